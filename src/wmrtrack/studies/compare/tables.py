"""compare.csv and compare.md (best value per column in bold)."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from wmrtrack.provenance import __version__
from wmrtrack.studies.compare.figure import figure
from wmrtrack.studies.compare.run import KEY_COLUMNS, METRIC_COLUMNS, CompareResult

MD_COLUMNS = {
    "rms_pos_after": "RMS pos. err. after t_settle [m]",
    "max_pos_after": "max pos. err. after t_settle [m]",
    "iae": "IAE [m s]",
    "itae": "ITAE [m s²]",
    "settling_time": "settling time [s]",
    "ss_pos": "pos. err. at t_final [m]",
    "peak_torque": "peak wheel torque [N m]",
    "rms_torque": "RMS wheel torque [N m]",
    "effort": "effort ∫τ² [N² m² s]",
    "chattering": "chattering [N m/s]",
}
"""The columns of ``compare.md`` (compare.csv has all of :data:`METRIC_COLUMNS`)."""

PATH_MD_COLUMNS = {
    "t_goal": "t_goal [s]",
    "cross_track_rms": "cross-track RMS [m]",
    "cross_track_max": "cross-track max [m]",
    "heading_error_rms": "heading error RMS [rad]",
    "along_track_lag_rms": "along-track lag RMS [m]",
    "peak_torque": "peak wheel torque [N m]",
    "rms_torque": "RMS wheel torque [N m]",
    "effort": "effort ∫τ² [N² m² s]",
    "chattering": "chattering [N m/s]",
}
"""The columns of ``compare.md`` on a ``path`` reference: the path metrics, on
which a path follower and a time-parametrized law are measured alike
(docs/controllers.md, "Path metrics"), then the torques."""


def write_csv(rows: Iterable[Mapping[str, Any]], path: str | Path) -> Path:
    """compare.csv: the header, then one row per run: key columns, one column
    per metric (empty when not ok), status, message.  The environment is in
    the summary.json beside it (:func:`summary`)."""
    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*KEY_COLUMNS, *METRIC_COLUMNS, "status", "message"])
        for r in rows:
            w.writerow(
                [
                    *(r[k] for k in KEY_COLUMNS),
                    *("" if not math.isfinite(r[m]) else repr(r[m]) for m in METRIC_COLUMNS),
                    r["status"],
                    r["message"],
                ]
            )
    return path


def summary(result: CompareResult) -> dict[str, Any]:
    """summary.json beside compare.csv: the runs, how many failed (by status), the
    spec's labels and time base, and the environment that wrote it."""
    from wmrtrack.provenance import environment

    spec, sim = result.spec, result.spec.simulation
    failures: dict[str, int] = {}
    for r in result.rows:
        if r["status"] != "ok":
            failures[r["status"]] = failures.get(r["status"], 0) + 1
    return {
        "runs": len(result.rows),
        "ok": len(result.rows) - result.n_failed,
        "failures": failures,
        "steering": list(spec.steering),
        "velocity": list(spec.velocity),
        "reference": list(spec.reference),
        "condition": list(spec.condition),
        "simulation": {
            "t_final": sim.t_final,
            "dt": sim.dt,
            "t_settle": sim.t_settle,
            "settle_tolerance": sim.settle_tolerance,
        },
        "version": __version__,
        "environment": environment(),
    }


def best_cells(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> set[tuple[int, str]]:
    """(row index, column) of the best (smallest) value of each column within each
    reference x condition block, ties included; failed runs and NaN are never best."""
    best: dict[tuple, float] = {}
    for r in rows:
        if r["status"] != "ok":
            continue
        for c in columns:
            x = r[c]
            key = (r["reference"], r["condition"], c)
            if math.isfinite(x) and x < best.get(key, math.inf):
                best[key] = x
    return {
        (k, c)
        for k, r in enumerate(rows)
        for c in columns
        if r["status"] == "ok" and r[c] == best.get((r["reference"], r["condition"], c))
    }


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return "—"
    if x == 0:
        return "0"
    return f"{x:.3g}" if 1e-3 <= abs(x) < 1e5 else f"{x:.2e}"


def markdown(result: CompareResult) -> str:
    """compare.md: one table per reference x condition, best value per column in bold."""
    spec, rows = result.spec, result.rows
    sim = spec.simulation

    def columns(ref: str) -> dict[str, str]:
        return PATH_MD_COLUMNS if hasattr(spec.reference[ref], "vertices") else MD_COLUMNS

    best = best_cells(rows, list(MD_COLUMNS)) | best_cells(rows, list(PATH_MD_COLUMNS))
    lines = [
        "# Controller comparison",
        "",
        (
            f"{len(rows)} runs: steering {', '.join(f'`{s}`' for s in spec.steering)} × velocity "
            f"{', '.join(f'`{v}`' for v in spec.velocity)}, on references "
            f"{', '.join(f'`{r}`' for r in spec.reference)}, under conditions "
            f"{', '.join(f'`{c}`' for c in spec.condition)}; t_final = {sim.t_final:g} s, "
            f"dt = {sim.dt:g} s, t_settle = {sim.t_settle:g} s, settling tolerance = "
            f"{sim.settle_tolerance:g} m. wmrtrack {__version__}."
        ),
        "",
        (
            "In each table the best (smallest) value of each column is in **bold**; failed runs "
            "(steering singular, diverged) show — and are never best. Settling time — = not settled "
            "by t_final. On a path reference the tables show the path metrics, to t_goal "
            "(— = the goal not reached). compare.csv has every metric (metrics.METRIC_NAMES, STEADY_NAMES)."
        ),
        "",
    ]
    for ref in spec.reference:
        names = columns(ref)
        cols = list(names)
        header = ["steering", "velocity", *names.values(), "status"]
        for cond in spec.condition:
            lines += [
                f"## `{ref}` — `{cond}`",
                "",
                "| " + " | ".join(header) + " |",
                "|" + "---|" * 2 + "--:|" * len(cols) + "---|",
            ]
            for k, r in enumerate(rows):
                if r["reference"] != ref or r["condition"] != cond:
                    continue
                cells = [f"**{_fmt(r[c])}**" if (k, c) in best else _fmt(r[c]) for c in cols]
                status = r["status"] if r["status"] == "ok" else f"{r['status']}: {r['message']}"
                row = [r["steering"], r["velocity"], *cells, status]
                lines.append("| " + " | ".join(c.replace("|", "\\|") for c in row) + " |")
            lines.append("")
    return "\n".join(lines)


def write_outputs(result: CompareResult, folder: str | Path, figures: bool = True) -> Path:
    """Write compare.csv, summary.json, compare.md, compare.png and spec.toml into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_csv(result.rows, folder / "compare.csv")
    (folder / "summary.json").write_text(json.dumps(summary(result), indent=2) + "\n", encoding="utf-8")
    (folder / "compare.md").write_text(markdown(result), encoding="utf-8")
    (folder / "spec.toml").write_text(result.spec.to_toml(), encoding="utf-8")
    if figures:
        figure(result, folder / "compare.png")
    return folder
