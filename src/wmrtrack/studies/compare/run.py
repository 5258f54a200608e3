"""run_compare: one batch per reference, one compiled kernel for all; the runs
on a MuJoCo plant through the plant's own loop."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from wmrtrack.engine.batch import Batch, concat
from wmrtrack.engine.channels import CHANNELS
from wmrtrack.engine.metrics import METRIC_NAMES, STEADY_NAMES, steady_state, summarize
from wmrtrack.engine.rows import sensor_period
from wmrtrack.engine.run import run_batch
from wmrtrack.errors import ScenarioError
from wmrtrack.reference.table import reference_table
from wmrtrack.scenario.validation import (
    Problem,
    toml_key,
)
from wmrtrack.studies.compare.spec import NO_VELOCITY, CompareSpec, plant_backend

if TYPE_CHECKING:
    from distributed import Client

    from wmrtrack.execute import Executor

OUTPUT_FILES = ("compare.csv", "summary.json", "compare.md", "compare.png", "spec.toml")
KEY_COLUMNS = ("steering", "velocity", "reference", "condition")

METRIC_COLUMNS = METRIC_NAMES + STEADY_NAMES
"""One column per metric (``metrics.METRIC_NAMES``, ``metrics.STEADY_NAMES``); all
lower-is-better."""


@dataclass
class CompareResult:
    """Rows of the comparison (dicts with the CSV's columns), the spec, timings [s]."""

    spec: CompareSpec
    rows: list[dict[str, Any]]
    seconds: float
    kernel_seconds: float = 0.0

    @property
    def n_failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.rows)


def _plan(spec: CompareSpec):
    """One batch per reference and kernel (every steering x velocity x
    condition run on it, one robot each; the conditions on a kinematic plant
    have a kernel of their own), the runs that could not start, and each
    kernel's batches joined (so that every reference runs the same kernel)."""
    sim = spec.simulation
    problems, tables = [], {}
    for label, ref in spec.reference.items():
        try:
            with np.errstate(all="ignore"):
                tables[label] = reference_table(
                    ref.build(),
                    sim.n_steps,
                    sim.dt,
                    where=("reference", label),
                    shown=f"reference.{toml_key(label)}",
                )
        except ScenarioError as err:
            problems += err.issues
        except (ValueError, TypeError, ArithmeticError) as err:
            problems.append(
                Problem(("reference", label), f"[reference.{toml_key(label)}] cannot be evaluated: {err}")
            )
    for c, cond in spec.condition.items():
        try:
            sensor_period(
                cond.get("sensor"),
                sim,
                where=("condition", c, "sensor"),
                shown=f"condition.{toml_key(c)}.sensor",
            )
        except ScenarioError as err:
            problems += err.issues
    if problems:
        raise ScenarioError(problems)
    batches, failed, outside = [], [], []
    for r, table in tables.items():
        groups: dict[bool, tuple[list, list]] = {}  # kernel group -> (keys, scenarios)
        mj_keys, mj_scenarios = [], []
        for s in spec.steering:
            for c, cond in spec.condition.items():
                backend = plant_backend(cond)
                for v in spec.velocities(c):
                    keys, scenarios = (
                        (mj_keys, mj_scenarios)
                        if not backend.compiled
                        else groups.setdefault(_kernel_group(cond), ([], []))
                    )
                    keys.append((s, v, c))
                    scenarios.append(spec.scenario(s, v, r, c))
        for group, (keys, scenarios) in groups.items():
            batch, errors = Batch.build(scenarios, streams=[0] * len(scenarios), ref=table)
            failed += _refused(r, keys, errors)
            if batch is not None:
                batches.append((r, group, [k for n, k in enumerate(keys) if n not in errors], batch))
        if mj_scenarios:  # the runs whose controller cannot be built (as Controller.from_scenario builds it)
            _, errors = Batch.build(mj_scenarios, streams=[0] * len(mj_scenarios), ref=table)
            failed += _refused(r, mj_keys, errors)
            outside += [
                ((s, v, r, c), sc)
                for n, ((s, v, c), sc) in enumerate(zip(mj_keys, mj_scenarios))
                if n not in errors
            ]
    joined = {g: _join([b for _, group, _, b in batches if group == g]) for g in {b[1] for b in batches}}
    return batches, failed, joined, outside


def _kernel_group(cond) -> bool:
    """Which kernel a condition's runs share: those on a plant that moves at the
    commands (kinematic) have their own."""
    return getattr(type(cond.get("plant")), "moves_at_commands", False)


def _refused(reference, keys, errors) -> list[tuple]:
    """(steering, velocity, reference, condition, message) of the runs Batch.build refused."""
    return [(*keys[n][:2], reference, keys[n][2], "; ".join(err.problems)) for n, err in errors.items()]


def _join(batches):
    """The batches' robots with one set of components (the reference tables differ)."""
    return concat(dataclasses.replace(b, ref=batches[0].ref) for b in batches)


_STATUS = {0: "ok", 1: "diverged", 2: "singular"}


def _outside_row(key, summary: dict) -> dict:
    """The row of one MuJoCo run from its summary (``Result.summary()``'s status,
    message, final values and metrics; a metric kept as None is NaN)."""
    s, v, r, c = key
    row = {"steering": s, "velocity": v, "reference": r, "condition": c}
    ok = summary["status"] == "ok"
    final = np.array([[summary["final"].get(ch, math.nan) for ch in CHANNELS]])
    values = {**summary["metrics"], **{k: float(x[0]) for k, x in steady_state(final).items()}}
    row.update({m: float(values[m]) if ok and values[m] is not None else math.nan for m in METRIC_COLUMNS})
    row["status"], row["message"] = summary["status"], summary["message"]
    return row


def run_compare(
    spec: CompareSpec,
    *,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    executor: Executor | Client | None = None,
) -> CompareResult:
    """Run every combination of ``spec``: the conditions on the ideal plant in one
    compiled kernel, one :func:`~wmrtrack.engine.run.run_batch` call per
    reference, on ``threads`` threads; those on a plant stepped outside the
    engine (MuJoCo) one run each through
    :func:`wmrtrack.plants.summaries.run_summaries` on ``executor``
    (:mod:`wmrtrack.execute`; None = this process).  ``progress(done, total)``
    counts runs."""
    start = time.perf_counter()
    batches, failed, joined, outside = _plan(spec)
    kernels = {g: j.kernel() for g, j in joined.items()}
    rows = []
    total = spec.n_runs
    done = len(failed)
    t_kernel = 0.0
    first = dict.fromkeys(joined, 0)
    for reference, group, keys, b in batches:
        part = joined[group][
            first[group] : first[group] + len(b)
        ]  # this reference's robots, joined components
        part.ref = b.ref
        first[group] += len(b)
        offset = done
        t0 = time.perf_counter()
        out = run_batch(
            part,
            kernel=kernels[group],
            traced=(),
            threads=threads,
            progress=(lambda d, n, offset=offset: progress(offset + d, total)) if progress else None,
        )
        t_kernel += time.perf_counter() - t0
        done += len(keys)
        values = {
            **summarize(out.metrics, out.time.t_final, out.time.dt),
            **steady_state(out.final, out.metrics),
        }
        for j, (s, v, c) in enumerate(keys):
            ok = out.status[j] == 0
            row = {"steering": s, "velocity": v, "reference": reference, "condition": c}
            row.update({m: float(values[m][j]) if ok else math.nan for m in METRIC_COLUMNS})
            row["status"] = _STATUS[int(out.status[j])]
            row["message"] = out.messages[j]
            rows.append(row)
    if outside:
        from wmrtrack.plants.registry import simulate
        from wmrtrack.plants.summaries import run_summaries

        offset = done
        summaries = run_summaries(
            [sc for _, sc in outside],
            simulate,
            executor,
            per_task=1,
            progress=(lambda d, n: progress(offset + d, total)) if progress else None,
        )
        rows += [_outside_row(key, summary) for (key, _), summary in zip(outside, summaries)]
    for s, v, r, c, msg in failed:
        rows.append(
            {
                "steering": s,
                "velocity": v,
                "reference": r,
                "condition": c,
                **dict.fromkeys(METRIC_COLUMNS, math.nan),
                "status": "not run",
                "message": msg,
            }
        )
    order = {name: {label: k for k, label in enumerate(getattr(spec, name))} for name in KEY_COLUMNS}
    order["velocity"][NO_VELOCITY] = len(spec.velocity)
    rows.sort(key=lambda r: tuple(order[n][r[n]] for n in KEY_COLUMNS))
    return CompareResult(spec, rows, time.perf_counter() - start, t_kernel)
