"""What ``wmrtrack tune`` writes: tuned.toml, history.csv, summary.json,
convergence.png, comparison.md and comparison.png."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np

# wmrtrack.studies.tune.run.TuneResult: that module imports this one
TuneResult: TypeAlias = Any


OUTPUT_FILES = (
    "tuned.toml",
    "history.csv",
    "summary.json",
    "convergence.png",
    "comparison.md",
    "comparison.png",
)

_SHOWN = ("rms_pos_after", "itae", "peak_torque")
_PATH_SHOWN = ("cross_track_rms", "t_goal", "peak_torque")  # on a path reference
_UNITS = {
    "rms_pos_after": "m",
    "itae": "m s^2",
    "peak_torque": "N m",
    "effort": "N^2 m^2 s",
    "cross_track_rms": "m",
    "t_goal": "s",
}


def _num(x) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return f"{x:.3g}"


def tuned_toml(result: TuneResult) -> str:
    """The scenario with the tuned values, runnable as it is; a comment header
    names the tuned keys (and says when the search was interrupted)."""
    head = [
        "# Tuned by `wmrtrack tune` ("
        + (
            "interrupted = true: the best candidate when the search was stopped"
            if result.interrupted
            else "completed"
        )
        + ")"
    ]
    for k in result.keys:
        head.append(f"#   {k} = {result.best[k]!r}   (was {result.start[k]!r})")
    return "\n".join(head) + "\n\n" + result.scenario.to_toml()


def write_history(result: TuneResult, path: str | Path) -> Path:
    """history.csv: the header, then one row per candidate evaluated (stage
    search or confirm); the environment is in summary.json."""
    rows = result.history
    columns = list(rows[0]) if rows else ["stage", "generation", "candidate", *result.keys]
    with Path(path).open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        for row in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    return Path(path)


def read_history(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a history.csv (this version's, or 0.2.0's with its ``# `` first
    line): stage as written, generation and candidate as int, feasible as bool,
    every other column as float (NaN where empty)."""
    from wmrtrack.report.tables import csv_rows

    rows, _ = csv_rows(path)
    out = []
    for row in rows:
        parsed: dict[str, Any] = {}
        for k, v in row.items():
            if k == "stage":
                parsed[k] = v
            elif k in ("generation", "candidate"):
                parsed[k] = int(v)
            elif k == "feasible":
                parsed[k] = v == "True"
            else:
                parsed[k] = float(v) if v != "" else math.nan
        out.append(parsed)
    return out


def summary(result: TuneResult) -> dict[str, Any]:
    """What summary.json holds."""

    def clean(d: dict[str, Any]) -> dict[str, Any]:
        return {
            k: (v if not (isinstance(v, float) and not math.isfinite(v)) else str(v)) for k, v in d.items()
        }

    return {
        "interrupted": result.interrupted,
        "method": result.spec.method,
        "generations": result.generations,
        "candidates": result.evaluated,
        "runs": result.runs,
        "seconds": round(result.seconds, 3),
        "engine_seconds": round(result.engine_seconds, 3),
        "seconds_per_engine_second": (
            round(result.seconds / result.engine_seconds, 4) if result.engine_seconds > 0 else None
        ),
        "failure_bound": result.spec.target_bound,
        "failure_bound_source": result.spec.bound_source,
        "confirm_samples": result.spec.confirm_samples,
        "cos_margin": ({**result.cos_margin, "source": "default"} if result.cos_margin else None),
        "bound": result.bound,
        "start": result.start,
        "best": result.best,
        "seeds": result.seeds,
        "comparison": {k: clean(v) for k, v in result.comparison.items()},
    }


def comparison_markdown(result: TuneResult) -> str:
    """comparison.md: the scenario's own values against the tuned ones on the held-out samples."""
    spec = result.spec
    s, t = result.comparison["start"], result.comparison["tuned"]
    objective = (
        spec.objective
        if isinstance(spec.objective, str)
        else " + ".join(f"{w:g} {m}" for m, w in spec.objective.items())
    )
    lines = [
        "# Tuned against the scenario's own values",
        "",
        f"Held-out samples: {s['samples']} fresh draws of [montecarlo.vary] (root seed "
        f"{result.seeds['holdout']}, never used while tuning)."
        + (
            " **interrupted = true**: the search was stopped; the best candidate so far."
            if result.interrupted
            else ""
        ),
        "",
        "| key | scenario | tuned |",
        "|---|---|---|",
    ]
    lines += [f"| `{k}` | {result.start[k]:.5g} | {result.best[k]:.5g} |" for k in result.keys]
    lines += ["", "| held-out | scenario | tuned | ratio |", "|---|---|---|---|"]

    def line(label, a, b):
        ratio = ""
        if a and b and math.isfinite(a) and math.isfinite(b) and a > 0 and b > 0:
            ratio = f"{a / b:.3g}x lower" if a >= b else f"{b / a:.3g}x higher"
        return f"| {label} | {_num(a)} | {_num(b)} | {ratio} |"

    lines.append(line(f"objective: {spec.statistic} of {objective}", s["objective"], t["objective"]))
    for metric in _SHOWN:
        for stat in ("p50", "p95"):
            lines.append(
                line(f"{stat} {metric} [{_UNITS[metric]}]", s[f"{stat}.{metric}"], t[f"{stat}.{metric}"])
            )
    lines.append(line("max peak_torque [N m]", s["max.peak_torque"], t["max.peak_torque"]))
    for key in spec.bounds():
        lines.append(line(f"constraint {key}", s.get(key), t.get(key)))
    lines.append(f"| failures | {s['failures']} of {s['samples']} | {t['failures']} of {t['samples']} | |")
    lines += ["", *bound_lines(result)]
    lines += [
        "",
        (
            f"Search: {spec.method}, {result.evaluated} candidates in {result.generations} generations "
            f"of {spec.samples} samples each (redrawn each generation: {str(spec.redraw).lower()}), "
            f"{result.runs} runs in {result.seconds:.1f} s, {result.engine_seconds:.1f} s of them in "
            f"the engine."
        ),
        "",
    ]
    margin = cos_margin_line(result)
    if margin:
        lines += [margin, ""]
    return "\n".join(lines)


def cos_margin_line(result: TuneResult) -> str:
    """comparison.md's statement of the default |cos theta| margin of the search ("" if none)."""
    m = result.cos_margin
    if not m:
        return ""
    return (
        f"Search margin by default ({m['law']} steering: Eq 7 divides by cos θ): `{m['key']}` >= "
        f"{m['min']:.4g}, {m['scale']:g} × the reference's smallest |cos θ_d| over the run "
        f"({m['reference_min_abs_cos_theta_d']:.4g}); in the search only.  Your own "
        f'`"{m["key"]}"` in [tune.margins] replaces it, `cos_margin = false` turns it off.'
    )


def _pct(p) -> str:
    return f"{100 * p:.3g} %"


def bound_lines(result: TuneResult) -> list[str]:
    """comparison.md's statement of the failure bound reached, the held-out failures beside it."""
    b = result.bound
    if not b:
        return []
    out = [
        "Failure rate of the tuned values (95 % upper bound: "
        + (
            "exact one-sided Clopper-Pearson; with no failure 1 - 0.05^(1/n), just below the rule of "
            "three's 3/n):"
        ),
        "",
        "| samples | n | failures k | 95 % upper bound |",
        "|---|---|---|---|",
    ]
    c = b.get("confirm")
    if c:
        target = ""
        if c.get("target") is not None:
            default = ", the default for failures = 0" if c.get("source") == "default" else ""
            target = (
                f" (failure_bound {_pct(c['target'])}{default}: "
                + ("reached" if c["reached"] else "**not reached**")
                + ")"
            )
        out.append(
            f"| confirmation (the leaders' check) | {c['samples']} | {c['failures']} | "
            f"{_pct(c['upper_95'])}{target} |"
        )
    else:
        out.append("| confirmation | not run | | |")
    h = b["holdout"]
    out.append(
        f"| held-out (never used while tuning) | {h['samples']} | {h['failures']} | {_pct(h['upper_95'])} |"
    )
    return out


def figures(result: TuneResult, folder: str | Path) -> list[Path]:
    """convergence.png and comparison.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wmrtrack.report.plots import save_png

    folder = Path(folder)
    out = []
    rows = [r for r in result.history if r["stage"] == "search"]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    if rows:
        n = np.arange(1, len(rows) + 1)
        obj = np.array([r["objective"] for r in rows], dtype=float)
        feas = np.array([r["feasible"] for r in rows])
        shown = np.where(np.isfinite(obj) & (obj > 0), obj, np.nan)
        ax.plot(n[feas], shown[feas], ".", ms=3, color="tab:blue", label="feasible candidate")
        ax.plot(n[~feas], shown[~feas], "x", ms=3, color="tab:red", alpha=0.5, label="infeasible")
        best = np.fmin.accumulate(np.where(feas, shown, np.nan))
        ax.plot(n, best, color="k", lw=1.2, label="best feasible so far")
        start = result.comparison["start"]["objective"]
        if start and math.isfinite(start):
            ax.axhline(start, color="0.5", ls="--", lw=1, label="scenario's values (held-out)")
        ax.set_yscale("log")
        ax.legend(fontsize=8)
    ax.set_xlabel("candidate")
    ax.set_ylabel(f"{result.spec.statistic} objective (tuning samples)")
    ax.set_title("Convergence" + (" (interrupted)" if result.interrupted else ""))
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    save_png(fig, folder / "convergence.png", dpi=110)
    out.append(folder / "convergence.png")

    shown = _PATH_SHOWN if hasattr(result.scenario.reference, "vertices") else _SHOWN
    fig, axes = plt.subplots(1, len(shown), figsize=(4 * len(shown), 4))
    for ax, metric in zip(axes, shown):
        data = []
        for name in ("start", "tuned"):
            x = np.asarray(result.holdout_metrics[name][metric], dtype=float)
            data.append(x[np.isfinite(x)])
        ax.boxplot(data, whis=(5, 95), showfliers=True, flierprops={"ms": 2})
        ax.set_xticks([1, 2], ["scenario", "tuned"])
        if any((d > 0).any() for d in data):
            ax.set_yscale("log")
        else:  # undefined here (no torque on a kinematic plant, no goal reached)
            ax.text(0.5, 0.5, "no values", transform=ax.transAxes, ha="center", color="0.4")
        ax.set_title(f"{metric} [{_UNITS[metric]}]", fontsize=10)
        ax.grid(alpha=0.3)
    s, t = result.comparison["start"], result.comparison["tuned"]
    fig.suptitle(
        f"Held-out samples ({s['samples']}): whiskers 5-95 %; failures {s['failures']} "
        f"(scenario), {t['failures']} (tuned)",
        fontsize=10,
    )
    fig.tight_layout()
    save_png(fig, folder / "comparison.png", dpi=110)
    out.append(folder / "comparison.png")
    return out


def save(result: TuneResult, folder: str | Path, figures_too: bool = True) -> Path:
    """Write :data:`OUTPUT_FILES` into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "tuned.toml").write_text(tuned_toml(result))
    write_history(result, folder / "history.csv")
    from wmrtrack.provenance import environment

    written = {**summary(result), "environment": environment()}
    (folder / "summary.json").write_text(json.dumps(written, indent=2) + "\n")
    (folder / "comparison.md").write_text(comparison_markdown(result))
    if figures_too:
        figures(result, folder)
    return folder
