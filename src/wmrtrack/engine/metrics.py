"""Performance metrics, derived from the engine's running accumulators.

Position error p(t) = |(e1, e2)| [m].  Integrals are rectangle sums over
the step times t_k = k dt, k = 0 .. n-1 (the engine accumulates them while
running, ``channels.METRICS``, so no time series is needed); peaks and the total
variation are taken on the same samples, with the wheel torques
(tau_L, tau_R) = wheel_torques(u1, u2) that the plant receives (after the
actuator).

Control energy: the mechanical energy integral |tau_L omega_L| + |tau_R
omega_R| (wheel speeds (v -/+ L omega)/r) needs the wheel speeds inside the
integral, which the accumulators do not hold; ``effort`` = integral of
tau_L^2 + tau_R^2 dt is the energy proxy (the Joule losses of DC wheel
motors, R/k_t^2 times effort).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from wmrtrack.engine.channels import CHANNELS, METRICS

_CH = {name: k for k, name in enumerate(CHANNELS)}

METRIC_NAMES = (
    "ise",
    "iae",
    "itae",
    "rms_pos_after",
    "max_pos_after",
    "settling_time",
    "peak_tau_l",
    "peak_tau_r",
    "peak_torque",
    "rms_torque",
    "effort",
    "chattering",
    "t_goal",
    "cross_track_rms",
    "cross_track_max",
    "heading_error_rms",
    "along_track_lag_rms",
)
"""Metrics of a run:

* ise = integral of p^2 dt [m^2 s]; iae = integral of p dt [m s];
  itae = integral of t p dt [m s^2];
* rms_pos_after = sqrt(mean of p^2 over t >= t_settle), max_pos_after = max
  p over t >= t_settle [m] (NaN if t_settle >= t_final);
* settling_time: the last sample time with p > settle_tolerance [s]; 0 if p
  never exceeds it, NaN if it still does at the last step (not settled);
  on a path reference the windows of these and the steady-state errors end
  at t_goal;
* peak_tau_l, peak_tau_r = max |tau_L|, max |tau_R|; peak_torque the larger;
  rms_torque = sqrt(effort / (2 t_final)), the RMS over both wheels [N m];
* effort = integral of tau_L^2 + tau_R^2 dt [N^2 m^2 s] (control energy proxy);
* chattering = (TV(tau_L) + TV(tau_R)) / t_final, the total variation of the
  wheel torques per second, sampled every dt [N m / s];
* t_goal: on a ``path`` reference, the first look of the goal checker (a
  sampled law's sample, else every ``[goal] period``) at which the goal
  holds [s]; NaN (null in metrics.json) where it never does and off a path;
* on a ``path`` reference, to its polyline (the nearest segment, searched
  forward, :func:`wmrtrack.reference.polyline.track_errors`), over the samples
  from t_settle to t_goal (or t_final): cross_track_rms and cross_track_max
  the distance [m], heading_error_rms the heading error to the segment's
  direction [rad], along_track_lag_rms the component along the segment of
  the reference's lead on the robot [m] (time-parametrized laws only: NaN
  for a sampled law, which has no timed point); NaN on other references."""


STEADY_NAMES = ("ss_pos", "ss_e3", "ss_v_e", "ss_omega_e")
"""Steady-state errors, magnitudes at t_final (at t_goal on a path run that
reached its goal): |(e1, e2)| [m], |e3| [rad], |v - v_c| [m/s],
|omega - omega_c| [rad/s] (signed values: ``Result.final``)."""

_IX = {name: k for k, name in enumerate(METRICS)}
_CH = {name: k for k, name in enumerate(CHANNELS)}


MARGIN_NAMES = ("min_cos_theta",)
"""Margins from failure of a run (:func:`margins`): min_cos_theta = the smallest
|cos theta| over the sample times t_k [-] (Eq 7 divides by cos theta; the
steering law is singular below ``laws.steering.COS_MIN``)."""


def margins(acc: np.ndarray) -> dict[str, np.ndarray]:
    """:data:`MARGIN_NAMES` from accumulator rows ``acc`` (N, len(METRICS)) as arrays of N.

    The kernel keeps the smallest distance d of the heading from +-pi/2
    (``heading_gap``, no trigonometry in the step loop); |cos theta| = sin d."""
    from wmrtrack.compile import pmath

    acc = np.atleast_2d(acc)
    gap = acc[:, _IX["heading_gap"]]
    return {"min_cos_theta": np.array([pmath.sin(float(d)) for d in gap])}  # the portable sine


def summarize(acc: np.ndarray, t_final: float, dt: float) -> dict[str, np.ndarray]:
    """Metrics from accumulator rows ``acc`` (N, len(METRICS)) as arrays of N."""
    acc = np.atleast_2d(acc)
    col = lambda name: acc[:, _IX[name]]  # noqa: E731
    after = col("n_after") * dt
    last_step = (round(t_final / dt) - 1) * dt
    with np.errstate(invalid="ignore", divide="ignore"):
        rms_after = np.where(after > 0, np.sqrt(col("sq_after") / after), np.nan)
        max_after = np.where(after > 0, col("max_after"), np.nan)
    end = np.where(col("t_goal") >= 0.0, col("t_goal"), last_step)  # a path run's windows end at its goal
    settling = np.where(col("settling_time") >= end - 0.5 * dt, np.nan, col("settling_time"))
    n_path = np.where(col("n_path") > 0, col("n_path"), np.nan)
    on_path = lambda x: np.where(col("n_path") > 0, x, np.nan)  # noqa: E731
    return {
        "ise": col("ise"),
        "iae": col("iae"),
        "itae": col("itae"),
        "rms_pos_after": rms_after,
        "max_pos_after": max_after,
        "settling_time": settling,
        "peak_tau_l": col("peak_tau_l"),
        "peak_tau_r": col("peak_tau_r"),
        "peak_torque": np.maximum(col("peak_tau_l"), col("peak_tau_r")),
        "rms_torque": np.sqrt(col("effort") / (2.0 * t_final)),
        "effort": col("effort"),
        "chattering": col("tv_tau") / t_final,
        "t_goal": np.where(col("t_goal") >= 0.0, col("t_goal"), np.nan),
        "cross_track_rms": on_path(np.sqrt(col("ct_sq") / n_path)),
        "cross_track_max": on_path(col("ct_max")),
        "heading_error_rms": on_path(np.sqrt(col("he_sq") / n_path)),
        "along_track_lag_rms": on_path(np.sqrt(col("lag_sq") / n_path)),
    }


def steady_state(final: np.ndarray, acc: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """:data:`STEADY_NAMES` from rows of ``channels.CHANNELS`` at t_final (N, len(CHANNELS));
    with the accumulator rows ``acc``, a run that reached its goal has them at t_goal."""
    final = np.atleast_2d(final)
    col = lambda name: final[:, _CH[name]]  # noqa: E731
    out = {
        "ss_pos": np.sqrt(col("e1") * col("e1") + col("e2") * col("e2")),  # as the kernel's band
        "ss_e3": np.abs(col("e3")),
        "ss_v_e": np.abs(col("v_e")),
        "ss_omega_e": np.abs(col("omega_e")),
    }
    if acc is None:
        return out
    acc = np.atleast_2d(acc)
    at_goal = acc[:, _IX["t_goal"]] >= 0.0
    for name, goal in zip(STEADY_NAMES, ("goal_pos", "goal_e3", "goal_v_e", "goal_omega_e")):
        out[name] = np.where(at_goal, acc[:, _IX[goal]], out[name])
    return out


def as_floats(d: dict[str, Any]) -> dict[str, float]:
    """First entry of each array, as plain floats (NaN kept as None for JSON)."""
    out = {}
    for k, v in d.items():
        x = float(np.asarray(v).ravel()[0])
        out[k] = x if math.isfinite(x) else None
    return out


def accumulate_rows(
    rows: np.ndarray,
    t_settle: float,
    tol: float,
    dt: float,
    path: np.ndarray | None = None,
    t_goal: float | None = None,
    sampled: bool = False,
) -> np.ndarray:
    """The kernel's metric accumulators (``channels.METRICS``) of rows recorded
    outside the kernel (``channels.CHANNELS``) at t_k = k dt, k < n (the final
    row is not a sample), for plants stepped elsewhere (MuJoCo, the ROS 2
    simulated robot).  On a path (``path``, the (n, 3) vertices the laws
    follow), the path metrics as the kernel takes them, the windows ending at
    ``t_goal`` [s] (None: not reached), no along-track lag for a ``sampled``
    law.  NumPy's sums: the last bits may differ from the kernel's running sums."""
    from wmrtrack.model.angles import wrap_angle

    s = rows[:-1]
    t = s[:, _CH["t"]]
    p = np.hypot(s[:, _CH["e1"]], s[:, _CH["e2"]])
    tl, tr = s[:, _CH["tau_l"]], s[:, _CH["tau_r"]]
    before_goal = t <= (math.inf if t_goal is None else t_goal)  # a path run's windows end at its goal
    after = (t >= t_settle) & before_goal
    acc: dict[str, float] = dict.fromkeys(METRICS, 0.0)
    acc["t_goal"] = -1.0 if t_goal is None else float(t_goal)
    acc["ise"] = float(np.sum(p * p * dt))
    acc["iae"] = float(np.sum(p * dt))
    acc["itae"] = float(np.sum(t * p * dt))
    acc["sq_after"] = float(np.sum(p[after] ** 2 * dt))
    acc["max_after"] = float(p[after].max()) if after.any() else 0.0
    acc["n_after"] = float(after.sum())
    acc["peak_tau_l"] = float(np.abs(tl).max())
    acc["peak_tau_r"] = float(np.abs(tr).max())
    acc["effort"] = float(np.sum((tl * tl + tr * tr) * dt))
    acc["tv_tau"] = float(np.abs(np.diff(tl)).sum() + np.abs(np.diff(tr)).sum())
    late = np.flatnonzero((p > tol) & before_goal)
    acc["settling_time"] = float(t[late[-1]]) if late.size else 0.0
    gap = np.abs(np.abs(wrap_angle(s[:, _CH["theta"]])) - 0.5 * np.pi)
    acc["heading_gap"] = float(gap.min()) if len(s) else 0.5 * np.pi
    if path is not None and path.shape[0] > 1:
        acc.update(_path_sums(s, path, after, t_goal, sampled))
    return np.array([acc[m] for m in METRICS])


def _path_sums(
    s: np.ndarray, path: np.ndarray, window: np.ndarray, t_goal: float | None, sampled: bool
) -> dict[str, float]:
    """The kernel's path accumulators over rows ``s`` (the nearest segment
    followed from the first row, the sums over the ``window`` rows, the
    errors at the row at ``t_goal``)."""
    from wmrtrack.reference.polyline import along_track, track_errors

    path = np.ascontiguousarray(path, dtype=np.float64)
    n = path.shape[0]
    out: dict[str, float] = dict.fromkeys(("ct_sq", "ct_max", "he_sq", "n_path", "lag_sq"), 0.0)
    seg = 0
    col = {name: s[:, _CH[name]] for name in ("t", "x", "y", "theta", "e1", "e2", "e3", "v_e", "omega_e")}
    for k in range(len(s)):
        seg, ct, he = track_errors(path, n, seg, col["x"][k], col["y"][k], col["theta"][k])
        if window[k]:
            out["ct_sq"] += ct * ct
            out["ct_max"] = max(out["ct_max"], ct)
            out["he_sq"] += he * he
            out["lag_sq"] += along_track(path, seg, -col["e1"][k], -col["e2"][k]) ** 2
            out["n_path"] += 1.0
        if col["t"][k] == t_goal:
            out["goal_pos"] = math.hypot(col["e1"][k], col["e2"][k])
            out["goal_e3"] = abs(col["e3"][k])
            out["goal_v_e"] = abs(col["v_e"][k])
            out["goal_omega_e"] = abs(col["omega_e"][k])
    if sampled:  # a path follower has no timed point
        out["lag_sq"] = math.nan
    return out
