"""A ROS 2 node tracking a wmrtrack scenario's reference: ``wmrtrack ros2 controller``.

A thin script over the command (see docs/ros2.md for topics, QoS and
parameters)::

    pip install 'wmrtrack[ros2]'          # or a ROS 2 installation's rclpy
    python examples/ros2_node.py scenario.toml                  # efforts to JointGroupEffortController
    python examples/ros2_node.py scenario.toml --mode velocity  # cmd_vel to diff_drive_controller
    python examples/ros2_node.py scenario.toml --ros-args -r /odom:=/robot/odom

The node subscribes to ``nav_msgs/Odometry`` on ``/odom`` and answers each
message with one control update of the scenario's
:class:`wmrtrack.runtime.Controller`: wheel efforts [N m] as
``std_msgs/Float64MultiArray`` on ``/effort_controller/commands``, or, in
velocity mode, the steering law's (v_c, omega_c) as ``TwistStamped`` on
``/diff_drive_controller/cmd_vel``; ``~/tracking`` reports the errors.
To try it against a simulated robot: ``wmrtrack ros2 run scenario.toml
--out out/ros --isolated``.
"""

import sys

from wmrtrack.cli import main

if __name__ == "__main__":
    sys.exit(main(["ros2", "controller", *sys.argv[1:]]))
