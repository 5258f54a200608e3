"""Body velocities from poses: v and omega of a log that records x, y, theta only.

Each of x(t), y(t) and the unwrapped theta(t) is fitted with a cubic
smoothing spline (:func:`scipy.interpolate.make_smoothing_spline`, its
smoothing weight chosen by generalised cross-validation), and Eq 2 is
inverted on the spline's derivatives: v = x' cos(theta) + y' sin(theta),
omega = theta'.

What it costs: the derived v and omega are smoothed (a low-pass of the true
velocities) and their errors are correlated from sample to sample, so the
intervals of the fit, which assume independent errors in each window's
velocity change, are only approximate; on noise-free poses the estimates are
limited by the spline's interpolation error (see docs/identify.md for the
measured figures).
"""

from __future__ import annotations

import numpy as np


def velocities_from_poses(
    t: np.ndarray, x: np.ndarray, y: np.ndarray, theta: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(v [m/s], omega [rad/s]) at ``t`` from the poses (x, y [m], theta [rad])."""
    from scipy.interpolate import make_smoothing_spline

    th = np.unwrap(theta)
    sx = make_smoothing_spline(t, x)
    sy = make_smoothing_spline(t, y)
    sth = make_smoothing_spline(t, th)
    heading = sth(t)
    v = sx.derivative()(t) * np.cos(heading) + sy.derivative()(t) * np.sin(heading)
    omega = sth.derivative()(t)
    return np.asarray(v, dtype=np.float64), np.asarray(omega, dtype=np.float64)
