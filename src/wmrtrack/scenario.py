"""Scenarios: the TOML files and the Python objects are one representation.

A scenario is a set of tables, each validated by a :class:`~wmrtrack.models.Config`
model.  Tables with a ``type`` key (``[reference]``, ``[steering]``,
``[velocity]``) pick their model from a registry, so new laws and references
plug in without touching this module.  Every problem found is reported, one
line each, in a :class:`ScenarioError`.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from pydantic import Field, model_validator

from .errors import ScenarioError
from .models import Config, Robot
from .reference import REFERENCES, ReferenceSpec
from .steering import STEERING_LAWS, SteeringLaw
from .validation import Problem, key_lines, locate, model_problems, show, suggest, toml_type
from .velocity import VELOCITY_LAWS, VelocityLaw

__all__ = [
    "Scenario", "PlantSpec", "Initial", "Simulation", "load_scenario",
    "parse_scenario", "check_scenario", "EXTRA_TABLES", "TABLES", "TABLE_MODULES",
    "load_table_modules", "locate_problems", "MAX_RECORDED_SAMPLES",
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


MAX_RECORDED_SAMPLES = 5_000_000
"""Most time-series samples a run may record (28 channels: about 1.1 GB)."""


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
        problems = []  # one line each, all reported together
        n = self.t_final / self.dt
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            problems.append(f"t_final = {self.t_final:g} is not a whole multiple of dt = {self.dt:g}")
        if self.control_period is not None:
            m = self.control_period / self.dt
            if round(m) < 1 or abs(m - round(m)) > 1e-9 * max(1.0, m):
                problems.append(f"control_period = {self.control_period:g} is not a whole multiple "
                                f"of dt = {self.dt:g}")
        samples = math.ceil(round(n) / self.record_every) + 1
        if samples > MAX_RECORDED_SAMPLES:
            need = math.ceil(round(n) / (MAX_RECORDED_SAMPLES - 1))
            problems.append(f"t_final / (dt * record_every) = {samples - 1} recorded samples is more "
                            f"than {MAX_RECORDED_SAMPLES}; set record_every >= {need}")
        if problems:
            raise ValueError("\n".join(problems))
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

EXTRA_TABLES: dict[str, Any] = {}
"""Optional tables added by other modules (e.g. ``[montecarlo]``): a Config
model, or a registry of them keyed by ``type``.  The module must be listed in
:data:`TABLE_MODULES` so that every file using its table loads."""

TABLE_MODULES = ("wmrtrack.effects", "wmrtrack.montecarlo")
"""Modules imported before a scenario is validated, to register their tables."""


_TRIED: set = set()


def load_table_modules() -> None:
    """Import :data:`TABLE_MODULES` once each (those not written yet are skipped)."""
    import importlib

    for name in TABLE_MODULES:
        if name in _TRIED:
            continue
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as err:
            if err.name != name:
                raise
        _TRIED.add(name)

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


def _table_keys(known: dict) -> dict[str, set]:
    """'[robot]' -> the keys its model(s) accept, to point a misplaced key home."""
    out = {}
    for name, spec in known.items():
        models = spec.values() if isinstance(spec, dict) else [spec]
        out[f"[{name}]"] = {k for m in models for k in m.model_fields} - {"type"}
    return out


def _validate_table(name: str, spec, data, homes: dict | None = None) -> tuple[Any, list[Problem]]:
    """Validate one table with its model, or with the registry entry its ``type`` names."""
    homes = {k: v for k, v in (homes or {}).items() if k != f"[{name}]"}
    if isinstance(data, list) and data and all(isinstance(d, dict) for d in data):
        return None, [Problem((name,), f"[{name}] must be one table [{name}], "
                                       f"not an array of tables [[{name}]]")]
    if not isinstance(data, dict):
        return None, [Problem((name,), f"{name} = {show(data)}: must be a table [{name}], "
                                       f"not {toml_type(data)}")]
    label = ""
    if isinstance(spec, dict):  # registry keyed by type
        kind = data.get("type", _DEFAULT_TYPES.get(name))
        valid = ", ".join(json.dumps(k) for k in sorted(spec))
        if kind is None:
            return None, [Problem((name, "type"), f"[{name}] type: is required; one of {valid}")]
        if not isinstance(kind, str) or kind not in spec:
            close = suggest(kind, spec) if isinstance(kind, str) else None
            hint = f"; did you mean {json.dumps(close)}?" if close else ""
            return None, [Problem((name, "type"), f"[{name}] type = {show(kind)}: unknown type; "
                                                  f"one of {valid}{hint}")]
        model = spec[kind]
        label = f"type {json.dumps(kind)}"
        for other, m in spec.items():
            if other != kind:
                homes[f"[{name}] type {json.dumps(other)}"] = set(m.model_fields) - {"type"}
    else:
        model = spec
    try:
        return model_problems(name, model, data, label, homes)
    except (ValueError, TypeError) as err:  # raised outside pydantic's wrapping
        return None, [Problem((name,), f"[{name}] {err}")]


def _parse(data) -> tuple[Scenario | None, list[Problem]]:
    if not isinstance(data, dict):
        return None, [Problem((), "a scenario must be a table of tables")]
    load_table_modules()
    known = {**TABLES, **EXTRA_TABLES}
    homes = _table_keys(known)
    problems: list[Problem] = []
    parts: dict[str, Any] = {}
    extras: dict[str, Any] = {}
    for name, value in data.items():
        if name not in known:
            if not isinstance(value, dict):
                tables = sorted(t for t, keys in homes.items() if name in keys)
                hint = (f"; it belongs in {' or '.join(tables)}" if tables
                        else "; keys go inside a table such as [simulation]")
                problems.append(Problem((name,), f"key {name!r} is outside any table{hint}"))
                continue
            close = suggest(name, known)
            hint = (f"; did you mean [{close}]?" if close
                    else f"; valid tables: {', '.join(f'[{k}]' for k in known)}")
            problems.append(Problem((name,), f"unknown table [{name}]{hint}"))
            continue
        obj, errs = _validate_table(name, known[name], value, homes)
        problems.extend(errs)
        if obj is not None:
            (parts if name in TABLES else extras)[name] = obj
    if problems:
        return None, problems
    return Scenario(**parts, extras=extras), []


def parse_scenario(data: dict, source: str = "<scenario>") -> Scenario:
    """Validate a nested dict (the tables of a scenario).

    Raises :class:`~wmrtrack.errors.ScenarioError` listing every problem,
    one line each (prefixed with ``source`` when one is given).
    """
    scenario, problems = _parse(data)
    if problems:
        prefix = "" if source == "<scenario>" else f"{source}: "
        raise ScenarioError([prefix + p.text for p in problems], None if not prefix else source)
    return scenario


_TOML_AT = re.compile(r"^(.*?)\s*\(at line (\d+), column (\d+)\)\s*$", re.S)


def load_scenario(path) -> Scenario:
    """Read and validate a TOML scenario file.

    Raises :class:`~wmrtrack.errors.ScenarioError` whose lines start with
    ``file:line:`` (``file:line:column:`` for TOML syntax errors) and name
    the table and key.
    """
    path = Path(path)
    if path.is_dir():
        raise ScenarioError([f"{path}: is a folder, not a scenario file"], str(path))
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError([f"{path}: no such file"], str(path)) from None
    except OSError as err:
        raise ScenarioError([f"{path}: cannot read: {err.strerror or err}"], str(path)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError([f"{path}: not UTF-8 text (bad byte at offset {err.start})"],
                            str(path)) from None
    if not text.strip():
        raise ScenarioError([f"{path}: the file is empty (write one with `wmrtrack init`)"], str(path))
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        m = _TOML_AT.match(str(err))
        where = f"{path}:{m.group(2)}:{m.group(3)}" if m else str(path)
        msg = m.group(1) if m else str(err)
        raise ScenarioError([f"{where}: TOML syntax error: {msg}"], str(path)) from None
    if not data:
        raise ScenarioError([f"{path}: the file has no tables, only comments "
                             "(write one with `wmrtrack init`)"], str(path))
    scenario, problems = _parse(data)
    if problems:
        lines = key_lines(text)
        found = sorted(((locate(lines, p.loc), k, p.text) for k, p in enumerate(problems)),
                       key=lambda item: (item[0] is None, item[0] or 0, item[1]))
        raise ScenarioError([f"{path}:{n}: {text}" if n else f"{path}: {text}"
                             for n, _, text in found], str(path))
    return scenario


def check_scenario(scenario: Scenario, source: str | None = None) -> None:
    """The checks that need the reference evaluated, without simulating.

    The reference must build, be finite and keep a non-zero speed on the
    whole run; the steering law must be defined at the initial pose; rule
    gains (Eq 21-22) must be computable.  Raises
    :class:`~wmrtrack.errors.ScenarioError`; with ``source`` (the scenario's
    file) its lines start with ``file:line:``.
    """
    import numpy as np

    from .runner import reference_table, resolve_velocity

    sim = scenario.simulation
    problems: list[str] = []
    table = None
    with np.errstate(all="ignore"):
        try:
            table = reference_table(scenario.reference.build(), sim.n_steps, sim.dt)
        except ScenarioError as err:
            problems.extend(err.problems)
        except (ValueError, TypeError, ArithmeticError) as err:
            problems.append(f"[reference] cannot be evaluated: {err}")
    if table is not None:
        state0 = scenario.initial.state()
        code, *_ = scenario.steering.commands(table[0], *state0)
        if code != 0:
            problems.append(f"[initial] theta = {state0[2]:g}: the steering law "
                            f"{json.dumps(getattr(scenario.steering, 'type', ''))} is singular "
                            "at the initial pose")
        else:
            try:
                resolve_velocity(scenario, table[0], state0)
            except ScenarioError as err:
                problems.extend(err.problems)
    if problems:
        raise ScenarioError(locate_problems(problems, source), source)


_NAMED = re.compile(r"^\[([^\]]+)\](?:\s+([A-Za-z_][A-Za-z0-9_]*))?")


def locate_problems(problems: list[str], source) -> list[str]:
    """Prefix ``source:line:`` to lines that start with "[table] key", when
    ``source`` is a readable TOML file holding that table or key."""
    if not source:
        return problems
    try:
        lines = key_lines(Path(source).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError):
        lines = {}
    out = []
    for p in problems:
        m = _NAMED.match(p)
        n = None
        if m:
            loc = tuple(m.group(1).split(".")) + ((m.group(2),) if m.group(2) else ())
            n = locate(lines, loc)
        out.append(f"{source}:{n}: {p}" if n else f"{source}: {p}")
    return out
