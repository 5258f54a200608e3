"""monte_carlo: draw the samples, build their batch, run it in blocks, in slices on an executor.

:func:`run_samples` runs samples ``lo`` to ``hi`` of a Monte Carlo alone: a
sample's values, rows and random streams depend on its index only, so the
slices of a Monte Carlo, run anywhere, join into the rows of the whole.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from wmrtrack.errors import ScenarioError
from wmrtrack.plants.registry import backend_of
from wmrtrack.scenario.scenario import Scenario
from wmrtrack.studies.montecarlo.columns import FINAL_COLUMNS, METRIC_COLUMNS, STATUS
from wmrtrack.studies.montecarlo.draw import draw_values
from wmrtrack.studies.montecarlo.keep import (
    BAND_BYTES,
    BAND_POINTS,
    BLOCK,
    TRACE_POINTS,
    TRACED,
)
from wmrtrack.studies.montecarlo.result import MonteCarloResult
from wmrtrack.studies.montecarlo.samples import Sampler, checked_settings

if TYPE_CHECKING:
    from distributed import Client

    from wmrtrack.execute import Executor
    from wmrtrack.scenario.tables import Simulation


@dataclass
class SampleBlock:
    """Samples ``lo`` to ``hi`` of a Monte Carlo: as :class:`MonteCarloResult`
    holds them, for these rows only (``traces`` keyed by the global sample index)."""

    lo: int
    hi: int
    values: np.ndarray
    status: list[str]
    messages: list[str]
    results: dict[str, np.ndarray]
    band: np.ndarray | None
    traces: dict[int, np.ndarray] = field(default_factory=dict)
    engine_seconds: float = 0.0
    seconds: float = 0.0
    """Wall time of :func:`run_samples` for this block [s] (engine, rows, draws)."""


def band_grid(simulation: Simulation, samples: int) -> tuple[int, np.ndarray]:
    """Steps between band points and the band times [s] for a Monte Carlo of
    ``samples`` samples (coarser beyond :data:`BAND_BYTES`)."""
    n_steps = simulation.n_steps
    band_points = int(max(2, min(BAND_POINTS, BAND_BYTES / (12.0 * max(1, samples)))))
    band_every = max(1, math.ceil(n_steps / band_points))
    t_band = np.append(np.arange(0, n_steps, band_every), n_steps) * simulation.dt
    return band_every, t_band


def run_samples(
    scenario: Scenario,
    samples: int | None = None,
    seed: int | None = None,
    lo: int = 0,
    hi: int | None = None,
    *,
    bands: bool = True,
    traced: int = TRACED,
    threads: int | None = None,
    pieces: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    block: int = BLOCK,
) -> SampleBlock:
    """Run samples ``lo`` to ``hi`` (default: all) of the Monte Carlo of
    ``scenario`` with ``samples`` samples and root ``seed`` (default: the table's).

    ``bands`` keeps each sample's band errors on :func:`band_grid`;
    ``traced`` full time series are kept, of the first valid samples of the slice.
    ``progress(done, hi - lo)`` counts finished samples.
    """
    from wmrtrack.engine.batch import Batch
    from wmrtrack.engine.channels import CHANNELS
    from wmrtrack.engine.metrics import summarize
    from wmrtrack.engine.run import run_batch
    from wmrtrack.reference.table import reference_table

    began = time.perf_counter()
    spec, samples, seed = checked_settings(scenario, samples, seed)
    hi = samples if hi is None else hi
    if not 0 <= lo < hi <= samples:
        raise ValueError(f"samples {lo} to {hi}: not a slice of 0 to {samples}")
    n = hi - lo
    keys = tuple(spec.vary)
    sim = scenario.simulation
    with np.errstate(all="ignore"):
        table = reference_table(scenario.reference.build(), sim.n_steps, sim.dt)
    values = draw_values(spec, samples, seed, lo, hi)

    # sample scenarios and their batch rows; samples refused by a key are not run
    sampler = Sampler(scenario, keys)
    center = sampler([spec.vary[k].center() for k in keys])
    status = ["ok"] * n
    messages = ["completed"] * n

    def refuse(r, err):
        status[r] = "singular" if any("singular" in p for p in err.problems) else "invalid"
        messages[r] = "; ".join(err.problems)

    drawn: list[int] = []
    scenarios = []
    for r in range(n):
        try:
            scenarios.append(sampler(values[r]) if keys else center)
        except ScenarioError as err:
            refuse(r, err)
            continue
        drawn.append(r)
    if not backend_of(scenario).compiled:
        return _outside_block(
            lo,
            hi,
            values,
            status,
            messages,
            drawn,
            scenarios,
            bands,
            band_grid(sim, samples)[1] if bands else None,
            began,
        )
    streams = [lo + r for r in drawn]
    batch, errors = Batch.build(scenarios, streams=streams, ref=table) if drawn else (None, {})
    for k, err in errors.items():
        refuse(drawn[k], err)
    valid = [r for k, r in enumerate(drawn) if k not in errors]

    n_steps = sim.n_steps
    band_every, t_band = band_grid(sim, samples) if bands else (0, None)
    band = np.full((n, len(t_band), 3), np.nan, dtype=np.float32) if t_band is not None else None
    results = {m: np.full(n, np.nan) for m in METRIC_COLUMNS}
    traces: dict[int, np.ndarray] = {}
    trace_every = max(sim.record_every, math.ceil(n_steps / TRACE_POINTS))
    kept = set(valid[:traced])
    fin_ix = [CHANNELS.index(c) for c in FINAL_COLUMNS]
    threads = threads or os.cpu_count() or 1
    kernel = batch.kernel() if valid and batch is not None else None
    engine = 0.0
    done = n - len(valid)
    if progress:
        progress(done, n)
    for b0 in range(0, len(valid), block):
        assert batch is not None  # the valid samples were built into it
        idx = valid[b0 : b0 + block]
        keep = [k for k, r in enumerate(idx) if r in kept]
        offset = done
        t0 = time.perf_counter()
        out = run_batch(
            batch[b0 : b0 + len(idx)],
            kernel=kernel,
            traced=keep,
            trace_every=trace_every,
            band_every=band_every,
            threads=threads,
            pieces=pieces or max(threads, 8),
            progress=(lambda d, _, offset=offset: progress(offset + d, n)) if progress else None,
        )
        engine += time.perf_counter() - t0
        done += len(idx)
        met = summarize(out.metrics, out.time.t_final, out.time.dt)
        for k, r in enumerate(idx):
            st = STATUS[int(out.status[k])]
            status[r], messages[r] = st, out.messages[k]
            if st != "ok":
                continue
            for name, q in zip(FINAL_COLUMNS, fin_ix):
                results[name][r] = out.final[k, q]
            for name in METRIC_COLUMNS[len(FINAL_COLUMNS) :]:
                results[name][r] = met[name][k]
            if band is not None:
                band[r] = out.band[k]
        for slot, k in enumerate(keep):
            traces[lo + idx[k]] = out.trace[slot]
    return SampleBlock(
        lo, hi, values, status, messages, results, band, traces, engine, time.perf_counter() - began
    )


def _outside_block(lo, hi, values, status, messages, drawn, scenarios, bands, t_band, began):
    """The samples of a plant stepped outside the engine (MuJoCo): each one run by
    its backend's own loop (no band errors: their columns stay NaN)."""
    from wmrtrack.plants.registry import simulate
    from wmrtrack.plants.summaries import summaries_task

    n = hi - lo
    results = {m: np.full(n, np.nan) for m in METRIC_COLUMNS}
    for r, summary in zip(drawn, summaries_task(scenarios, simulate)):
        status[r], messages[r] = summary["status"], summary["message"]
        if summary["status"] != "ok":
            continue
        for name in METRIC_COLUMNS:
            v = summary["final"].get(name, summary["metrics"].get(name))
            results[name][r] = np.nan if v is None else v
    band = np.full((n, len(t_band), 3), np.nan, dtype=np.float32) if t_band is not None else None
    return SampleBlock(lo, hi, values, status, messages, results, band, {}, 0.0, time.perf_counter() - began)


def run_slice(
    scenario: Scenario,
    samples: int | None,
    seed: int | None,
    lo: int,
    hi: int,
    bands: bool = True,
    traced: int = TRACED,
    *,
    threads: int | None,
) -> SampleBlock:
    """:func:`run_samples` as an executor task (module level, so that it pickles)."""
    with np.errstate(all="ignore"):
        return run_samples(scenario, samples, seed, lo, hi, bands=bands, traced=traced, threads=threads)


SHARD = 1000
"""Samples per executor task when a Monte Carlo runs on worker processes or Dask."""


def monte_carlo(
    scenario: Scenario,
    samples: int | None = None,
    seed: int | None = None,
    *,
    threads: int | None = None,
    chunk: int = 64,
    pieces: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    block: int = BLOCK,
    executor: Executor | Client | None = None,
    shard: int | None = None,
) -> MonteCarloResult:
    """Run the Monte Carlo of ``scenario``'s ``[montecarlo]`` table.

    ``samples`` and ``seed`` override the table's; ``threads`` and ``pieces`` go
    to :func:`wmrtrack.engine.run.run_batch` (they change the speed, never the
    numbers; ``chunk`` is accepted and ignored, as there);
    ``progress(done, total)`` counts finished samples.
    ``executor`` (an :class:`wmrtrack.execute.Executor` or a ``distributed.Client``)
    runs the samples in slices of ``shard`` (default :data:`SHARD`, or the plant
    backend's ``samples_per_task``: 8 for MuJoCo) as its tasks, with the same
    numbers.  A plant stepped outside the engine (a MuJoCo plant: its backend's
    ``compiled`` is False, :mod:`wmrtrack.plants.registry`) runs each sample
    through its own loop; its samples have no band errors.
    Raises :class:`ScenarioError` for a table that does not fit the scenario.
    """
    start = time.perf_counter()
    from wmrtrack.studies.memory import check_montecarlo_fits

    check_montecarlo_fits(scenario, samples)  # before anything is allocated (None: the table's)
    spec, samples, seed = checked_settings(scenario, samples, seed)
    if executor is None:
        blocks = [
            run_samples(
                scenario, samples, seed, threads=threads, pieces=pieces, progress=progress, block=block
            )
        ]
    else:
        from wmrtrack.engine.batch import kernel_of
        from wmrtrack.execute import as_executor

        backend = backend_of(scenario)
        if backend.compiled:
            kernel_of(scenario)  # compiled (or loaded) here once, then loaded by the workers
        shard = shard or backend.samples_per_task or SHARD
        ex, owned = as_executor(executor)
        try:
            cuts = [(a, min(a + shard, samples)) for a in range(0, samples, shard)]
            tasks = [(scenario, samples, seed, a, b) for a, b in cuts]
            sizes = [b - a for a, b in cuts]
            done = [0]

            def advance(i):
                done[0] += sizes[i]
                if progress:
                    progress(done[0], samples)

            blocks = []
            for i, part in ex.run(run_slice, tasks):
                blocks.append(part)
                advance(i)
        finally:
            if owned:
                ex.close()
    return _join(scenario, samples, seed, spec, blocks, time.perf_counter() - start)


def _join(scenario, samples, seed, spec, blocks, seconds) -> MonteCarloResult:
    """The result of the whole from its slices (in any order)."""
    blocks = sorted(blocks, key=lambda b: b.lo)
    keys = tuple(spec.vary)
    _, t_band = band_grid(scenario.simulation, samples)
    traces = {}
    for b in blocks:
        traces.update(b.traces)
    traces = {s: traces[s] for s in sorted(traces)[:TRACED]}
    return MonteCarloResult(
        scenario=scenario,
        samples=samples,
        seed=seed,
        keys=keys,
        distributions={k: spec.vary[k].text() for k in keys},
        values=np.concatenate([b.values for b in blocks]),
        status=[s for b in blocks for s in b.status],
        messages=[m for b in blocks for m in b.messages],
        results={m: np.concatenate([b.results[m] for b in blocks]) for m in METRIC_COLUMNS},
        t_band=t_band,
        band=np.concatenate([b.band for b in blocks]),
        traces=traces,
        seconds=seconds,
        engine_seconds=sum(b.engine_seconds for b in blocks),
    )
