"""What ``samples.csv`` and ``summary.json`` hold."""

from __future__ import annotations

PERCENTILES = (5, 50, 95, 99)
"""Percentiles reported in ``summary.json``."""

FINAL_COLUMNS = ("e1", "e2", "e3", "v_e", "omega_e")
"""Errors at t_final [m, m, rad, m/s, rad/s]."""

PATH_COLUMNS = ("t_goal", "cross_track_rms", "cross_track_max", "heading_error_rms", "along_track_lag_rms")
"""The path metrics: empty except on a ``path`` reference (t_goal: where the goal was reached)."""

METRIC_COLUMNS = (
    *FINAL_COLUMNS,
    "rms_pos_after",
    "max_pos_after",
    "settling_time",
    "peak_tau_l",
    "peak_tau_r",
    "effort",
    "ise",
    "iae",
    "itae",
    "peak_torque",
    *PATH_COLUMNS,
)
"""Per-sample results in ``samples.csv`` (see :data:`wmrtrack.engine.metrics.METRIC_NAMES`)."""

OUTPUT_FILES = ("samples.csv", "summary.json", "scenario.toml", "bands.png", "hist.png", "sensitivity.png")


STATUS = {0: "ok", 1: "diverged", 2: "singular"}
