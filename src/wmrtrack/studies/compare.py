"""``wmrtrack compare``: every steering x velocity law, on every reference,
under every condition, with the same metrics.

A spec (TOML, ``data/compare_default.toml`` by default) names labelled
tables: ``[steering.<label>]``, ``[velocity.<label>]`` and
``[reference.<label>]`` (``type`` defaults to the label; an array of type
names, ``velocity = ["ismc", "pi"]``, is short for tables of defaults), and
``[condition.<label>]``, each with optional ``plant``, ``initial`` and effect
sub-tables (:data:`wmrtrack.EFFECT_TABLES`).  ``[simulation]``,
``[robot]`` and ``[initial]`` are shared.  A spec file replaces the default
spec section by section.

Batching: the whole comparison is one compiled kernel.  Its steering and
velocity components dispatch, robot by robot, on a code in the last column
of the robot's parameter row (:func:`dispatcher`: the laws' own kernels,
unchanged), and its plant, actuator and sensor are the union that the
conditions need (:func:`wmrtrack.effects.union`; zero parameters are the
ideal components bit for bit).  All runs on one reference share its table,
so each reference is one :func:`wmrtrack.sim.run_batch` call with one robot
per steering x velocity x condition (per-robot SP, VP, PP, AP, NP rows).

Outputs: ``compare.csv`` (``KEY_COLUMNS``, then :data:`METRIC_COLUMNS`,
then ``status``, ``message``; metrics empty for a failed run),
``compare.md`` (one table per reference and condition, the best value of
each column in bold), ``compare.png`` (heat maps of key metrics) and
``spec.toml`` (the resolved spec).
"""

from __future__ import annotations

import csv
import math
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wmrtrack import __version__
from wmrtrack.engine.batch import Batch, concat
from wmrtrack.engine.metrics import METRIC_NAMES, STEADY_NAMES, steady_state, summarize
from wmrtrack.engine.run import run_batch
from wmrtrack.errors import ScenarioError
from wmrtrack.laws.steering import STEERING_LAWS
from wmrtrack.laws.velocity import VELOCITY_LAWS
from wmrtrack.model.config import Config
from wmrtrack.model.robot import Robot
from wmrtrack.reference.specs import REFERENCES
from wmrtrack.reference.table import reference_table
from wmrtrack.engine.rows import BUILDERS
from wmrtrack.scenario.effects import EFFECT_TABLES
from wmrtrack.scenario.scenario import Scenario
from wmrtrack.scenario.tables import Initial, PlantSpec, Simulation
from wmrtrack.scenario.toml_lines import key_lines, locate
from wmrtrack.scenario.validation import (
    Problem,
    model_problems,
    show,
    suggest,
    toml_key,
)

DEFAULT_SPEC = Path(__file__).parents[1] / "data" / "compare_default.toml"


OUTPUT_FILES = ("compare.csv", "compare.md", "compare.png", "spec.toml")


KEY_COLUMNS = ("steering", "velocity", "reference", "condition")


METRIC_COLUMNS = METRIC_NAMES + STEADY_NAMES
"""One column per metric (``metrics.METRIC_NAMES``, ``metrics.STEADY_NAMES``); all
lower-is-better."""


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


FIGURE_METRICS = {
    "rms_pos_after": "RMS position error after t_settle [m]",
    "rms_torque": "RMS wheel torque [N m]",
    "chattering": "chattering index: total variation of τ_L, τ_R per second [N m/s]",
}


_SECTIONS = ("simulation", "robot", "initial", "steering", "velocity", "reference", "condition")


_SHARED = {"simulation": Simulation, "robot": Robot, "initial": Initial}


_REGISTRIES = {"steering": STEERING_LAWS, "velocity": VELOCITY_LAWS, "reference": REFERENCES}


def _condition_tables() -> dict[str, type[Config]]:
    return {"plant": PlantSpec, "initial": Initial, **EFFECT_TABLES}


@dataclass(frozen=True)
class CompareSpec:
    """A validated compare spec; labelled laws, references and conditions in file order."""

    simulation: Simulation
    robot: Robot
    initial: Initial
    steering: dict
    velocity: dict
    reference: dict
    condition: dict = field(default_factory=lambda: {"nominal": {}})

    @property
    def n_runs(self) -> int:
        return len(self.steering) * len(self.velocity) * len(self.reference) * len(self.condition)

    def scenario(self, steering: str, velocity: str, reference: str, condition: str) -> Scenario:
        """The scenario of one run."""
        cond = self.condition[condition]
        return Scenario(
            robot=self.robot, plant=cond.get("plant", PlantSpec()),
            reference=self.reference[reference], initial=cond.get("initial", self.initial),
            steering=self.steering[steering], velocity=self.velocity[velocity],
            simulation=self.simulation,
            **{k: v for k, v in cond.items() if k in EFFECT_TABLES},
        )

    def to_dict(self) -> dict:
        dump = lambda m: {k: v for k, v in m.model_dump(mode="json").items() if v is not None}  # noqa: E731
        out: dict[str, Any] = {k: dump(getattr(self, k)) for k in _SHARED}
        for k in _REGISTRIES:
            out[k] = {label: dump(m) for label, m in getattr(self, k).items()}
        out["condition"] = {label: {t: dump(m) for t, m in c.items()} for label, c in self.condition.items()}
        return out

    def to_toml(self) -> str:
        import tomli_w

        return tomli_w.dumps(self.to_dict())


def _relabel(problems, section: str, label: str, inner: str | None = None):
    """Problems of table ``inner or section`` validated alone, placed at [section.label(.inner)]."""
    table = inner or section
    where = f"{section}.{toml_key(label)}" + (f".{inner}" if inner else "")
    out = []
    for p in problems:
        text = p.text.replace(f"[{table}]", f"[{where}]", 1)
        if text == p.text:
            text = p.text.replace(f"[{table}.", f"[{where}.", 1)
        loc = (section, label, *(p.loc[1:] if not inner else (inner, *p.loc[1:])))
        out.append(Problem(loc, text))
    return out


def _labelled(section: str, value) -> tuple[dict, list[Problem]]:
    """``{label: table}`` from an array of type names or a table of tables."""
    if isinstance(value, list):
        if not all(isinstance(v, str) for v in value):
            return {}, [Problem((section,), f"{section} = {show(value)}: must be an array of type "
                                           f"names or tables [{section}.<label>]")]
        dup = sorted({v for v in value if value.count(v) > 1})
        if dup:
            return {}, [Problem((section,), f"{section} = {show(value)}: names {', '.join(dup)} "
                                           "more than once")]
        value = {name: {} for name in value}
    if not isinstance(value, dict):
        return {}, [Problem((section,), f"{section} = {show(value)}: must be an array of type "
                                       f"names or tables [{section}.<label>]")]
    if not value:
        return {}, [Problem((section,), f"[{section}] names nothing; give at least one "
                                       f"[{section}.<label>]")]
    bad = [Problem((section, k), f"{section}.{toml_key(k)} = {show(v)}: must be a table "
                                 f"[{section}.{toml_key(k)}]")
           for k, v in value.items() if not isinstance(v, dict)]
    return value, bad


def _parse_registered(section: str, value) -> tuple[dict, list[Problem]]:
    registry = _REGISTRIES[section]
    tables, problems = _labelled(section, value)
    out = {}
    for label, data in tables.items():
        if not isinstance(data, dict):
            continue
        kind = data.get("type", label)
        if not isinstance(kind, str) or kind not in registry:
            valid = ", ".join(f'"{k}"' for k in sorted(registry))
            close = suggest(kind, registry) if isinstance(kind, str) else None
            hint = f'; did you mean "{close}"?' if close else ""
            what = "type" if "type" in data else "type (from the label)"
            problems.append(Problem((section, label, "type"),
                                    f"[{section}.{toml_key(label)}] {what} = {show(kind)}: unknown "
                                    f"type; one of {valid}{hint}"))
            continue
        try:
            obj, errs = model_problems(section, registry[kind], {**data, "type": kind}, f'type "{kind}"')
        except (ValueError, TypeError) as err:
            obj, errs = None, [Problem((section,), f"[{section}] {err}")]
        problems.extend(_relabel(errs, section, label))
        if obj is not None:
            out[label] = obj
    return out, problems


def _parse_conditions(value) -> tuple[dict, list[Problem]]:
    tables, problems = _labelled("condition", value)
    known = _condition_tables()
    out = {}
    for label, data in tables.items():
        if not isinstance(data, dict):
            continue
        cond, ok = {}, True
        for name, sub in data.items():
            where = f"[condition.{toml_key(label)}]"
            if name not in known:
                close = suggest(name, known)
                hint = (f"; did you mean {close!r}?" if close
                        else f"; a condition holds {', '.join(f'[{where[1:-1]}.{k}]' for k in known)}")
                problems.append(Problem(("condition", label, name),
                                        f"unknown table {name!r} in {where}{hint}"))
                ok = False
                continue
            if not isinstance(sub, dict):
                problems.append(Problem(("condition", label, name),
                                        f"{where[1:-1]}.{name} = {show(sub)}: must be a table"))
                ok = False
                continue
            obj, errs = model_problems(name, known[name], sub)
            problems.extend(_relabel(errs, "condition", label, name))
            if obj is None:
                ok = False
            else:
                cond[name] = obj
        if ok:
            out[label] = cond
    return out, problems


def parse_spec(data: dict, source: str | None = None, text: str | None = None) -> CompareSpec:
    """Validate a spec dict over the default spec; raise :class:`ScenarioError`
    with one line per problem (``file:line:`` when ``source`` and ``text`` are given)."""
    problems: list[Problem] = []
    if not isinstance(data, dict):
        problems.append(Problem((), "a compare spec must be a table of tables"))
        data = {}
    for key in data:
        if key not in _SECTIONS:
            close = suggest(key, _SECTIONS)
            hint = f"; did you mean {close!r}?" if close else f"; valid: {', '.join(_SECTIONS)}"
            problems.append(Problem((key,), f"unknown section {key!r} in the compare spec{hint}"))
    merged = {**_default_data(), **{k: v for k, v in data.items() if k in _SECTIONS}}
    parts: dict[str, Any] = {}
    for name, model in _SHARED.items():
        value = merged.get(name, {})
        if not isinstance(value, dict):
            problems.append(Problem((name,), f"{name} = {show(value)}: must be a table [{name}]"))
            continue
        obj, errs = model_problems(name, model, value)
        problems.extend(errs)
        parts[name] = obj
    for name in _REGISTRIES:
        parts[name], errs = _parse_registered(name, merged.get(name))
        problems.extend(errs)
    parts["condition"], errs = _parse_conditions(merged.get("condition"))
    problems.extend(errs)
    if problems:
        _raise(problems, source, text)
    return CompareSpec(**parts)


def _raise(problems, source, text):
    if source and text is not None:
        lines = key_lines(text)
        out = []
        for p in problems:
            n = locate(lines, p.loc) or min(
                (n for k, n in lines.items() if p.loc and k[: len(p.loc)] == p.loc), default=None)
            out.append(f"{source}:{n}: {p.text}" if n else f"{source}: {p.text}")
    else:
        out = [f"{source}: {p.text}" if source else p.text for p in problems]
    raise ScenarioError(out, source)


_DEFAULT_DATA: dict | None = None


def _default_data() -> dict:
    global _DEFAULT_DATA
    if _DEFAULT_DATA is None:
        _DEFAULT_DATA = tomllib.loads(DEFAULT_SPEC.read_text(encoding="utf-8"))
    return _DEFAULT_DATA


def load_spec(path=None) -> CompareSpec:
    """Read and validate a spec file (``None``: the default spec)."""
    if path is None:
        return parse_spec({})
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError([f"{path}: no such file"], str(path)) from None
    except IsADirectoryError:
        raise ScenarioError([f"{path}: is a folder, not a spec file"], str(path)) from None
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError([f"{path}: cannot read: {err}"], str(path)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError([f"{path}: TOML syntax error: {err}"], str(path)) from None
    return parse_spec(data, str(path), text)


@dataclass
class CompareResult:
    """Rows of the comparison (dicts with the CSV's columns), the spec, timings [s]."""

    spec: CompareSpec
    rows: list
    seconds: float
    kernel_seconds: float = 0.0

    @property
    def n_failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.rows)


def _plan(spec: CompareSpec):
    """One batch per reference (every steering x velocity x condition run on
    it, one robot each), the runs that could not start, and the batches
    joined (so that every reference runs the same kernel)."""
    sim = spec.simulation
    problems, tables = [], {}
    for label, ref in spec.reference.items():
        try:
            with np.errstate(all="ignore"):
                tables[label] = reference_table(ref.build(), sim.n_steps, sim.dt)
        except ScenarioError as err:
            problems += [p.replace("[reference]", f"[reference.{toml_key(label)}]", 1)
                         for p in err.problems]
        except (ValueError, TypeError, ArithmeticError) as err:
            problems.append(f"[reference.{toml_key(label)}] cannot be evaluated: {err}")
    some = (next(iter(spec.steering)), next(iter(spec.velocity)), next(iter(spec.reference)))
    for c in spec.condition:
        try:
            BUILDERS["sensor"].build(spec.scenario(*some, c), None, 0)
        except ScenarioError as err:
            problems += [p.replace("[sensor]", f"[condition.{toml_key(c)}.sensor]", 1)
                         for p in err.problems]
    if problems:
        raise ScenarioError(problems)
    batches, failed = [], []
    for r, table in tables.items():
        keys, scenarios = [], []
        for s in spec.steering:
            for v in spec.velocity:
                for c in spec.condition:
                    keys.append((s, v, c))
                    scenarios.append(spec.scenario(s, v, r, c))
        batch, errors = Batch.build(scenarios, streams=[0] * len(scenarios), ref=table)
        for n, err in errors.items():
            s, v, c = keys[n]
            failed.append((s, v, r, c, "; ".join(err.problems)))
        if batch is not None:
            batches.append((r, [k for n, k in enumerate(keys) if n not in errors], batch))
    joined = _join([b for _, _, b in batches]) if batches else None
    return batches, failed, joined


def _join(batches):
    """The batches' robots with one set of components (the reference tables differ)."""
    same_ref = [Batch(b.time, batches[0].ref, b.X0, b.tables, b.components, b.codes, b.scenarios)
                for b in batches]
    return concat(same_ref)


_STATUS = {0: "ok", 1: "diverged", 2: "singular"}


def run_compare(spec: CompareSpec, *, threads: int | None = None, progress=None) -> CompareResult:
    """Run every combination of ``spec`` in one compiled kernel, one
    :func:`~wmrtrack.engine.run.run_batch` call per reference, on ``threads``
    threads; ``progress(done, total)`` counts runs."""
    start = time.perf_counter()
    batches, failed, joined = _plan(spec)
    kernel = joined.kernel() if joined is not None else None
    rows = []
    total = spec.n_runs
    done = len(failed)
    t_kernel = 0.0
    first = 0
    for reference, keys, b in batches:
        part = joined[first:first + len(b)]  # this reference's robots, the joined components
        part.ref = b.ref
        first += len(b)
        offset = done
        t0 = time.perf_counter()
        out = run_batch(part, kernel=kernel, traced=(), threads=threads,
                        progress=(lambda d, n: progress(offset + d, total)) if progress else None)
        t_kernel += time.perf_counter() - t0
        done += len(keys)
        values = {**summarize(out.metrics, out.time.t_final, out.time.dt), **steady_state(out.final)}
        for j, (s, v, c) in enumerate(keys):
            ok = out.status[j] == 0
            row = {"steering": s, "velocity": v, "reference": reference, "condition": c}
            row.update({m: float(values[m][j]) if ok else math.nan for m in METRIC_COLUMNS})
            row["status"] = _STATUS[int(out.status[j])]
            row["message"] = out.messages[j]
            rows.append(row)
    for s, v, r, c, msg in failed:
        rows.append({"steering": s, "velocity": v, "reference": r, "condition": c,
                     **{m: math.nan for m in METRIC_COLUMNS}, "status": "not run", "message": msg})
    order = {name: {label: k for k, label in enumerate(getattr(spec, name))} for name in KEY_COLUMNS}
    rows.sort(key=lambda r: tuple(order[n][r[n]] for n in KEY_COLUMNS))
    return CompareResult(spec, rows, time.perf_counter() - start, t_kernel)


def write_csv(rows, path) -> Path:
    """compare.csv: key columns, one column per metric (empty when not ok), status, message."""
    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*KEY_COLUMNS, *METRIC_COLUMNS, "status", "message"])
        for r in rows:
            w.writerow([*(r[k] for k in KEY_COLUMNS),
                        *("" if not math.isfinite(r[m]) else repr(r[m]) for m in METRIC_COLUMNS),
                        r["status"], r["message"]])
    return path


def best_cells(rows, columns) -> set[tuple[int, str]]:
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
    return {(k, c) for k, r in enumerate(rows) for c in columns
            if r["status"] == "ok" and r[c] == best.get((r["reference"], r["condition"], c))}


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
    cols = list(MD_COLUMNS)
    best = best_cells(rows, cols)
    lines = [
        "# Controller comparison", "",
        f"{len(rows)} runs: steering {', '.join(f'`{s}`' for s in spec.steering)} × velocity "
        f"{', '.join(f'`{v}`' for v in spec.velocity)}, on references "
        f"{', '.join(f'`{r}`' for r in spec.reference)}, under conditions "
        f"{', '.join(f'`{c}`' for c in spec.condition)}; t_final = {sim.t_final:g} s, "
        f"dt = {sim.dt:g} s, t_settle = {sim.t_settle:g} s, settling tolerance = "
        f"{sim.settle_tolerance:g} m. wmrtrack {__version__}.", "",
        "In each table the best (smallest) value of each column is in **bold**; failed runs "
        "(steering singular, diverged) show — and are never best. Settling time — = not settled "
        "by t_final. compare.csv has every metric (metrics.METRIC_NAMES, STEADY_NAMES).", "",
    ]
    header = ["steering", "velocity", *MD_COLUMNS.values(), "status"]
    for ref in spec.reference:
        for cond in spec.condition:
            lines += [f"## `{ref}` — `{cond}`", "",
                      "| " + " | ".join(header) + " |", "|" + "---|" * 2 + "--:|" * len(cols) + "---|"]
            for k, r in enumerate(rows):
                if r["reference"] != ref or r["condition"] != cond:
                    continue
                cells = [f"**{_fmt(r[c])}**" if (k, c) in best else _fmt(r[c]) for c in cols]
                status = r["status"] if r["status"] == "ok" else f"{r['status']}: {r['message']}"
                row = [r["steering"], r["velocity"], *cells, status]
                lines.append("| " + " | ".join(c.replace("|", "\\|") for c in row) + " |")
            lines.append("")
    return "\n".join(lines)


def figure(result: CompareResult, path) -> Path:
    """compare.png: a heat map per key metric (rows: steering/velocity pairs;
    columns: reference x condition; log colour scale; failed runs hatched)."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    spec, rows = result.spec, result.rows
    pairs = [(s, v) for s in spec.steering for v in spec.velocity]
    cols = [(r, c) for r in spec.reference for c in spec.condition]
    at = {(r["steering"], r["velocity"], r["reference"], r["condition"]): r for r in rows}
    n_m = len(FIGURE_METRICS)
    # fixed margins [inch] (one draw, no tight_layout): labels left, titles and ticks between
    cell_h, gap, top, bottom, left = 0.42, 1.3, 0.95, 0.75, 2.0
    width = max(7.0, 0.95 * len(cols) + 3.0)
    height = top + bottom + n_m * cell_h * len(pairs) + (n_m - 1) * gap
    fig, axes = plt.subplots(n_m, 1, figsize=(width, height), squeeze=False, gridspec_kw=dict(
        left=left / width, right=1 - 0.75 / width, top=1 - top / height, bottom=bottom / height,
        hspace=gap / (cell_h * len(pairs))))
    for ax, (metric, title) in zip(axes[:, 0], FIGURE_METRICS.items()):
        M = np.full((len(pairs), len(cols)), np.nan)
        for i, (s, v) in enumerate(pairs):
            for j, (r, c) in enumerate(cols):
                row = at.get((s, v, r, c))
                if row is not None and row["status"] == "ok":
                    M[i, j] = row[metric]
        good = M[np.isfinite(M) & (M > 0)]
        norm = LogNorm(vmin=good.min(), vmax=max(good.max(), good.min() * 1.01)) if good.size else None
        ax.set_facecolor("0.85")
        im = ax.imshow(np.where(M > 0, M, np.nan), aspect="auto", cmap="viridis_r", norm=norm,
                       interpolation="nearest")
        for i in range(len(pairs)):
            for j in range(len(cols)):
                x = M[i, j]
                if np.isfinite(x):
                    light = norm is not None and x > 0 and norm(x) > 0.6
                    ax.text(j, i, f"{x:.2g}", ha="center", va="center", fontsize=7,
                            color="black" if not light else "white")
                else:
                    ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///",
                                               edgecolor="0.6", lw=0))
                    ax.text(j, i, "fail", ha="center", va="center", fontsize=6, color="0.35")
        ax.set_yticks(range(len(pairs)), [f"{s} / {v}" for s, v in pairs], fontsize=8)
        ax.set_xticks(range(len(cols)), [c for _, c in cols], fontsize=7, rotation=30, ha="right")
        for j in range(len(spec.condition), len(cols), len(spec.condition)):
            ax.axvline(j - 0.5, color="white", lw=3)
        for k, ref in enumerate(spec.reference):
            mid = k * len(spec.condition) + (len(spec.condition) - 1) / 2
            ax.text(mid, -0.6, ref, ha="center", va="bottom", fontsize=9, fontweight="bold")
        ax.set_title(title, fontsize=10, pad=20)
        if norm is not None:
            fig.colorbar(im, ax=ax, fraction=0.03, pad=0.01)
    fig.suptitle("wmrtrack compare: steering / velocity law × reference × condition "
                 "(lower is better; hatched = failed run)", fontsize=11)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_outputs(result: CompareResult, folder, figures: bool = True) -> Path:
    """Write compare.csv, compare.md, compare.png and spec.toml into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_csv(result.rows, folder / "compare.csv")
    (folder / "compare.md").write_text(markdown(result), encoding="utf-8")
    (folder / "spec.toml").write_text(result.spec.to_toml(), encoding="utf-8")
    if figures:
        figure(result, folder / "compare.png")
    return folder
