"""Switching functions of the sliding-mode laws (Eq 16, Eq 18)."""

from wmrtrack.compile import pmath
from wmrtrack.jit import njit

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
        r = s * (1.0 / eps)  # the reciprocal written out (laws.velocity)
        if r > 1.0:
            return 1.0
        if r < -1.0:
            return -1.0
        return r
    return pmath.tanh(s * (1.0 / eps))
