"""Scenarios: the TOML files and the Python objects are one representation.

A scenario is a set of tables, each validated by a :class:`~wmrtrack.model.config.Config`
model.  Tables with a ``type`` key (``[reference]``, ``[steering]``,
``[velocity]``) pick their model from a registry, so new laws and references
plug in without touching this module.  Every problem found is reported, one
line each, in a :class:`ScenarioError`.
"""

from __future__ import annotations

import json
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from os import PathLike
from pathlib import Path
from typing import Any

from wmrtrack.errors import ScenarioError
from wmrtrack.laws.steering import STEERING_LAWS, SteeringLaw
from wmrtrack.laws.velocity import VELOCITY_LAWS, VelocityLaw
from wmrtrack.model.config import Config, knows
from wmrtrack.model.robot import Robot
from wmrtrack.reference.specs import REFERENCES, ReferenceSpec
from wmrtrack.scenario.effects import EFFECT_TABLES, ActuatorSpec, DisturbanceSpec, FrictionSpec, SensorSpec
from wmrtrack.scenario.tables import PLANTS, Goal, Initial, PlantSpec, Simulation
from wmrtrack.scenario.toml_lines import key_lines, locate
from wmrtrack.scenario.validation import (
    Problem,
    model_problems,
    show,
    suggest,
    toml_type,
)

TABLES: dict[str, Any] = {
    "robot": Robot,
    "plant": PLANTS,
    "reference": REFERENCES,
    "initial": Initial,
    "steering": STEERING_LAWS,
    "velocity": VELOCITY_LAWS,
    "simulation": Simulation,
}
"""Scenario tables: a Config model, or a registry of them keyed by ``type``."""

OPTIONAL_TABLES: dict[str, Any] = {**EFFECT_TABLES, "goal": Goal}
"""Tables that may be left out (a field of None): the real-robot effects and ``[goal]``."""

STUDY_TABLE_GROUP = "wmrtrack.study_tables"
"""The entry-point group of the study tables: each entry point names a module
that registers one (:func:`register_study_table`) when imported; wmrtrack's
own studies are entry points of this group too (pyproject.toml)."""

STUDY_TABLES: set[str] = set()
"""Tables that belong to a study (e.g. ``[montecarlo]``): kept as given, in
``Scenario.extras``, and parsed by the study that reads them
(:meth:`wmrtrack.studies.montecarlo.MonteCarloSpec.of`).  Filled by
:func:`register_study_table`; :func:`load_study_tables` loads them all."""

EXTRA_TABLES: dict[str, Any] = {}
"""The models of study tables (for the documentation and ``wmrtrack init``);
parsing a scenario does not need them."""

STUDY_CHECKS: dict[str, Callable[[Scenario], object]] = {}
"""What ``wmrtrack check`` and ``run`` parse of a study table, by its name
(:func:`wmrtrack.studies.check.check_study_tables`)."""

_STUDY_TABLES_LOADED: list[bool] = []


def register_study_table(
    name: str, model: Any = None, check: Callable[[Scenario], object] | None = None
) -> None:
    """Accept a table ``[name]`` in scenario files, left to the study that
    reads it; ``model`` documents its keys, ``check(scenario)`` parses it
    for ``wmrtrack check`` (raising :class:`~wmrtrack.errors.ScenarioError`)."""
    STUDY_TABLES.add(name)
    if model is not None:
        EXTRA_TABLES[name] = model
    if check is not None:
        STUDY_CHECKS[name] = check


def load_study_tables() -> None:
    """Import, once, every module of :data:`STUDY_TABLE_GROUP`'s entry points
    (each registers its table).  Called when a scenario names a table that is
    not known, and for the key reference; a module that fails to import is
    a :class:`~wmrtrack.plugins.PluginError` naming it."""
    if _STUDY_TABLES_LOADED:
        return
    from importlib.metadata import entry_points

    from wmrtrack.plugins import PluginError

    for ep in sorted(entry_points(group=STUDY_TABLE_GROUP), key=lambda e: e.name):
        try:
            ep.load()
        except Exception as err:
            raise PluginError(
                [f"study table [{ep.name}] ({ep.value}): {type(err).__name__}: {err}"]
            ) from None
    _STUDY_TABLES_LOADED.append(True)


_DEFAULT_TYPES = {"reference": "graph", "steering": "ailon", "velocity": "ismc", "plant": "model"}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.  Build from Python objects or with :func:`parse_scenario`."""

    robot: Robot = field(default_factory=Robot)
    plant: PlantSpec = field(default_factory=PlantSpec)
    reference: ReferenceSpec = field(default_factory=lambda: REFERENCES["graph"]())  # noqa: PLW0108  (looked up when made)
    initial: Initial = field(default_factory=Initial)
    steering: SteeringLaw = field(default_factory=lambda: STEERING_LAWS["ailon"]())  # noqa: PLW0108
    velocity: VelocityLaw = field(default_factory=lambda: VELOCITY_LAWS["ismc"]())  # noqa: PLW0108
    simulation: Simulation = field(default_factory=Simulation)
    actuator: ActuatorSpec | None = None
    friction: FrictionSpec | None = None
    disturbance: DisturbanceSpec | None = None
    sensor: SensorSpec | None = None
    goal: Goal | None = None
    extras: dict[str, Any] = field(default_factory=dict)
    """Study tables (:data:`STUDY_TABLES`), by name: as given, or parsed objects."""

    def __post_init__(self) -> None:
        if self.initial.on_path:  # the start on the reference, at rest
            object.__setattr__(self, "initial", self.initial.placed_on(self.reference))
        kind = type(self.plant)  # looked up on the class: fast where a plant has none
        check = getattr(kind, "check_scenario", None)  # a plant's rules across tables
        if check is not None:
            check(self.plant, self)
        if self.robot.from_plant:  # the nominal model is the plant's ([robot] from_plant = true)
            nominal = getattr(kind, "nominal_robot", None)
            if nominal is None:
                raise ScenarioError(
                    [
                        Problem(
                            ("robot", "from_plant"),
                            "[robot] from_plant = true: needs "
                            'a [plant] that defines a robot (type = "mujoco")',
                        )
                    ]
                )
            object.__setattr__(self, "robot", nominal(self.plant, self.robot))

    @property
    def effects(self) -> dict[str, Config]:
        """The effect tables present, by name."""
        return {k: getattr(self, k) for k in EFFECT_TABLES if getattr(self, k) is not None}

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some tables replaced."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Nested dict of the resolved scenario (None values dropped), TOML-ready."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "extras" or value is None:
                continue
            if f.name == "velocity" and getattr(type(self.plant), "moves_at_commands", False):
                continue  # no velocity law on a plant that moves at the commands
            out[f.name] = _dump(value)
        if self.initial.on_path:  # the start follows from the reference
            out["initial"] = {"on_path": True}
        else:  # as before on_path existed: the same text, the same digests of a scenario
            out["initial"].pop("on_path", None)
        for name, value in self.extras.items():
            out[name] = value if isinstance(value, dict) else _dump(value)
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
        if spec is None:  # a study table, parsed by its study
            continue
        models = spec.values() if isinstance(spec, dict) else [spec]
        out[f"[{name}]"] = {k for m in models for k in m.model_fields} - {"type"}
    return out


def _validate_table(name: str, spec, data, homes: dict | None = None) -> tuple[Any, list[Problem]]:
    """Validate one table with its model, or with the registry entry its ``type`` names."""
    homes = {k: v for k, v in (homes or {}).items() if k != f"[{name}]"}
    if isinstance(data, list) and data and all(isinstance(d, dict) for d in data):
        return None, [
            Problem((name,), f"[{name}] must be one table [{name}], not an array of tables [[{name}]]")
        ]
    if not isinstance(data, dict):
        return None, [
            Problem((name,), f"{name} = {show(data)}: must be a table [{name}], not {toml_type(data)}")
        ]
    label = ""
    if isinstance(spec, dict):  # registry keyed by type
        kind = data.get("type", _DEFAULT_TYPES.get(name))
        known = knows(spec, kind)  # an unknown name loads the installed plugins first
        valid = ", ".join(json.dumps(k) for k in sorted(spec))
        if kind is None:
            return None, [Problem((name, "type"), f"[{name}] type: is required; one of {valid}")]
        if not known:
            from wmrtrack.plugins import HOW_TO_REGISTER

            close = suggest(kind, spec) if isinstance(kind, str) else None
            hint = f"; did you mean {json.dumps(close)}?" if close else ""
            return None, [
                Problem(
                    (name, "type"),
                    f"[{name}] type = {show(kind)}: unknown type; one of {valid}{hint}; {HOW_TO_REGISTER}",
                )
            ]
        model = spec[kind]
        # the plain form of a table, whose type is never written out ([plant] without
        # type: Eq 3), is named without its type
        plain = "type" not in data and model.model_fields["type"].exclude is True
        label = "" if plain else f"type {json.dumps(kind)}"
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
    if any(name not in TABLES and name not in OPTIONAL_TABLES and name not in STUDY_TABLES for name in data):
        load_study_tables()
    known = {**TABLES, **OPTIONAL_TABLES, **dict.fromkeys(sorted(STUDY_TABLES))}
    homes = _table_keys(known)
    problems: list[Problem] = []
    parts: dict[str, Any] = {}
    extras: dict[str, Any] = {}
    for name, value in data.items():
        if name not in known:
            if not isinstance(value, dict):
                tables = sorted(t for t, keys in homes.items() if name in keys)
                hint = (
                    f"; it belongs in {' or '.join(tables)}"
                    if tables
                    else "; keys go inside a table such as [simulation]"
                )
                problems.append(Problem((name,), f"key {name!r} is outside any table{hint}"))
                continue
            close = suggest(name, known)
            hint = (
                f"; did you mean [{close}]?"
                if close
                else f"; valid tables: {', '.join(f'[{k}]' for k in known)}"
            )
            problems.append(Problem((name,), f"unknown table [{name}]{hint}"))
            continue
        if name in STUDY_TABLES and name not in TABLES and name not in OPTIONAL_TABLES:
            if isinstance(value, dict):
                extras[name] = value
            else:
                problems.append(
                    Problem(
                        (name,), f"{name} = {show(value)}: must be a table [{name}], not {toml_type(value)}"
                    )
                )
            continue
        obj, errs = _validate_table(name, known[name], value, homes)
        problems.extend(errs)
        if obj is not None:
            parts[name] = obj
    if problems:
        return None, problems
    try:
        scenario = Scenario(**parts, extras=extras)
    except ScenarioError as err:  # a rule across tables ([robot] from_plant)
        return None, err.issues
    if "velocity" in data and getattr(type(scenario.plant), "moves_at_commands", False):
        from wmrtrack.compile.native import notice

        notice(f"[velocity] is not used: [plant] type = {scenario.plant.type!r} moves at the commands")
    return scenario, []


def parse_scenario(data: dict[str, Any], source: str = "<scenario>") -> Scenario:
    """Validate a nested dict (the tables of a scenario).

    Raises :class:`~wmrtrack.errors.ScenarioError` listing every problem,
    one line each (prefixed with ``source`` when one is given).
    """
    scenario, problems = _parse(data)
    if problems or scenario is None:
        prefix = "" if source == "<scenario>" else f"{source}: "
        raise ScenarioError([prefix + p.text for p in problems], None if not prefix else source)
    return scenario


_TOML_AT = re.compile(r"^(.*?)\s*\(at line (\d+), column (\d+)\)\s*$", re.S)


def load_scenario(path: str | PathLike[str]) -> Scenario:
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
        raise ScenarioError([f"{path}: not UTF-8 text (bad byte at offset {err.start})"], str(path)) from None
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
        raise ScenarioError(
            [f"{path}: the file has no tables, only comments (write one with `wmrtrack init`)"], str(path)
        )
    scenario, problems = _parse(_beside(data, path.parent))
    if problems or scenario is None:
        lines = key_lines(text)
        found = sorted(
            ((locate(lines, p.loc), k, p.text) for k, p in enumerate(problems)),
            key=lambda item: (item[0] is None, item[0] or 0, item[1]),
        )
        raise ScenarioError(
            [f"{path}:{n}: {text}" if n else f"{path}: {text}" for n, _, text in found], str(path)
        )
    return scenario


def _beside(data: dict, folder: Path) -> dict:
    """Files a scenario file names (a MuJoCo plant's ``mjcf``, a path
    reference's ``file``) taken relative to its folder."""
    for table, key in (("plant", "mjcf"), ("reference", "file")):
        spec = data.get(table)
        name = spec.get(key) if isinstance(spec, dict) else None
        if isinstance(spec, dict) and isinstance(name, str) and not Path(name).is_absolute():
            data = {**data, table: {**spec, key: str(folder / name)}}
    return data
