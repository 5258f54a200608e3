"""Controllers outside the engine: :class:`Controller` (one compiled update
per call), for physics-engine plants and robots."""

from wmrtrack.runtime.controller import Controller

__all__ = ["Controller"]
