"""A bare peer robot for the controller node alone, as on a real stack where no
simulator runs: a minimal rclpy node that publishes ``nav_msgs/Odometry`` on
``/odom`` at a fixed rate and counts the controller's answers on
``/effort_controller/commands``.

The poses are the paper's reference itself (y = sin(0.5 x) + 0.5 x + 1 at
x = t m, the heading along it, v = |(1, y')|), stamped t = k period, so the
controller tracks and never faults.  The k-th command answers odometry k (the
controller answers each message once); a period is missed when its answer
comes after the next odometry is published.  Latency: odometry published ->
command received, steady clock.  Same QoS and executor as ``wmrtrack ros2``.

Run only inside a loopback-only namespace, beside ``wmrtrack ros2 controller``
(``bench_ros2.py --cases alone1000`` starts both through
``wmrtrack.ros2.isolation.LoopbackNamespace``)::

    python benchmarks/peer_ros2_robot.py --rate 1000 --seconds 60   # prints JSON
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args(argv)

    import os

    from wmrtrack.ros2.isolation import require_isolation

    os.environ["WMRTRACK_ROS2_REQUIRE_ISOLATION"] = "1"  # refuse on any network but loopback
    require_isolation()
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    rclpy.init()
    qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
    node = Node("peer_robot")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    pub = node.create_publisher(Odometry, "/odom", qos)
    got: list[float] = []
    sub = node.create_subscription(
        Float64MultiArray, "/effort_controller/commands", lambda msg: got.append(time.monotonic()), qos
    )
    deadline = time.monotonic() + 60.0
    while pub.get_subscription_count() == 0 or sub.get_publisher_count() == 0:
        if time.monotonic() > deadline:
            raise SystemExit("no controller node within 60 s")
        executor.spin_once(timeout_sec=0.02)
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
    period = 1.0 / args.rate
    n = round(args.seconds * args.rate)
    sent = np.empty(n)
    msg = Odometry()
    msg.header.frame_id = "odom"
    start = time.monotonic()
    for k in range(n):
        t = k * period
        slope = 0.5 * math.cos(0.5 * t) + 0.5
        yaw = math.atan(slope)
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), round((t - int(t)) * 1e9) % 1_000_000_000
        msg.pose.pose.position.x = t
        msg.pose.pose.position.y = math.sin(0.5 * t) + 0.5 * t + 1.0
        msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        msg.twist.twist.linear.x = math.hypot(1.0, slope)
        sent[k] = time.monotonic()
        pub.publish(msg)
        due = start + (k + 1) * period
        while (left := due - time.monotonic()) > 0:
            executor.spin_once(timeout_sec=left)
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
    back = np.full(n, np.inf)
    back[: min(n, len(got))] = got[:n]
    nxt = np.append(sent[1:], np.inf)
    answered = np.isfinite(back)
    lat = (back - sent)[answered] * 1e3
    q = np.percentile(lat, [50, 99, 99.9]) if lat.size else [np.nan] * 3
    print(
        json.dumps(
            {
                "periods": n,
                "missed": int(np.sum(~answered | (back > nxt))),
                "unanswered": int(np.sum(~answered)),
                "latency_ms": {
                    "p50": q[0],
                    "p99": q[1],
                    "p99.9": q[2],
                    "max": float(lat.max()) if lat.size else math.nan,
                },
            }
        )
    )
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
