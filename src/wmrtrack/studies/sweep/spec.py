"""The ``[sweep]`` table: the design (grid, random, Latin hypercube) and its keys."""

from __future__ import annotations

import json
import math
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from wmrtrack.compile import pmath
from wmrtrack.errors import Problem, ScenarioError
from wmrtrack.model.config import Config
from wmrtrack.scenario.scenario import OPTIONAL_TABLES, TABLES, Scenario
from wmrtrack.scenario.validation import model_problems, suggest
from wmrtrack.studies.montecarlo.columns import METRIC_COLUMNS, PERCENTILES
from wmrtrack.studies.montecarlo.spec import numeric_kind

MAX_POINTS = 1000
"""Most points a sweep runs without ``--yes`` (``yes=True`` in Python)."""

SWEPT_TABLES = tuple(t for t in (*TABLES, *OPTIONAL_TABLES))
"""Tables a swept key may point into: every scenario table (each point is a whole scenario)."""

STATISTICS = tuple(f"p{p}" for p in PERCENTILES)


def log10(x: float) -> float:
    """log10(x) by the portable math: k for x = 10^k exactly (|k| <= 22, where
    10^k is a double), else log(x) / log(10)."""
    x = float(x)
    for k in range(23):
        if x == float(10**k):
            return float(k)
        if x == 1.0 / 10**k:  # the double nearest 10^-k, as 1e-3 is written
            return float(-k)
    return pmath.log(x) / pmath.log(10.0)


def _number(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def grid_values(path: str, spec: object) -> list[float]:
    """The values of one ``[sweep.grid]`` entry: a list, ``{ linspace = [a, b, n] }``
    or ``{ logspace = [a, b, n] }`` (a and b the end values, not exponents)."""
    shown = json.dumps(path)
    if isinstance(spec, list):
        if not spec:
            raise ValueError(f"{shown} = []: give at least one value")
        bad = [v for v in spec if not _number(v)]
        if bad:
            raise ValueError(f"{shown}: {bad[0]!r} is not a finite number")
        if len(set(spec)) != len(spec):
            raise ValueError(f"{shown}: a value is listed twice")
        return list(spec)
    if isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in ("linspace", "logspace"):
        kind, arg = next(iter(spec.items()))
        if not (
            isinstance(arg, list)
            and len(arg) == 3
            and all(_number(v) for v in arg)
            and isinstance(arg[2], int)
            and arg[2] >= 1
        ):
            raise ValueError(
                f"{shown} = {{ {kind} = {arg!r} }}: must be [start, stop, n] with n a whole number >= 1"
            )
        a, b, n = arg
        if kind == "logspace":
            if a <= 0 or b <= 0:
                raise ValueError(f"{shown} = {{ logspace = {arg!r} }}: the end values must be > 0")
            return [pmath.pow(10.0, float(v)) for v in np.linspace(log10(a), log10(b), n)]
        return [float(v) for v in np.linspace(a, b, n)]
    raise ValueError(
        f"{shown}: must be a list of values, {{ linspace = [a, b, n] }} or {{ logspace = [a, b, n] }}"
    )


def space_range(path: str, spec: object) -> tuple[float, float, bool]:
    """``(low, high, log)`` of one ``[sweep.space]`` entry: ``[low, high]`` or
    ``{ bounds = [low, high], log = true }``."""
    shown = json.dumps(path)
    log = False
    if isinstance(spec, dict):
        unknown = set(spec) - {"bounds", "log"}
        if unknown:
            raise ValueError(
                f"{shown}: unknown key {sorted(unknown)[0]!r}; use bounds = [low, high] and log = true|false"
            )
        if "bounds" not in spec:
            raise ValueError(f"{shown}: bounds = [low, high] is required")
        log = spec.get("log", False)
        if not isinstance(log, bool):
            raise ValueError(f"{shown}: log = {log!r} must be true or false")
        spec = spec["bounds"]
    if not (isinstance(spec, list) and len(spec) == 2 and all(_number(v) for v in spec)):
        raise ValueError(
            f"{shown}: must be [low, high] (two finite numbers) or {{ bounds = [low, high], log = true }}"
        )
    low, high = float(spec[0]), float(spec[1])
    if not low < high:
        raise ValueError(f"{shown} = [{spec[0]:g}, {spec[1]:g}]: low must be < high")
    if log and low <= 0:
        raise ValueError(f"{shown}: log = true needs low > 0, not {low:g}")
    return low, high, log


class SweepSpec(Config):
    """A sweep over whole scenarios (``wmrtrack sweep``)."""

    design: Literal["grid", "random", "lhs"] = Field(
        default="grid",
        description='"grid": every combination of the grid values; "random" or "lhs" (Latin '
        "hypercube): `points` points in the space ranges",
    )
    grid: dict[str, Any] = Field(
        default_factory=dict,
        description='per quoted "table.key": a list of '
        "values, or a linspace or logspace table of start, stop (end values, "
        "not exponents) and count (design grid; docs/sweeps.md)",
    )
    space: dict[str, Any] = Field(
        default_factory=dict,
        description='per quoted "table.key": low and '
        "high, or a table of bounds and log = true (designs random, lhs)",
    )
    points: int | None = Field(default=None, ge=1, description="number of points (design random, lhs)")
    seed: int = Field(default=0, ge=0, description="seed of the random and lhs designs")
    shard_samples: int = Field(
        default=1000, ge=1, description="Monte Carlo samples per shard (a unit of work)"
    )
    metric: str = Field(default="rms_pos_after", description="metric of sweep.png (a samples.csv column)")
    statistic: str = Field(
        default="p95",
        description=f"statistic of sweep.png over each point's samples: {', '.join(STATISTICS)}",
    )

    @field_validator("grid")
    @classmethod
    def _grid(cls, v):
        return {k: grid_values(k, s) for k, s in v.items()}

    @field_validator("space")
    @classmethod
    def _space(cls, v):
        return {k: space_range(k, s) for k, s in v.items()}

    @field_validator("metric")
    @classmethod
    def _metric(cls, v):
        if v not in METRIC_COLUMNS:
            close = suggest(v, METRIC_COLUMNS)
            hint = (
                f"; did you mean {json.dumps(close)}?" if close else f"; one of {', '.join(METRIC_COLUMNS)}"
            )
            raise ValueError(f"metric = {json.dumps(v)}: not a metric of samples.csv{hint}")
        return v

    @field_validator("statistic")
    @classmethod
    def _statistic(cls, v):
        if v not in STATISTICS:
            raise ValueError(f"statistic = {json.dumps(v)}: one of {', '.join(STATISTICS)}")
        return v

    @model_validator(mode="after")
    def _design(self):
        if self.design == "grid":
            if not self.grid:
                raise ValueError('design = "grid" needs a [sweep.grid] table with at least one key')
            if self.space or self.points is not None:
                raise ValueError(
                    'design = "grid" takes [sweep.grid]; [sweep.space] and points belong '
                    'to design = "random" or "lhs"'
                )
        else:
            if not self.space:
                raise ValueError(
                    f'design = "{self.design}" needs a [sweep.space] table with at least one key'
                )
            if self.points is None:
                raise ValueError(f'design = "{self.design}" needs points = N')
            if self.grid:
                raise ValueError(
                    f'design = "{self.design}" takes [sweep.space]; [sweep.grid] belongs to design = "grid"'
                )
        return self

    def resolved(self) -> dict[str, Any]:
        """The table with every grid entry as its list of values and every space
        entry as ``{ bounds, log }``: what the resolved scenario.toml holds (TOML
        writes it back in the same key order, which fixes the points' order)."""
        out = self.model_dump(exclude={"grid", "space", "points"})
        if self.design == "grid":
            out["grid"] = {k: list(v) for k, v in self.grid.items()}
        else:
            out["points"] = self.points
            out["space"] = {k: {"bounds": [lo, hi], "log": log} for k, (lo, hi, log) in self.space.items()}
        return out

    @property
    def keys(self) -> tuple[str, ...]:
        """The swept keys, in the table's order."""
        return tuple(self.grid or self.space)

    @property
    def n_points(self) -> int:
        if self.design == "grid":
            return math.prod(len(v) for v in self.grid.values())
        assert self.points is not None  # required by the random and lhs designs (validated)
        return int(self.points)

    @classmethod
    def of(cls, scenario: Scenario) -> SweepSpec:
        """The scenario's ``[sweep]`` table, parsed and checked against the scenario;
        raises :class:`ScenarioError` with one line per problem."""
        value = scenario.extras.get("sweep")
        if value is None:
            raise ScenarioError(
                [
                    Problem(
                        ("sweep",),
                        "no [sweep] table; add one with design and [sweep.grid] keys (docs/sweeps.md)",
                    )
                ]
            )
        if isinstance(value, cls):
            return value
        obj, problems = model_problems("sweep", cls, value)
        if problems:
            raise ScenarioError(
                [
                    Problem(p.loc, p.text if p.text.startswith("[sweep]") else f"[sweep] {p.text}")
                    for p in problems
                ]
            )
        problems = [
            Problem(("sweep", "grid" if obj.grid else "space", k), f"[sweep] {text}")
            for k in obj.keys
            if (text := key_problem(scenario, k, obj))
        ]
        if problems:
            raise ScenarioError(problems)
        return obj


def _model(scenario: Scenario, table: str):
    obj = getattr(scenario, table)
    return type(obj) if obj is not None else OPTIONAL_TABLES[table]


def key_problem(scenario: Scenario, path: str, spec: SweepSpec) -> str | None:
    """Why ``path`` cannot be swept in ``scenario`` (None if it can)."""
    shown = json.dumps(path)
    if path.count(".") != 1 or not all(path.split(".")):
        return f'key {shown}: must be "table.key", e.g. "velocity.eps1"'
    table, key = path.split(".")
    if table not in SWEPT_TABLES:
        close = suggest(table, SWEPT_TABLES)
        hint = f"; did you mean [{close}]?" if close else f"; tables: {', '.join(SWEPT_TABLES)}"
        return f"key {shown}: unknown table [{table}]{hint}"
    model = _model(scenario, table)
    if key not in model.model_fields:
        close = suggest(key, model.model_fields)
        numeric = [k for k in model.model_fields if numeric_kind(model, k)]
        hint = f'; did you mean "{table}.{close}"?' if close else f"; its numeric keys: {', '.join(numeric)}"
        return f"key {shown}: [{table}] has no key {key!r}{hint}"
    kind = numeric_kind(model, key)
    if kind is None:
        return f"key {shown}: [{table}] {key} is not a number and cannot be swept"
    if kind == "int":
        values = spec.grid.get(path)
        if values is None or any(v != int(v) for v in values):
            return (
                f"key {shown}: [{table}] {key} is a whole number; sweep it with a grid list of whole numbers"
            )
    vary = scenario.extras.get("montecarlo", {})
    vary = vary.get("vary", {}) if isinstance(vary, dict) else getattr(vary, "vary", {})
    if path in vary:
        return f"key {shown} is also varied by [montecarlo.vary]; a key is swept or varied, not both"
    return None
