"""wmrtrack: wheeled-mobile-robot trajectory tracking.

Differential-drive robot models, kinematic steering laws, sliding-mode and
computed-torque velocity laws, a compiled batch simulator and the
reproduction of "Wheeled Mobile Robot Trajectory Tracking using Sliding Mode
Control" (Table 1, Figures 5-7).

>>> import wmrtrack
>>> result = wmrtrack.simulate(wmrtrack.load_scenario("scenario.toml"))  # doctest: +SKIP
"""

__version__ = "0.1.0"

from wmrtrack.engine.result import Result
from wmrtrack.laws.steering import Ailon
from wmrtrack.laws.velocity import CTC, ISMC
from wmrtrack.model.robot import Robot
from wmrtrack.reference.curves import GraphReference, ParametricReference, Reference
from wmrtrack.scenario.scenario import Scenario, load_scenario, parse_scenario
from wmrtrack.studies.montecarlo import monte_carlo
from wmrtrack.studies.single import simulate

from .errors import ScenarioError, SimulationError  # noqa: E402

__all__ = [
    "__version__", "ScenarioError", "SimulationError", "Robot", "Reference",
    "GraphReference", "ParametricReference", "Scenario", "load_scenario",
    "parse_scenario", "Ailon", "ISMC", "CTC", "simulate", "Result", "monte_carlo",
]
