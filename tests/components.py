"""Test-only engine components, importable by name so kernels built from
them are cached like the package's own."""

import math

from numba import njit


@njit(cache=True, inline="always")
def null_steering(ref, x, y, th, v, w, e1, e2, e3, P, i):
    """Commands nothing; never singular (the arc test crosses cos(theta) = 0)."""
    return 0, 0.0, 0.0, 0.0, 0.0


@njit(cache=True, inline="always")
def zero_torque(ref, vc, wc, vcd, wcd, v, w, z1, z2, P, i):
    """u1 = u2 = 0: the ideal plant keeps v and omega constant."""
    return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@njit(cache=True, inline="always")
def libm_steering(ref, x, y, th, v, w, e1, e2, e3, P, i):
    """A steering law on libm's sine: numba compiles it, the C translator refuses it."""
    return 0, 0.1 * math.sin(th), 0.0, 0.0, 0.0
