"""``wmrtrack_planner``: a stand-in for a planner (tests and examples), publishing ``nav_msgs/Path``.

At the first ``/odom`` message it publishes a path from the robot's pose
then (heading along it): in the robot's frame, u forward and w to the left,
w = A (1 - cos(u / lam)) (A = 1 m, lam = 3 m), a pose every ``step`` [m].
At the first odometry stamped ``second_at`` [s] or later (the odometry's
clock) it publishes a second path from the robot's pose then: a quarter
circle of radius 3 m to the left, then straight on.  Each path is long
enough for ``path_speed`` until the next or ``t_final`` (+ 3 m).  With
``grid`` > 0 the poses are snapped to grid cells of that size, with the
corner cell between diagonal neighbours: a grid planner's staircase.

With ``subscribers`` > 0 a path is held (and made at a later odometry's
pose) until that many subscriptions have matched the path topic: a volatile
subscriber, such as Nav2's or the bag recorder's, gets only what is
published after it matched.

Paths are stamped with the node's clock (``use_sim_time`` follows
``/clock``), in ``frame`` (``odom``, or e.g. ``map`` with ``map_to_odom``,
tf's map -> odom transform X, Y, YAW), reliable and transient local.
"""

from __future__ import annotations

import math
import signal
from collections.abc import Iterable
from typing import Any

import numpy as np

from wmrtrack.ros2.interface import ODOM_TOPIC, unwrap, yaw_of

__all__ = ["PARAMETERS", "PLANNER_NODE", "first_path", "grid_path", "run_planner", "second_path"]

PLANNER_NODE = "wmrtrack_planner"

PARAMETERS: dict[str, tuple[Any, str]] = {
    "path_topic": ("/plan", "nav_msgs/Path out"),
    "odom_topic": (ODOM_TOPIC, "odometry in (the robot's pose)"),
    "frame": ("odom", "frame_id of the paths"),
    "map_to_odom": ([0.0, 0.0, 0.0], "tf's frame -> odom transform X, Y, YAW, when frame is not odom"),
    "second_at": (-1.0, "publish the second path at this odometry time [s] (< 0: none)"),
    "path_speed": (0.5, "the speed the paths are followed at [m/s] (their lengths)"),
    "t_final": (60.0, "the run's end [s] (the lengths)"),
    "step": (0.05, "pose spacing [m]"),
    "grid": (0.0, "> 0: snap the poses to grid cells of this size [m] (a staircase)"),
    "subscribers": (0, "hold each path until this many subscriptions have matched the path topic"),
}


def _local(u: np.ndarray, w: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    return np.column_stack([x + c * u - s * w, y + s * u + c * w])


def first_path(pose: tuple[float, float, float], length: float, step: float) -> np.ndarray:
    """(n, 2) poses of the first path from ``pose`` (x, y [m], heading [rad])."""
    u = np.arange(0.0, length + 0.5 * step, step)
    return _local(u, 1.0 * (1.0 - np.cos(u / 3.0)), pose)


def second_path(pose: tuple[float, float, float], length: float, step: float) -> np.ndarray:
    """(n, 2) poses of the second path: a quarter circle of radius 3 m to the left, then straight."""
    R = 3.0
    arc = 0.5 * math.pi * R
    s = np.arange(0.0, max(length, arc + step) + 0.5 * step, step)
    on_arc = s <= arc
    phi = np.where(on_arc, s / R, 0.5 * math.pi)
    u = np.where(on_arc, R * np.sin(phi), R)
    w = np.where(on_arc, R * (1.0 - np.cos(phi)), R + (s - arc))
    return _local(u, w, pose)


def grid_path(points: np.ndarray, cell: float) -> np.ndarray:
    """``points`` snapped to grid cells of ``cell`` [m], 4-connected (the corner
    cell inserted between diagonal neighbours), repeated cells dropped."""
    cells = np.round(np.asarray(points) / cell).astype(np.int64)
    out: list[np.ndarray] = []
    for c in cells:
        if out and np.array_equal(c, out[-1]):
            continue
        if out:
            d = c - out[-1]
            while abs(d[0]) + abs(d[1]) > 1:  # walk cell by cell: x first, then y
                nxt = out[-1].copy()
                if d[0] != 0:
                    nxt[0] += int(np.sign(d[0]))
                else:
                    nxt[1] += int(np.sign(d[1]))
                out.append(nxt)
                d = c - out[-1]
        out.append(c)
    return np.asarray(out, dtype=np.float64) * cell


def run_planner(ros_args: Iterable[str] = (), **defaults: Any) -> int:
    """Start the node and spin until SIGINT or SIGTERM."""
    from wmrtrack.ros2.support import import_rclpy, node_context

    import_rclpy()
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))
    with node_context(list(ros_args)) as rclpy:
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry, Path
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from wmrtrack.ros2.interface import quaternion_of
        from wmrtrack.ros2.support import make_executor

        node = Node(PLANNER_NODE)
        for name, (value, _meaning) in PARAMETERS.items():
            node.declare_parameter(name, defaults.get(name, value))
        p = {name: node.get_parameter(name).value for name in PARAMETERS}
        latched = QoSProfile(
            depth=1,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        pub = node.create_publisher(Path, p["path_topic"], latched)
        X, Y, YAW = (float(v) for v in p["map_to_odom"])
        sent: list[str] = []
        yaw: list[float | None] = [None]

        def publish(points: np.ndarray) -> None:
            if float(p["grid"]) > 0:
                points = grid_path(points, float(p["grid"]))
            if p["frame"] != "odom":  # p_frame = R(YAW) p_odom + (X, Y)
                c, s = math.cos(YAW), math.sin(YAW)
                points = np.column_stack(
                    [X + c * points[:, 0] - s * points[:, 1], Y + s * points[:, 0] + c * points[:, 1]]
                )
            msg = Path()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.header.frame_id = p["frame"]
            d = np.diff(points, axis=0)
            heading = np.append(np.arctan2(d[:, 1], d[:, 0]), math.atan2(d[-1, 1], d[-1, 0]))
            poses = []
            for (x, y), h in zip(points, heading):
                ps = PoseStamped()
                ps.header = msg.header
                ps.pose.position.x, ps.pose.position.y = float(x), float(y)
                q = ps.pose.orientation
                q.x, q.y, q.z, q.w = quaternion_of(float(h))
                poses.append(ps)
            msg.poses = poses
            pub.publish(msg)

        def on_odometry(msg) -> None:
            q = msg.pose.pose.orientation
            yaw[0] = unwrap(yaw_of(q.x, q.y, q.z, q.w), yaw[0])
            pose = (msg.pose.pose.position.x, msg.pose.pose.position.y, yaw[0])
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            speed, t_final, second = float(p["path_speed"]), float(p["t_final"]), float(p["second_at"])
            if pub.get_subscription_count() < int(p["subscribers"]):
                return  # a volatile subscriber not yet matched would miss it: a later pose's path
            if not sent:
                until = second if second >= 0 else t_final
                publish(first_path(pose, speed * max(until - t, 0.0) + 3.0, float(p["step"])))
                sent.append("first")
            elif len(sent) == 1 and second >= 0 and t >= second:
                publish(second_path(pose, speed * max(t_final - t, 0.0) + 3.0, float(p["step"])))
                sent.append("second")

        reliable = QoSProfile(
            depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
        )
        node.create_subscription(Odometry, p["odom_topic"], on_odometry, reliable)
        executor = make_executor()
        executor.add_node(node)
        try:
            while not stop and rclpy.ok():
                executor.spin_once(timeout_sec=0.05)
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
    return 0
