"""The searches: CMA-ES (the ``cma`` package) and differential evolution (scipy).

Both search the unit cube, one coordinate per tuned key (the key's bounds,
log-scaled where asked, mapped to [0, 1]), and start from the scenario's
own values.  Each calls ``generation(U)`` with a whole generation of
candidates at once (rows of ``U``) and gets their scores back (lower is
better); ``generation`` raises :class:`StopSearch` when the budget is spent,
which ends the search.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


class StopSearch(Exception):
    """Raised by a generation callback to end the search (budget spent, asked to stop)."""


def default_popsize(method: str, n: int) -> int:
    """Candidates per generation for ``n`` tuned keys: CMA-ES's 4 + 3 ln n, or
    max(8, 4 n) for differential evolution."""
    if method == "cmaes":
        return 4 + int(3 * math.log(n))
    return max(8, 4 * n)


def cmaes(
    x0: np.ndarray, sigma: float, popsize: int, seed: int, generation: Callable[[np.ndarray], np.ndarray]
) -> None:
    """CMA-ES from ``x0`` with step ``sigma`` (both in the unit cube)."""
    import cma

    n = len(x0)
    opts = {
        "bounds": [[0.0] * n, [1.0] * n],
        "popsize": popsize,
        "seed": seed + 1,  # cma: 0 = clock
        "verbose": -9,
        "tolfun": 0.0,
        "tolfunhist": 0.0,
        "tolflatfitness": 10**9,
        "tolx": 1e-9,
        "maxiter": 10**9,
    }
    if n == 1:  # cma needs two dimensions; a second, ignored coordinate
        x0 = np.append(x0, 0.5)
        opts["bounds"] = [[0.0, 0.0], [1.0, 1.0]]
    es = cma.CMAEvolutionStrategy(list(np.clip(x0, 0, 1)), sigma, opts)
    try:
        while not es.stop():
            X = es.ask()
            U = np.clip(np.array(X), 0.0, 1.0)[:, : len(x0) if n > 1 else 1]
            scores = generation(U)
            es.tell(X, list(map(float, scores)))
    except StopSearch:
        return


def differential_evolution(
    x0: np.ndarray, popsize: int, seed: int, generation: Callable[[np.ndarray], np.ndarray]
) -> None:
    """scipy's differential evolution (``vectorized = True``: one call per
    generation), its first population ``x0`` and a Latin hypercube."""
    from scipy.optimize import differential_evolution as de
    from scipy.stats import qmc

    n = len(x0)
    init = qmc.LatinHypercube(d=n, rng=np.random.default_rng(seed)).random(popsize)
    init[0] = np.clip(x0, 0.0, 1.0)

    def func(xt):  # (n, S) -> (S,)
        return np.asarray(generation(np.clip(np.asarray(xt).T, 0.0, 1.0)), dtype=np.float64)

    try:
        de(
            func,
            [(0.0, 1.0)] * n,
            init=init,  # pyright: ignore[reportArgumentType]  (an array is allowed: scipy's docs)
            vectorized=True,
            updating="deferred",
            maxiter=10**9,
            tol=0.0,
            atol=0,
            polish=False,
            rng=np.random.default_rng(seed + 1),
        )
    except StopSearch:
        return


def search(
    method: str,
    x0: ArrayLike,
    sigma: float,
    popsize: int,
    seed: int,
    generation: Callable[[np.ndarray], np.ndarray],
) -> None:
    """Run ``method`` ("cmaes" or "de") until ``generation`` raises :class:`StopSearch`
    (or the method itself converges)."""
    x0 = np.asarray(x0, dtype=np.float64)
    if method == "cmaes":
        cmaes(x0, sigma, popsize, seed, generation)
    else:
        differential_evolution(x0, popsize, seed, generation)
