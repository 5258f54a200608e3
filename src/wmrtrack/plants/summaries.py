"""Summaries of runs made one at a time (plants stepped outside the batch engine),
on an executor: the seam of a Monte Carlo or a comparison over such plants."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from distributed import Client

    from wmrtrack.execute import Executor
    from wmrtrack.report.result import Result
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["SUMMARY_KEYS", "run_summaries", "summaries_task"]

SUMMARY_KEYS = ("status", "message", "final", "metrics", "gains")
"""What :func:`run_summaries` keeps of each run (``Result.summary()``'s keys)."""


def summaries_task(
    scenarios: Iterable[Scenario], simulate: Callable[[Scenario], Result], threads: int = 1
) -> list[dict[str, Any]]:
    """One task of :func:`run_summaries`: ``simulate`` of each of ``scenarios`` (a
    list), as its ``Result.summary()`` without the time series (small to send back
    from a worker).  ``threads`` is the executor's engine-thread budget (a plant
    stepped outside the engine runs on one)."""
    out: list[dict[str, Any]] = []
    for sc in scenarios:
        summary = simulate(sc).summary()
        out.append({k: summary[k] for k in SUMMARY_KEYS})
    return out


def run_summaries(
    scenarios: Iterable[Scenario],
    simulate: Callable[[Scenario], Result],
    executor: Executor | Client | None = None,
    per_task: int = 4,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """``simulate`` (a module-level function, as tasks pickle it, e.g.
    :func:`wmrtrack.plants.registry.simulate`) of each scenario on an executor
    (:mod:`wmrtrack.execute`: None = this process; local worker processes or
    Dask), ``per_task`` runs per task; the summaries (status, message, final
    values, metrics, gains) in the order of ``scenarios``, the same whatever
    the executor; ``progress(done, total)`` counts finished runs.  The seam
    for a Monte Carlo or a comparison over plants stepped outside the engine."""
    from wmrtrack.execute import as_executor

    scenarios = list(scenarios)
    tasks = [(scenarios[a : a + per_task], simulate) for a in range(0, len(scenarios), per_task)]
    ex, close = as_executor(executor)
    parts: dict[int, list[dict[str, Any]]] = {}
    try:
        for i, part in ex.run(summaries_task, tasks):
            parts[i] = part
            if progress:
                progress(sum(map(len, parts.values())), len(scenarios))
    finally:
        if close:
            ex.close()
    return [s for i in range(len(tasks)) for s in parts[i]]
