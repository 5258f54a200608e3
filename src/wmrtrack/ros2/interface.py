"""What the two nodes agree on, without rclpy: topics, the ``~/tracking``
layout, status codes, heading <-> quaternion.  The simulated robot's wheel
speed loop (velocity mode), :class:`WheelLoop`, lives in
:mod:`wmrtrack.plants.wheels` (importable from here too), and the
``~/tracking`` entries, :data:`TRACKING_FIELDS`, are the controller's report
that the plants' steppers read (:mod:`wmrtrack.plants.tracking`).

``~/tracking`` is a ``std_msgs/Float64MultiArray`` published after every
control update, with one dimension labelled ``fields`` and the entries of
:data:`TRACKING_FIELDS` in that order:

====  ============  ==========================================================
 idx  field         meaning
====  ============  ==========================================================
  0   t             controller time [s] (0 at the first odometry message; a
                    new path does not restart it)
  1   e1            x - x_d [m]
  2   e2            y - y_d [m]
  3   e3            wrap(theta - theta_d) [rad]
  4   v_e           v - v_c [m/s]
  5   omega_e       omega - omega_c [rad/s]
  6   tau_l         left wheel torque of the law [N m] (0 when not OK)
  7   tau_r         right wheel torque of the law [N m] (0 when not OK)
  8   status        :data:`STATUS` code
  9   v_c           steering law's forward speed command [m/s]
 10   omega_c       steering law's yaw-rate command [rad/s]
 11   v_c_dot       its derivative [m/s^2]
 12   omega_c_dot   its derivative [rad/s^2]
 13   u1            tau_l + tau_r [N m]
 14   u2            tau_r - tau_l [N m]
 15   s1            sliding variable 1 of the velocity law
 16   s2            sliding variable 2
 17   z1            velocity law's own state 1 (the ISMC integral)
 18   z2            velocity law's own state 2
 19   z1_dot        its rate, held until the next update
 20   z2_dot        its rate
 21   path_sec      ``header.stamp.sec`` of the path followed (0: the scenario's
                    ``[reference]``)
 22   path_nanosec  its ``nanosec``
 23   t_goal        on a path, the time [s] (as ``t``) the goal was reached
                    (Nav2's SimpleGoalChecker; the command is (0, 0) from
                    then on); NaN before, and off a path
====  ============  ==========================================================

In velocity mode the torques (6, 7, 13, 14) are those the torque law would
have applied; the robot's own wheel loop applies its own.
"""

from __future__ import annotations

from wmrtrack.model.angles import quaternion_of as quaternion_of
from wmrtrack.model.angles import unwrap as unwrap
from wmrtrack.model.angles import yaw_of as yaw_of
from wmrtrack.plants.tracking import TRACKING as TRACKING
from wmrtrack.plants.tracking import TRACKING_FIELDS as TRACKING_FIELDS
from wmrtrack.plants.wheels import WHEEL_FIELDS as WHEEL_FIELDS
from wmrtrack.plants.wheels import WheelLoop as WheelLoop

STATUS = {"ok": 0.0, "stale": 1.0, "singular": 2.0, "diverged": 3.0}
"""``~/tracking`` status codes: ok; odometry older than ``stale_after`` (zeros
sent, back to ok with the next odometry); steering law singular and diverged
(zeros sent until ``~/reset``)."""

MODES = ("effort", "velocity")

EFFORT_TOPIC = "/effort_controller/commands"
"""``effort_controllers/JointGroupEffortController``'s ``~/commands``."""
CMD_VEL_TOPIC = "/diff_drive_controller/cmd_vel"
"""``diff_drive_controller``'s ``~/cmd_vel`` (``TwistStamped``, Jazzy and later; Humble too)."""
CMD_VEL_UNSTAMPED_TOPIC = "/diff_drive_controller/cmd_vel_unstamped"
"""Humble and Iron with ``use_stamped_vel: false`` (``Twist``)."""
ODOM_TOPIC = "/odom"
JOINT_STATES_TOPIC = "/joint_states"
CLOCK_TOPIC = "/clock"
TRACKING_TOPIC = "/wmrtrack_controller/tracking"
JOINTS = ("left_wheel_joint", "right_wheel_joint")
CONTROLLER_NODE = "wmrtrack_controller"
SIM_NODE = "wmrtrack_sim"


def command_topic(mode: str, unstamped: bool = False) -> str:
    """The default command topic of a mode."""
    if mode == "effort":
        return EFFORT_TOPIC
    return CMD_VEL_UNSTAMPED_TOPIC if unstamped else CMD_VEL_TOPIC
