"""Candidates x uncertainty samples as one batch: one engine call per generation.

:class:`Evaluator` holds what every generation shares: the reference table,
the compiled kernel (all candidates run the same laws, so it is compiled
once), a builder of candidate scenarios (the tuned keys set on the scenario)
and one of robot scenarios (the tuned keys and the sample's drawn
``[montecarlo.vary]`` values set together).  Robot ``c * S + s`` of a
generation's batch is candidate ``c`` on sample ``s`` (a candidate or a
sample whose scenario is refused is left out); it draws its random numbers
(disturbances, sensor noise) from the stream of its sample (the sample's
index, as in ``wmrtrack montecarlo``; corners from :data:`CORNER_STREAM`
on), so every candidate of a generation meets the same samples, noise
included.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from wmrtrack.errors import ScenarioError
from wmrtrack.studies.montecarlo.columns import STATUS
from wmrtrack.studies.montecarlo.draw import draw_values
from wmrtrack.studies.montecarlo.samples import Sampler, check_vary
from wmrtrack.studies.montecarlo.spec import MonteCarloSpec
from wmrtrack.studies.tune.objective import REFUSED, evaluate
from wmrtrack.studies.tune.spec import TUNE_METRICS as METRIC_COLUMNS

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from wmrtrack.engine.batch import Batch
    from wmrtrack.scenario.scenario import Scenario
    from wmrtrack.studies.tune.spec import TuneSpec

CORNER_STREAM = 1 << 40
"""Random-draw stream of the first corner sample (drawn samples use their index)."""


class Evaluator:
    """Evaluates candidate values of ``spec.params`` on uncertainty samples of ``scenario``."""

    def __init__(self, scenario: Scenario, spec: TuneSpec, threads: int | None = None, record: bool = False):
        from wmrtrack.reference.table import reference_table

        self.scenario: Scenario = scenario
        self.spec: TuneSpec = spec
        self.keys: tuple[str, ...] = tuple(spec.params)
        self.mc: MonteCarloSpec = MonteCarloSpec.of(scenario)
        check_vary(scenario, self.mc)
        self.vary: tuple[str, ...] = tuple(self.mc.vary)
        sim = scenario.simulation
        with np.errstate(all="ignore"):
            self.table: np.ndarray = reference_table(scenario.reference.build(), sim.n_steps, sim.dt)
        self.candidate: Sampler = Sampler(scenario, self.keys)
        self.sample: Sampler = Sampler(scenario, self.vary)
        self.robot: Sampler = Sampler(scenario, self.keys + self.vary)
        self.threads: int = threads or os.cpu_count() or 1
        self.kernel: Any = None
        """The compiled kernel of the candidates' laws (``Batch.kernel()``), once a batch is built."""
        self.runs: int = 0
        self.engine_seconds: float = 0.0
        """Wall seconds inside :func:`~wmrtrack.engine.run.run_batch`, summed over the batches."""
        self.batches: list[Batch] | None = [] if record else None
        """With ``record``: every batch run, in order (``benchmarks/bench_tune.py`` runs them again)."""

    def draw(self, samples: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """(values, index): drawn ``[montecarlo.vary]`` values (rows, len(vary)) of
        samples 0 .. samples-1 of root ``seed``, as
        :func:`wmrtrack.studies.montecarlo.monte_carlo` draws them, and each row's
        sample index (its random-draw stream); samples the scenario itself
        refuses (a drawn mass below zero) are left out."""
        values = draw_values(self.mc, samples, seed)
        keep = []
        for s in range(samples):
            try:
                self.sample(values[s])
            except ScenarioError:
                continue
            keep.append(s)
        return values[keep], np.array(keep, dtype=np.int64)

    def corners(self, most: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """(values, streams) of ``most`` corners of the uncertainty box (all of them if
        there are fewer, else a subset drawn with ``seed``): each varied key at the
        low or the high end of its support (mean -/+ 3 std for an untruncated
        normal), or ``corner_scale`` of the way there from the support's centre.
        Their streams start at :data:`CORNER_STREAM`."""
        ends = []
        for dist in self.mc.vary.values():
            lo, hi = dist.support()
            if not (math.isfinite(lo) and math.isfinite(hi)):
                assert dist.normal is not None  # only an untruncated normal is unbounded
                mean, std = dist.normal
                lo, hi = mean - 3 * std, mean + 3 * std
            mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * self.spec.corner_scale
            ends.append((mid - half, mid + half) if self.spec.corner_scale != 1 else (lo, hi))
        q = len(ends)
        total = 2**q
        if total <= most:
            picks = np.arange(total)
        else:
            picks = np.sort(np.random.default_rng(seed).choice(total, size=most, replace=False))
        bits = (picks[:, None] >> np.arange(q)[None, :]) & 1
        values = np.array([[ends[k][b] for k, b in enumerate(row)] for row in bits]).reshape(len(picks), q)
        keep = []
        for n, row in enumerate(values):
            try:
                self.sample(row)
            except ScenarioError:
                continue
            keep.append(n)
        return values[keep], CORNER_STREAM + picks[keep]

    def run(
        self,
        candidates: ArrayLike,
        drawn: tuple[np.ndarray, np.ndarray],
        progress: Callable[[int, int], None] | None = None,
        corners: tuple[np.ndarray, np.ndarray] | None = None,
        margin: float = 0.0,
        search: bool = False,
    ) -> list[dict[str, Any]]:
        """Each candidate (rows of ``candidates``, columns in ``spec.params`` order) on
        every sample of ``drawn`` (what :meth:`draw` returns) and of ``corners``
        (what :meth:`corners` returns, see :func:`~wmrtrack.studies.tune.objective.evaluate`):
        one batch, one engine call.  ``margin`` tightens the metric constraints
        (the search's ``search_margin``); ``search`` adds the ``margins``.

        Returns per candidate the dict of :func:`~wmrtrack.studies.tune.objective.evaluate`
        plus ``metrics`` (metric -> per-sample values, NaN where failed) and
        ``status`` (per sample: ok, diverged, singular, refused)."""
        from wmrtrack.engine.batch import Batch
        from wmrtrack.engine.metrics import margins, summarize
        from wmrtrack.engine.run import run_batch

        candidates = np.atleast_2d(np.asarray(candidates, dtype=np.float64))
        values, index_of = drawn
        n_drawn = len(values)
        if corners is not None and len(corners[0]):
            values = np.concatenate([values, corners[0]])
            index_of = np.concatenate([index_of, corners[1]])
        S = len(values)
        corner = np.arange(S) >= n_drawn
        scenarios, index, streams = [], [], []
        status = np.full((len(candidates), S), "refused", dtype=object)
        refused = np.zeros(len(candidates), dtype=bool)
        # the tuned keys' tables and the varied keys' tables are validated once per candidate and
        # once per sample, and shared by the robots (so Batch.build builds their rows once too)
        tuned_tables = {k.split(".")[0] for k in self.keys}
        varied_tables = {k.split(".")[0] for k in self.vary}
        shared = not (tuned_tables & varied_tables)
        drawn_parts = []
        if shared:
            for s in range(S):
                try:
                    sc = self.sample(values[s])
                except ScenarioError:
                    drawn_parts.append(None)
                    continue
                drawn_parts.append({t: getattr(sc, t) for t in varied_tables})
        for c, x in enumerate(candidates):
            try:
                cand = self.candidate(x)
            except ScenarioError:
                refused[c] = True
                continue
            mine = {t: getattr(cand, t) for t in tuned_tables}
            for s in range(S):
                try:
                    if shared:
                        if drawn_parts[s] is None:
                            continue
                        sc = self.scenario.replace(**mine, **drawn_parts[s])
                    else:
                        sc = self.robot(np.concatenate([x, values[s]]))
                except ScenarioError:
                    continue
                scenarios.append(sc)
                index.append((c, s))
                streams.append(int(index_of[s]))
        metrics = {m: np.full((len(candidates), S), np.nan) for m in METRIC_COLUMNS}
        if scenarios:
            batch, errors = Batch.build(scenarios, streams=streams, ref=self.table)
            kept = [ix for n, ix in enumerate(index) if n not in errors]
            if batch is not None:
                if self.kernel is None:
                    self.kernel = batch.kernel()
                t0 = time.perf_counter()
                out = run_batch(
                    batch,
                    kernel=self.kernel,
                    traced=(),
                    threads=self.threads,
                    pieces=pieces_of(len(batch), self.threads),
                    progress=progress,
                )
                self.engine_seconds += time.perf_counter() - t0
                self.runs += len(batch)
                if self.batches is not None:
                    self.batches.append(batch)
                met = summarize(out.metrics, out.time.t_final, out.time.dt)
                met.update(margins(out.metrics))
                from wmrtrack.engine.channels import CHANNELS

                cols = {m: out.final[:, CHANNELS.index(m)] for m in METRIC_COLUMNS if m in CHANNELS}
                rows, cols_s = np.array([c for c, _ in kept]), np.array([s for _, s in kept])
                codes = out.status.astype(int)
                status[rows, cols_s] = [STATUS[k] for k in codes]
                good = codes == 0
                for m in METRIC_COLUMNS:
                    x = cols[m] if m in cols else met[m]
                    metrics[m][rows[good], cols_s[good]] = x[good]
        results = []
        for c in range(len(candidates)):
            if refused[c]:
                res = {
                    "objective": math.inf,
                    "failures": 1.0,
                    "corner_failures": 1.0,
                    "violation": math.inf,
                    "feasible": False,
                    "score": REFUSED,
                }
            else:
                ok = status[c] == "ok"
                res = evaluate(
                    self.spec, {m: metrics[m][c] for m in METRIC_COLUMNS}, ok, corner, margin, search
                )
            res["metrics"] = {m: metrics[m][c] for m in METRIC_COLUMNS}
            res["status"] = list(status[c])
            res["corner"] = corner
            results.append(res)
        return results


def pieces_of(n: int, threads: int) -> int:
    """Slices of a batch of ``n`` robots on ``threads`` threads: 16 per thread (at
    least 8), so that a thread finishing early (robots that failed stop at once)
    waits for no more than a small slice at the end of the batch."""
    return max(8, 16 * threads) if n > 0 else 1
