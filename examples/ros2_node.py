"""A ROS 2 node that tracks a wmrtrack scenario's reference with ``wmrtrack.Controller``.

The node subscribes to odometry (``nav_msgs/Odometry``: the pose in the odom
frame, the twist in the robot's frame) and, at a fixed rate (the scenario's
``[simulation] control_period``, else ``dt``), publishes the wheel efforts
[N m] of one ``Controller.step`` as ``std_msgs/Float64MultiArray``
``[tau_left, tau_right]``, the message a ros2_control
``effort_controllers/JointGroupEffortController`` takes, so it drives a
differential drive whose wheel joints take efforts.  Time t is the node
clock's time since the first odometry message (the reference's t = 0).

Run (rclpy comes with a ROS 2 installation, not from PyPI)::

    pip install wmrtrack
    python examples/ros2_node.py --ros-args -p scenario:=scenario.toml \\
        -r odom:=/odom -r wheel_efforts:=/effort_controller/commands

Parameters: ``scenario`` (a wmrtrack TOML file; its ``[robot]`` is the
controller's nominal model, its ``[initial]`` chooses the rule gains).
Topics: ``odom`` (in), ``wheel_efforts`` (out).  Before the first odometry
message nothing is published; if odometry stops for longer than
``stale_after`` [s] (default 0.5) the node publishes zero efforts.
The logic is tested against a stand-in for rclpy (tests/test_ros2_example.py).
"""

from __future__ import annotations

import math
import sys

import rclpy
from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

import wmrtrack


def yaw_of(q) -> float:
    """Yaw [rad] of a geometry_msgs/Quaternion (x, y, z, w), in (-pi, pi]."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class TrackingNode(Node):
    """Odometry in, wheel efforts out, ``Controller.step`` at a fixed rate."""

    def __init__(self, scenario=None):
        super().__init__("wmrtrack_controller")
        self.declare_parameter("scenario", "scenario.toml")
        self.declare_parameter("stale_after", 0.5)
        if scenario is None:
            scenario = wmrtrack.load_scenario(self.get_parameter("scenario").value)
        self.controller = wmrtrack.Controller.from_scenario(scenario)
        self.stale_after = float(self.get_parameter("stale_after").value)
        self.state = None  # x, y, theta (continuous), v, omega
        self.stamp = None  # node time of the last odometry [ns]
        self.start = None  # node time of t = 0 [ns]
        self.publisher = self.create_publisher(Float64MultiArray, "wheel_efforts", 10)
        self.create_subscription(Odometry, "odom", self.on_odometry, 10)
        self.timer = self.create_timer(self.controller.period, self.on_timer)

    def now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def on_odometry(self, msg) -> None:
        p, tw = msg.pose.pose, msg.twist.twist
        yaw = yaw_of(p.orientation)
        if self.state is not None:  # continue the heading: no jump of 2 pi
            yaw = self.state[2] + math.remainder(yaw - self.state[2], 2.0 * math.pi)
        self.state = (p.position.x, p.position.y, yaw, tw.linear.x, tw.angular.z)
        self.stamp = self.now_ns()
        if self.start is None:
            self.start = self.stamp
            self.controller.reset()

    def on_timer(self) -> None:
        if self.state is None:
            return
        now = self.now_ns()
        msg = Float64MultiArray()
        if (now - self.stamp) * 1e-9 > self.stale_after:
            msg.data = [0.0, 0.0]
        else:
            tau_l, tau_r = self.controller.step((now - self.start) * 1e-9, *self.state)
            msg.data = [float(tau_l), float(tau_r)]
        self.publisher.publish(msg)


def main(args=None) -> None:
    rclpy.init(args=args)
    node = TrackingNode()
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    main(sys.argv)
