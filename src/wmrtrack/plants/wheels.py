"""The simulated robot's wheel-speed loop (velocity mode): a PI on each wheel's
speed, as a motor driver under ``diff_drive_controller`` runs it.  Only the
simulated plants use it (:class:`~wmrtrack.plants.model_stepper.SimPlant`,
:class:`~wmrtrack.plants.mujoco_stepper.MujocoSimPlant`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["WHEEL_FIELDS", "WheelLoop"]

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
