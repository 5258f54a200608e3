"""The per-period messages as bytes (wmrtrack.ros2.cdr): what is read from a
message's bytes equals rclpy's deserialization, for every alignment the
strings before the fields can leave, and what is written into a serialized
message is what rclpy (and rosbags, a strict reader) read back."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("nav_msgs.msg")

from geometry_msgs.msg import Twist, TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402

from wmrtrack.ros2 import cdr  # noqa: E402

NAMES = ["", "o", "od", "odo", "odom", "base_lnk", "base_link", "a_frame_of_13"]
ODD = [0.1, -2.5, -0.0, math.inf, 1e-300, 3.0, -7.25, math.nan]


def _bits(values):
    return [struct.pack("<d", float(v)) for v in values]


@pytest.mark.parametrize("frame", NAMES)
def test_odometry_read_from_its_bytes_equals_rclpy(frame):
    for child in NAMES:
        m = Odometry()
        m.header.frame_id, m.child_frame_id = frame, child
        m.header.stamp.sec, m.header.stamp.nanosec = 1234, 999_999_999
        p, q = m.pose.pose.position, m.pose.pose.orientation
        p.x, p.y, p.z = ODD[0], ODD[1], 5.0
        q.x, q.y, q.z, q.w = ODD[2], ODD[3], ODD[4], ODD[5]
        m.pose.covariance = np.arange(36.0)
        m.twist.twist.linear.x, m.twist.twist.linear.y = ODD[6], 9.0
        m.twist.twist.angular.z = ODD[7]
        got = cdr.odometry(serialize_message(m))
        want = cdr._odometry_of(deserialize_message(serialize_message(m), Odometry))
        assert got[:2] == (1234, 999_999_999)
        assert _bits(got[2:]) == _bits(want[2:]) == _bits([*ODD[:6], ODD[6], ODD[7]])


@pytest.mark.parametrize("label", NAMES)
def test_float64_arrays_and_twists_read_from_their_bytes(label):
    data = [float(i) - 0.5 for i in range(30)] + ODD
    f = Float64MultiArray()
    f.data = data
    f.layout.dim = [MultiArrayDimension(label=label, size=38, stride=38)] * 2
    f.layout.data_offset = 3
    assert _bits(cdr.float64_array(serialize_message(f))) == _bits(data)
    ts = TwistStamped()
    ts.header.frame_id = label
    ts.twist.linear.x, ts.twist.angular.z, ts.twist.angular.y = -0.0, 2.5, 8.0
    assert _bits(cdr.twist_stamped(serialize_message(ts))) == _bits([-0.0, 2.5])
    t = Twist()
    t.linear.x, t.angular.z, t.linear.y = 1.5, -3.0, 8.0
    assert cdr.twist(serialize_message(t)) == (1.5, -3.0)


def test_a_reader_falls_back_to_rclpy_on_bytes_of_another_encoding():
    rosbags = pytest.importorskip("rosbags.typesys")
    store = rosbags.get_typestore(rosbags.Stores.LATEST)
    F = store.types["std_msgs/msg/Float64MultiArray"]
    L = store.types["std_msgs/msg/MultiArrayLayout"]
    msg = F(layout=L(dim=[], data_offset=0), data=np.array([1.0, -2.0, 3.5]))
    big = bytes(store.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray", little_endian=False))
    assert big[:2] == b"\x00\x00"
    with pytest.raises(cdr.Unsupported):
        cdr.float64_array(big)
    read = cdr.Reader(Float64MultiArray, cdr.float64_array)
    little = serialize_message(Float64MultiArray(data=[4.0, 5.0]))
    assert read(little) == (4.0, 5.0)  # checked against rclpy, then read from the bytes
    assert read.checked and read.fast
    assert read(big) == (1.0, -2.0, 3.5)  # through rclpy
    assert read(little) == (4.0, 5.0)


def test_filled_bytes_are_the_message_with_the_values_written():
    js = JointState()
    js.name = ["wheel_left_joint", "wheel_right_joint"]
    js.position = [0.0, 0.0]
    js.velocity = [0.0, 0.0]
    fields = [("header.stamp.sec", "i"), ("header.stamp.nanosec", "I")]
    fields += [(f"position[{i}]", "d") for i in range(2)] + [(f"velocity[{i}]", "d") for i in range(2)]
    filled = cdr.Filled(js, fields)
    assert js.position.tolist() == [0.0, 0.0]  # the message given is left as it was
    for values in [(7, 5, 1.0, -2.0, 3.0, -0.0), (-3, 999_999_999, math.nan, math.inf, 1e-310, 4.0)]:
        raw = filled.bytes_of(*values)
        back = deserialize_message(raw, JointState)
        assert (back.header.stamp.sec, back.header.stamp.nanosec) == values[:2]
        assert _bits([*back.position, *back.velocity]) == _bits(values[2:])
        assert back.name == js.name and len(back.effort) == 0
        assert cdr._exact(raw, JointState) == raw  # nothing past the message's end
    rosbags = pytest.importorskip("rosbags.typesys")
    store = rosbags.get_typestore(rosbags.Stores.LATEST)
    read = store.deserialize_cdr(filled.bytes_of(1, 2, 0.5, 0.25, 0.125, 1.5), "sensor_msgs/msg/JointState")
    assert list(read.velocity) == [0.125, 1.5]


def test_a_field_that_is_not_in_the_bytes_once_is_refused():
    with pytest.raises(cdr.Unsupported, match="not found once"):
        cdr.Filled(Float64MultiArray(data=[0.0]), [("layout.data_offset", "I"), ("layout.data_offset", "I")])


class _Sink:
    def __init__(self):
        self.sent = []

    def publish(self, msg):
        self.sent.append(msg if isinstance(msg, bytes) else serialize_message(msg))


def test_outgoing_sends_bytes_or_where_the_fields_cannot_be_placed_the_message():
    sink = _Sink()
    out = cdr.Outgoing(sink, Float64MultiArray(data=[0.0, 0.0]), [("data[0]", "d"), ("data[1]", "d")])
    assert out.filled is not None
    out.publish(1.5, -2.0)
    # a field given twice cannot be placed: the message object is filled and sent instead
    slow = cdr.Outgoing(
        sink, Float64MultiArray(data=[0.0, 0.0]), [("data[0]", "d"), ("data[0]", "d"), ("data[1]", "d")]
    )
    assert slow.filled is None
    slow.publish(9.0, 1.5, -2.0)
    assert isinstance(sink.sent[0], bytes)
    assert [list(deserialize_message(b, Float64MultiArray).data) for b in sink.sent] == [[1.5, -2.0]] * 2
