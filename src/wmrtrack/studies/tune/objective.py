"""A candidate's objective and constraints from its samples' metrics.

A failed sample (diverged, singular, or a candidate value the sample's
scenario refuses) counts as the worst value: +inf for the objective and for
a ``max`` constraint, -inf for a ``min`` one; an unsettled ``settling_time``
(NaN) counts as +inf too.  So a p95 with more than 5 % of failures is
infinite, whatever the constraints say.

The search minimises :func:`score`: log10 of the objective for a candidate
that meets every constraint, and ``PENALTY`` plus the sum of its
violations (log(1 + relative excess) per constraint, the share of failed
samples for ``failures``) for one that does not (any feasible candidate ranks before any
infeasible one, and infeasible ones rank by how far they are from feasible).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from wmrtrack.studies.tune.spec import Bound, TuneSpec

PENALTY = 1e3
"""Score of an infeasible candidate, before its violations are added."""

REFUSED = 2 * PENALTY
"""Score of a candidate whose values a key refuses (no sample was run)."""

INFINITE_EXCESS = 100.0
"""Violation of a constraint whose statistic is infinite (a failed sample in a max)."""


def statistic(x: np.ndarray, name: str) -> float:
    """``name`` (mean, p50, p95, max) of the per-sample values ``x`` (inf allowed)."""
    x = np.asarray(x, dtype=np.float64)
    if x.size == 0:
        return math.inf
    if name == "mean":
        return float(np.mean(x))
    if name == "max":
        return float(np.max(x))
    if name == "min":
        return float(np.min(x))
    q = {"p50": 50, "p95": 95}[name]
    with np.errstate(invalid="ignore"):
        value = np.percentile(x, q, method="higher")  # an order statistic: never mixes inf in
    return float(value)


def per_sample(metrics: dict[str, np.ndarray], ok: np.ndarray, name: str, worst: float) -> np.ndarray:
    """Metric ``name`` of each sample with failed samples (and NaN) set to ``worst``."""
    x = np.array(metrics[name], dtype=np.float64)
    x[~ok | np.isnan(x)] = worst
    return x


def weighted(metrics: dict[str, np.ndarray], ok: np.ndarray, weights: dict[str, float]) -> np.ndarray:
    """The objective of each sample: the weighted sum of its metrics (+inf if failed)."""
    total = np.zeros(len(ok))
    for name, w in weights.items():
        with np.errstate(invalid="ignore"):
            total = total + w * per_sample(metrics, ok, name, math.inf)
    total[~ok] = math.inf
    return total


def tightened(bound: Bound, margin: float) -> Bound:
    """``bound`` (a :class:`~wmrtrack.studies.tune.spec.Bound`) with its limits
    ``margin`` of their magnitude further in: max - m |max|, min + m |min|."""
    if not margin:
        return bound
    return type(bound).model_construct(
        max=None if bound.max is None else bound.max - margin * abs(bound.max),
        min=None if bound.min is None else bound.min + margin * abs(bound.min),
    )


def evaluate(
    spec: TuneSpec,
    metrics: dict[str, np.ndarray],
    ok: ArrayLike,
    corner: ArrayLike | None = None,
    margin: float = 0.0,
    search: bool = False,
) -> dict[str, Any]:
    """Objective, constraint values, violation and score of one candidate.

    ``metrics[name]`` holds the candidate's value per sample (``ok`` marks the
    samples that finished).  ``corner`` marks the corner samples (extremes of
    the uncertainty, not draws of it): they are left out of the statistics,
    except that a failure among them breaks ``failures`` and their values
    count in ``max.<metric>`` constraints.  Returns a dict: ``objective``
    (the statistic of the weighted metrics), ``failures`` (share of the drawn
    samples failed), ``corner_failures`` (share of the corners failed), one
    entry per metric constraint, ``violation`` (sum of relative violations, 0
    when feasible), ``feasible`` and ``score`` (what the search minimises).
    ``margin`` tightens every metric constraint (:func:`tightened`; the search's
    ``search_margin``), the values reported stay the statistics; ``search`` adds
    the ``margins`` (constraints of the search only).
    """
    ok = np.asarray(ok, dtype=bool)
    corner = np.zeros(len(ok), dtype=bool) if corner is None else np.asarray(corner, dtype=bool)
    drawn = ~corner
    ok_d = ok[drawn]
    m_d = {k: np.asarray(v)[drawn] for k, v in metrics.items()}
    n = len(ok_d)
    out: dict[str, Any] = {
        "objective": statistic(weighted(m_d, ok_d, spec.weights), spec.statistic),
        "failures": float((~ok_d).sum() / n) if n else 1.0,
        "corner_failures": float((~ok[corner]).sum() / corner.sum()) if corner.any() else 0.0,
    }
    violation = 0.0
    if spec.failures is not None:
        violation += max(0.0, out["failures"] - spec.failures) + out["corner_failures"]
    for key, (stat, given) in spec.bounds(search=search).items():
        metric = key.split(".")[1].split(" ")[0]
        bound = tightened(given, margin)
        m, okk = (metrics, ok) if stat in ("max", "min") else (m_d, ok_d)
        value = math.nan  # a Bound has a max, a min or both
        if bound.max is not None:
            value = statistic(per_sample(m, okk, metric, math.inf), stat)
            violation += _excess(value, bound.max)
        if bound.min is not None:
            low = statistic(per_sample(m, okk, metric, -math.inf), stat)
            violation += _excess(-low, -bound.min)
            value = low if bound.max is None else value
        out[key] = value
    if not math.isfinite(out["objective"]):
        violation += 1.0
    out["violation"] = violation
    out["feasible"] = violation == 0.0
    out["score"] = (
        math.log10(max(out["objective"], 1e-300)) if out["feasible"] else PENALTY + min(violation, PENALTY)
    )
    return out


def _excess(value: float, limit: float) -> float:
    """How far ``value`` is above ``limit``: log(1 + excess / |limit|), not capped, so
    that infeasible candidates still rank (:data:`INFINITE_EXCESS` if ``value`` is infinite)."""
    if value <= limit:
        return 0.0
    if not math.isfinite(value):
        return INFINITE_EXCESS
    return math.log1p((value - limit) / max(abs(limit), 1e-12))


LEVEL = 0.95
"""Confidence of the stated upper bound on the failure rate."""

BOUND_METHOD = "Clopper-Pearson exact one-sided 95 % upper bound"


def failure_upper_bound(n: int, k: int, level: float = LEVEL) -> float:
    """The exact (Clopper-Pearson) one-sided ``level`` upper bound on a failure rate
    after ``k`` failures in ``n`` independent samples: the p with P(X <= k | n, p)
    = 1 - level.  For k = 0 it is 1 - (1 - level)^(1/n), just below the rule of
    three's 3 / n; 1 for n = 0 or k = n."""
    if n <= 0 or k >= n:
        return 1.0
    if k == 0:
        return float(-math.expm1(math.log1p(-level) / n))
    from scipy.stats import beta

    return float(beta.ppf(level, k + 1, n - k))


def bound_record(n: int, k: int, target: float | None = None) -> dict[str, Any]:
    """What summary.json states about ``k`` failures in ``n`` samples."""
    out: dict[str, Any] = {
        "samples": int(n),
        "failures": int(k),
        "upper_95": failure_upper_bound(n, k),
        "rule_of_three": (3.0 / n if n and k == 0 else None),
        "method": BOUND_METHOD,
    }
    if target is not None:
        out["target"] = float(target)
        out["reached"] = bool(out["upper_95"] <= target)
    return out
