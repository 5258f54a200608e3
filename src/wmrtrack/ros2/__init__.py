"""ROS 2 nodes over real DDS: the scenario's controller as a node, its plant as a
simulated robot, the two-process runner, a bag recorder and a stand-in planner
(``wmrtrack ros2 controller | sim | run | planner``).

Nothing here imports rclpy at import time except the node modules
(:mod:`~wmrtrack.ros2.controller_node`, :mod:`~wmrtrack.ros2.sim_node`,
:mod:`~wmrtrack.ros2.planner_node`, and :func:`wmrtrack.ros2.bag.record`);
:mod:`~wmrtrack.ros2.interface` (topics, the ``~/tracking`` layout),
:mod:`~wmrtrack.ros2.path` (a ``nav_msgs/Path`` as a waypoint reference) and
:mod:`~wmrtrack.ros2.isolation` (the loopback-only network namespace) need no
ROS 2.  The simulated robot's plant, stepped period by period, and its wheel
loop are :mod:`wmrtrack.plants` (:mod:`~wmrtrack.plants.stepper`; importable
from ``ros2.plant``, ``ros2.mujoco_plant`` and ``ros2.interface`` too).  See
docs/ros2.md.
"""
