"""The ``[tune]`` table: what is tuned, the objective, the constraints, the search.

::

    [tune]
    objective = "rms_pos_after"          # a samples.csv metric, or { rms_pos_after = 1.0, effort = 1e-6 }
    statistic = "p95"                    # over the uncertainty samples: mean, p50, p95, max, min
    method = "cmaes"                     # or "de"
    budget = 500                         # candidates (or { candidates = 500, seconds = 60 })
    samples = 32                         # uncertainty samples per candidate, redrawn each generation
    seed = 0

    [tune.params]
    "steering.gamma" = [0.5, 3.0]
    "velocity.eps1" = { bounds = [0.005, 0.2], log = true }

    [tune.constraints]
    failures = 0                         # share of failed samples allowed
    "p95.peak_torque" = { max = 115 }    # statistic.metric with max and/or min

A tuned key is ``table.key`` of a numeric key of the scenario's steering or
velocity law (the controller's gains); only the listed keys change.

Two defaults follow from the table: with ``failures = 0`` and neither
``failure_bound`` nor ``confirm`` given, the leaders are confirmed on
``ceil(3 / DEFAULT_FAILURE_BOUND)`` = 3000 samples (:attr:`TuneSpec.bound_source`
"default"); with a steering law that divides by cos(theta) (``ailon``, Eq 7),
the search gets the margin ``"min.min_cos_theta" = { min = COS_MARGIN_SCALE x
the reference's smallest |cos(theta_d)| }`` unless the table names
``min.min_cos_theta`` itself or sets ``cos_margin = false``
(:func:`default_cos_margin`).
"""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Any

from pydantic import Field, field_validator, model_validator

from wmrtrack.engine.metrics import MARGIN_NAMES
from wmrtrack.errors import ScenarioError
from wmrtrack.model.config import Config
from wmrtrack.scenario.scenario import TABLES, Scenario, register_study_table
from wmrtrack.scenario.validation import model_problems, suggest
from wmrtrack.studies.montecarlo.columns import METRIC_COLUMNS
from wmrtrack.studies.montecarlo.spec import numeric_kind

if TYPE_CHECKING:
    import numpy as np

TUNE_METRICS = METRIC_COLUMNS + MARGIN_NAMES
"""Metrics an objective or a constraint may name: samples.csv's and the margins
(``min_cos_theta``, the smallest |cos theta| of a run)."""

TUNABLE_TABLES = ("steering", "velocity")
"""Tables whose keys may be tuned: the controller's laws."""

STATISTICS = ("mean", "p50", "p95", "max", "min")
"""Statistics over a candidate's uncertainty samples (p95: the 95th percentile)."""

METHODS = ("cmaes", "de")

DEFAULT_FAILURE_BOUND = 0.001
"""The failure bound the leaders' check aims at when the constraints say ``failures = 0``
and neither ``failure_bound`` nor ``confirm`` is given: 3000 confirmation samples."""

COS_MARGIN_KEY = "min.min_cos_theta"
"""The margin :func:`default_cos_margin` adds to the search."""

COS_MARGIN_LAWS = ("ailon",)
"""Steering laws that divide by cos(theta) (Eq 7), so get the default |cos theta| margin."""

COS_MARGIN_SCALE = 0.15
"""The default margin's share of the reference's smallest |cos(theta_d)| over the run
(0.106 on the paper's reference, whose smallest |cos(theta_d)| is 1/sqrt(2)); docs/tuning.md,
"Margins from failure"."""


def _law_fields(table: str) -> dict:
    """key -> model, over every registered law of ``table``."""
    return {k: m for m in TABLES[table].values() for k in m.model_fields}


def _metric_problem(name, where: str) -> str | None:
    if name in TUNE_METRICS:
        return None
    close = suggest(str(name), TUNE_METRICS)
    hint = f"; did you mean {json.dumps(close)}?" if close else f"; metrics: {', '.join(TUNE_METRICS)}"
    return f"{where} {json.dumps(name)} is not a metric of samples.csv{hint}"


def bound_samples(bound: float) -> int:
    """Confirmation samples for a 95 % bound ``bound`` on the failure rate with no
    failure: the rule of three, n = ceil(3 / bound) (3 / bound rounded to 9
    digits first, so that 3 / 0.003 is 1000, not 1001)."""
    return math.ceil(round(3.0 / bound, 9))


def param_problem(path: str) -> str | None:
    """Why ``path`` cannot be tuned, as far as the table alone tells (None if it can)."""
    shown = json.dumps(path)
    if path.count(".") != 1 or not all(path.split(".")):
        return f'params key {shown}: must be "table.key", e.g. "steering.gamma"'
    table, key = path.split(".")
    if table not in TUNABLE_TABLES:
        close = suggest(table, TUNABLE_TABLES)
        hint = f"; did you mean [{close}]?" if close else ""
        return (
            f"params key {shown}: [{table}] is not a controller table; tune keys of "
            f"[steering] or [velocity]{hint}"
        )
    fields = _law_fields(table)
    if key not in fields:
        close = suggest(key, fields)
        hint = f'; did you mean "{table}.{close}"?' if close else ""
        return f"params key {shown}: unknown key {key!r} in [{table}]{hint}"
    if numeric_kind(fields[key], key) != "float":
        numeric = [k for k, m in fields.items() if numeric_kind(m, k) == "float"]
        return (
            f"params key {shown}: [{table}] {key} is not a real number and cannot be tuned; "
            f"tunable keys: {', '.join(numeric)}"
        )
    return None


class Param(Config):
    """One tuned key: its search interval, searched on a log scale if ``log``."""

    bounds: tuple[float, float] = Field(description="[low, high] of the search [key's unit]")
    log: bool = Field(default=False, description="search log(value) (low > 0 needed)")

    @model_validator(mode="after")
    def _check(self):
        lo, hi = self.bounds
        if not lo < hi:
            raise ValueError(f"bounds = [{lo:g}, {hi:g}]: needs low < high")
        if self.log and not lo > 0:
            raise ValueError(f"bounds = [{lo:g}, {hi:g}] with log = true: needs low > 0")
        return self

    def to_unit(self, value: float) -> float:
        """``value`` mapped to [0, 1] (clipped into the bounds)."""
        lo, hi = self.bounds
        value = min(max(value, lo), hi)
        if self.log:
            return (math.log(value) - math.log(lo)) / (math.log(hi) - math.log(lo))
        return (value - lo) / (hi - lo)

    def from_unit(self, u: float) -> float:
        """The value at ``u`` in [0, 1]."""
        lo, hi = self.bounds
        u = min(max(float(u), 0.0), 1.0)
        if self.log:
            return float(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
        return float(lo + u * (hi - lo))


class Bound(Config):
    """A constraint on one statistic of one metric: ``max`` and/or ``min``."""

    max: float | None = Field(default=None, description="the statistic must be <= max [metric's unit]")
    min: float | None = Field(default=None, description="the statistic must be >= min [metric's unit]")

    @model_validator(mode="after")
    def _one(self):
        if self.max is None and self.min is None:
            raise ValueError("give max = ... and/or min = ...")
        if self.max is not None and self.min is not None and not self.min <= self.max:
            raise ValueError(f"min = {self.min:g} > max = {self.max:g}")
        return self


class Budget(Config):
    """When the search stops: after ``candidates`` evaluated and/or ``seconds``."""

    candidates: int | None = Field(default=None, ge=1, description="candidates evaluated at most")
    seconds: float | None = Field(default=None, gt=0, description="wall time of the search at most [s]")

    @model_validator(mode="after")
    def _one(self):
        if self.candidates is None and self.seconds is None:
            raise ValueError("give candidates = ... and/or seconds = ...")
        return self


class TuneSpec(Config):
    """Gains tuned over the Monte Carlo uncertainty (``wmrtrack tune``)."""

    params: dict[str, Param] = Field(
        description='"table.key" = [low, high] or { bounds = [low, high], log = true } per tuned key'
    )
    objective: str | dict[str, float] = Field(
        default="rms_pos_after",
        description="a metric of samples.csv, or { metric = weight, ... } (weighted sum)",
    )
    statistic: str = Field(default="p95", description="over the samples: mean, p50, p95, max or min")
    constraints: dict[str, float | Bound] = Field(
        default_factory=dict,
        description='failures = share allowed (0: none); "statistic.metric" = { max = ..., min = ... }',
    )
    method: str = Field(default="cmaes", description='"cmaes" (the cma package) or "de" (scipy)')
    budget: int | Budget = Field(
        default=500, description="candidates, or { candidates = ..., seconds = ... }"
    )
    samples: int = Field(
        default=32, ge=1, description="uncertainty samples per candidate, redrawn each generation"
    )
    redraw: bool = Field(
        default=True, description="draw new samples each generation (false: one set for all)"
    )
    seed: int = Field(default=0, ge=0, description="seed of the search and of the tuning samples")
    popsize: int | None = Field(
        default=None, ge=2, description="candidates per generation (default: the method's)"
    )
    sigma: float = Field(
        default=0.2, gt=0, le=1, description="CMA-ES initial step, as a share of each interval"
    )
    corners: int = Field(
        default=0,
        ge=0,
        description="corner samples of the uncertainty box added to each generation (a new subset "
        "each; all, up to 256, for the leaders): none may fail, and max.<metric> constraints hold on them",
    )
    corner_scale: float = Field(
        default=1.0,
        gt=0,
        le=1,
        description="corners at this share of the way from the centre of each key's "
        "support to its ends (1: the ends; mean -/+ 3 std for an untruncated normal)",
    )
    confirm: int = Field(
        default=512,
        ge=0,
        description="samples on which the leading candidates are evaluated again (0: not); "
        f"not given, with failures = 0 and no failure_bound: {bound_samples(DEFAULT_FAILURE_BOUND)} "
        f"(failure_bound {DEFAULT_FAILURE_BOUND:g})",
    )
    failure_bound: float | None = Field(
        default=None,
        gt=0,
        lt=1,
        description="the 95 % upper bound on the failure rate to reach with no "
        "confirmation failure: sets confirm = ceil(3 / failure_bound) (the rule of three); "
        f"default {DEFAULT_FAILURE_BOUND:g} with failures = 0 and no confirm",
    )
    margins: dict[str, Bound] = Field(
        default_factory=dict,
        description='constraints of the search only, "statistic.metric" = { max = ..., min = ... }, e.g. '
        '"min.min_cos_theta" = { min = 0.2 }: candidates near a failure mode lose in the search; the '
        "leaders' check and the held-out comparison use constraints alone",
    )
    cos_margin: bool = Field(
        default=True,
        description="with a steering law that divides by cos theta (ailon, Eq 7), the search's margin "
        f'"min.min_cos_theta" = {{ min = {COS_MARGIN_SCALE:g} x the reference\'s smallest |cos theta_d| '
        "over the run }, "
        "unless margins or constraints name min.min_cos_theta; false: none",
    )
    search_margin: float = Field(
        default=0.0,
        ge=0,
        lt=1,
        description="in the search only, every metric constraint tightened by this "
        "share of its limit (max x (1 - m), min x (1 + m)); confirmation and held-out use the limits",
    )
    leaders: int = Field(
        default=6, ge=1, description="leading candidates evaluated again on the confirm samples"
    )
    holdout: int = Field(default=1000, ge=1, description="fresh samples of the comparison (comparison.md)")
    holdout_seed: int | None = Field(
        default=None,
        ge=0,
        description="seed of the comparison samples (default: drawn from seed, never tuned on)",
    )

    @field_validator("params", mode="before")
    @classmethod
    def _pairs(cls, value):
        if isinstance(value, dict):
            return {k: ({"bounds": v} if isinstance(v, (list, tuple)) else v) for k, v in value.items()}
        return value

    @model_validator(mode="after")
    def _check(self):
        problems: list[str | None] = [p for p in (param_problem(k) for k in self.params) if p]
        if not self.params:
            problems.append('params: give at least one "table.key" = [low, high] to tune')
        if isinstance(self.objective, str):
            problems.append(_metric_problem(self.objective, "objective"))
        else:
            if not self.objective:
                problems.append("objective: give at least one metric = weight")
            problems += [_metric_problem(k, "objective") for k in self.objective]
            problems += [
                f"objective {json.dumps(k)} = {w!r}: weights must be finite numbers >= 0"
                for k, w in self.objective.items()
                if not (math.isfinite(w) and w >= 0)
            ]
        if self.statistic not in STATISTICS:
            problems.append(
                f"statistic = {json.dumps(self.statistic)}: one of {', '.join(map(json.dumps, STATISTICS))}"
            )
        if self.method not in METHODS:
            problems.append(
                f"method = {json.dumps(self.method)}: one of {', '.join(map(json.dumps, METHODS))}"
            )
        if isinstance(self.budget, int) and self.budget < 1:
            problems.append(f"budget = {self.budget}: must be >= 1 candidate")
        for name, c in self.constraints.items():
            problems.append(_constraint_problem(name, c))
        for name, c in self.margins.items():
            problems.append(
                "margins failures: a failure is no margin; set it in [tune.constraints]"
                if name == "failures"
                else _constraint_problem(name, c)
            )
        if self.failure_bound is not None and "confirm" in self.model_fields_set:
            problems.append(
                f"failure_bound = {self.failure_bound:g} sets confirm = "
                f"{bound_samples(self.failure_bound)}; give confirm or failure_bound, not both"
            )
        found = [p for p in problems if p]
        if found:
            raise ValueError("\n".join(found))
        return self

    @property
    def weights(self) -> dict[str, float]:
        """The objective as metric -> weight."""
        return {self.objective: 1.0} if isinstance(self.objective, str) else dict(self.objective)

    @property
    def max_candidates(self) -> int | None:
        return self.budget if isinstance(self.budget, int) else self.budget.candidates

    @property
    def max_seconds(self) -> float | None:
        return None if isinstance(self.budget, int) else self.budget.seconds

    @property
    def bound_source(self) -> str | None:
        """Where the failure bound of the leaders' check comes from: "given" (``failure_bound``),
        "default" (:data:`DEFAULT_FAILURE_BOUND`: ``failures = 0`` and neither ``failure_bound``
        nor ``confirm`` given) or None (``confirm`` samples, no bound aimed at)."""
        if self.failure_bound is not None:
            return "given"
        if self.failures == 0 and "confirm" not in self.model_fields_set:
            return "default"
        return None

    @property
    def target_bound(self) -> float | None:
        """The failure bound the leaders' check aims at (None: none)."""
        source = self.bound_source
        return self.failure_bound if source == "given" else DEFAULT_FAILURE_BOUND if source else None

    @property
    def confirm_samples(self) -> int:
        """Samples of the leaders' check: ceil(3 / :attr:`target_bound`) if there is one, else ``confirm``."""
        bound = self.target_bound
        return self.confirm if bound is None else bound_samples(bound)

    def bounds(self, search: bool = False) -> dict[str, tuple[str, Bound]]:
        """'statistic.metric' -> (statistic, Bound) for the metric constraints (and, with
        ``search``, the margins; a key in both is held to both)."""
        out = {
            k: (k.split(".")[0], c)
            for k, c in self.constraints.items()
            if k != "failures" and isinstance(c, Bound)
        }
        if search:
            for k, c in self.margins.items():
                name = k + " (margin)" if k in out else k
                out[name] = (name.split(".")[0], c)
        return out

    @property
    def failures(self) -> float | None:
        """Share of samples allowed to fail (None: not constrained)."""
        f = self.constraints.get("failures")
        return None if f is None or isinstance(f, Bound) else float(f)

    @classmethod
    def of(cls, scenario: Scenario) -> TuneSpec:
        """The scenario's ``[tune]`` table, parsed; raises :class:`ScenarioError`
        with one line per problem (also for keys the scenario's laws lack)."""
        value = scenario.extras.get("tune")
        if value is None:
            raise ScenarioError(
                [('no [tune] table; add one with [tune.params] "table.key" = [low, high] (docs/tuning.md)')]
            )
        if isinstance(value, cls):
            obj = value
        else:
            obj, problems = model_problems("tune", cls, value)
            if problems:
                raise ScenarioError(problems)
        check_against(scenario, obj)
        return obj


def default_cos_margin(scenario: Scenario, spec: TuneSpec, table: np.ndarray) -> dict[str, Any] | None:
    """The search's default |cos theta| margin, or None: with a steering law of
    :data:`COS_MARGIN_LAWS` (Eq 7 divides by cos theta), ``cos_margin`` on and no
    ``min.min_cos_theta`` in ``margins`` or ``constraints``, the margin
    min.min_cos_theta >= :data:`COS_MARGIN_SCALE` x the smallest |cos(theta_d)| of
    ``table`` (the reference on the run's grid, theta_d its column 2 [rad]); None
    too where that smallest value is 0 (a reference that turns through pi/2)."""
    import numpy as np

    law = getattr(scenario.steering, "type", None)  # every registered law's
    if not spec.cos_margin or law not in COS_MARGIN_LAWS:
        return None
    if COS_MARGIN_KEY in spec.margins or COS_MARGIN_KEY in spec.constraints:
        return None
    smallest = float(np.min(np.abs(np.cos(np.asarray(table)[:, 2]))))
    value = COS_MARGIN_SCALE * smallest
    if not value > 0:
        return None
    return {
        "key": COS_MARGIN_KEY,
        "min": value,
        "scale": COS_MARGIN_SCALE,
        "reference_min_abs_cos_theta_d": smallest,
        "law": law,
    }


def with_margin(spec: TuneSpec, margin: dict[str, Any]) -> TuneSpec:
    """``spec`` with ``margin`` (what :func:`default_cos_margin` returns) among its margins."""
    return spec.model_copy(update={"margins": {**spec.margins, margin["key"]: Bound(min=margin["min"])}})


def _constraint_problem(name: str, c) -> str | None:
    shown = json.dumps(name)
    if name == "failures":
        if isinstance(c, Bound) or not 0 <= c <= 1:
            return f"constraints failures = {c!r}: the share of failed samples allowed, 0 <= failures <= 1"
        return None
    if name.count(".") != 1:
        return (
            f'constraints key {shown}: must be failures or "statistic.metric", '
            'e.g. "p95.peak_torque" = { max = 100 }'
        )
    stat, metric = name.split(".")
    if stat not in STATISTICS:
        return f"constraints key {shown}: statistic {json.dumps(stat)} is not one of {', '.join(STATISTICS)}"
    problem = _metric_problem(metric, f"constraints key {shown}:")
    if problem:
        return problem
    if not isinstance(c, Bound):
        return f"constraints key {shown} = {c!r}: must be a table {{ max = ... }} and/or {{ min = ... }}"
    return None


def check_against(scenario: Scenario, spec: TuneSpec) -> None:
    """Problems only the scenario shows: a tuned key its law lacks, or one also
    varied by [montecarlo.vary].  (A value inside the bounds that a key refuses,
    e.g. gamma = 0, is no error here: such a candidate is penalised.)"""
    from wmrtrack.errors import Problem

    vary = scenario.extras.get("montecarlo") or {}
    vary = vary.get("vary", {}) if isinstance(vary, dict) else getattr(vary, "vary", {})
    problems = []
    for path in spec.params:
        table, key = path.split(".")
        law = getattr(scenario, table)
        if key not in type(law).model_fields:
            numeric = [k for k in type(law).model_fields if numeric_kind(type(law), k) == "float"]
            problems.append(
                Problem(
                    ("tune", "params", path),
                    f"[tune] params key {json.dumps(path)}: [{table}] type "
                    f"{json.dumps(law.type)} has no key {key!r}; its tunable keys: "
                    f"{', '.join(numeric)}",
                )
            )
        elif path in vary:
            problems.append(
                Problem(
                    ("tune", "params", path),
                    f"[tune] params key {json.dumps(path)} is drawn by [montecarlo.vary]; "
                    "a key is tuned or varied, not both",
                )
            )
    if problems:
        raise ScenarioError(problems)


register_study_table("tune", TuneSpec, TuneSpec.of)
