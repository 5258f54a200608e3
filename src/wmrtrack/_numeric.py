"""Small compiled helpers shared by the control laws and the engine."""

import math

from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def wrap(a):
    """Wrap an angle to (-pi, pi] [rad]."""
    w = a - TWO_PI * math.floor((a + math.pi) / TWO_PI)
    if w == -math.pi:
        w = math.pi
    return w


SWITCH_CODES = {"sign": 0.0, "sat": 1.0, "tanh": 2.0}


@njit(cache=True, inline="always")
def switch(s, eps, mode):
    """Switching function of a sliding-mode law.

    mode 0: sign(s) (Eq 16); 1: sat(s/eps) (boundary layer, Eq 18);
    2: tanh(s/eps).
    """
    if mode == 0.0:
        if s > 0.0:
            return 1.0
        if s < 0.0:
            return -1.0
        return 0.0
    if mode == 1.0:
        r = s / eps
        if r > 1.0:
            return 1.0
        if r < -1.0:
            return -1.0
        return r
    return math.tanh(s / eps)
