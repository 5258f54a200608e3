"""Scenarios: TOML files and Python objects as one representation.

``tables`` holds the core tables, ``effects`` the real-robot effect tables,
``scenario`` the :class:`Scenario` and its parsing, ``validation`` and
``toml_lines`` the one-line messages with their file lines, ``check`` the
checks that need the reference evaluated, ``schema`` the generated key
reference and example file.
"""

from wmrtrack.scenario.check import check_scenario, locate_problems
from wmrtrack.scenario.scenario import (EXTRA_TABLES, TABLES, Scenario, load_scenario,
                                        parse_scenario)
from wmrtrack.scenario.tables import MAX_RECORDED_SAMPLES, Initial, PlantSpec, Simulation

__all__ = ["Scenario", "load_scenario", "parse_scenario", "check_scenario", "locate_problems",
           "EXTRA_TABLES", "TABLES", "Initial", "PlantSpec", "Simulation", "MAX_RECORDED_SAMPLES"]
from wmrtrack.scenario import effects  # noqa: E402,F401  (registers the effect tables first)
