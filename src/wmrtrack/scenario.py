"""Scenarios: the TOML files and the Python objects are one representation.

A scenario is a set of tables, each validated by a :class:`~wmrtrack.models.Config`
model.  Tables with a ``type`` key (``[reference]``, ``[steering]``,
``[velocity]``) pick their model from a registry, so new laws and references
plug in without touching this module.  Every problem found is reported, one
line each, in a :class:`ScenarioError`.
"""

from __future__ import annotations

import difflib
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from pydantic import Field, ValidationError, model_validator

from .errors import ScenarioError
from .models import Config, Robot
from .reference import REFERENCES, ReferenceSpec
from .steering import STEERING_LAWS, SteeringLaw
from .velocity import VELOCITY_LAWS, VelocityLaw

__all__ = [
    "Scenario", "PlantSpec", "Initial", "Simulation", "load_scenario",
    "parse_scenario", "EXTRA_TABLES", "TABLES",
]


class PlantSpec(Config):
    """The simulated robot; every key omitted is the nominal ``[robot]``'s."""

    mass: float | None = Field(None, gt=0, description="M of the plant [kg]")
    inertia: float | None = Field(None, gt=0, description="I of the plant [kg m^2]")
    wheel_radius: float | None = Field(None, gt=0, description="r of the plant [m]")
    half_axle: float | None = Field(None, gt=0, description="L of the plant [m]")
    friction_force: float | None = Field(None, description="f_f of the plant [N]")
    friction_torque: float | None = Field(None, description="tau_f of the plant [N m]")
    mass_scale: float = Field(1.0, gt=0, description="plant mass = mass_scale * [robot] mass")
    inertia_scale: float = Field(1.0, gt=0, description="plant inertia = inertia_scale * [robot] inertia")

    @model_validator(mode="after")
    def _not_both(self):
        for key in ("mass", "inertia"):
            if getattr(self, key) is not None and f"{key}_scale" in self.model_fields_set:
                raise ValueError(f"give {key} or {key}_scale, not both")
        return self

    def resolve(self, robot: Robot) -> Robot:
        """The plant's :class:`Robot`."""
        values = robot.model_dump()
        for key in values:
            own = getattr(self, key)
            if own is not None:
                values[key] = own
        if self.mass is None:
            values["mass"] = robot.mass * self.mass_scale
        if self.inertia is None:
            values["inertia"] = robot.inertia * self.inertia_scale
        return Robot(**values)


class Initial(Config):
    """Initial state of the plant (the paper's case by default)."""

    x: float = Field(3.0, description="x(0) [m]")
    y: float = Field(2.0, description="y(0) [m]")
    theta: float = Field(0.0, description="theta(0) [rad]")
    v: float = Field(0.0, description="v(0) [m/s]")
    omega: float = Field(-1.0, description="omega(0) [rad/s]")

    def state(self):
        """(x, y, theta, v, omega)."""
        return (self.x, self.y, self.theta, self.v, self.omega)


class Simulation(Config):
    """Integration settings."""

    t_final: float = Field(30.0, gt=0, description="end time [s]")
    dt: float = Field(0.001, gt=0, description="RK4 step [s]")
    control_period: float | None = Field(
        None, gt=0, description="sampling period of the controller, a whole multiple of dt [s]; "
        "omitted = continuous (controller at every RK4 stage)")
    record_every: int = Field(1, ge=1, description="keep every n-th step in the time series")
    t_settle: float = Field(10.0, ge=0, description="metrics 'after settling' start here [s]")
    settle_tolerance: float = Field(0.01, gt=0, description="position error that counts as settled [m]")

    @model_validator(mode="after")
    def _whole_multiples(self):
        n = self.t_final / self.dt
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            raise ValueError(f"t_final = {self.t_final} is not a whole multiple of dt = {self.dt}")
        if self.control_period is not None:
            m = self.control_period / self.dt
            if round(m) < 1 or abs(m - round(m)) > 1e-9 * max(1.0, m):
                raise ValueError(f"control_period = {self.control_period} is not a whole multiple "
                                 f"of dt = {self.dt}")
        return self

    @property
    def n_steps(self) -> int:
        return int(round(self.t_final / self.dt))

    @property
    def hold(self) -> int:
        """Control period in steps (0 = continuous)."""
        return 0 if self.control_period is None else int(round(self.control_period / self.dt))


TABLES: dict[str, Any] = {
    "robot": Robot,
    "plant": PlantSpec,
    "reference": REFERENCES,
    "initial": Initial,
    "steering": STEERING_LAWS,
    "velocity": VELOCITY_LAWS,
    "simulation": Simulation,
}
"""Scenario tables: a Config model, or a registry of them keyed by ``type``."""

EXTRA_TABLES: dict[str, type[Config]] = {}
"""Optional tables added by other modules (e.g. ``[montecarlo]``)."""

_DEFAULT_TYPES = {"reference": "graph", "steering": "ailon", "velocity": "ismc"}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.  Build from Python objects or with :func:`parse_scenario`."""

    robot: Robot = field(default_factory=Robot)
    plant: PlantSpec = field(default_factory=PlantSpec)
    reference: ReferenceSpec = field(default_factory=lambda: REFERENCES["graph"]())
    initial: Initial = field(default_factory=Initial)
    steering: SteeringLaw = field(default_factory=lambda: STEERING_LAWS["ailon"]())
    velocity: VelocityLaw = field(default_factory=lambda: VELOCITY_LAWS["ismc"]())
    simulation: Simulation = field(default_factory=Simulation)
    extras: dict = field(default_factory=dict)

    def replace(self, **changes) -> "Scenario":
        """A copy with some tables replaced."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """Nested dict of the resolved scenario (None values dropped), TOML-ready."""
        out = {}
        for f in fields(self):
            if f.name == "extras":
                continue
            out[f.name] = _dump(getattr(self, f.name))
        for name, value in self.extras.items():
            out[name] = _dump(value)
        return out

    def to_toml(self) -> str:
        import tomli_w

        return tomli_w.dumps(self.to_dict())


def _dump(model):
    return {k: v for k, v in model.model_dump(mode="json").items() if v is not None}


def _format_errors(table: str, model: type[Config], err: ValidationError, data: dict) -> list[str]:
    lines = []
    for e in err.errors():
        loc = [p for p in e["loc"] if not (isinstance(p, str) and p in ("function-after",))]
        key = ".".join(str(p) for p in loc)
        if e["type"] == "extra_forbidden":
            valid = list(model.model_fields)
            close = difflib.get_close_matches(str(loc[-1]), valid, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else f"; valid keys: {', '.join(valid)}"
            lines.append(f"unknown key '{key}' in [{table}]{hint}")
            continue
        msg = e["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        if key:
            got = e.get("input")
            shown = "" if isinstance(got, dict) else f" (got {got!r})"
            lines.append(f"[{table}] {key}: {msg}{shown}")
        else:
            lines.append(f"[{table}] {msg}")
    return lines


def _validate_table(name: str, spec, data) -> tuple[Any, list[str]]:
    if not isinstance(data, dict):
        return None, [f"[{name}] must be a table, got {type(data).__name__}"]
    if isinstance(spec, dict):  # registry keyed by type
        kind = data.get("type", _DEFAULT_TYPES.get(name))
        if kind not in spec:
            close = difflib.get_close_matches(str(kind), list(spec), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            return None, [f"[{name}] type: unknown type {kind!r}; valid: {', '.join(sorted(spec))}{hint}"]
        model = spec[kind]
    else:
        model = spec
    try:
        return model.model_validate(data), []
    except ValidationError as err:
        return None, _format_errors(name, model, err, data)
    except ValueError as err:  # raised outside pydantic's wrapping
        return None, [f"[{name}] {err}"]


def parse_scenario(data: dict, source: str = "<scenario>") -> Scenario:
    """Validate a nested dict; raise :class:`ScenarioError` listing every problem."""
    if not isinstance(data, dict):
        raise ScenarioError([f"{source}: a scenario must be a table of tables"])
    known = {**TABLES, **EXTRA_TABLES}
    errors: list[str] = []
    parts: dict[str, Any] = {}
    extras: dict[str, Any] = {}
    for name, value in data.items():
        if name not in known:
            close = difflib.get_close_matches(name, list(known), n=1)
            hint = f"; did you mean [{close[0]}]?" if close else f"; valid tables: {', '.join(known)}"
            errors.append(f"unknown table [{name}]{hint}")
            continue
        obj, errs = _validate_table(name, known[name], value)
        errors.extend(errs)
        if obj is not None:
            (parts if name in TABLES else extras)[name] = obj
    if errors:
        raise ScenarioError(errors, source)
    return Scenario(**parts, extras=extras)


def load_scenario(path) -> Scenario:
    """Read and validate a TOML scenario file.

    Raises :class:`ScenarioError` (file, line and column for TOML syntax
    errors; table and key for everything else).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError([f"{path}: no such file"]) from None
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError([f"{path}: cannot read: {err}"]) from None
    if not text.strip():
        raise ScenarioError([f"{path}: the file is empty"])
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError([f"{path}: TOML syntax error: {err}"]) from None
    return parse_scenario(data, str(path))

