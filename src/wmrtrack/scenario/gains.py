"""Gains chosen by the paper's rule (Eq 21-22), resolved for one scenario."""

from __future__ import annotations

from typing import TYPE_CHECKING

from wmrtrack.errors import Problem, ScenarioError

if TYPE_CHECKING:
    import numpy as np

    from wmrtrack.laws.velocity import VelocityLaw
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["resolve_velocity"]


def resolve_velocity(scenario: Scenario, ref_row0: np.ndarray) -> VelocityLaw:
    """The velocity law with any rule-chosen gains fixed (Eq 21-22), from the
    initial velocity errors; ``ref_row0`` is the reference at t = 0."""
    law = scenario.velocity
    if not law.uses_rule:
        return law
    x, y, th, v, w = scenario.initial.state()
    steering = scenario.steering
    code, vc, wc, _, _ = steering.commands(ref_row0, x, y, th, v, w, steering.scenario_row(scenario))
    if code != 0:
        raise ScenarioError(
            [
                Problem(
                    ("velocity",),
                    "[velocity] the gain rule needs the initial velocity "
                    "errors, but the steering law is singular at the initial pose; "
                    "give k1 and k2",
                )
            ]
        )
    return law.resolve(v - vc, w - wc)
