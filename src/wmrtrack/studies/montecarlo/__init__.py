"""Monte Carlo robustness: one batch of robots whose parameters are drawn at random.

The ``[montecarlo]`` table of a scenario::

    [montecarlo]
    samples = 10000
    seed = 7

    [montecarlo.vary]
    "plant.mass_scale" = { uniform = [0.9, 1.1] }
    "initial.x" = { normal = [3.0, 0.2], truncate = [2.5, 3.5] }
    "velocity.k1" = { choice = [1.8, 1.949, 2.1] }

Each key of ``[montecarlo.vary]`` is a dotted path ``table.key`` to a numeric
key of a per-robot table (:func:`variable_tables`: the robot, the plant, the
initial state, the steering and velocity laws and the effect tables); its
value is one distribution.  Sample ``s`` draws one uniform number per varied
key, in the order of the keys, from its own generator
``numpy.random.default_rng(SeedSequence(seed).spawn(samples)[s])`` (the
child seed ``SeedSequence(seed, spawn_key=(s,))``, written ``seed:s`` in
``samples.csv``), and maps it through the inverse distribution function, so a
sample's values do not depend on the batch, its slicing or the thread count.

All samples run as one :func:`wmrtrack.engine.run.run_batch` batch (in blocks, for
the progress line and memory): per-robot rows of the parameter tables, the
switching gains chosen by the rule (Eq 21-22) resolved from each robot's own
initial state, metrics accumulated while running, the position and velocity
errors kept on a decimated grid for the percentile bands, and full time
series for :data:`TRACED` samples only.  A sample whose drawn values break a
key's constraint (a normal draw of a mass below zero) is not run and is
marked ``invalid``; one that diverges or meets the steering singularity is
marked with its status and message, and the others finish.

Modules: ``distributions``, ``spec`` (the table), ``draw`` (seeds and
values), ``samples`` (sample scenarios, and the table checked against its
scenario: :class:`Sampler`, :func:`check_vary`, :func:`checked_settings`,
which tuning and sweeps use too), ``run`` (:func:`monte_carlo`), ``result``
(:class:`MonteCarloResult`, samples.csv), ``columns``, ``keep`` (what is
kept per sample), ``figures``.
"""

from wmrtrack.studies.montecarlo.columns import (
    FINAL_COLUMNS,
    METRIC_COLUMNS,
    OUTPUT_FILES,
    PERCENTILES,
)
from wmrtrack.studies.montecarlo.distributions import Distribution
from wmrtrack.studies.montecarlo.draw import child_seed, draw_values
from wmrtrack.studies.montecarlo.keep import TRACED
from wmrtrack.studies.montecarlo.result import MonteCarloResult
from wmrtrack.studies.montecarlo.run import monte_carlo
from wmrtrack.studies.montecarlo.samples import Sampler, check_vary, checked_settings, sample_scenario
from wmrtrack.studies.montecarlo.spec import MonteCarloSpec, variable_tables

__all__ = [
    "FINAL_COLUMNS",
    "METRIC_COLUMNS",
    "OUTPUT_FILES",
    "PERCENTILES",
    "TRACED",
    "Distribution",
    "MonteCarloResult",
    "MonteCarloSpec",
    "Sampler",
    "check_vary",
    "checked_settings",
    "child_seed",
    "draw_values",
    "monte_carlo",
    "sample_scenario",
    "variable_tables",
]
