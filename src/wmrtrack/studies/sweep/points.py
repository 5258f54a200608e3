"""The scenario of each sweep point: the base scenario with the swept keys set."""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Sequence
from typing import TYPE_CHECKING

from wmrtrack.errors import Problem, ScenarioError
from wmrtrack.scenario.scenario import Scenario, _parse
from wmrtrack.studies.montecarlo.spec import numeric_kind
from wmrtrack.studies.sweep.spec import _model

if TYPE_CHECKING:
    import numpy as np

    from wmrtrack.studies.sweep.spec import SweepSpec

MAX_LISTED = 5
"""Refused points named one by one before the rest are counted."""


def digest(scenario: Scenario) -> str:
    """12 hex digits of SHA-256 over the resolved scenario's TOML."""
    return hashlib.sha256(scenario.to_toml().encode()).hexdigest()[:12]


def value_problems(scenario: Scenario, spec: SweepSpec) -> list[Problem]:
    """Each swept value (a grid's values, a space's bounds) a key's own rules
    refuse, set alone on ``scenario``: one problem per value."""
    base = scenario.to_dict()
    base.pop("sweep", None)
    table_of = "grid" if spec.design == "grid" else "space"
    problems = []
    for path in spec.keys:
        table, key = path.split(".")
        kind = numeric_kind(_model(scenario, table), key)
        tries = spec.grid[path] if spec.design == "grid" else spec.space[path][:2]
        for v in tries:
            data = copy.deepcopy(base)
            data.setdefault(table, {})[key] = int(v) if kind == "int" else float(v)
            _, errs = _parse(data)
            if errs:
                problems.append(
                    Problem(
                        ("sweep", table_of, path),
                        f"[sweep.{table_of}] {json.dumps(path)} reaches {v:g}: {errs[0].text}",
                    )
                )
    return problems


def point_scenarios(scenario: Scenario, keys: Sequence[str], values: np.ndarray) -> list[Scenario]:
    """One scenario per row of ``values``: ``scenario`` without its ``[sweep]``
    table, ``keys[q]`` set to ``values[p, q]``, validated as a scenario file is.
    Raises :class:`ScenarioError` naming the points a key's rules refuse."""
    base = scenario.to_dict()
    base.pop("sweep", None)
    kinds = [numeric_kind(_model(scenario, k.split(".")[0]), k.split(".")[1]) for k in keys]
    out, problems, refused = [], [], 0
    for p, row in enumerate(values):
        data = copy.deepcopy(base)
        for path, kind, v in zip(keys, kinds, row):
            table, key = path.split(".")
            data.setdefault(table, {})[key] = int(v) if kind == "int" else float(v)
        sc, errs = _parse(data)
        if errs:
            refused += 1
            if refused <= MAX_LISTED:
                where = ", ".join(f"{json.dumps(k)} = {v:g}" for k, v in zip(keys, row))
                problems.append(Problem(("sweep",), f"[sweep] point {p} ({where}): {errs[0].text}"))
            continue
        out.append(sc)
    if problems:
        if refused > MAX_LISTED:
            problems.append(
                Problem(
                    ("sweep",),
                    f"[sweep] {refused - MAX_LISTED} more points refused ({refused} of {len(values)})",
                )
            )
        raise ScenarioError(problems)
    return out
