"""Drawing: one child seed per sample, one uniform number per varied key."""

from __future__ import annotations

import numpy as np

from wmrtrack.studies.montecarlo.spec import MonteCarloSpec


def child_seed(seed: int, s: int) -> str:
    """How ``samples.csv`` writes sample ``s``'s seed: ``SeedSequence(seed, spawn_key=(s,))``."""
    return f"{seed}:{s}"


def draw_values(spec: MonteCarloSpec, samples: int | None = None, seed: int | None = None) -> np.ndarray:
    """The drawn values, (samples, len(spec.vary)), column q for the q-th key."""
    samples = spec.samples if samples is None else samples
    seed = spec.seed if seed is None else seed
    keys = list(spec.vary)
    U = np.empty((samples, len(keys)))
    for s, child in enumerate(np.random.SeedSequence(seed).spawn(samples)):
        U[s] = np.random.default_rng(child).random(len(keys))
    out = np.empty_like(U)
    for q, key in enumerate(keys):
        out[:, q] = spec.vary[key].ppf(U[:, q])
    return out
