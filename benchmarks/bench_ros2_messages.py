"""The ROS 2 nodes' per-period messages: rclpy's message objects against their
bytes (:mod:`wmrtrack.ros2.cdr`), side by side in one process.

For each message a node sends or takes every control period (the sim's
``/odom``, ``/joint_states`` and ``/clock``; the controller's effort command
and ``~/tracking``), microseconds per message of:

* **publish**: the message object filled in place and published (what the
  nodes did before), against :class:`~wmrtrack.ros2.cdr.Outgoing`'s
  bytes with the fields written in place and published as bytes.  A
  publisher with no subscriber: the serialization and rmw's publish, no
  delivery.
* **read**: rclpy's deserialization into a message object and the fields a
  node uses taken from it (what a subscription's callback got before),
  against :class:`~wmrtrack.ros2.cdr.Reader` on the same bytes.

Interleaved rounds of ``--calls`` calls each; medians of the rounds and of
the per-round ratios (message object / bytes).  rclpy starts a DDS
participant, so the measurement runs in a loopback-only network namespace
(the script re-runs itself there).

Run::

    python benchmarks/bench_ros2_messages.py [--rounds 5] [--calls 5000] [--results [PATH]]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

from _results import Results, add_results_argument


def _measure(rounds: int, calls: int) -> dict:
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from wmrtrack.ros2 import cdr
    from wmrtrack.ros2.interface import TRACKING_FIELDS

    rclpy.init()
    node = rclpy.create_node("bench_messages")
    qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
    n_trk = len(TRACKING_FIELDS)

    def odom_msg():
        m = Odometry()
        m.header.frame_id, m.child_frame_id = "odom", "base_link"
        m.pose.covariance = [1e-6 if i % 7 == 0 else 0.0 for i in range(36)]
        m.twist.covariance = [1e-6 if i % 7 == 0 else 0.0 for i in range(36)]
        return m

    def joints_msg():
        m = JointState()
        m.name = ["wheel_left_joint", "wheel_right_joint"]
        m.position, m.velocity = [0.0, 0.0], [0.0, 0.0]
        return m

    def fill_odom(m, k):
        m.header.stamp.sec, m.header.stamp.nanosec = k, 1000 * k
        p, q = m.pose.pose.position, m.pose.pose.orientation
        p.x, p.y = 0.001 * k, 2.0
        q.x, q.y, q.z, q.w = 0.0, 0.0, 0.1, 0.99
        m.twist.twist.linear.x, m.twist.twist.angular.z = 0.5, 0.1

    def fill_joints(m, k):
        m.header.stamp.sec, m.header.stamp.nanosec = k, 1000 * k
        m.position[0], m.position[1], m.velocity[0], m.velocity[1] = 0.1 * k, 0.2, 3.0, 4.0

    def fill_clock(m, k):
        m.clock.sec, m.clock.nanosec = k, 1000 * k

    def fill_array(m, k):
        d = m.data
        for i in range(len(d)):
            d[i] = 0.5 * k + i

    kinds = {  # name: (type, a message, fill it for period k, the fields that change, their values)
        "odometry": (
            Odometry,
            odom_msg,
            fill_odom,
            cdr.ODOMETRY_FIELDS,
            lambda k: (k, 1000 * k, 0.001 * k, 2.0, 0.0, 0.0, 0.1, 0.99, 0.5, 0.1),
        ),
        "joint_states": (
            JointState,
            joints_msg,
            fill_joints,
            cdr.joint_state_fields(2),
            lambda k: (k, 1000 * k, 0.1 * k, 0.2, 3.0, 4.0),
        ),
        "clock": (Clock, Clock, fill_clock, cdr.CLOCK_FIELDS, lambda k: (k, 1000 * k)),
        "command": (
            Float64MultiArray,
            lambda: Float64MultiArray(data=[0.0, 0.0]),
            fill_array,
            cdr.array_fields(2),
            lambda k: (0.5 * k, 0.5 * k + 1),
        ),
        "tracking": (
            Float64MultiArray,
            lambda: Float64MultiArray(data=[0.0] * n_trk),
            fill_array,
            cdr.array_fields(n_trk),
            lambda k: tuple(0.5 * k + i for i in range(n_trk)),
        ),
    }
    readers = {"odometry": cdr.odometry, "command": cdr.float64_array, "tracking": cdr.float64_array}
    times: dict[str, list[float]] = {}
    for r in range(rounds):
        for name, (msg_type, make, fill, fields, values) in kinds.items():
            pub = node.create_publisher(msg_type, f"/bench_{name}_{r}", qos)
            msg = make()
            t0 = time.perf_counter()
            for k in range(calls):
                fill(msg, k)
                pub.publish(msg)
            times.setdefault(f"{name}_publish_object_us", []).append((time.perf_counter() - t0) / calls * 1e6)
            out = cdr.Outgoing(pub, make(), fields)
            assert out.filled is not None, name
            vals = [values(k) for k in range(calls)]
            t0 = time.perf_counter()
            for v in vals:
                out.publish(*v)
            times.setdefault(f"{name}_publish_bytes_us", []).append((time.perf_counter() - t0) / calls * 1e6)
            node.destroy_publisher(pub)
            if name not in readers:
                continue
            m = make()
            fill(m, 7)
            raw = serialize_message(m)
            read = cdr.Reader(msg_type, readers[name])
            t0 = time.perf_counter()
            for _ in range(calls):
                read.through_rclpy(raw)  # a message object, and the fields a node uses from it
            times.setdefault(f"{name}_read_object_us", []).append((time.perf_counter() - t0) / calls * 1e6)
            read(raw)  # the first message: checked against rclpy
            t0 = time.perf_counter()
            for _ in range(calls):
                read(raw)
            times.setdefault(f"{name}_read_bytes_us", []).append((time.perf_counter() - t0) / calls * 1e6)
            assert read.fast and read(raw) == read.through_rclpy(raw), name
    node.destroy_node()
    rclpy.shutdown()
    return times


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--calls", type=int, default=5000)
    ap.add_argument("--inside", action="store_true", help=argparse.SUPPRESS)
    add_results_argument(ap, "bench_ros2_messages")
    args = ap.parse_args(argv)
    if args.inside:
        print(json.dumps(_measure(args.rounds, args.calls)))
        return 0
    from wmrtrack.ros2.isolation import LoopbackNamespace

    rec = Results("bench_ros2_messages", argv=None if argv is None else [__file__, *argv])
    cmd = [sys.executable, __file__, "--inside", "--rounds", str(args.rounds), "--calls", str(args.calls)]
    with LoopbackNamespace() as ns:
        done = ns.run(cmd, capture_output=True, text=True, timeout=1800)
    if done.returncode != 0:
        raise SystemExit(done.stderr.strip()[-2000:])
    times = json.loads(done.stdout.strip().splitlines()[-1])
    print(f"microseconds per message, medians of {args.rounds} rounds of {args.calls} calls")
    print(f"  {'message':14s} {'what':8s} {'object':>8s} {'bytes':>8s} {'object / bytes':>15s}")
    for key in [k for k in times if k.endswith("_object_us")]:
        name, what = key[: -len("_object_us")].rsplit("_", 1)
        obj, raw = times[key], times[key.replace("_object_", "_bytes_")]
        ratios = [a / b for a, b in zip(obj, raw)]
        print(
            f"  {name:14s} {what:8s} {statistics.median(obj):8.2f} {statistics.median(raw):8.2f} "
            f"{statistics.median(ratios):14.1f}x"
        )
        rec.figure(f"{name}_{what}_object_us", statistics.median(obj), "us", values=obj)
        rec.figure(f"{name}_{what}_bytes_us", statistics.median(raw), "us", values=raw)
        rec.figure(f"{name}_{what}_object_over_bytes", statistics.median(ratios), "x", values=ratios)
    if args.results:
        print(f"wrote {rec.write(args.results)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
