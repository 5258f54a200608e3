"""Kinematics (Eq 2) and the wheel-torque mapping."""

from __future__ import annotations

import numpy as np

from wmrtrack.compile import pmath
from wmrtrack.jit import njit


@njit(cache=True, inline="always")
def unicycle_rates(theta, v, omega):
    """Kinematic model, Eq 2: returns (x', y', theta')."""
    s, c = pmath.sincos(theta)
    return v * c, v * s, omega


@njit(cache=True, inline="always")
def wheel_torques(u1, u2):
    """(u1, u2) -> (tau_L, tau_R), with u1 = tau_L + tau_R, u2 = tau_R - tau_L."""
    return 0.5 * (u1 - u2), 0.5 * (u1 + u2)


def torque_sum_difference(tau_l: float, tau_r: float) -> tuple[float, float]:
    """(tau_L, tau_R) -> (u1, u2); the inverse of :func:`wheel_torques`."""
    return tau_l + tau_r, tau_r - tau_l


def nonholonomic_residual(
    xdot: np.ndarray | float, ydot: np.ndarray | float, theta: np.ndarray | float
) -> np.ndarray | float:
    """Eq 3, first line: y' cos(theta) - x' sin(theta), zero when wheels do not slip."""
    return ydot * np.cos(theta) - xdot * np.sin(theta)
