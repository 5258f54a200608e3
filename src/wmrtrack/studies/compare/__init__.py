"""``wmrtrack compare``: every steering x velocity law, on every reference,
under every condition, with the same metrics.

A spec (TOML, ``data/compare_default.toml`` by default) names labelled
tables: ``[steering.<label>]``, ``[velocity.<label>]`` and
``[reference.<label>]`` (``type`` defaults to the label; an array of type
names, ``velocity = ["ismc", "pi"]``, is short for tables of defaults), and
``[condition.<label>]``, each with optional ``plant``, ``initial`` and effect
sub-tables (:data:`wmrtrack.scenario.effects.EFFECT_TABLES`).  ``[simulation]``,
``[robot]`` and ``[initial]`` are shared.  A spec file replaces the default
spec section by section.

Batching: the whole comparison is one compiled kernel.  Each reference is
one :class:`~wmrtrack.engine.batch.Batch` with one robot per steering x
velocity x condition; the batches are joined
(:func:`wmrtrack.engine.batch.concat`), so the steering and velocity laws
dispatch robot by robot on a code in the last column of their tables and
the plant, actuator and sensor are the most capable ones any condition
needs (zero parameters are the ideal components bit for bit).  Each
reference is then one :func:`wmrtrack.engine.run.run_batch` call on its
robots of the joined batch.  A condition whose plant is stepped outside the
engine (a MuJoCo robot in ``[condition.<label>.plant]``: its backend in
:mod:`wmrtrack.plants.registry`) is not in the batches: each of its runs
(one per steering x velocity x reference) goes through the plant's own
loop, :func:`wmrtrack.plants.summaries.run_summaries`, on an
executor (:mod:`wmrtrack.execute`), with the same metrics in the same columns
(its wheel slip is in ``wmrtrack run``'s metrics, not here).

Outputs: ``compare.csv`` (``KEY_COLUMNS``, then :data:`METRIC_COLUMNS`,
then ``status``, ``message``; metrics empty for a failed run),
``compare.md`` (one table per reference and condition, the best value of
each column in bold), ``compare.png`` (heat maps of key metrics) and
``spec.toml`` (the resolved spec).

Modules: ``spec`` (the spec file), ``run`` (:func:`run_compare`),
``tables`` (compare.csv, compare.md), ``figure`` (compare.png).
"""

from wmrtrack.studies.compare.figure import FIGURE_METRICS, figure
from wmrtrack.studies.compare.run import (
    KEY_COLUMNS,
    METRIC_COLUMNS,
    OUTPUT_FILES,
    CompareResult,
    run_compare,
)
from wmrtrack.studies.compare.spec import (
    DEFAULT_SPEC,
    CompareSpec,
    load_spec,
    parse_spec,
)
from wmrtrack.studies.compare.tables import (
    MD_COLUMNS,
    best_cells,
    markdown,
    write_csv,
    write_outputs,
)

__all__ = [
    "DEFAULT_SPEC",
    "FIGURE_METRICS",
    "KEY_COLUMNS",
    "MD_COLUMNS",
    "METRIC_COLUMNS",
    "OUTPUT_FILES",
    "CompareResult",
    "CompareSpec",
    "best_cells",
    "figure",
    "load_spec",
    "markdown",
    "parse_spec",
    "run_compare",
    "write_csv",
    "write_outputs",
]
