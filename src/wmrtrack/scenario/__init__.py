"""Scenarios: TOML files and Python objects as one representation.

``tables`` holds the core tables, ``effects`` the real-robot effect tables,
``scenario`` the :class:`Scenario` and its parsing, ``validation`` and
``toml_lines`` the one-line messages with their file lines, ``check`` the
checks that need the reference evaluated, ``schema`` the generated key
reference and example file.
"""

from typing import TYPE_CHECKING

from wmrtrack.scenario.check import check_scenario, located
from wmrtrack.scenario.scenario import (
    EXTRA_TABLES,
    OPTIONAL_TABLES,
    STUDY_CHECKS,
    TABLES,
    Scenario,
    load_scenario,
    load_study_tables,
    parse_scenario,
    register_study_table,
)

if TYPE_CHECKING:  # at run time the module's __getattr__ gives it, every study table loaded
    from wmrtrack.scenario.scenario import STUDY_TABLES
from wmrtrack.scenario.tables import MAX_RECORDED_SAMPLES, Initial, PlantSpec, Simulation

__all__ = [
    "EXTRA_TABLES",
    "MAX_RECORDED_SAMPLES",
    "OPTIONAL_TABLES",
    "STUDY_CHECKS",
    "STUDY_TABLES",
    "TABLES",
    "Initial",
    "PlantSpec",
    "Scenario",
    "Simulation",
    "check_scenario",
    "load_scenario",
    "load_study_tables",
    "located",
    "parse_scenario",
    "register_study_table",
]


def __getattr__(name: str) -> object:
    """``STUDY_TABLES``, read from here, holds every study table: their
    modules are loaded first (:func:`load_study_tables`; parsing a scenario
    loads them only when it names a table the core does not know)."""
    if name == "STUDY_TABLES":
        from wmrtrack.scenario import scenario

        load_study_tables()
        return scenario.STUDY_TABLES
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
