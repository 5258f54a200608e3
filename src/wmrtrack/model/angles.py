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
