"""Gains tuned over the Monte Carlo uncertainty: ``wmrtrack tune``.

The scenario's ``[tune]`` table (:class:`TuneSpec`) lists the keys to tune
with their bounds, the objective (a metric of samples.csv or a weighted sum)
and its statistic over the uncertainty samples, constraints, the search
(CMA-ES or differential evolution) and its budget.  The uncertainty is the
scenario's ``[montecarlo.vary]``: each generation's candidates x samples run
as one batch (:class:`~wmrtrack.studies.tune.evaluate.Evaluator`), the
leading candidates are evaluated again on more samples, and the result is
compared with the scenario's own values on held-out samples.

Modules: ``spec`` (the table), ``objective`` (statistics, constraints,
score), ``evaluate`` (one batch per generation), ``search`` (CMA-ES, DE),
``run`` (:func:`tune`, :class:`TuneResult`), ``outputs`` (the files),
``command`` (the CLI command).
"""

from wmrtrack.studies.tune.outputs import OUTPUT_FILES
from wmrtrack.studies.tune.run import TuneResult, stage_seed, tune
from wmrtrack.studies.tune.spec import TuneSpec

__all__ = ["OUTPUT_FILES", "TuneResult", "TuneSpec", "stage_seed", "tune"]
