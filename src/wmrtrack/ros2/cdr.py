"""The serialized (CDR) bytes of the messages the nodes exchange each control period.

Converting a message between rclpy's Python objects and its bytes is most of
a period's cost in Python: taking an ``nav_msgs/Odometry`` as a message
object costs about 110 µs here, its bytes about 20 µs; publishing it, 28 µs
against 7 µs for its bytes.  So the nodes publish bytes and subscribe raw:

* :class:`Filled`: a message serialized once by rclpy, with the fields that
  change each period (a stamp, a pose, a command) written into those bytes
  in place.  Where each field lies is found by serializing the message with
  a distinct marker in every such field (no layout is assumed), and the
  result is checked by deserializing it once with rclpy.
* :class:`Reader`: the fields a node needs, read from a received message's
  bytes by walking its CDR layout (plain CDR, little endian: what the
  middleware sends here).  The first message is also deserialized by rclpy
  and the two compared; bytes of another encoding, or a disagreement, are
  read through rclpy from then on.

Plain CDR (XCDR1): a 4-byte encapsulation header (``00 01``: little
endian), then the fields in order, each aligned to its own size counted
from the end of that header; a string is a uint32 length (its NUL included)
and its bytes, a sequence a uint32 count and its elements.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from typing import Any

__all__ = [
    "CLOCK_FIELDS",
    "ODOMETRY_FIELDS",
    "TWIST_FIELDS",
    "TWIST_STAMPED_FIELDS",
    "Filled",
    "Outgoing",
    "Reader",
    "array_fields",
    "float64_array",
    "joint_state_fields",
    "odometry",
    "twist",
    "twist_stamped",
]

CDR_LE = b"\x00\x01"
"""Encapsulation of plain CDR, little endian."""

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_POSE = struct.Struct("<7d")
_TWIST = struct.Struct("<6d")
_KINDS = {"d": struct.Struct("<d"), "i": struct.Struct("<i"), "I": struct.Struct("<I")}


def _stamp(prefix: str) -> list[tuple[str, str]]:
    return [(f"{prefix}.sec", "i"), (f"{prefix}.nanosec", "I")]


ODOMETRY_FIELDS = (
    _stamp("header.stamp")
    + [(f"pose.pose.position.{c}", "d") for c in "xy"]
    + [(f"pose.pose.orientation.{c}", "d") for c in "xyzw"]
    + [("twist.twist.linear.x", "d"), ("twist.twist.angular.z", "d")]
)
"""The ``nav_msgs/Odometry`` fields the nodes change each period, in :func:`odometry`'s order
(as :class:`Filled` takes them: dotted path, kind)."""
CLOCK_FIELDS = _stamp("clock")
"""``rosgraph_msgs/Clock``: sec, nanosec."""
TWIST_FIELDS = [("linear.x", "d"), ("angular.z", "d")]
"""``geometry_msgs/Twist``: linear.x, angular.z."""
TWIST_STAMPED_FIELDS = _stamp("header.stamp") + [(f"twist.{f}", k) for f, k in TWIST_FIELDS]
"""``geometry_msgs/TwistStamped``: the stamp, linear.x, angular.z."""


def array_fields(n: int) -> list[tuple[str, str]]:
    """``std_msgs/Float64MultiArray``'s ``data`` of ``n`` values."""
    return [(f"data[{i}]", "d") for i in range(n)]


def joint_state_fields(n: int) -> list[tuple[str, str]]:
    """``sensor_msgs/JointState`` of ``n`` joints: the stamp, the positions, the velocities."""
    return (
        _stamp("header.stamp")
        + [(f"position[{i}]", "d") for i in range(n)]
        + [(f"velocity[{i}]", "d") for i in range(n)]
    )


class Unsupported(ValueError):
    """Bytes this module does not read (another encoding, a short buffer)."""


# --- reading ------------------------------------------------------------------------------------


def _align(pos: int, size: int) -> int:
    """``pos`` moved up to a multiple of ``size`` counted from the end of the 4-byte header."""
    return pos + (-(pos - 4)) % size


def _after_string(buf: bytes, pos: int) -> int:
    pos = _align(pos, 4)
    (n,) = _U32.unpack_from(buf, pos)
    return pos + 4 + n


def _body(buf: bytes) -> None:
    if buf[:2] != CDR_LE:
        raise Unsupported(f"encapsulation {bytes(buf[:2]).hex()}: not plain little-endian CDR")


def odometry(buf: bytes) -> tuple[float, ...]:
    """``nav_msgs/Odometry``: (stamp sec, nanosec, x, y, q.x, q.y, q.z, q.w, linear.x, angular.z)."""
    _body(buf)
    sec, nsec = _STAMP.unpack_from(buf, 4)
    pos = _after_string(buf, 12)  # header.frame_id
    pos = _align(_after_string(buf, pos), 8)  # child_frame_id
    x, y, _z, qx, qy, qz, qw = _POSE.unpack_from(buf, pos)
    vx, _vy, _vz, _wx, _wy, wz = _TWIST.unpack_from(buf, pos + 8 * (7 + 36))  # after the covariance
    return (sec, nsec, x, y, qx, qy, qz, qw, vx, wz)


def float64_array(buf: bytes) -> tuple[float, ...]:
    """``std_msgs/Float64MultiArray``: its ``data``."""
    _body(buf)
    (dims,) = _U32.unpack_from(buf, 4)
    pos = 8
    for _ in range(dims):  # label, size, stride
        pos = _align(_after_string(buf, pos), 4) + 8
    pos = _align(pos, 4) + 4  # data_offset
    (n,) = _U32.unpack_from(buf, pos)
    return struct.unpack_from(f"<{n}d", buf, _align(pos + 4, 8))


def twist(buf: bytes) -> tuple[float, ...]:
    """``geometry_msgs/Twist``: (linear.x, angular.z)."""
    _body(buf)
    vx, _vy, _vz, _wx, _wy, wz = _TWIST.unpack_from(buf, 4)
    return (vx, wz)


def twist_stamped(buf: bytes) -> tuple[float, ...]:
    """``geometry_msgs/TwistStamped``: (linear.x, angular.z)."""
    _body(buf)
    vx, _vy, _vz, _wx, _wy, wz = _TWIST.unpack_from(buf, _align(_after_string(buf, 12), 8))
    return (vx, wz)


def _odometry_of(m: Any) -> tuple[float, ...]:
    p, q, t = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    return (m.header.stamp.sec, m.header.stamp.nanosec, p.x, p.y, q.x, q.y, q.z, q.w, t.linear.x, t.angular.z)


_FROM_MESSAGE: dict[Callable[[bytes], tuple[float, ...]], Callable[[Any], tuple[float, ...]]] = {
    odometry: _odometry_of,
    float64_array: lambda m: tuple(m.data),
    twist: lambda m: (m.linear.x, m.angular.z),
    twist_stamped: lambda m: (m.twist.linear.x, m.twist.angular.z),
}


def _same(a: Sequence[float], b: Sequence[float]) -> bool:
    """Equal value for value, NaN where the other has NaN."""
    return len(a) == len(b) and all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b))


class Reader:
    """Reads ``fields`` (one of this module's readers: :func:`odometry`, ...) from a
    raw subscription's bytes; through rclpy's deserialization where the bytes are
    not read here, and once at first to check the walk."""

    def __init__(self, msg_type: type, fields: Callable[[bytes], tuple[float, ...]]):
        self.msg_type = msg_type
        self.fields = fields
        self._of_message = _FROM_MESSAGE[fields]
        self.checked = False  # the first message compared
        self.fast = True  # the walk agreed with rclpy

    def through_rclpy(self, buf: bytes) -> tuple[float, ...]:
        """The fields, read by deserializing ``buf`` into a message object."""
        from rclpy.serialization import deserialize_message

        return self._of_message(deserialize_message(buf, self.msg_type))

    def __call__(self, buf: bytes) -> tuple[float, ...]:
        if self.checked and self.fast:
            try:
                return self.fields(buf)
            except (Unsupported, struct.error):
                return self.through_rclpy(buf)
        ref = self.through_rclpy(buf)
        if self.fast:  # not checked yet
            try:
                got = self.fields(buf)
            except (Unsupported, struct.error):
                return ref  # another encoding: checked on the next message
            self.checked = True
            if not _same(got, ref):  # pragma: no cover - a layout this module misreads
                import warnings

                self.fast = False
                warnings.warn(f"{self.msg_type.__name__}: bytes read through rclpy", stacklevel=2)
        return ref


# --- writing ------------------------------------------------------------------------------------


def _resolve(msg: Any, path: str) -> tuple[Any, str | int]:
    """(container, attribute name or index) of ``path`` ("pose.pose.position.x", "data[1]")."""
    *parents, last = path.split(".")
    obj = msg
    for name in parents:
        obj = getattr(obj, name)
    if last.endswith("]"):
        name, index = last[:-1].split("[")
        return getattr(obj, name), int(index)
    return obj, last


def _assign(msg: Any, path: str, value: Any) -> None:
    obj, key = _resolve(msg, path)
    if isinstance(key, int):
        obj[key] = value
    else:
        setattr(obj, key, value)


def _marker(kind: str, i: int) -> int | float:
    """A value of ``kind`` whose bytes occur nowhere else in a message (checked)."""
    if kind == "d":
        return struct.unpack("<d", struct.pack("<Q", 0x4A5B6C7D_1F2E3D00 + 7 * i))[0]
    return 0x3B6C5D00 + 7 * i  # an int32 and a nanosec below 1e9 alike


def _exact(buf: bytes, msg_type: type) -> bytes:
    """``buf`` without the bytes rclpy's serialization may leave beyond the message's
    end (4 for a ``sensor_msgs/JointState``, which strict readers such as
    rosbags refuse): its shortest head that still deserializes to the same message."""
    from rclpy.serialization import deserialize_message

    whole = deserialize_message(buf, msg_type)
    for size in range(max(4, len(buf) - 8), len(buf)):
        try:
            if deserialize_message(buf[:size], msg_type) == whole:
                return buf[:size]
        except Exception:  # rclpy's error for a buffer too short
            continue
    return buf


class Filled:
    """``msg``'s serialized bytes, made once, with ``fields`` (dotted paths into the
    message, each with its kind: ``"d"`` float64, ``"i"`` int32, ``"I"`` uint32)
    written in place by :meth:`bytes_of`.  The other fields keep the values
    ``msg`` has when this is made.  Raises :class:`Unsupported` where the fields
    cannot be placed (then publish the message object)."""

    def __init__(self, msg: Any, fields: Sequence[tuple[str, str]]):
        from rclpy.serialization import deserialize_message, serialize_message

        msg = deserialize_message(serialize_message(msg), type(msg))  # a copy, for the markers
        for i, (path, kind) in enumerate(fields):
            _assign(msg, path, _marker(kind, i))
        buf = bytearray(_exact(serialize_message(msg), type(msg)))
        runs: list[list[Any]] = []  # [kind, offset, count]: fields side by side, written in one pack
        for i, (path, kind) in enumerate(fields):
            packed = _KINDS[kind].pack(_marker(kind, i))
            at = buf.find(packed)
            if at < 0 or buf.find(packed, at + 1) >= 0:
                raise Unsupported(f"{type(msg).__name__}.{path}: not found once in its bytes")
            last = runs[-1] if runs else None
            if last and last[0] == kind and last[1] + last[2] * _KINDS[kind].size == at:
                last[2] += 1
            else:
                runs.append([kind, at, 1])
        self._writes = []
        start = 0
        for kind, at, count in runs:
            self._writes.append((struct.Struct(f"<{count}{kind}").pack_into, at, start, start + count))
            start += count
        self._buf = buf
        self._type = type(msg)
        self._fields = list(fields)
        # the check: values written here read back by rclpy
        probe = [float(i) + 0.25 if kind == "d" else i + 1 for i, (_, kind) in enumerate(fields)]
        back = deserialize_message(self.bytes_of(*probe), self._type)
        for (path, _), want in zip(fields, probe):
            obj, key = _resolve(back, path)
            got = obj[key] if isinstance(key, int) else getattr(obj, key)
            if got != want:
                raise Unsupported(f"{self._type.__name__}.{path}: wrote {want}, rclpy read {got}")

    def bytes_of(self, *values: float | int) -> bytes:
        """The message's bytes with ``values`` in ``fields``' order."""
        buf = self._buf
        for pack_into, at, start, end in self._writes:
            pack_into(buf, at, *values[start:end])
        return bytes(buf)


class Outgoing:
    """A publisher of one message of which only ``fields`` (as :class:`Filled` takes
    them) change: :meth:`publish` sends the bytes of a :class:`Filled`, or, where
    the fields cannot be placed, ``msg`` itself filled in place."""

    def __init__(self, publisher: Any, msg: Any, fields: Sequence[tuple[str, str]]):
        self.publisher = publisher
        self.msg = msg
        self._paths = [path for path, _ in fields]
        try:
            self.filled: Filled | None = Filled(msg, fields)
        except Unsupported:  # a field not found once in the bytes
            self.filled = None

    def publish(self, *values: float | int) -> None:
        """Publish the message with ``values`` in ``fields``' order."""
        if self.filled is not None:
            self.publisher.publish(self.filled.bytes_of(*values))
            return
        for path, value in zip(self._paths, values):
            _assign(self.msg, path, value)
        self.publisher.publish(self.msg)
