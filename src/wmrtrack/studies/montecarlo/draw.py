"""Drawing: one child seed per sample, one uniform number per varied key."""

from __future__ import annotations

import numpy as np

from wmrtrack.studies.montecarlo.spec import MonteCarloSpec


def child_seed(seed: int, s: int) -> str:
    """How ``samples.csv`` writes sample ``s``'s seed: ``SeedSequence(seed, spawn_key=(s,))``."""
    return f"{seed}:{s}"


def draw_values(
    spec: MonteCarloSpec,
    samples: int | None = None,
    seed: int | None = None,
    lo: int = 0,
    hi: int | None = None,
) -> np.ndarray:
    """The drawn values of samples ``lo`` to ``hi`` (default: all ``samples``),
    (hi - lo, len(spec.vary)), column q for the q-th key.  Sample s draws from
    its child seed alone, so any slice equals those rows of the whole draw."""
    samples = spec.samples if samples is None else samples
    seed = spec.seed if seed is None else seed
    hi = samples if hi is None else hi
    keys = list(spec.vary)
    U = np.empty((hi - lo, len(keys)))
    for r, s in enumerate(range(lo, hi)):  # SeedSequence(seed).spawn(samples)[s], without the others
        U[r] = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(s,))).random(len(keys))
    out = np.empty_like(U)
    for q, key in enumerate(keys):
        out[:, q] = spec.vary[key].ppf(U[:, q])
    return out
