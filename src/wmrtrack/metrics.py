"""Performance metrics, derived from the engine's running accumulators.

Position error p(t) = |(e1, e2)| [m]; integrals are rectangle sums over the
step times t_k = k dt (the engine accumulates them while running, so no
time series is needed).
"""

from __future__ import annotations

import math

import numpy as np

from .sim import METRICS

__all__ = ["METRIC_NAMES", "summarize"]

METRIC_NAMES = (
    "ise", "iae", "itae", "rms_pos_after", "max_pos_after", "settling_time",
    "peak_tau_l", "peak_tau_r", "rms_torque", "effort", "chattering",
)
"""Metrics of a run: ISE [m^2 s], IAE [m s], ITAE [m s^2]; RMS and max position
error for t >= t_settle [m]; settling time, the last time p > tolerance [s];
peak |tau_L|, |tau_R| and RMS wheel torque [N m]; control effort, the
integral of tau_L^2 + tau_R^2 [N^2 m^2 s]; chattering index, the total
variation of tau_L and tau_R per second [N m / s]."""

_IX = {name: k for k, name in enumerate(METRICS)}


def summarize(acc: np.ndarray, t_final: float, dt: float) -> dict[str, np.ndarray]:
    """Metrics from accumulator rows ``acc`` (N, len(METRICS)) as arrays of N."""
    acc = np.atleast_2d(acc)
    col = lambda name: acc[:, _IX[name]]  # noqa: E731
    after = col("n_after") * dt
    with np.errstate(invalid="ignore", divide="ignore"):
        rms_after = np.where(after > 0, np.sqrt(col("sq_after") / after), np.nan)
        max_after = np.where(after > 0, col("max_after"), np.nan)
    return {
        "ise": col("ise"),
        "iae": col("iae"),
        "itae": col("itae"),
        "rms_pos_after": rms_after,
        "max_pos_after": max_after,
        "settling_time": col("settling_time"),
        "peak_tau_l": col("peak_tau_l"),
        "peak_tau_r": col("peak_tau_r"),
        "rms_torque": np.sqrt(col("effort") / (2.0 * t_final)),
        "effort": col("effort"),
        "chattering": col("tv_tau") / t_final,
    }


def as_floats(d: dict) -> dict[str, float]:
    """First entry of each array, as plain floats (NaN kept as None for JSON)."""
    out = {}
    for k, v in d.items():
        x = float(np.asarray(v).ravel()[0])
        out[k] = x if math.isfinite(x) else None
    return out
