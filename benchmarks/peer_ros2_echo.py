"""The floor of a Python round trip over DDS: two bare rclpy nodes, nothing else.

``pinger`` publishes a 2-entry ``std_msgs/Float64MultiArray`` (the size of an
effort command) on ``/floor_ping`` at a fixed rate; ``echo`` publishes each
one back on ``/floor_pong`` from its callback; the pinger measures publish ->
echo received on the steady clock.  Same QoS (reliable, keep last 10), the
same ``SingleThreadedExecutor`` and the same rclpy as ``wmrtrack ros2``.  A
period is missed, as in ``bench_ros2.py``, when its echo comes after the
next ping.  The nodes do no work besides the echo, so this is what the
middleware and rclpy cost alone: the peer the ROS 2 latencies are read
against.

Run only inside a loopback-only namespace (``bench_ros2.py --cases floor100``
starts both roles through ``wmrtrack.ros2.isolation.LoopbackNamespace``)::

    python benchmarks/peer_ros2_echo.py echo
    python benchmarks/peer_ros2_echo.py pinger --rate 100 --seconds 60   # prints JSON
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("role", choices=["echo", "pinger"])
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args(argv)

    import os

    from wmrtrack.ros2.isolation import require_isolation

    os.environ["WMRTRACK_ROS2_REQUIRE_ISOLATION"] = "1"  # refuse on any network but loopback
    require_isolation()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    rclpy.init()
    qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
    node = Node(f"floor_{args.role}")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    if args.role == "echo":
        pub = node.create_publisher(Float64MultiArray, "/floor_pong", qos)
        node.create_subscription(Float64MultiArray, "/floor_ping", pub.publish, qos)
        try:
            executor.spin()
        except KeyboardInterrupt:
            pass
        finally:
            rclpy.try_shutdown()
        return
    pub = node.create_publisher(Float64MultiArray, "/floor_ping", qos)
    back = {}  # ping index -> steady time the echo arrived

    def on_pong(msg):
        back.setdefault(int(msg.data[0]), time.monotonic())

    sub = node.create_subscription(Float64MultiArray, "/floor_pong", on_pong, qos)
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() == 0 or sub.get_publisher_count() == 0:
        if time.monotonic() > deadline:
            raise SystemExit("no echo node within 30 s")
        executor.spin_once(timeout_sec=0.02)
    end = time.monotonic() + 0.5  # the echo's matching of our endpoints
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
    period = 1.0 / args.rate
    n = round(args.seconds * args.rate)
    sent = np.empty(n)
    start = time.monotonic()
    for k in range(n):
        msg = Float64MultiArray()
        msg.data = [float(k), 0.0]
        sent[k] = time.monotonic()
        pub.publish(msg)
        due = start + (k + 1) * period
        while (left := due - time.monotonic()) > 0:
            executor.spin_once(timeout_sec=left)
    end = time.monotonic() + 0.2
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
    got = np.array([back.get(k, np.inf) for k in range(n)])
    nxt = np.append(sent[1:], np.inf)
    answered = np.isfinite(got)
    lat = (got - sent)[answered] * 1e3
    q = np.percentile(lat, [50, 99, 99.9]) if lat.size else [np.nan] * 3
    print(
        json.dumps(
            {
                "periods": n,
                "missed": int(np.sum(~answered | (got > nxt))),
                "unanswered": int(np.sum(~answered)),
                "latency_ms": {"p50": q[0], "p99": q[1], "p99.9": q[2], "max": float(lat.max())},
            }
        )
    )
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
