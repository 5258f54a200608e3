"""tune: search the gains, check the leaders on more samples, compare on fresh ones.

Seeds.  Generation ``g`` of the search draws its ``samples`` uncertainty
samples from the root seed :func:`stage_seed` (seed, "search", g) (or (seed,
"search", 0) for every generation with ``redraw = false``), the same for
every candidate of the generation; the leading candidates are evaluated
again on ``confirm`` samples of (seed, "confirm"); the comparison uses
``holdout`` samples of ``holdout_seed`` (default (seed, "holdout")), a seed
tuning never drew from.  Each root seed spawns its samples as
:func:`wmrtrack.studies.montecarlo.draw_values` does.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from wmrtrack.errors import Problem, ScenarioError
from wmrtrack.scenario.scenario import Scenario
from wmrtrack.studies.tune.evaluate import Evaluator
from wmrtrack.studies.tune.search import StopSearch, default_popsize, search
from wmrtrack.studies.tune.spec import TuneSpec, default_cos_margin, with_margin

if TYPE_CHECKING:
    import threading

    from wmrtrack.engine.batch import Batch

_STAGES = {"search": 1, "confirm": 2, "holdout": 3, "corners": 4}
CONFIRM_CORNERS = 256
"""Most corner samples the leaders are evaluated on (when ``corners`` > 0)."""
SIGNIFICANT = 5
"""Significant digits of the candidate values (what tuned.toml writes is what ran)."""


def stage_seed(seed: int, stage: str, g: int = 0) -> int:
    """The root seed of a stage's samples: a 32-bit word of SeedSequence((seed, stage, g))."""
    return int(np.random.SeedSequence([seed, _STAGES[stage], g]).generate_state(1)[0])


@dataclass
class TuneResult:
    """What :func:`tune` found.

    ``best``: tuned key -> value; ``start``: the scenario's own values;
    ``scenario``: the scenario with the tuned values (its ``[tune]`` table
    kept); ``history``: one dict per candidate evaluated (stage, generation,
    values, objective, failures, constraints, score, feasible); ``comparison``:
    "start" and "tuned" -> statistics on the held-out samples; ``seeds``: the
    root seeds of the samples each stage drew.
    """

    scenario: Scenario
    start: dict[str, float]
    best: dict[str, float]
    history: list[dict[str, Any]]
    comparison: dict[str, dict[str, Any]]
    spec: TuneSpec
    seeds: dict[str, Any]
    interrupted: bool = False
    generations: int = 0
    evaluated: int = 0
    runs: int = 0
    seconds: float = 0.0
    search_seconds: float = 0.0
    engine_seconds: float = 0.0
    """Wall seconds of the engine calls (run_batch) of every run made: search, confirmation, held-out."""
    bound: dict[str, dict[str, Any]] = field(default_factory=dict)
    """"confirm" and "holdout" -> samples, failures, upper_95 (the exact one-sided 95 % bound on
    the tuned values' failure rate), method; "confirm" also target, source ("given" or "default")
    and reached when the check aims at a failure bound (:attr:`TuneSpec.target_bound`)."""
    cos_margin: dict[str, Any] | None = None
    """The default |cos theta| margin the search got (:func:`~wmrtrack.studies.tune.spec.default_cos_margin`:
    key, min, scale, reference_min_abs_cos_theta_d, law), None if none; ``spec.margins`` holds it."""
    holdout_values: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    """The held-out samples' drawn [montecarlo.vary] values (rows: samples)."""
    holdout_metrics: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    """"start" / "tuned" -> metric -> per held-out sample (NaN where failed)."""
    holdout_status: dict[str, list[str]] = field(default_factory=dict)
    """"start" / "tuned" -> status per held-out sample (ok, diverged, singular, refused)."""
    batches: list[Batch] | None = None
    """With ``tune(..., record=True)``: every batch the engine ran, in order."""

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(self.spec.params)

    def save(self, folder: str | Path, figures: bool = True) -> Path:
        """Write :data:`~wmrtrack.studies.tune.outputs.OUTPUT_FILES` into ``folder``."""
        from wmrtrack.studies.tune import outputs

        return outputs.save(self, folder, figures_too=figures)


def _round(x: float) -> float:
    return float(f"{x:.{SIGNIFICANT}g}")


def _start_values(scenario: Scenario, spec: TuneSpec) -> dict[str, float]:
    out: dict[str, float] = {}
    for path, p in spec.params.items():
        table, key = path.split(".")
        v = getattr(getattr(scenario, table), key)
        out[path] = float(v) if isinstance(v, (int, float)) else p.from_unit(0.5)
    return out


def _row(stage, g, c, keys, x, res, constraints) -> dict:
    row = {"stage": stage, "generation": g, "candidate": c}
    row.update({k: float(v) for k, v in zip(keys, x)})
    row["objective"] = res["objective"]
    row["samples"] = int(res["samples_run"] if "samples_run" in res else (~np.asarray(res["corner"])).sum())
    row["failures"] = res["failures"]
    row["corner_failures"] = res["corner_failures"]
    row.update({k: res.get(k, math.nan) for k in constraints})
    row["score"] = res["score"]
    row["feasible"] = bool(res["feasible"])
    return row


def holdout_seed(spec: TuneSpec) -> int:
    """The root seed of the held-out samples: ``holdout_seed``, else :func:`stage_seed` (seed, "holdout")."""
    return spec.holdout_seed if spec.holdout_seed is not None else stage_seed(spec.seed, "holdout")


def tune(
    scenario: Scenario,
    spec: TuneSpec | dict[str, Any] | None = None,
    *,
    budget: int | None = None,
    samples: int | None = None,
    seed: int | None = None,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    stop: threading.Event | None = None,
    on_generation: Callable[[int, dict[str, Any]], None] | None = None,
    stage: Callable[[str], None] | None = None,
    record: bool = False,
) -> TuneResult:
    """Tune ``scenario``'s ``[tune.params]`` over its ``[montecarlo.vary]`` uncertainty.

    ``spec`` overrides the scenario's ``[tune]`` table; ``budget`` (candidates),
    ``samples`` and ``seed`` override the table's.  ``progress(done, total)``
    counts the search's robot runs; ``stop`` (a ``threading.Event``) ends the
    search after the generation running when it is set, as Ctrl-C (a
    KeyboardInterrupt in the generation loop) does: the result is then marked
    ``interrupted`` and holds the best candidate so far, compared on the
    held-out samples.  ``on_generation(g, best_row)`` is called after each
    generation, ``stage(label)`` when the confirmation and the comparison start.
    ``record`` keeps every batch run in ``result.batches`` (benchmarks/bench_tune.py).
    Raises :class:`ScenarioError` for a table that does not fit the scenario.
    """
    start_time = time.perf_counter()
    spec = TuneSpec.of(scenario) if spec is None else spec
    if isinstance(spec, dict):
        spec = TuneSpec.of(scenario.replace(extras={**scenario.extras, "tune": spec}))
    changes = {k: v for k, v in (("budget", budget), ("samples", samples), ("seed", seed)) if v is not None}
    if changes:
        spec = spec.model_copy(update=changes)
        if not (isinstance(spec.budget, int) and spec.budget >= 1) and "budget" in changes:
            raise ScenarioError([Problem(("tune", "budget"), f"budget = {budget!r}: must be >= 1 candidate")])
    ev = Evaluator(scenario, spec, threads=threads, record=record)
    cos_margin = default_cos_margin(scenario, spec, ev.table)
    if cos_margin is not None:
        spec = ev.spec = with_margin(spec, cos_margin)
    keys = ev.keys
    params = [spec.params[k] for k in keys]
    start = _start_values(scenario, spec)
    x0 = np.array([p.to_unit(start[k]) for k, p in zip(keys, params)])
    n = len(keys)
    popsize = spec.popsize or default_popsize(spec.method, n)
    max_candidates, max_seconds = spec.max_candidates, spec.max_seconds
    if max_candidates is not None and max_candidates < popsize:
        raise ScenarioError(
            [
                Problem(
                    ("tune", "budget"),
                    f"[tune] budget = {max_candidates} candidates is less "
                    f"than one generation (popsize = {popsize}); raise it or lower popsize",
                )
            ]
        )
    constraints = list(spec.bounds(search=True))
    history: list[dict] = []
    state = {"g": 0, "evaluated": 0, "interrupted": False}
    seeds = {"search": [], "confirm": None, "holdout": holdout_seed(spec)}
    t_search = time.perf_counter()
    total_runs = (max_candidates or popsize * 10**6) * (spec.samples + spec.corners)

    def values_of(U):
        return np.array([[_round(p.from_unit(u)) for p, u in zip(params, row)] for row in U])

    def generation(U):
        g = state["g"]
        if stop is not None and stop.is_set():
            raise StopSearch
        if max_candidates is not None and state["evaluated"] + len(U) > max_candidates:
            raise StopSearch
        if max_seconds is not None and g > 0 and time.perf_counter() - t_search >= max_seconds:
            raise StopSearch
        sseed = stage_seed(spec.seed, "search", g if spec.redraw else 0)
        seeds["search"].append(sseed)
        X = values_of(U)
        done = state["evaluated"] * (spec.samples + spec.corners)
        draw = ev.draw(spec.samples, sseed)
        corners = ev.corners(spec.corners, stage_seed(spec.seed, "corners", g)) if spec.corners else None
        res = ev.run(
            X,
            draw,
            progress=(lambda d, N, report=progress: report(done + d, total_runs)) if progress else None,
            corners=corners,
            margin=spec.search_margin,
            search=True,
        )
        for c, (x, r) in enumerate(zip(X, res)):
            history.append(_row("search", g, c, keys, x, r, constraints))
        state["g"] += 1
        state["evaluated"] += len(X)
        if on_generation:
            on_generation(g, _leaders(history, 1, keys)[0])
        return np.array([r["score"] for r in res])

    try:
        search(spec.method, x0, spec.sigma, popsize, spec.seed, generation)
    except KeyboardInterrupt:
        state["interrupted"] = True
    if stop is not None and stop.is_set():
        state["interrupted"] = True
    search_seconds = time.perf_counter() - t_search

    start_x = np.array([_round(start[k]) for k in keys])
    leaders = _leaders(history, spec.leaders, keys) if history else []
    n_confirm = spec.confirm_samples
    confirmed = None
    if history and n_confirm > 0 and not state["interrupted"]:
        cseed = seeds["confirm"] = stage_seed(spec.seed, "confirm")
        if stage:
            aim = (
                f" (failure_bound {spec.target_bound:g}"
                + (", the default for failures = 0)" if spec.bound_source == "default" else ")")
                if spec.target_bound is not None
                else ""
            )
            stage(f"tune: {len(leaders) + 1} leading candidates on {n_confirm} more samples{aim}")
        X = np.array([start_x] + [[row[k] for k in keys] for row in leaders])
        corners = (
            ev.corners(max(spec.corners, CONFIRM_CORNERS), stage_seed(spec.seed, "corners", 10**6))
            if spec.corners
            else None
        )
        res = confirm(ev, X, ev.draw(n_confirm, cseed), corners, popsize * (spec.samples + spec.corners))
        rows = [
            _row("confirm", state["g"], c, keys, x, r, constraints) for c, (x, r) in enumerate(zip(X, res))
        ]
        history.extend(rows)
        pick = min(range(len(rows)), key=lambda c: rows[c]["score"])
        best_row, confirmed = rows[pick], res[pick]
    elif leaders:
        best_row = leaders[0]
    else:
        best_row = dict(zip(keys, start_x))
    best = {k: float(best_row[k]) for k in keys}
    best_x = np.array([best[k] for k in keys])
    tuned = ev.candidate(best_x)
    tuned = tuned.replace(extras=dict(scenario.extras))

    # the comparison on samples tuning never drew
    if seeds["holdout"] in seeds["search"] or seeds["holdout"] == seeds["confirm"]:
        raise ScenarioError(
            [
                Problem(
                    ("tune", "holdout_seed"),
                    f"[tune] holdout_seed = {seeds['holdout']}: "
                    "the tuning drew samples from it; choose another",
                )
            ]
        )
    if stage:
        stage(f"tune: the scenario's values and the tuned ones on {spec.holdout} held-out samples")
    hdrawn = ev.draw(spec.holdout, seeds["holdout"])
    res = ev.run(np.array([start_x, best_x]), hdrawn)
    comparison = {name: _summary(spec, r) for name, r in zip(("start", "tuned"), res)}
    from wmrtrack.studies.tune.objective import bound_record

    bound = {"holdout": bound_record(comparison["tuned"]["samples"], comparison["tuned"]["failures"])}
    if confirmed is not None:
        ok = np.array([st == "ok" for st in confirmed["status"]]) | confirmed["corner"]
        drawn_n = int((~confirmed["corner"]).sum())
        bound["confirm"] = bound_record(drawn_n, int((~ok).sum()), spec.target_bound)
        if spec.bound_source is not None:
            bound["confirm"]["source"] = spec.bound_source
    return TuneResult(
        scenario=tuned,
        start={k: float(v) for k, v in zip(keys, start_x)},
        best=best,
        history=history,
        comparison=comparison,
        spec=spec,
        seeds=seeds,
        interrupted=state["interrupted"],
        generations=state["g"],
        evaluated=state["evaluated"],
        runs=ev.runs,
        seconds=time.perf_counter() - start_time,
        search_seconds=search_seconds,
        engine_seconds=ev.engine_seconds,
        bound=bound,
        cos_margin=cos_margin,
        batches=ev.batches,
        holdout_values=hdrawn[0],
        holdout_metrics={name: r["metrics"] for name, r in zip(("start", "tuned"), res)},
        holdout_status={name: r["status"] for name, r in zip(("start", "tuned"), res)},
    )


def confirm(
    ev: Evaluator,
    X: np.ndarray,
    drawn: tuple[np.ndarray, np.ndarray],
    corners: tuple[np.ndarray, np.ndarray] | None,
    chunk_runs: int,
) -> list[dict[str, Any]]:
    """Candidates ``X`` on the samples of ``drawn`` (and every corner of ``corners``),
    in batches of about ``chunk_runs`` runs (the search's batch): each batch runs
    the candidates still in the race on the next samples (the corners with the
    first).  A candidate leaves the race as soon as it cannot be feasible any
    more: more failures than ``failures`` allows over all the samples, a failed
    corner, or a ``max.`` / ``min.`` constraint already broken (those statistics
    only get worse with more samples).  Returns one dict per candidate as
    :func:`~wmrtrack.studies.tune.objective.evaluate` gives it on the samples
    the candidate ran, with ``samples_run`` (drawn samples run, corners apart)."""
    from wmrtrack.studies.tune.objective import evaluate

    spec = ev.spec
    values, index = drawn
    n = len(values)
    parts: list[list] = [[] for _ in X]  # per candidate: (metrics, status, corner) of each batch
    alive = list(range(len(X)))
    pos, first = 0, True
    result: list = [None] * len(X)
    while alive and (pos < n or first):
        take = max(1, chunk_runs // len(alive) - (len(corners[0]) if first and corners is not None else 0))
        part = (values[pos : pos + take], index[pos : pos + take])
        res = ev.run(X[alive], part, corners=corners if first else None)
        pos += take
        first = False
        still = []
        for c, batch in zip(alive, res):
            if batch["score"] >= 2 * 1e3:  # refused values: nothing ran
                result[c] = {**batch, "samples_run": 0}
                continue
            parts[c].append((batch["metrics"], batch["status"], batch["corner"]))
            joined = _joined(parts[c])
            r = evaluate(spec, joined["metrics"], joined["ok"], joined["corner"])
            r.update(joined)
            r["samples_run"] = int((~joined["corner"]).sum())
            result[c] = r
            if not _hopeless(spec, r, n):
                still.append(c)
        alive = still
    return result


def _joined(parts: list) -> dict:
    metrics = {m: np.concatenate([p[0][m] for p in parts]) for m in parts[0][0]}
    status = [s for p in parts for s in p[1]]
    corner = np.concatenate([np.asarray(p[2], dtype=bool) for p in parts])
    return {
        "metrics": metrics,
        "status": status,
        "corner": corner,
        "ok": np.array([s == "ok" for s in status], dtype=bool),
    }


def _hopeless(spec: TuneSpec, r: dict, n: int) -> bool:
    """Whether more samples cannot make candidate ``r`` feasible (of ``n`` in all)."""
    if r["feasible"]:
        return False
    drawn = ~r["corner"]
    if spec.failures is not None and (
        (~r["ok"][drawn]).sum() > spec.failures * n or (~r["ok"][r["corner"]]).any()
    ):
        return True
    for key, (stat, bound) in spec.bounds().items():
        value = r.get(key)
        if value is None:
            continue
        if stat == "max" and bound.max is not None and value > bound.max:
            return True
        if stat == "min" and bound.min is not None and value < bound.min:
            return True
    return False


def _leaders(history: list, k: int, keys) -> list:
    """The ``k`` best distinct search candidates (feasible first, then by score)."""
    out, seen = [], set()
    for row in sorted((r for r in history if r["stage"] == "search"), key=lambda r: r["score"]):
        key = tuple(row[name] for name in keys)
        if key in seen:
            continue
        seen.add(key)
        out.append(row)
        if len(out) == k:
            break
    return out


def _summary(spec: TuneSpec, res: dict) -> dict:
    """Held-out statistics of one candidate."""
    from wmrtrack.studies.tune.objective import per_sample, statistic

    m, ok = res["metrics"], np.array([s == "ok" for s in res["status"]])
    out = {
        "objective": res["objective"],
        "feasible": bool(res["feasible"]),
        "samples": len(ok),
        "failures": int((~ok).sum()),
    }
    for metric in ("rms_pos_after", "itae", "peak_torque", "effort"):
        x = per_sample(m, ok, metric, math.inf)
        out.update({f"{stat}.{metric}": statistic(x, stat) for stat in ("p50", "p95", "max")})
    out.update({k: res.get(k) for k in spec.bounds()})
    return out
