"""The compare spec: labelled laws, references and conditions, validated over the default spec.

A condition's ``plant`` table is a scenario file's ``[plant]``, by ``type``
(:data:`wmrtrack.scenario.tables.PLANTS`): the ideal plant of Eq 3 with its
scales (no ``type``), or a MuJoCo robot
(:class:`~wmrtrack.model.mujoco_spec.MujocoPlant`, whose ``mjcf`` is relative
to the spec file's folder); a condition holds only the effect tables its plant
backend simulates (:attr:`wmrtrack.plants.registry.PlantBackend.effects`: a
MuJoCo condition ``actuator`` alone).  Each condition's rules across
tables (a MuJoCo physics step against ``[simulation]``, ``[robot]
from_plant``) are checked when the spec is read."""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wmrtrack.errors import ScenarioError
from wmrtrack.laws.steering import STEERING_LAWS
from wmrtrack.laws.velocity import VELOCITY_LAWS
from wmrtrack.model.config import knows
from wmrtrack.model.robot import Robot
from wmrtrack.plants.registry import backend_for
from wmrtrack.reference.specs import REFERENCES
from wmrtrack.scenario.check import located
from wmrtrack.scenario.effects import EFFECT_TABLES
from wmrtrack.scenario.scenario import Scenario, _beside, _validate_table
from wmrtrack.scenario.tables import PLANTS, Goal, Initial, PlantSpec, Simulation
from wmrtrack.scenario.validation import (
    Problem,
    model_problems,
    show,
    suggest,
    toml_key,
)

if TYPE_CHECKING:
    from os import PathLike

    from wmrtrack.laws.steering import SteeringLaw
    from wmrtrack.laws.velocity import VelocityLaw
    from wmrtrack.model.config import Config
    from wmrtrack.plants.registry import PlantBackend
    from wmrtrack.reference.specs import ReferenceSpec

DEFAULT_SPEC = Path(__file__).parents[2] / "data" / "compare_default.toml"
_SECTIONS = ("simulation", "robot", "initial", "goal", "steering", "velocity", "reference", "condition")
_SHARED = {"simulation": Simulation, "robot": Robot, "initial": Initial}
_REGISTRIES = {"steering": STEERING_LAWS, "velocity": VELOCITY_LAWS, "reference": REFERENCES}

NO_VELOCITY = "-"
"""The velocity cell of a run on a plant with no velocity law (``[plant] type = "kinematic"``)."""


def _condition_tables() -> dict[str, Any]:
    """A condition's tables: a Config model, or a registry keyed by ``type`` (``plant``)."""
    return {"plant": PLANTS, "initial": Initial, **EFFECT_TABLES}


def plant_backend(cond: Mapping[str, object]) -> PlantBackend:
    """The backend of a condition's plant (:func:`wmrtrack.plants.registry.backend_for`;
    no ``plant`` table: the Eq 3 plant's)."""
    return backend_for(cond.get("plant"))


@dataclass(frozen=True)
class CompareSpec:
    """A validated compare spec; labelled laws, references and conditions in file order."""

    simulation: Simulation
    robot: Robot
    initial: Initial
    steering: dict[str, SteeringLaw]
    velocity: dict[str, VelocityLaw]
    reference: dict[str, ReferenceSpec]
    condition: dict[str, dict[str, Any]] = field(default_factory=lambda: {"nominal": {}})
    """Label -> the condition's tables by name (``plant``, ``initial``, effect tables: each
    the :class:`~wmrtrack.model.config.Config` its :class:`Scenario` field takes)."""
    goal: Goal | None = None
    """The goal checker of every run on a path reference (None: ``[goal]``'s defaults)."""

    def velocities(self, condition: str) -> list[str]:
        """The velocity labels run under ``condition``: every law, or :data:`NO_VELOCITY`
        alone on a plant that moves at the commands (its rows differ by steering law only)."""
        plant = self.condition[condition].get("plant")
        return [NO_VELOCITY] if getattr(type(plant), "moves_at_commands", False) else list(self.velocity)

    @property
    def n_runs(self) -> int:
        per_reference = sum(len(self.velocities(c)) for c in self.condition)
        return len(self.steering) * len(self.reference) * per_reference

    def scenario(self, steering: str, velocity: str, reference: str, condition: str) -> Scenario:
        """The scenario of one run."""
        cond = self.condition[condition]
        return Scenario(
            robot=self.robot,
            plant=cond.get("plant", PlantSpec()),
            reference=self.reference[reference],
            initial=cond.get("initial", self.initial),
            steering=self.steering[steering],
            **({} if velocity == NO_VELOCITY else {"velocity": self.velocity[velocity]}),
            simulation=self.simulation,
            goal=self.goal,
            **{k: v for k, v in cond.items() if k in EFFECT_TABLES},
        )

    def to_dict(self) -> dict[str, Any]:
        """The spec as a nested dict (None values dropped), TOML-ready."""

        def dump(m: Config) -> dict[str, Any]:
            return {k: v for k, v in m.model_dump(mode="json").items() if v is not None}

        out: dict[str, Any] = {k: dump(getattr(self, k)) for k in _SHARED}
        if self.goal is not None:
            out["goal"] = dump(self.goal)
        for k in _REGISTRIES:
            out[k] = {label: dump(m) for label, m in getattr(self, k).items()}
        out["condition"] = {label: {t: dump(m) for t, m in c.items()} for label, c in self.condition.items()}
        return out

    def to_toml(self) -> str:
        import tomli_w

        return tomli_w.dumps(self.to_dict())


def _labelled(section: str, value) -> tuple[dict, list[Problem]]:
    """``{label: table}`` from an array of type names or a table of tables."""
    if isinstance(value, list):
        if not all(isinstance(v, str) for v in value):
            return {}, [
                Problem(
                    (section,),
                    f"{section} = {show(value)}: must be an array of type "
                    f"names or tables [{section}.<label>]",
                )
            ]
        dup = sorted({v for v in value if value.count(v) > 1})
        if dup:
            return {}, [
                Problem((section,), f"{section} = {show(value)}: names {', '.join(dup)} more than once")
            ]
        value = {name: {} for name in value}
    if not isinstance(value, dict):
        return {}, [
            Problem(
                (section,),
                f"{section} = {show(value)}: must be an array of type names or tables [{section}.<label>]",
            )
        ]
    if not value:
        return {}, [Problem((section,), f"[{section}] names nothing; give at least one [{section}.<label>]")]
    bad = [
        Problem(
            (section, k), f"{section}.{toml_key(k)} = {show(v)}: must be a table [{section}.{toml_key(k)}]"
        )
        for k, v in value.items()
        if not isinstance(v, dict)
    ]
    return value, bad


def _parse_registered(section: str, value) -> tuple[dict, list[Problem]]:
    registry = _REGISTRIES[section]
    tables, problems = _labelled(section, value)
    out = {}
    for label, data in tables.items():
        if not isinstance(data, dict):
            continue
        kind = data.get("type", label)
        if not knows(registry, kind):  # an unknown name loads the installed plugins first
            from wmrtrack.plugins import HOW_TO_REGISTER

            valid = ", ".join(f'"{k}"' for k in sorted(registry))
            close = suggest(kind, registry) if isinstance(kind, str) else None
            hint = f'; did you mean "{close}"?' if close else ""
            what = "type" if "type" in data else "type (from the label)"
            problems.append(
                Problem(
                    (section, label, "type"),
                    f"[{section}.{toml_key(label)}] {what} = {show(kind)}: unknown "
                    f"type; one of {valid}{hint}; {HOW_TO_REGISTER}",
                )
            )
            continue
        try:
            obj, errs = model_problems(
                (section, label), registry[kind], {**data, "type": kind}, f'type "{kind}"'
            )
        except (ValueError, TypeError) as err:
            obj, errs = None, [Problem((section,), f"[{section}] {err}")]
        problems.extend(errs)
        if obj is not None:
            out[label] = obj
    return out, problems


def _parse_conditions(value) -> tuple[dict, list[Problem]]:
    tables, problems = _labelled("condition", value)
    known = _condition_tables()
    out = {}
    for label, data in tables.items():
        if not isinstance(data, dict):
            continue
        cond, ok = {}, True
        for name, sub in data.items():
            where = f"[condition.{toml_key(label)}]"
            if name not in known:
                close = suggest(name, known)
                hint = (
                    f"; did you mean {close!r}?"
                    if close
                    else f"; a condition holds {', '.join(f'[{where[1:-1]}.{k}]' for k in known)}"
                )
                problems.append(
                    Problem(("condition", label, name), f"unknown table {name!r} in {where}{hint}")
                )
                ok = False
                continue
            if not isinstance(sub, dict):
                problems.append(
                    Problem(
                        ("condition", label, name), f"{where[1:-1]}.{name} = {show(sub)}: must be a table"
                    )
                )
                ok = False
                continue
            if isinstance(known[name], dict):
                obj, errs = _registered_table(label, name, known[name], sub)
            else:
                obj, errs = model_problems(("condition", label, name), known[name], sub)
            problems.extend(errs)
            if obj is None:
                ok = False
            else:
                cond[name] = obj
        simulated = plant_backend(cond) if ok else None
        if simulated is not None and simulated.effects is not None:
            for name in cond:
                if name in EFFECT_TABLES and name not in simulated.effects:
                    problems.append(
                        Problem(
                            ("condition", label, name),
                            (
                                f"[condition.{toml_key(label)}.{name}]: not simulated on a "
                                f"{simulated.label} plant "
                                f'([condition.{toml_key(label)}.plant] type = "{simulated.name}"); '
                                f"of the effects only {', '.join(f'[{k}]' for k in simulated.effects)} "
                                "applies there"
                            ),
                        )
                    )
                    ok = False
        if ok:
            out[label] = cond
    return out, problems


def _readdressed(label: str, name: str, problems) -> list[Problem]:
    """Problems of a scenario's ``[name]`` table said of ``[condition.<label>.name]``."""
    table = f"[condition.{toml_key(label)}.{name}]"
    return [
        Problem(
            ("condition", label, *p.loc) if p.loc[:1] == (name,) else p.loc,
            p.text.replace(f"[{name}]", table),
        )
        for p in problems
    ]


def _registered_table(label: str, name: str, registry: dict, data: dict):
    """A condition's table picked from ``registry`` by its ``type``, validated as a
    scenario file's ``[name]`` is (:func:`wmrtrack.scenario.scenario._validate_table`:
    the default type, unknown types, keys of another type pointed to it)."""
    obj, problems = _validate_table(name, registry, data)
    return obj, _readdressed(label, name, problems)


def _check_conditions(parts: dict) -> list[Problem]:
    """The rules across tables of each condition's scenario (a MuJoCo plant's
    physics step against ``[simulation]``, ``[robot] from_plant``); they do not
    depend on the laws or the reference."""
    problems = []
    for label, cond in parts["condition"].items():
        try:
            Scenario(
                robot=parts["robot"],
                plant=cond.get("plant", PlantSpec()),
                initial=cond.get("initial", parts["initial"]),
                simulation=parts["simulation"],
            )
        except ScenarioError as err:
            problems += _readdressed(label, "plant", err.issues)
    return problems


def parse_spec(data: dict[str, Any], source: str | None = None, text: str | None = None) -> CompareSpec:
    """Validate a spec dict over the default spec; raise :class:`ScenarioError`
    with one line per problem (``file:line:`` when ``source`` and ``text`` are given)."""
    problems: list[Problem] = []
    if not isinstance(data, dict):
        problems.append(Problem((), "a compare spec must be a table of tables"))
        data = {}
    for key in data:
        if key not in _SECTIONS:
            close = suggest(key, _SECTIONS)
            hint = f"; did you mean {close!r}?" if close else f"; valid: {', '.join(_SECTIONS)}"
            problems.append(Problem((key,), f"unknown section {key!r} in the compare spec{hint}"))
    merged = {**_default_data(), **{k: v for k, v in data.items() if k in _SECTIONS}}
    parts: dict[str, Any] = {}
    for name, model in _SHARED.items():
        value = merged.get(name, {})
        if not isinstance(value, dict):
            problems.append(Problem((name,), f"{name} = {show(value)}: must be a table [{name}]"))
            continue
        obj, errs = model_problems(name, model, value)
        problems.extend(errs)
        parts[name] = obj
    if "goal" in merged:
        value = merged["goal"]
        if isinstance(value, dict):
            parts["goal"], errs = model_problems("goal", Goal, value)
            problems.extend(errs)
        else:
            problems.append(Problem(("goal",), f"goal = {show(value)}: must be a table [goal]"))
    for name in _REGISTRIES:
        parts[name], errs = _parse_registered(name, merged.get(name))
        problems.extend(errs)
    parts["condition"], errs = _parse_conditions(merged.get("condition"))
    problems.extend(errs)
    if not problems:
        problems = _check_conditions(parts)
    if problems:
        _raise(problems, source, text)
    return CompareSpec(**parts)


def _raise(problems, source, text):
    err = ScenarioError(problems)
    raise located(err, source, text) if source else err


_DEFAULT_DATA: dict | None = None


def _default_data() -> dict:
    global _DEFAULT_DATA  # noqa: PLW0603  (read once, on first use)
    if _DEFAULT_DATA is None:
        _DEFAULT_DATA = tomllib.loads(DEFAULT_SPEC.read_text(encoding="utf-8"))
    return _DEFAULT_DATA


def load_spec(path: str | PathLike[str] | None = None) -> CompareSpec:
    """Read and validate a spec file (``None``: the default spec)."""
    if path is None:
        return parse_spec({})
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError([f"{path}: no such file"], str(path)) from None
    except IsADirectoryError:
        raise ScenarioError([f"{path}: is a folder, not a spec file"], str(path)) from None
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError([f"{path}: cannot read: {err}"], str(path)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError([f"{path}: TOML syntax error: {err}"], str(path)) from None
    return parse_spec(_files_beside(data, path.parent.resolve()), str(path), text)


def _files_beside(data: dict, folder: Path) -> dict:
    """The files the spec names (a condition's MuJoCo ``mjcf``, a path
    reference's ``file``) taken relative to the spec file's folder, as a
    scenario file's are."""
    out = dict(data)
    conditions = data.get("condition")
    if isinstance(conditions, dict):
        out["condition"] = {
            label: _beside(cond, folder) if isinstance(cond, dict) else cond
            for label, cond in conditions.items()
        }
    references = data.get("reference")
    if isinstance(references, dict):
        out["reference"] = {
            label: _beside({"reference": ref}, folder)["reference"] if isinstance(ref, dict) else ref
            for label, ref in references.items()
        }
    return out
