"""The files of ``wmrtrack identify``: identified.toml, report.md, fit.png, summary.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from wmrtrack.studies.identify.result import UNITS, Identification

OUTPUT_FILES = ("identified.toml", "report.md", "fit.png", "summary.json")
"""What an identification folder holds."""

SYMBOLS = {
    "mass": "M",
    "inertia": "I",
    "friction_force": "f_f",
    "friction_torque": "tau_f",
    "coulomb_force": "c_f",
    "coulomb_torque": "c_tau",
    "viscous_force": "b_f",
    "viscous_torque": "b_tau",
}


def report_markdown(ident: Identification) -> str:
    """report.md: the model, the estimates with their intervals, the fit's
    numbers, the held-out prediction, and the Eq 21-22 gains."""
    s = ident.summary()
    level = f"{100 * ident.spec.confidence:g} %"
    lines = [
        "# Identified plant (Eq 3)",
        "",
        f"Log: `{ident.source}`; velocities {ident.motion.velocities}; torque between samples: "
        f"{'held (zoh)' if ident.hold == 'zoh' else 'linear'}; r = {ident.wheel_radius:g} m and "
        f"L = {ident.half_axle:g} m taken as known.",
        "",
        "Model: M v' = u1/r + f_f - c_f sign(v) - b_f v; I omega' = L u2/r + tau_f - c_tau sign(omega) "
        "- b_tau omega, fitted in integral form over non-overlapping windows of "
        f"{ident.spec.window:g} s on the first {100 * (1 - ident.spec.holdout):g} % of the log "
        "(1/M, 1/I and each term over M or I by least squares; docs/identify.md).",
        "",
        f"| parameter | symbol | estimate | {level} interval | unit |",
        "|---|---|---|---|---|",
    ]
    for name in ident.names:
        lo, hi = ident.intervals[name]
        lines.append(
            f"| `{name}` | {SYMBOLS[name]} | {ident.value(name):.6g} | [{lo:.6g}, {hi:.6g}] | {UNITS[name]} |"
        )
    lines += ["", "| equation | windows | condition number | residual RMS |", "|---|---|---|---|"]
    for eq, unit in (("v", "m/s"), ("omega", "rad/s")):
        f = s["equations"][eq]
        lines.append(
            f"| {eq} | {f['windows']} | {f['condition_number']:.3g} | {f['residual_rms']:.3g} {unit} |"
        )
    p = s["prediction_rms"]
    q = s["prediction_rms_scenario_robot"]
    lines += [
        "",
        "Held-out prediction (Eq 3 driven by the logged torques, restarted from the measured "
        f"velocities every {p['horizon']:g} s): RMS error v {p['v']:.3g} m/s, omega {p['omega']:.3g} rad/s; "
        f"with the scenario's `[robot]` (M = {q['mass']:.4g} kg, I = {q['inertia']:.4g} kg m^2): "
        f"v {q['v']:.3g} m/s, omega {q['omega']:.3g} rad/s.",
        "",
    ]
    g = s["gains"]
    lines += [
        "## Switching gains (Eq 21-22) from the identified bounds",
        "",
        "The controller's nominal model is the estimate; the plant may be anywhere in the "
        f"intervals. The disturbance bounds are d1_max = {g['d1_max']:.4g} m/s^2 and d2_max = "
        f"{g['d2_max']:.4g} rad/s^2 (`Identification.disturbance_bounds`), and with c1 = {g['c1']:g}, "
        f"c2 = {g['c2']:g} and the initial velocity errors of `[initial]`: k1 = {g['k1']:.4g} m/s^2, "
        f"k2 = {g['k2']:.4g} rad/s^2 (written in identified.toml when the law is ISMC).",
        "",
    ]
    if ident.notes:
        lines += ["## Notes", "", *[f"- {n}" for n in ident.notes], ""]
    lines += [
        "Next: `wmrtrack montecarlo identified.toml --out mc` or add a `[tune]` table and "
        "`wmrtrack tune identified.toml --out tuned`.",
        "",
    ]
    return "\n".join(lines)


def plot_fit(ident: Identification, path: Path) -> Path:
    """fit.png: measured and predicted v and omega on the held-out part, and the residuals."""
    from wmrtrack.report.plots import plt, save_png

    t, v, w = ident.predict()
    m = ident.motion
    s = m.split
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    if len(t) < 2:
        fig.text(0.5, 0.5, "nothing held out (holdout = 0): no prediction to show", ha="center")
    for col, (meas, pred, name, unit) in enumerate(
        ((m.v[s:], v, "v", "m/s"), (m.omega[s:], w, "omega", "rad/s"))
    ):
        ax = axes[0, col]
        ax.plot(t, meas, color="0.3", lw=1.0, label="measured")
        ax.plot(t, pred, color="C1", lw=1.0, ls="--", label="predicted (identified)")
        ax.set_ylabel(f"{name} [{unit}]")
        ax.legend(loc="best", fontsize=8)
        ax.set_title(f"{name}, held-out part of the log")
        ax = axes[1, col]
        ax.plot(t, meas - pred, color="C3", lw=0.8)
        ax.set_ylabel(f"residual [{unit}]")
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    try:
        return save_png(fig, path)
    finally:
        plt.close(fig)


def write_outputs(
    ident: Identification, folder: Path, samples: int | None = None, seed: int | None = None
) -> None:
    """The four :data:`OUTPUT_FILES` into ``folder``."""
    folder = Path(folder)
    (folder / "identified.toml").write_text(ident.to_toml(samples, seed), encoding="utf-8")
    (folder / "report.md").write_text(report_markdown(ident), encoding="utf-8")
    summary = ident.summary()
    (folder / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2) + "\n", encoding="utf-8")
    plot_fit(ident, folder / "fit.png")


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    return x
