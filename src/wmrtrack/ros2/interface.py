"""What the two nodes agree on, without rclpy: topics, the ``~/tracking``
layout, status codes, heading <-> quaternion, and the simulated robot's wheel
speed loop (velocity mode).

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
====  ============  ==========================================================

In velocity mode the torques (6, 7, 13, 14) are those the torque law would
have applied; the robot's own wheel loop applies its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from builtin_interfaces.msg import Time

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
)
"""The entries of ``~/tracking``, in order (see the module's table)."""
TRACKING = {name: i for i, name in enumerate(TRACKING_FIELDS)}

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


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    """Yaw [rad] of a quaternion (x, y, z, w), in (-pi, pi]."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def quaternion_of(yaw: float) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) of a rotation by ``yaw`` about z."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def unwrap(yaw: float, previous: float | None) -> float:
    """``yaw`` moved by a multiple of 2 pi to within pi of ``previous`` (heading kept continuous)."""
    if previous is None:
        return yaw
    return previous + math.remainder(yaw - previous, 2.0 * math.pi)


def stamp_ns(stamp: Time) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


WHEEL_FIELDS = ("wheel_radius", "half_axle", "kp", "ki", "i_l", "i_r")
"""The entries of :attr:`WheelLoop.array`: r [m], L [m], the gains kp [N m s/rad],
ki [N m/rad], the integrals of the wheel speed errors [rad]."""


@dataclass
class WheelLoop:
    """The simulated robot's wheel-speed loop in velocity mode: a PI on each
    wheel's speed, as a motor driver under ``diff_drive_controller`` runs it.

    The commanded body velocities (v_c, omega_c) become wheel speed set points
    phi'_L = (v_c - L omega_c) / r, phi'_R = (v_c + L omega_c) / r; each wheel
    gets tau = J (2 zeta w_b e + w_b^2 int e), e = set point - speed, with J the
    wheel's effective inertia in Eq 3, J = 1 / (1 / (r^2 M) + L^2 / (r^2 I))
    (the coupling between the wheels ignored), so that each loop is
    J s^2 + 2 zeta w_b J s + w_b^2 J: critically damped (zeta = 1) at the
    bandwidth w_b [rad/s].  It runs every ``dt`` (the plant step), the
    integral by forward Euler, from the nominal ``[robot]``.

    :attr:`array` (:data:`WHEEL_FIELDS`) holds r, L, the gains and the
    integrals, as the compiled loop of ``period``
    (:mod:`wmrtrack.runtime.compiled`) reads and advances them; :meth:`torques`
    is the same arithmetic in Python.
    """

    mass: float
    inertia: float
    wheel_radius: float
    half_axle: float
    bandwidth: float = 50.0
    zeta: float = 1.0

    def __post_init__(self) -> None:
        r, L = self.wheel_radius, self.half_axle
        self.J: float = 1.0 / (1.0 / (r * r * self.mass) + L * L / (r * r * self.inertia))
        self.kp: float = 2.0 * self.zeta * self.bandwidth * self.J
        self.ki: float = self.bandwidth * self.bandwidth * self.J
        if not hasattr(self, "array"):
            self.array: np.ndarray = np.zeros(len(WHEEL_FIELDS))
        self.array[:4] = r, L, self.kp, self.ki
        self.reset()

    def reset(self) -> None:
        """The integrals back to zero."""
        self.array[4:] = 0.0

    @property
    def i_l(self) -> float:
        """The integral of the left wheel's speed error [rad]."""
        return float(self.array[4])

    @property
    def i_r(self) -> float:
        """The integral of the right wheel's speed error [rad]."""
        return float(self.array[5])

    def torques(self, v_c: float, omega_c: float, v: float, omega: float, dt: float) -> tuple[float, float]:
        """(tau_L, tau_R) [N m] for this step, the integrals advanced by dt."""
        r, L = self.wheel_radius, self.half_axle
        i_l, i_r = self.i_l, self.i_r
        e_l = ((v_c - L * omega_c) - (v - L * omega)) / r
        e_r = ((v_c + L * omega_c) - (v + L * omega)) / r
        tl = self.kp * e_l + self.ki * i_l
        tr = self.kp * e_r + self.ki * i_r
        self.array[4] = i_l + e_l * dt
        self.array[5] = i_r + e_r * dt
        return tl, tr
