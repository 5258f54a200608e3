"""The points of a sweep design: one row of values per point, one column per key."""

from __future__ import annotations

import itertools

import numpy as np

from wmrtrack.compile import pmath
from wmrtrack.studies.sweep.spec import SweepSpec, log10


def design_values(spec: SweepSpec) -> np.ndarray:
    """(points, keys) values.  Grid: the product of the keys' values, the last key
    varying fastest.  Random: uniform in each range (in log10 where ``log``).
    Latin hypercube: each range cut into ``points`` equal strata (in log10 where
    ``log``), one point per stratum and key, strata paired by random
    permutations.  Both draw from ``numpy.random.default_rng(seed)``; the
    powers of ten are the portable math's (:func:`wmrtrack.compile.pmath.pow`)."""
    if spec.design == "grid":
        rows = list(itertools.product(*spec.grid.values()))
        return np.array(rows, dtype=float).reshape(len(rows), len(spec.grid))
    assert spec.points is not None  # required by the random and lhs designs (validated)
    n, k = int(spec.points), len(spec.space)
    rng = np.random.default_rng(spec.seed)
    if spec.design == "random":
        u = rng.random((n, k))
    else:  # lhs
        u = np.empty((n, k))
        for q in range(k):
            u[:, q] = (rng.permutation(n) + rng.random(n)) / n
    out = np.empty((n, k))
    for q, (low, high, log) in enumerate(spec.space.values()):
        if log:
            a, b = log10(low), log10(high)
            out[:, q] = [pmath.pow(10.0, a + float(x) * (b - a)) for x in u[:, q]]
        else:
            out[:, q] = low + u[:, q] * (high - low)
    return out
