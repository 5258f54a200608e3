"""The ``[montecarlo]`` table: samples, seed and the distributions of the varied keys."""

from __future__ import annotations

import functools
import json
from typing import Union, get_args, get_origin

from pydantic import Field, model_validator

from wmrtrack.errors import ScenarioError
from wmrtrack.model.config import Config
from wmrtrack.scenario.scenario import OPTIONAL_TABLES, TABLES, Scenario, register_study_table
from wmrtrack.scenario.validation import model_problems, suggest
from wmrtrack.studies.montecarlo.distributions import Distribution

CORE_TABLES = ("robot", "plant", "initial", "steering", "velocity")
"""Scenario tables whose values become per-robot rows of the batch."""


def variable_tables() -> tuple[str, ...]:
    """Tables a ``[montecarlo.vary]`` key may point into."""
    return CORE_TABLES + tuple(OPTIONAL_TABLES)


def _models(table: str) -> list:
    spec = {**TABLES, **OPTIONAL_TABLES}[table]
    return list(spec.values()) if isinstance(spec, dict) else [spec]


def _strip_optional(ann):
    if get_origin(ann) in (Union, type(int | None)):
        members = [a for a in get_args(ann) if a is not type(None)]
        if len(members) == 1:
            return members[0]
    return ann


@functools.cache
def numeric_kind(model, key: str) -> str | None:
    """'float' or 'int' if ``key`` of ``model`` takes a number, else None."""
    ann = _strip_optional(model.model_fields[key].annotation)
    members = get_args(ann) if get_origin(ann) in (Union, type(int | None)) else (ann,)
    if any(m is float for m in members):
        return "float"
    if any(m is int for m in members):
        return "int"
    return None


def _path_problem(path: str, dist: Distribution) -> str | None:
    """Why ``path`` cannot be varied (None if it can, as far as the table alone tells)."""
    shown = json.dumps(path)
    if path.count(".") != 1 or not all(path.split(".")):
        return f'vary key {shown}: must be "table.key", e.g. "plant.mass_scale"'
    table, key = path.split(".")
    known = {**TABLES, **OPTIONAL_TABLES}
    variable = variable_tables()
    if table not in known:
        close = suggest(table, variable)
        hint = f"; did you mean [{close}]?" if close else f"; vary keys of {_listing(variable)}"
        return f"vary key {shown}: unknown table [{table}]{hint}"
    if table not in variable:
        return (
            f"vary key {shown}: [{table}] is shared by the whole batch and cannot vary "
            f"per sample; vary keys of {_listing(variable)}"
        )
    fields = {k: m for m in _models(table) for k in m.model_fields}
    if key not in fields:
        close = suggest(key, fields)
        hint = f'; did you mean "{table}.{close}"?' if close else ""
        return f"vary key {shown}: unknown key {key!r} in [{table}]{hint}"
    kind = numeric_kind(fields[key], key)
    if kind is None:
        numeric = [k for k, m in fields.items() if numeric_kind(m, k)]
        return (
            f"vary key {shown}: [{table}] {key} is not a number and cannot be varied; "
            f"numeric keys: {', '.join(numeric)}"
        )
    if kind == "int" and (dist.choice is None or any(c != int(c) for c in dist.choice)):
        return (
            f"vary key {shown}: [{table}] {key} is a whole number; "
            "vary it with choice = [...] of whole numbers"
        )
    return None


def _listing(tables) -> str:
    return ", ".join(f"[{t}]" for t in tables)


class MonteCarloSpec(Config):
    """Monte Carlo over drawn parameters (``wmrtrack montecarlo``)."""

    samples: int = Field(default=1000, ge=1, description="number of robots (samples)")
    seed: int = Field(
        default=0, ge=0, description="root seed; sample s draws from SeedSequence(seed).spawn(samples)[s]"
    )
    vary: dict[str, Distribution] = Field(
        default_factory=dict, description='"table.key" = { distribution } for each varied numeric key'
    )

    @model_validator(mode="after")
    def _paths(self):
        problems = [p for p in (_path_problem(k, d) for k, d in self.vary.items()) if p]
        if problems:
            raise ValueError("\n".join(problems))
        return self

    @classmethod
    def of(cls, scenario: Scenario) -> MonteCarloSpec:
        """The scenario's ``[montecarlo]`` table, parsed (defaults where it has none);
        raises :class:`ScenarioError` with one line per problem."""
        value = scenario.extras.get("montecarlo")
        if value is None or isinstance(value, cls):
            return value or cls()
        obj, problems = model_problems("montecarlo", cls, value)
        if problems:
            raise ScenarioError(problems)
        return obj


register_study_table("montecarlo", MonteCarloSpec, MonteCarloSpec.of)
