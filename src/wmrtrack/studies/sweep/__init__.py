"""Sweeps: a study over whole scenarios, cut into shards that run anywhere and resume.

The ``[sweep]`` table of a scenario::

    [sweep]
    design = "grid"                      # or "random", "lhs" (with points, seed, [sweep.space])
    [sweep.grid]
    "velocity.eps1" = [0.02, 0.05, 0.1]
    "steering.a" = { linspace = [1.0, 3.0, 5] }

Each point is the scenario with the swept keys set (validated as a file
is).  With a ``[montecarlo]`` table each point runs its Monte Carlo with the
child-seed scheme of :mod:`wmrtrack.studies.montecarlo`, so a point's samples
are those of ``wmrtrack montecarlo`` of the point's scenario, bit for bit.
The work is cut into shards (``shard_samples`` samples of one point) run by
an executor (:mod:`wmrtrack.execute`); each finished shard is a Parquet file
in ``DIR/shards/``, and a run that was stopped goes on from them.

Modules: ``spec`` (the table), ``design`` (the points' values), ``points``
(their scenarios), ``run`` (:func:`plan`, :func:`sweep`), ``store`` (the
folder: lock, marks, atomic files), ``tables`` (shard and point tables),
``figure`` (sweep.png), ``command`` (``wmrtrack sweep``).
"""

from wmrtrack.studies.sweep.design import design_values
from wmrtrack.studies.sweep.run import OUTPUT_FILES, Plan, Shard, SweepResult, load, plan, sweep
from wmrtrack.studies.sweep.spec import MAX_POINTS, SweepSpec

__all__ = [
    "MAX_POINTS",
    "OUTPUT_FILES",
    "Plan",
    "Shard",
    "SweepResult",
    "SweepSpec",
    "design_values",
    "load",
    "plan",
    "sweep",
]
