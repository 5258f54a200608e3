"""ROS 2 nodes over real DDS: the scenario's controller as a node, its plant as a
simulated robot, the two-process runner, a bag recorder and a stand-in planner
(``wmrtrack ros2 controller | sim | run | planner``).

Nothing here imports rclpy at import time except the node modules
(:mod:`~wmrtrack.ros2.controller_node`, :mod:`~wmrtrack.ros2.sim_node`,
:mod:`~wmrtrack.ros2.planner_node`, and :func:`wmrtrack.ros2.bag.record`);
:mod:`~wmrtrack.ros2.interface` (topics, the ``~/tracking`` layout, the wheel
loop), :mod:`~wmrtrack.ros2.path` (a ``nav_msgs/Path`` as a waypoint
reference), :mod:`~wmrtrack.ros2.plant` (the plant stepped period by period)
and :mod:`~wmrtrack.ros2.isolation` (the loopback-only network namespace)
need no ROS 2.  See docs/ros2.md.
"""
