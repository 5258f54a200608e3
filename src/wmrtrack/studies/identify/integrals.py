"""Running integrals of the integral form: torques, velocities and their signs.

Each function returns the integral from the first motion sample to every
motion sample (an array as long as ``t``), so a window's integral is the
difference of two entries.
"""

from __future__ import annotations

import numpy as np

from wmrtrack.studies.identify.log import Hold


def torque_integral(t: np.ndarray, t_torque: np.ndarray, u: np.ndarray, hold: Hold) -> np.ndarray:
    """Integral of the torque ``u`` [N m] (sampled at ``t_torque``) from ``t[0]``
    to each ``t`` [N m s].

    ``"zoh"``: u(s) = u_k on [t_k, t_{k+1}), the running integral is piecewise
    linear in time, so its linear interpolation at ``t`` is exact whatever the
    two clocks.  ``"linear"``: the trapezoid rule on the torque clock (exact
    for torques linear between samples), interpolated linearly at ``t``.
    """
    h = np.diff(t_torque)
    steps = u[:-1] * h if hold == "zoh" else 0.5 * (u[:-1] + u[1:]) * h
    running = np.concatenate(([0.0], np.cumsum(steps)))
    at = np.interp(t, t_torque, running)
    return at - at[0]


def trapezoid_integral(t: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Running trapezoid-rule integral of ``a`` over ``t`` (error O(h^2) per unit time)."""
    return np.concatenate(([0.0], np.cumsum(0.5 * (a[:-1] + a[1:]) * np.diff(t))))


def sign_integral(t: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Running integral of sign(a) [s], with ``a`` linear between samples:
    a step where ``a`` changes sign contributes (f sign(a_k) + (1 - f) sign(a_{k+1})) h,
    f = a_k / (a_k - a_{k+1}) the crossing's share of the step."""
    h = np.diff(t)
    a0, a1 = a[:-1], a[1:]
    crossing = a0 * a1 < 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(crossing, a0 / np.where(crossing, a0 - a1, 1.0), 0.0)
    steps = np.where(crossing, (f * np.sign(a0) + (1.0 - f) * np.sign(a1)) * h, np.sign(a0 + a1) * h)
    return np.concatenate(([0.0], np.cumsum(steps)))
