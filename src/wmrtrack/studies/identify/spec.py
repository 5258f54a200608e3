"""The ``[identify]`` table: which terms of Eq 3 are fitted, and how the log is read."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from wmrtrack.errors import ScenarioError
from wmrtrack.model.config import Config
from wmrtrack.scenario.scenario import Scenario, register_study_table
from wmrtrack.scenario.validation import model_problems

FRICTION_TERMS = ("constant", "coulomb", "viscous")
"""Friction terms that may be fitted, each in both equations of Eq 3."""

Friction = Literal["constant", "coulomb", "viscous"]


class IdentifySpec(Config):
    """Identification of the plant of Eq 3 from a log (`wmrtrack identify`).

    M and I are always fitted; r and L are known (`[robot]`, or the options).
    """

    friction: tuple[Friction, ...] = Field(
        default=(),
        description='friction terms also fitted, each for v and omega: "constant" (f_f, tau_f), '
        '"coulomb" (coulomb_force, coulomb_torque), "viscous" (viscous_force, viscous_torque)',
    )
    window: float = Field(
        default=0.2, gt=0, description="length of each integration window of the integral form [s]"
    )
    holdout: float = Field(
        default=0.25,
        ge=0,
        lt=1,
        description="share of the log, at its end, kept out of the fit and predicted",
    )
    hold: Literal["auto", "zoh", "linear"] = Field(
        default="auto",
        description='the torque between its samples: "zoh" held (a sampled controller), "linear" '
        'interpolated (the continuous loop); "auto": "linear" for a run without control_period, else "zoh"',
    )
    velocities: Literal["auto", "measured", "positions"] = Field(
        default="auto",
        description='"measured": v and omega of the log; "positions": from x, y, theta by a '
        'smoothing spline; "auto": measured when the log has them',
    )
    cutoff: float = Field(
        default=20.0,
        gt=0,
        description='velocities = "positions": the smoothing splines pass motion below this [Hz]',
    )
    confidence: float = Field(default=0.95, gt=0, lt=1, description="level of the intervals")
    odometry_topic: str = Field(default="/odom", description="nav_msgs/Odometry topic of a bag")
    joint_states_topic: str = Field(
        default="/joint_states", description="sensor_msgs/JointState topic with the applied efforts"
    )
    tracking_topic: str = Field(
        default="/wmrtrack_controller/tracking",
        description="wmrtrack's ~/tracking topic (t, tau_L, tau_R), used when the bag has no efforts",
    )
    joints: tuple[str, str] = Field(
        default=("left_wheel_joint", "right_wheel_joint"), description="left and right wheel joint names"
    )

    @classmethod
    def of(cls, scenario: Scenario | None, **overrides: Any) -> IdentifySpec:
        """The scenario's ``[identify]`` table (defaults when absent) with
        ``overrides`` (not None) applied; a ScenarioError names a bad key."""
        data = dict((scenario.extras.get("identify") if scenario is not None else None) or {})
        if isinstance(data, IdentifySpec):
            data = data.model_dump()
        data.update({k: v for k, v in overrides.items() if v is not None})
        spec, problems = model_problems("identify", cls, data)
        if problems or spec is None:
            raise ScenarioError(problems)
        return spec


register_study_table("identify", IdentifySpec)
