"""ROS 2 nodes over real DDS: the scenario's controller as a node, its plant as a
simulated robot, and the two-process runner (``wmrtrack ros2 controller | sim | run``).

Nothing here imports rclpy at import time except the node modules
(:mod:`~wmrtrack.ros2.controller_node`, :mod:`~wmrtrack.ros2.sim_node`);
:mod:`~wmrtrack.ros2.interface` (topics, the ``~/tracking`` layout, the wheel
loop), :mod:`~wmrtrack.ros2.plant` (the plant stepped period by period) and
:mod:`~wmrtrack.ros2.isolation` (the loopback-only network namespace) need no
ROS 2.  See docs/ros2.md.
"""
