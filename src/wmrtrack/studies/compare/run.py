"""run_compare: one batch per reference, one compiled kernel for all."""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from wmrtrack.engine.batch import Batch, concat
from wmrtrack.engine.metrics import METRIC_NAMES, STEADY_NAMES, steady_state, summarize
from wmrtrack.engine.rows import sensor_period
from wmrtrack.engine.run import run_batch
from wmrtrack.errors import ScenarioError
from wmrtrack.reference.table import reference_table
from wmrtrack.scenario.validation import (
    Problem,
    toml_key,
)
from wmrtrack.studies.compare.spec import CompareSpec

OUTPUT_FILES = ("compare.csv", "compare.md", "compare.png", "spec.toml")
KEY_COLUMNS = ("steering", "velocity", "reference", "condition")

METRIC_COLUMNS = METRIC_NAMES + STEADY_NAMES
"""One column per metric (``metrics.METRIC_NAMES``, ``metrics.STEADY_NAMES``); all
lower-is-better."""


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
                tables[label] = reference_table(ref.build(), sim.n_steps, sim.dt, where=("reference", label),
                                                shown=f"reference.{toml_key(label)}")
        except ScenarioError as err:
            problems += err.issues
        except (ValueError, TypeError, ArithmeticError) as err:
            problems.append(Problem(("reference", label),
                                    f"[reference.{toml_key(label)}] cannot be evaluated: {err}"))
    for c, cond in spec.condition.items():
        try:
            sensor_period(cond.get("sensor"), sim, where=("condition", c, "sensor"),
                          shown=f"condition.{toml_key(c)}.sensor")
        except ScenarioError as err:
            problems += err.issues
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
    return concat(dataclasses.replace(b, ref=batches[0].ref) for b in batches)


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
