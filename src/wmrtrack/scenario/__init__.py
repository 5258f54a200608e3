"""Scenarios: TOML files and Python objects as one representation.

``tables`` holds the core tables, ``effects`` the real-robot effect tables,
``scenario`` the :class:`Scenario` and its parsing, ``validation`` and
``toml_lines`` the one-line messages with their file lines, ``check`` the
checks that need the reference evaluated, ``schema`` the generated key
reference and example file.
"""

from wmrtrack.scenario.check import check_scenario, located
from wmrtrack.scenario.scenario import (
    EXTRA_TABLES,
    OPTIONAL_TABLES,
    STUDY_CHECKS,
    STUDY_TABLES,
    TABLES,
    Scenario,
    load_scenario,
    load_study_tables,
    parse_scenario,
    register_study_table,
)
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
