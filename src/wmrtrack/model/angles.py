"""Angle wrapping, compiled and vectorised."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from wmrtrack.jit import njit


def wrap_angle(a: ArrayLike) -> np.ndarray:
    """Wrap angles to (-pi, pi]."""
    a = np.asarray(a, dtype=float)
    w = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def wrap(a):
    """Wrap an angle to (-pi, pi] [rad].

    For |a| <= 3 the formula below gives a itself (the floor is 0 and
    a - 0.0 is a, -0.0 included), so that case returns a without its
    division: the same bits, a shorter dependency chain in the step loop."""
    if abs(a) <= 3.0:
        return a
    w = a - TWO_PI * math.floor((a + math.pi) / TWO_PI)
    if w == -math.pi:
        w = math.pi
    return w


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
