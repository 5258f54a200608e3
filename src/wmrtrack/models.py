"""Differential-drive robot: parameters, kinematics (Eq 2), dynamics (Eq 3).

Conventions (SI units throughout):

* pose ``q = (x, y, theta)`` of the axle centre; ``theta`` is measured
  counter-clockwise from the world x axis, so ``x' = v cos(theta)``,
  ``y' = v sin(theta)``, ``theta' = omega`` (Eq 2).
* ``v`` (m/s) and ``omega`` (rad/s, > 0 counter-clockwise) are the body
  velocities, the states of the dynamic model.
* controls ``u1 = tau_L + tau_R`` (N m, torque sum) and ``u2 = tau_R - tau_L``
  (N m, torque difference).  The paper prints ``u2 = tau_L - tau_R`` beside
  Eq 1's ``omega = (v_L - v_R)/l``; with ``theta`` counter-clockwise the right
  wheel pushing harder turns the robot counter-clockwise, so the consistent
  difference is ``tau_R - tau_L`` (paper NOTES item 6).  The closed loop in
  ``(v, omega, u1, u2)`` is the paper's either way.
* Eq 3: ``M v' - f_f = u1 / r`` and ``I omega' - tau_f = L u2 / r``, i.e.
  ``v' = alpha u1 + f_f / M`` and ``omega' = beta u2 + tau_f / I`` with
  ``alpha = 1/(M r)`` and ``beta = L/(I r)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "Robot",
    "unicycle_rates",
    "wheel_torques",
    "torque_sum_difference",
    "nonholonomic_residual",
    "PLANT_FIELDS",
    "Config",
    "wrap_angle",
]


class Config(BaseModel):
    """Immutable, strict configuration object: unknown keys are errors, NaN and
    infinities are refused, and values are checked when the object is built."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=False)


class Robot(Config):
    """Physical parameters of a differential-drive robot.

    ``alpha`` and ``beta`` (the input gains of Eq 13) are derived, never stored.
    """

    mass: float = Field(9.0, gt=0, description="M, total mass [kg]")
    inertia: float = Field(5.0, gt=0, description="I, moment of inertia about the vertical axis [kg m^2]")
    wheel_radius: float = Field(1.0, gt=0, description="r, wheel radius [m]")
    half_axle: float = Field(0.5, gt=0, description="L, half the axle length (axle 2L) [m]")
    friction_force: float = Field(0.0, description="f_f of Eq 3, a constant force on the body [N]")
    friction_torque: float = Field(0.0, description="tau_f of Eq 3, a constant torque on the body [N m]")

    @property
    def alpha(self) -> float:
        """alpha = 1/(M r): v' per unit of u1 [1/(kg m)]."""
        return 1.0 / (self.mass * self.wheel_radius)

    @property
    def beta(self) -> float:
        """beta = L/(I r): omega' per unit of u2 [1/(kg m^2)]."""
        return self.half_axle / (self.inertia * self.wheel_radius)

    def plant_row(self) -> np.ndarray:
        """The engine's per-robot plant parameters, in ``PLANT_FIELDS`` order."""
        return np.array([getattr(self, f) for f in PLANT_FIELDS], dtype=np.float64)


PLANT_FIELDS = ("mass", "inertia", "wheel_radius", "half_axle", "friction_force", "friction_torque")


@njit(cache=True, inline="always")
def unicycle_rates(theta, v, omega):
    """Kinematic model, Eq 2: returns (x', y', theta')."""
    return v * math.cos(theta), v * math.sin(theta), omega


@njit(cache=True, inline="always")
def wheel_torques(u1, u2):
    """(u1, u2) -> (tau_L, tau_R), with u1 = tau_L + tau_R, u2 = tau_R - tau_L."""
    return 0.5 * (u1 - u2), 0.5 * (u1 + u2)


def torque_sum_difference(tau_l, tau_r):
    """(tau_L, tau_R) -> (u1, u2); the inverse of :func:`wheel_torques`."""
    return tau_l + tau_r, tau_r - tau_l


def nonholonomic_residual(xdot, ydot, theta):
    """Eq 3, first line: y' cos(theta) - x' sin(theta), zero when wheels do not slip."""
    return ydot * np.cos(theta) - xdot * np.sin(theta)


def wrap_angle(a):
    """Wrap angles to (-pi, pi]."""
    a = np.asarray(a, dtype=float)
    w = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)
