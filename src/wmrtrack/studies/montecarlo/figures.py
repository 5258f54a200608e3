"""bands.png, hist.png and sensitivity.png."""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeAlias

import numpy as np

from wmrtrack.studies.montecarlo.columns import FINAL_COLUMNS

# wmrtrack.studies.montecarlo.result.MonteCarloResult: that module imports this one
MonteCarloResult: TypeAlias = Any


_BAND_LABELS = ("position error |(e1, e2)| [m]", "v - v_c [m/s]", "omega - omega_c [rad/s]")
_SENSITIVITY = ("rms_pos_after", "max_pos_after", "settling_time", "peak_tau_l", "peak_tau_r", "effort")
_MAX_SCATTER = 2000
_SYMLOG_LINEAR = 1e-4  # velocity errors below this [m/s, rad/s] are drawn on a linear scale
_MAX_KEYS_SHOWN = 8


_NARROW = 1e-9
"""Relative spread below which a histogram's range is widened to +/- this."""


def _hist_range(x: np.ndarray) -> tuple[float, float] | None:
    """None (the data's own range), or, for values equal to within
    :data:`_NARROW` relative (robots that all end in the same state, a few
    ulps apart), a range of that width around them: matplotlib cannot cut a
    few ulps into bins."""
    lo, hi = float(x.min()), float(x.max())
    scale = max(abs(lo), abs(hi))
    if hi - lo > _NARROW * scale or scale == 0.0:
        return None
    mid = 0.5 * (lo + hi)
    return mid - _NARROW * scale, mid + _NARROW * scale


def _figures(result: MonteCarloResult, folder: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wmrtrack.engine.channels import CHANNELS
    from wmrtrack.report.plots import save_png

    def save(fig, name):
        return save_png(fig, folder / name, dpi=110)  # with the environment as PNG metadata

    ok = result.ok
    n_ok = int(ok.sum())
    out = []
    # percentile bands of the errors against t
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    band = result.band[ok].astype(np.float64)
    t = result.t_band
    first_trace = next(iter(result.traces), None)

    def trace_values(tr, c):
        if c == 0:
            return np.hypot(tr[:, CHANNELS.index("e1")], tr[:, CHANNELS.index("e2")])
        return tr[:, CHANNELS.index(("v_e", "omega_e")[c - 1])]

    banded = n_ok and np.isfinite(band).any()  # a MuJoCo plant keeps no band errors
    for c, (ax, label) in enumerate(zip(axes, _BAND_LABELS)):
        if not banded:
            ax.text(
                0.5,
                0.5,
                "no band errors kept for this plant" if n_ok else "no sample ok",
                transform=ax.transAxes,
                ha="center",
                va="center",
                color="0.4",
            )
        if banded:
            q = np.percentile(band[:, :, c], [1, 5, 25, 50, 75, 95, 99], axis=0)
            ax.fill_between(t, q[0], q[6], color="tab:blue", alpha=0.12, lw=0, label="1-99 %")
            ax.fill_between(t, q[1], q[5], color="tab:blue", alpha=0.25, lw=0, label="5-95 %")
            ax.fill_between(t, q[2], q[4], color="tab:blue", alpha=0.45, lw=0, label="25-75 %")
            ax.plot(t, q[3], color="tab:blue", lw=1.4, label="median")
        for s, tr in result.traces.items():
            ax.plot(
                tr[:, 0],
                trace_values(tr, c),
                color="0.3",
                lw=0.6,
                alpha=0.7,
                label="kept samples" if s == first_trace else None,
            )
        if c == 0 and banded:
            ax.set_yscale("log")
            ax.legend(loc="upper right", fontsize=7, ncol=3)
        elif banded:  # linear near zero, so that the steady-state spread shows beside the transient
            ax.set_yscale("symlog", linthresh=_SYMLOG_LINEAR)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_title(f"Monte Carlo: {n_ok} of {result.samples} samples ok, percentile bands")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    out.append(save(fig, "bands.png"))

    # distributions of the final errors (and of the RMS error after settling)
    names = (*FINAL_COLUMNS, "rms_pos_after")
    fig, axes = plt.subplots(2, 3, figsize=(11, 6))
    for ax, name in zip(axes.ravel(), names):
        x = result.results[name][ok]
        x = x[np.isfinite(x)]
        if x.size:
            bins = min(60, max(10, int(np.sqrt(x.size))))
            ax.hist(x, bins=bins, range=_hist_range(x), color="tab:blue", alpha=0.8)
        ax.set_title(name + (" at t_final" if name in FINAL_COLUMNS else ""), fontsize=9)
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 3))
    fig.suptitle(f"Distributions over {n_ok} ok samples")
    fig.tight_layout()
    out.append(save(fig, "hist.png"))

    # each metric against each varied quantity
    keys = result.keys[:_MAX_KEYS_SHOWN]
    if not keys:
        fig, ax = plt.subplots(figsize=(6, 2))
        ax.axis("off")
        ax.text(0.5, 0.5, "nothing varied ([montecarlo.vary] is empty)", ha="center", va="center")
        out.append(save(fig, "sensitivity.png"))
        return out
    rng = np.random.default_rng(0)
    pick = np.flatnonzero(ok)
    if pick.size > _MAX_SCATTER:
        pick = np.sort(rng.choice(pick, _MAX_SCATTER, replace=False))
    fig, axes = plt.subplots(
        len(_SENSITIVITY), len(keys), figsize=(2.6 * len(keys) + 1.2, 12), squeeze=False, sharex="col"
    )
    for r, metric in enumerate(_SENSITIVITY):
        y = result.results[metric][pick]
        for c, key in enumerate(keys):
            ax = axes[r, c]
            x = result.values[pick, result.keys.index(key)]
            ax.plot(x, y, ".", ms=2, alpha=0.5, color="tab:blue")
            rho = _spearman(x, y)
            ax.set_title(f"rho = {rho:+.2f}" if rho is not None else "", fontsize=7)
            ax.tick_params(labelsize=6)
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_ylabel(metric, fontsize=8)
            if r == len(_SENSITIVITY) - 1:
                ax.set_xlabel(key, fontsize=8)
    fig.suptitle("Each metric against each varied quantity (rho: Spearman rank correlation)", fontsize=10)
    fig.tight_layout()
    out.append(save(fig, "sensitivity.png"))
    return out


def _spearman(x, y) -> float | None:
    good = np.isfinite(x) & np.isfinite(y)
    x, y = x[good], y[good]
    if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return None
    rx = np.argsort(np.argsort(x)).astype(float)
    ry = np.argsort(np.argsort(y)).astype(float)
    return float(np.corrcoef(rx, ry)[0, 1])
