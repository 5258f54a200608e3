"""Sample scenarios: the scenario with drawn values set, and the checks only it can make.

Monte Carlo, tuning and sweeps share these: :class:`Sampler` builds the
scenario of a sample, :func:`check_vary` checks a ``[montecarlo]`` table
against its scenario, :func:`checked_settings` gives the samples and seed a
Monte Carlo runs with."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from wmrtrack.errors import Problem, ScenarioError
from wmrtrack.model.config import Config
from wmrtrack.scenario.scenario import OPTIONAL_TABLES, Scenario
from wmrtrack.scenario.validation import model_problems
from wmrtrack.studies.montecarlo.spec import CORE_TABLES, MonteCarloSpec, numeric_kind

if TYPE_CHECKING:
    import numpy as np


def _base_data(scenario: Scenario, table: str) -> dict[str, Any]:
    obj = getattr(scenario, table)
    return {} if obj is None else obj.model_dump(exclude_unset=True)


def _model_of(scenario: Scenario, table: str) -> type[Config]:
    return type(getattr(scenario, table)) if table in CORE_TABLES else OPTIONAL_TABLES[table]


def check_vary(scenario: Scenario, spec: MonteCarloSpec) -> None:
    """Check ``spec.vary`` against ``scenario``; raises :class:`ScenarioError`
    listing the problems only the scenario shows: a key its table's type lacks, a
    structure no value repairs, a bounded support that breaks a constraint."""
    problems = []
    for path, dist in spec.vary.items():
        table, key = path.split(".")
        model = _model_of(scenario, table)
        shown = json.dumps(path)
        if key not in model.model_fields:
            kind = getattr(getattr(scenario, table, None), "type", None)
            label = f"[{table}] type {json.dumps(kind)}" if kind else f"[{table}]"
            numeric = [k for k in model.model_fields if numeric_kind(model, k)]
            problems.append(
                Problem(
                    ("montecarlo", "vary", path),
                    f"[montecarlo] vary key {shown}: {label} has no key {key!r}; "
                    f"its numeric keys: {', '.join(numeric)}",
                )
            )
            continue
        base = _base_data(scenario, table)
        lo, hi = dist.support()
        tries = [dist.center()] + [v for v in ((dist.choice or []) + [lo, hi]) if math.isfinite(v)]
        for tried in dict.fromkeys(tries):
            value = int(tried) if numeric_kind(model, key) == "int" else float(tried)
            _, errs = model_problems(table, model, {**base, key: value})
            if errs:
                problems.append(
                    Problem(
                        ("montecarlo", "vary", path),
                        f"[montecarlo] vary key {shown} ({dist.text()}) reaches {value:g}: {errs[0].text}",
                    )
                )
                break
    if problems:
        raise ScenarioError(problems)


def checked_settings(
    scenario: Scenario, samples: int | None = None, seed: int | None = None
) -> tuple[MonteCarloSpec, int, int]:
    """The scenario's ``[montecarlo]`` table, and the samples and seed it runs
    with (``None``: the table's), checked (:func:`check_vary` included).
    Raises :class:`ScenarioError`."""
    spec = MonteCarloSpec.of(scenario)
    samples = spec.samples if samples is None else samples
    seed = spec.seed if seed is None else seed
    if not (isinstance(samples, int) and samples >= 1):
        raise ScenarioError(
            [Problem(("montecarlo", "samples"), f"samples = {samples!r}: must be a whole number >= 1")]
        )
    if not (isinstance(seed, int) and seed >= 0):
        raise ScenarioError(
            [Problem(("montecarlo", "seed"), f"seed = {seed!r}: must be a whole number >= 0")]
        )
    check_vary(scenario, spec)
    return spec, samples, seed


class Sampler:
    """Builds sample scenarios: ``scenario`` with ``keys`` (dotted paths) set to values."""

    def __init__(self, scenario: Scenario, keys: Sequence[str]) -> None:
        self.scenario = scenario
        self.tables: dict[
            str, tuple[type[Config], dict[str, Any], list[tuple[int, str, str | None]]]
        ] = {}  # table -> (model, base data, [(column, key, kind)])
        for q, path in enumerate(keys):
            table, key = path.split(".")
            if table not in self.tables:
                self.tables[table] = (_model_of(scenario, table), _base_data(scenario, table), [])
            model = self.tables[table][0]
            self.tables[table][2].append((q, key, numeric_kind(model, key)))

    def __call__(self, values: Sequence[float] | np.ndarray) -> Scenario:
        core, problems = {}, []
        for table, (model, base, items) in self.tables.items():
            data = dict(base)
            for q, key, kind in items:
                data[key] = int(values[q]) if kind == "int" else float(values[q])
            try:
                obj = model.model_validate(data)
            except ValidationError:
                _, errs = model_problems(table, model, data)
                problems += errs
                continue
            core[table] = obj
        if problems:
            raise ScenarioError(problems)
        return self.scenario.replace(**core) if core else self.scenario


def sample_scenario(
    scenario: Scenario, keys: Sequence[str], values: Sequence[float] | np.ndarray
) -> Scenario:
    """The scenario of one sample: ``scenario`` with ``keys`` (dotted paths) set
    to ``values``.  Raises :class:`ScenarioError` for values a key refuses."""
    return Sampler(scenario, keys)(values)
