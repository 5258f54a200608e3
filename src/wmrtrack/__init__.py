"""wmrtrack: wheeled-mobile-robot trajectory tracking.

Differential-drive robot models, kinematic steering laws, sliding-mode and
computed-torque velocity laws, a compiled batch simulator and the
reproduction of "Wheeled Mobile Robot Trajectory Tracking using Sliding Mode
Control" (Table 1, Figures 5-7).

>>> import wmrtrack
>>> result = wmrtrack.simulate(wmrtrack.load_scenario("scenario.toml"))  # doctest: +SKIP
"""

__version__ = "0.1.0"

from .errors import ScenarioError, SimulationError  # noqa: E402
from .models import Robot  # noqa: E402
from .reference import GraphReference, ParametricReference, Reference  # noqa: E402
from .scenario import Scenario, load_scenario, parse_scenario  # noqa: E402
from .steering import Ailon  # noqa: E402
from .velocity import CTC, ISMC  # noqa: E402
from .runner import simulate  # noqa: E402
from .results import Result  # noqa: E402
from .montecarlo import monte_carlo  # noqa: E402

__all__ = [
    "__version__", "ScenarioError", "SimulationError", "Robot", "Reference",
    "GraphReference", "ParametricReference", "Scenario", "load_scenario",
    "parse_scenario", "Ailon", "ISMC", "CTC", "simulate", "Result", "monte_carlo",
]
