"""The controller's report of one update, as the plants' steppers read it
(:meth:`wmrtrack.plants.stepper.PeriodRows.set_tracking`) and the ROS 2
``~/tracking`` message carries it (:mod:`wmrtrack.ros2.interface`).  Imports nothing."""

__all__ = ["TRACKING", "TRACKING_FIELDS"]

TRACKING_FIELDS = (
    "t",
    "e1",
    "e2",
    "e3",
    "v_e",
    "omega_e",
    "tau_l",
    "tau_r",
    "status",
    "v_c",
    "omega_c",
    "v_c_dot",
    "omega_c_dot",
    "u1",
    "u2",
    "s1",
    "s2",
    "z1",
    "z2",
    "z1_dot",
    "z2_dot",
    "path_sec",
    "path_nanosec",
    "t_goal",
)
"""What a controller reports of each update, in order: the entries of the ROS 2
``~/tracking`` message (the table of :mod:`wmrtrack.ros2.interface`)."""
TRACKING = {name: i for i, name in enumerate(TRACKING_FIELDS)}
"""The index of each of :data:`TRACKING_FIELDS`."""
