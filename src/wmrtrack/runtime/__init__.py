"""Controllers outside the engine: :class:`Controller` (one compiled update
per call), for physics-engine plants and robots, on a scenario's
:class:`CompiledRobot`."""

from wmrtrack.runtime.controller import Controller
from wmrtrack.runtime.robot import CompiledRobot

__all__ = ["CompiledRobot", "Controller"]
