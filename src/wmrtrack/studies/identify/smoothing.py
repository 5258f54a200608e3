"""Body velocities from poses: v and omega of a log that records x, y, theta only.

Each of x(t), y(t) and the unwrapped theta(t) is fitted with a cubic
smoothing spline (:func:`scipy.interpolate.make_smoothing_spline`), and Eq 2
is inverted on the spline's derivatives: v = x' cos(theta) + y' sin(theta),
omega = theta'.  The smoothing weight is set from a cutoff frequency f_c
rather than by cross-validation (which takes minutes on a 60,000-sample
log): the spline minimises sum (y_i - s(t_i))^2 + lam int s''^2 dt, whose
response to a tone of angular frequency w, for samples h apart, is about
1 / (1 + lam h w^4); lam = 1 / (h (2 pi f_c)^4) puts its half-power point
near f_c.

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
    t: np.ndarray, x: np.ndarray, y: np.ndarray, theta: np.ndarray, cutoff: float = 20.0
) -> tuple[np.ndarray, np.ndarray]:
    """(v [m/s], omega [rad/s]) at ``t`` from the poses (x, y [m], theta [rad]),
    smoothed above about ``cutoff`` [Hz]."""
    from scipy.interpolate import make_smoothing_spline

    h = float(np.median(np.diff(t)))
    lam = 1.0 / (h * (2.0 * np.pi * cutoff) ** 4)
    th = np.unwrap(theta)
    sx = make_smoothing_spline(t, x, lam=lam)
    sy = make_smoothing_spline(t, y, lam=lam)
    sth = make_smoothing_spline(t, th, lam=lam)
    heading = sth(t)
    v = sx.derivative()(t) * np.cos(heading) + sy.derivative()(t) * np.sin(heading)
    omega = sth.derivative()(t)
    return np.asarray(v, dtype=np.float64), np.asarray(omega, dtype=np.float64)
