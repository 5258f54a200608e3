"""monte_carlo: draw the samples, build their batch, run it in blocks."""

from __future__ import annotations

import math
import os
import time

import numpy as np

from wmrtrack.errors import Problem, ScenarioError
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
from wmrtrack.studies.montecarlo.samples import _check_against, _Sampler
from wmrtrack.studies.montecarlo.spec import MonteCarloSpec


def monte_carlo(scenario: Scenario, samples: int | None = None, seed: int | None = None, *,
                threads: int | None = None, chunk: int = 64, pieces: int | None = None,
                progress=None, block: int = BLOCK) -> MonteCarloResult:
    """Run the Monte Carlo of ``scenario``'s ``[montecarlo]`` table.

    ``samples`` and ``seed`` override the table's; ``threads``, ``chunk`` and
    ``pieces`` go to :func:`wmrtrack.engine.run.run_batch` (they change the speed,
    never the numbers); ``progress(done, total)`` counts finished samples.
    Raises :class:`ScenarioError` for a table that does not fit the scenario.
    """
    from wmrtrack.engine.batch import Batch
    from wmrtrack.engine.channels import CHANNELS
    from wmrtrack.engine.metrics import summarize
    from wmrtrack.engine.run import run_batch
    from wmrtrack.reference.table import reference_table

    start = time.perf_counter()
    spec = MonteCarloSpec.of(scenario)
    from wmrtrack.studies.memory import check_montecarlo_fits

    check_montecarlo_fits(scenario, samples)  # before anything is allocated (None: the table's)
    samples = spec.samples if samples is None else samples
    seed = spec.seed if seed is None else seed
    if not (isinstance(samples, int) and samples >= 1):
        raise ScenarioError([Problem(("montecarlo", "samples"),
                                     f"samples = {samples!r}: must be a whole number >= 1")])
    if not (isinstance(seed, int) and seed >= 0):
        raise ScenarioError([Problem(("montecarlo", "seed"), f"seed = {seed!r}: must be a whole number >= 0")])
    _check_against(scenario, spec)
    keys = tuple(spec.vary)
    sim = scenario.simulation
    with np.errstate(all="ignore"):
        table = reference_table(scenario.reference.build(), sim.n_steps, sim.dt)
    values = draw_values(spec, samples, seed)

    # sample scenarios and their batch rows; samples refused by a key are not run
    sampler = _Sampler(scenario, keys)
    center = sampler([spec.vary[k].center() for k in keys])
    status = ["ok"] * samples
    messages = ["completed"] * samples

    def refuse(s, err):
        status[s] = "singular" if any("singular" in p for p in err.problems) else "invalid"
        messages[s] = "; ".join(err.problems)

    drawn: list[int] = []
    scenarios = []
    for s in range(samples):
        try:
            scenarios.append(sampler(values[s]) if keys else center)
        except ScenarioError as err:
            refuse(s, err)
            continue
        drawn.append(s)
    batch, errors = Batch.build(scenarios, streams=drawn, ref=table) if drawn else (None, {})
    for n, err in errors.items():
        refuse(drawn[n], err)
    valid = [s for n, s in enumerate(drawn) if n not in errors]

    n_steps = sim.n_steps
    band_points = int(max(2, min(BAND_POINTS, BAND_BYTES / (12.0 * max(1, len(valid))))))
    band_every = max(1, math.ceil(n_steps / band_points))
    n_band = math.ceil(n_steps / band_every) + 1
    t_band = np.append(np.arange(0, n_steps, band_every), n_steps) * sim.dt
    band = np.full((samples, n_band, 3), np.nan, dtype=np.float32)
    results = {m: np.full(samples, np.nan) for m in METRIC_COLUMNS}
    traces: dict[int, np.ndarray] = {}
    trace_every = max(sim.record_every, math.ceil(n_steps / TRACE_POINTS))
    kept = set(valid[:TRACED])
    fin_ix = [CHANNELS.index(c) for c in FINAL_COLUMNS]
    threads = threads or os.cpu_count() or 1
    kernel = batch.kernel() if valid else None
    engine = 0.0
    done = samples - len(valid)
    if progress:
        progress(done, samples)
    for b0 in range(0, len(valid), block):
        idx = valid[b0:b0 + block]
        traced = [k for k, s in enumerate(idx) if s in kept]
        offset = done
        t0 = time.perf_counter()
        out = run_batch(batch[b0:b0 + len(idx)], kernel=kernel, traced=traced, trace_every=trace_every,
                        band_every=band_every, chunk=chunk, threads=threads,
                        pieces=pieces or max(threads, 8),
                        progress=(lambda d, n: progress(offset + d, samples)) if progress else None)
        engine += time.perf_counter() - t0
        done += len(idx)
        met = summarize(out.metrics, out.time.t_final, out.time.dt)
        for k, s in enumerate(idx):
            st = STATUS[int(out.status[k])]
            status[s], messages[s] = st, out.messages[k]
            if st != "ok":
                continue
            for name, q in zip(FINAL_COLUMNS, fin_ix):
                results[name][s] = out.final[k, q]
            for name in METRIC_COLUMNS[len(FINAL_COLUMNS):]:
                results[name][s] = met[name][k]
            band[s] = out.band[k]
        for slot, k in enumerate(traced):
            traces[idx[k]] = out.trace[slot]
    return MonteCarloResult(
        scenario=scenario, samples=samples, seed=seed, keys=keys,
        distributions={k: spec.vary[k].text() for k in keys}, values=values, status=status,
        messages=messages, results=results, t_band=t_band, band=band, traces=traces,
        seconds=time.perf_counter() - start, engine_seconds=engine)
