"""The core scenario tables: [plant], [initial], [simulation]."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar, Literal, cast

from pydantic import Field, model_validator

from wmrtrack.model.config import Config
from wmrtrack.model.robot import Robot

if TYPE_CHECKING:
    from wmrtrack.reference.specs import ReferenceSpec


class PlantSpec(Config):
    """The simulated robot; every key omitted is the nominal ``[robot]``'s."""

    type: Literal["model"] = Field(
        default="model",
        exclude=True,  # the plain [plant]: never written out
        description='Eq 3 (the default; "kinematic": Eq 2 alone; "mujoco": a MuJoCo robot)',
    )
    mass: float | None = Field(default=None, gt=0, description="M of the plant [kg]")
    inertia: float | None = Field(default=None, gt=0, description="I of the plant [kg m^2]")
    wheel_radius: float | None = Field(default=None, gt=0, description="r of the plant [m]")
    half_axle: float | None = Field(default=None, gt=0, description="L of the plant [m]")
    friction_force: float | None = Field(default=None, description="f_f of the plant [N]")
    friction_torque: float | None = Field(default=None, description="tau_f of the plant [N m]")
    moves_at_commands: ClassVar[bool] = False
    """Eq 3 has body dynamics: the velocity law's torques move it (kinematic: True)."""
    mass_scale: float = Field(default=1.0, gt=0, description="plant mass = mass_scale * [robot] mass")
    inertia_scale: float = Field(
        default=1.0, gt=0, description="plant inertia = inertia_scale * [robot] inertia"
    )

    @model_validator(mode="after")
    def _not_both(self):
        # a scale of 1 beside the value is what a written-out scenario holds (to_toml
        # dumps every key), and means the same; any other scale contradicts the value
        for key in ("mass", "inertia"):
            scale = getattr(self, f"{key}_scale")
            if getattr(self, key) is not None and f"{key}_scale" in self.model_fields_set and scale != 1.0:
                raise ValueError(f"give {key} or {key}_scale, not both")
        return self

    def resolve(self, robot: Robot) -> Robot:
        """The plant's :class:`Robot`."""
        values = robot.model_dump(exclude={"from_plant"})
        for key in values:
            own = getattr(self, key)
            if own is not None:
                values[key] = own
        if self.mass is None:
            values["mass"] = robot.mass * self.mass_scale
        if self.inertia is None:
            values["inertia"] = robot.inertia * self.inertia_scale
        return Robot(**values)


KINEMATIC_REFUSED = ("friction", "disturbance", "actuator")
"""Effect tables a kinematic plant has no place for (they act on torques or forces)."""


class KinematicPlant(Config):
    """Eq 2 alone: the robot moves at the commanded (v_c, omega_c), with no
    body dynamics and no torque.  It needs no velocity law; the torque
    metrics and the u and tau channels are NaN."""

    type: Literal["kinematic"] = Field(description="Eq 2 alone: v = v_c, omega = omega_c")

    moves_at_commands: ClassVar[bool] = True
    """It moves at the commands: a ``[velocity]`` table is not used (one notice says so)."""

    def check_scenario(self, scenario: Any) -> None:
        """No effect table that acts on torques or forces (ScenarioError, one line each)."""
        from wmrtrack.errors import Problem, ScenarioError

        refused = [t for t in KINEMATIC_REFUSED if getattr(scenario, t, None) is not None]
        if refused:
            raise ScenarioError(
                [
                    Problem(
                        (t,),
                        f"[{t}]: a kinematic plant has no torque or force for it to act on; "
                        "remove the table or use the Eq 3 plant",
                    )
                    for t in refused
                ]
            )

    def resolve(self, robot: Robot) -> Robot:
        """The robot (its geometry converts commands to wheel speeds; M and I are unused)."""
        return robot


def _plant_types() -> dict:
    from wmrtrack.model.mujoco_spec import MujocoPlant

    return {"model": PlantSpec, "kinematic": KinematicPlant, "mujoco": MujocoPlant}


PLANTS: dict[str, type[Config]] = _plant_types()
"""``[plant]`` models by ``type``: Eq 3 (``model``, the default), Eq 2 alone
(``kinematic``) or a MuJoCo robot."""


class Initial(Config):
    """Initial state of the plant (the paper's case by default)."""

    x: float = Field(default=3.0, description="x(0) [m]")
    y: float = Field(default=2.0, description="y(0) [m]")
    theta: float = Field(default=0.0, description="theta(0) [rad]")
    v: float = Field(default=0.0, description="v(0) [m/s]")
    omega: float = Field(default=-1.0, description="omega(0) [rad/s]")
    on_path: bool = Field(
        default=False,
        description="start on the reference at rest: a path's first vertex headed along its first "
        "segment, another reference's pose at t = 0 (x, y, theta, v, omega are then not given)",
    )

    @model_validator(mode="after")
    def _on_path_alone(self):
        given = [k for k in STATE_KEYS if k in self.model_fields_set]
        if self.on_path and given:
            raise ValueError(f"on_path = true sets the start; drop {', '.join(given)}")
        return self

    def state(self) -> tuple[float, float, float, float, float]:
        """(x, y, theta, v, omega)."""
        return (self.x, self.y, self.theta, self.v, self.omega)

    def placed_on(self, reference: ReferenceSpec) -> Initial:
        """With ``on_path``, the start on ``reference`` (a ReferenceSpec) at rest; else itself."""
        if not self.on_path:
            return self
        of_path = getattr(reference, "vertices", None)  # a path's own vertices ([reference] type = "path")
        vertices = cast("list[list[float]] | None", of_path() if callable(of_path) else None)
        if vertices:
            (x0, y0), (x1, y1) = vertices[0][:2], vertices[1][:2]  # a path's first segment
            x, y, theta = x0, y0, math.atan2(y1 - y0, x1 - x0)
        else:
            import numpy as np

            row = reference.build().evaluate(np.zeros(1))[0]
            x, y, theta = float(row[0]), float(row[1]), float(row[2])
        return self.model_copy(update={"x": x, "y": y, "theta": theta, "v": 0.0, "omega": 0.0})


STATE_KEYS = ("x", "y", "theta", "v", "omega")
"""The keys of ``[initial]`` that ``on_path`` sets."""


MAX_RECORDED_SAMPLES = 5_000_000
"""Most time-series samples a run may record (28 channels: about 1.1 GB)."""

MAX_STEPS = 2 * MAX_RECORDED_SAMPLES
"""Most RK4 steps a run may take (t_final / dt), 10,000,000: the reference on
the RK4 stage grid alone is 2 n + 1 rows of 7 float64 (1.1 GB at the cap, as
much as the most samples recorded), and a run of that many steps took about
3 minutes and 6.7 GB; every step up to the cap can be recorded with
record_every = 2.  A dt so small that t_final / dt overflows is refused too."""


class Simulation(Config):
    """Integration settings."""

    t_final: float = Field(default=30.0, gt=0, description="end time [s]")
    dt: float = Field(
        default=0.001, gt=0, description=f"RK4 step [s]; t_final / dt at most {MAX_STEPS:,} steps"
    )
    control_period: float | None = Field(
        default=None,
        gt=0,
        description="sampling period of the controller, a whole multiple of dt [s]; "
        "omitted = continuous (controller at every RK4 stage)",
    )
    record_every: int = Field(default=1, ge=1, description="keep every n-th step in the time series")
    t_settle: float = Field(default=10.0, ge=0, description="metrics 'after settling' start here [s]")
    settle_tolerance: float = Field(
        default=0.01, gt=0, description="position error that counts as settled [m]"
    )

    @model_validator(mode="after")
    def _whole_multiples(self):
        problems = []  # one line each, all reported together
        n = self.t_final / self.dt
        if not (math.isfinite(n) and n <= MAX_STEPS + 0.5):  # dt = 1e-320 makes n inf
            key = "dt" if "dt" in self.model_fields_set else "t_final"  # the one written
            raise ValueError(
                f"{key} = {getattr(self, key)!r}: t_final / dt = {n:.4g} steps is more "
                f"than {MAX_STEPS:,}, the most a run may take; use a larger dt or a "
                "shorter t_final"
            )
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            problems.append(f"t_final = {self.t_final:g} is not a whole multiple of dt = {self.dt:g}")
        if self.control_period is not None:
            m = self.control_period / self.dt
            if not (math.isfinite(m) and m <= MAX_STEPS + 0.5):
                problems.append(
                    f"control_period = {self.control_period!r}: control_period / dt = "
                    f"{m:.4g} steps is more than {MAX_STEPS:,}, the most a run may "
                    "take"
                )
            elif round(m) < 1 or abs(m - round(m)) > 1e-9 * max(1.0, m):
                problems.append(
                    f"control_period = {self.control_period:g} is not a whole multiple of dt = {self.dt:g}"
                )
        samples = math.ceil(round(n) / self.record_every) + 1
        if samples > MAX_RECORDED_SAMPLES:
            need = math.ceil(round(n) / (MAX_RECORDED_SAMPLES - 1))
            problems.append(
                f"t_final / (dt * record_every) + 1 = {samples} recorded samples is "
                f"more than {MAX_RECORDED_SAMPLES}; set record_every >= {need}"
            )
        if problems:
            raise ValueError("\n".join(problems))
        return self

    @property
    def n_steps(self) -> int:
        return round(self.t_final / self.dt)

    @property
    def hold(self) -> int:
        """Control period in steps (0 = continuous)."""
        return 0 if self.control_period is None else round(self.control_period / self.dt)


class Goal(Config):
    """``[goal]``: Nav2's SimpleGoalChecker, for every run on a ``path``
    reference: at each sample of a path follower (``rpp``), before the law,
    and every ``period`` for a time-parametrized law, whose command is (0, 0)
    from the goal on.  The goal is the path's last vertex (its yaw, or the
    last segment's direction); the checker looks once the pruned local plan
    is at most ``path_length_tolerance`` long."""

    xy_goal_tolerance: float = Field(default=0.25, gt=0, description="distance to the goal [m]")
    yaw_goal_tolerance: float = Field(default=0.25, gt=0, description="heading error at the goal [rad]")
    path_length_tolerance: float = Field(
        default=1.0, gt=0, description="the local plan's length below which the checker looks [m]"
    )
    stateful: bool = Field(default=True, description="the XY test latches once it held")
    period: float = Field(
        default=0.05, gt=0, description="how often the checker looks for a time-parametrized law [s]"
    )
