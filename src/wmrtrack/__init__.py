"""wmrtrack: wheeled-mobile-robot trajectory tracking.

Differential-drive robot models, kinematic steering laws, sliding-mode and
computed-torque velocity laws, a compiled batch simulator and the
reproduction of "Wheeled Mobile Robot Trajectory Tracking using Sliding Mode
Control" (Table 1, Figures 5-7).

>>> import wmrtrack
>>> result = wmrtrack.simulate(wmrtrack.load_scenario("scenario.toml"))  # doctest: +SKIP

The public names are imported when first used (PEP 562): ``import wmrtrack``
alone loads neither numba, sympy nor pydantic, so the command line starts
fast and ``wmrtrack --help`` needs none of them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .errors import ScenarioError, SimulationError  # light: no dependencies
from .provenance import __version__  # light: the standard library only

_LAZY = {
    "Result": "wmrtrack.report.result",
    "Ailon": "wmrtrack.laws.steering",
    "CTC": "wmrtrack.laws.velocity",
    "ISMC": "wmrtrack.laws.velocity",
    "Robot": "wmrtrack.model.robot",
    "GraphReference": "wmrtrack.reference.curves",
    "ParametricReference": "wmrtrack.reference.curves",
    "Reference": "wmrtrack.reference.curves",
    "Scenario": "wmrtrack.scenario.scenario",
    "load_scenario": "wmrtrack.scenario.scenario",
    "load_result": "wmrtrack.plants.saved",
    "parse_scenario": "wmrtrack.scenario.scenario",
    "monte_carlo": "wmrtrack.studies.montecarlo",
    "tune": "wmrtrack.studies.tune",
    "identify": "wmrtrack.studies.identify",
    "Identification": "wmrtrack.studies.identify",
    "simulate": "wmrtrack.studies.single",
    "sweep": "wmrtrack.studies.sweep",
    "Controller": "wmrtrack.runtime.controller",
    "CompiledRobot": "wmrtrack.runtime.robot",
    "to_nlsys": "wmrtrack.interop.control",
    "serve": "wmrtrack.serve.api",
    "export_c": "wmrtrack.export",
}
"""Public name -> the module that defines it, imported on first access."""

if TYPE_CHECKING:  # what _LAZY imports on first access, for type checkers
    from wmrtrack.export import export_c
    from wmrtrack.interop.control import to_nlsys
    from wmrtrack.laws.steering import Ailon
    from wmrtrack.laws.velocity import CTC, ISMC
    from wmrtrack.model.robot import Robot
    from wmrtrack.plants.saved import load_result
    from wmrtrack.reference.curves import GraphReference, ParametricReference, Reference
    from wmrtrack.report.result import Result
    from wmrtrack.runtime.controller import Controller
    from wmrtrack.runtime.robot import CompiledRobot
    from wmrtrack.scenario.scenario import Scenario, load_scenario, parse_scenario
    from wmrtrack.serve.api import serve
    from wmrtrack.studies.identify import Identification, identify
    from wmrtrack.studies.montecarlo import monte_carlo
    from wmrtrack.studies.single import simulate
    from wmrtrack.studies.sweep import sweep
    from wmrtrack.studies.tune import tune

__all__ = [
    "CTC",
    "ISMC",
    "Ailon",
    "CompiledRobot",
    "Controller",
    "GraphReference",
    "Identification",
    "ParametricReference",
    "Reference",
    "Result",
    "Robot",
    "Scenario",
    "ScenarioError",
    "SimulationError",
    "__version__",
    "export_c",
    "identify",
    "load_result",
    "load_scenario",
    "monte_carlo",
    "parse_scenario",
    "serve",
    "simulate",
    "sweep",
    "to_nlsys",
    "tune",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'wmrtrack' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later accesses skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
