"""Monte Carlo robustness: one batch of robots whose parameters are drawn at random.

The ``[montecarlo]`` table of a scenario::

    [montecarlo]
    samples = 10000
    seed = 7

    [montecarlo.vary]
    "plant.mass_scale" = { uniform = [0.9, 1.1] }
    "initial.x" = { normal = [3.0, 0.2], truncate = [2.5, 3.5] }
    "velocity.k1" = { choice = [1.8, 1.949, 2.1] }

Each key of ``[montecarlo.vary]`` is a dotted path ``table.key`` to a numeric
key of a per-robot table (:func:`variable_tables`: the robot, the plant, the
initial state, the steering and velocity laws and the effect tables); its
value is one distribution.  Sample ``s`` draws one uniform number per varied
key, in the order of the keys, from its own generator
``numpy.random.default_rng(SeedSequence(seed).spawn(samples)[s])`` (the
child seed ``SeedSequence(seed, spawn_key=(s,))``, written ``seed:s`` in
``samples.csv``), and maps it through the inverse distribution function, so a
sample's values do not depend on the batch, its slicing or the thread count.

All samples run as one :func:`wmrtrack.engine.run.run_batch` batch (in blocks, for
the progress line and memory): per-robot rows of the parameter tables, the
switching gains chosen by the rule (Eq 21-22) resolved from each robot's own
initial state, metrics accumulated while running, the position and velocity
errors kept on a decimated grid for the percentile bands, and full time
series for :data:`TRACED` samples only.  A sample whose drawn values break a
key's constraint (a normal draw of a mass below zero) is not run and is
marked ``invalid``; one that diverges or meets the steering singularity is
marked with its status and message, and the others finish.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Union, get_args, get_origin

import numpy as np
from pydantic import Field, ValidationError, model_serializer, model_validator

from wmrtrack import __version__
from wmrtrack.errors import ScenarioError
from wmrtrack.model.config import Config
from wmrtrack.scenario.scenario import EXTRA_TABLES, OPTIONAL_TABLES, TABLES, Scenario
from wmrtrack.scenario.validation import model_problems, suggest

CORE_TABLES = ("robot", "plant", "initial", "steering", "velocity")
"""Scenario tables whose values become per-robot rows of the batch."""


PERCENTILES = (5, 50, 95, 99)
"""Percentiles reported in ``summary.json``."""


FINAL_COLUMNS = ("e1", "e2", "e3", "v_e", "omega_e")
"""Errors at t_final [m, m, rad, m/s, rad/s]."""


METRIC_COLUMNS = FINAL_COLUMNS + (
    "rms_pos_after", "max_pos_after", "settling_time", "peak_tau_l", "peak_tau_r", "effort")
"""Per-sample results in ``samples.csv`` (see :data:`wmrtrack.metrics.METRIC_NAMES`)."""


OUTPUT_FILES = ("samples.csv", "summary.json", "scenario.toml", "bands.png", "hist.png",
                "sensitivity.png")


TRACED = 3
"""Samples (the first valid ones) whose full time series is kept."""


TRACE_POINTS = 3000
"""About this many points in a kept time series."""


BAND_POINTS = 300
"""Most points of the percentile-band time grid."""


BAND_BYTES = 128e6
"""Memory for the band values of all samples (float32) [bytes]; fewer points beyond."""


BLOCK = 4096
"""Samples per engine call."""


STATUS = {0: "ok", 1: "diverged", 2: "singular"}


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


@functools.lru_cache(maxsize=None)
def numeric_kind(model, key: str) -> str | None:
    """'float' or 'int' if ``key`` of ``model`` takes a number, else None."""
    ann = _strip_optional(model.model_fields[key].annotation)
    members = get_args(ann) if get_origin(ann) in (Union, type(int | None)) else (ann,)
    if any(m is float for m in members):
        return "float"
    if any(m is int for m in members):
        return "int"
    return None


_TINY = 2.0 ** -54  # half the spacing of numpy's uniform doubles: u + _TINY is in (0, 1)


class Distribution(Config):
    """One distribution: exactly one of ``uniform``, ``normal`` (optionally
    ``truncate``d) or ``choice``; drawn by the inverse distribution function."""

    uniform: tuple[float, float] | None = Field(
        None, description="[lo, hi]: uniform on lo <= value < hi [key's unit]")
    normal: tuple[float, float] | None = Field(
        None, description="[mean, std]: Gaussian, std >= 0 [key's unit]")
    truncate: tuple[float, float] | None = Field(
        None, description="[lo, hi]: keep the normal inside lo <= value <= hi (inverse "
        "CDF on the interval, not rejection) [key's unit]")
    choice: list[float] | None = Field(
        None, min_length=1, description="values, each drawn with equal probability [key's unit]")

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("uniform", "normal", "choice") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of uniform = [lo, hi], normal = [mean, std] "
                             "or choice = [...]" + (f" (got {' and '.join(given)})" if given else ""))
        if self.uniform is not None and not self.uniform[0] <= self.uniform[1]:
            raise ValueError(f"uniform = [{self.uniform[0]:g}, {self.uniform[1]:g}]: needs lo <= hi")
        if self.truncate is not None and self.normal is None:
            raise ValueError("truncate applies to normal only")
        if self.normal is not None:
            mean, std = self.normal
            if not std >= 0:
                raise ValueError(f"normal = [{mean:g}, {std:g}]: needs std >= 0")
            if self.truncate is not None:
                lo, hi = self.truncate
                if not lo <= hi:
                    raise ValueError(f"truncate = [{lo:g}, {hi:g}]: needs lo <= hi")
                if std == 0 and not lo <= mean <= hi:
                    raise ValueError(f"truncate = [{lo:g}, {hi:g}] does not hold the mean {mean:g} "
                                     "of a normal with std = 0")
                if std > 0 and self._mass() <= 0:
                    raise ValueError(f"truncate = [{lo:g}, {hi:g}] holds no probability of "
                                     f"normal = [{mean:g}, {std:g}]")
        return self

    @model_serializer(mode="wrap")
    def _given_only(self, handler):
        """Dump only the keys given (TOML has no null)."""
        return {k: v for k, v in handler(self).items() if v is not None}

    def _bounds(self):
        """Standardised truncation bounds, reflected so that a < b <= 0 is never
        needed: returns (a, b, flip) with the interval in the lower tail if flip."""
        mean, std = self.normal
        a, b = (self.truncate[0] - mean) / std, (self.truncate[1] - mean) / std
        if a > 0:  # upper tail: reflect, where ndtr is accurate
            return -b, -a, True
        return a, b, False

    def _mass(self) -> float:
        from scipy.special import ndtr

        a, b, _ = self._bounds()
        return float(ndtr(b) - ndtr(a))

    def support(self) -> tuple[float, float]:
        """(lo, hi) of the values drawn (infinite for an untruncated normal)."""
        if self.uniform is not None:
            return self.uniform
        if self.choice is not None:
            return min(self.choice), max(self.choice)
        mean, std = self.normal
        if self.truncate is not None:
            return self.truncate
        return (mean, mean) if std == 0 else (-math.inf, math.inf)

    def center(self) -> float:
        """A typical value: the middle of the support, or the mean."""
        if self.choice is not None:
            return self.choice[0]
        if self.normal is not None and self.truncate is None:
            return self.normal[0]
        lo, hi = self.support()
        if self.normal is not None:
            return min(max(self.normal[0], lo), hi)
        return 0.5 * (lo + hi)

    def ppf(self, u) -> np.ndarray:
        """Values at uniform numbers ``u`` in [0, 1) (numpy's doubles, multiples of 2^-53)."""
        u = np.asarray(u, dtype=np.float64)
        if self.uniform is not None:
            lo, hi = self.uniform
            return lo + (hi - lo) * u
        if self.choice is not None:
            values = np.asarray(self.choice, dtype=np.float64)
            k = np.minimum((u * len(values)).astype(np.int64), len(values) - 1)
            return values[k]
        from scipy.special import ndtr, ndtri

        mean, std = self.normal
        p = u + _TINY  # in (0, 1)
        if std == 0:
            return np.full_like(u, mean)
        if self.truncate is None:
            return mean + std * ndtri(p)
        a, b, flip = self._bounds()
        fa, fb = ndtr(a), ndtr(b)
        z = ndtri(fa + p * (fb - fa))
        z = -z if flip else z
        return np.clip(mean + std * z, *self.truncate)

    def text(self) -> str:
        """The distribution as written in TOML."""
        if self.uniform is not None:
            return f"uniform = [{self.uniform[0]:g}, {self.uniform[1]:g}]"
        if self.choice is not None:
            return "choice = [" + ", ".join(f"{c:g}" for c in self.choice) + "]"
        out = f"normal = [{self.normal[0]:g}, {self.normal[1]:g}]"
        if self.truncate is not None:
            out += f", truncate = [{self.truncate[0]:g}, {self.truncate[1]:g}]"
        return out


def _path_problem(path: str, dist: Distribution) -> str | None:
    """Why ``path`` cannot be varied (None if it can, as far as the table alone tells)."""
    shown = json.dumps(path)
    if path.count(".") != 1 or not all(path.split(".")):
        return f"vary key {shown}: must be \"table.key\", e.g. \"plant.mass_scale\""
    table, key = path.split(".")
    known = {**TABLES, **OPTIONAL_TABLES}
    variable = variable_tables()
    if table not in known:
        close = suggest(table, variable)
        hint = f"; did you mean [{close}]?" if close else f"; vary keys of {_listing(variable)}"
        return f"vary key {shown}: unknown table [{table}]{hint}"
    if table not in variable:
        return (f"vary key {shown}: [{table}] is shared by the whole batch and cannot vary "
                f"per sample; vary keys of {_listing(variable)}")
    fields = {k: m for m in _models(table) for k in m.model_fields}
    if key not in fields:
        close = suggest(key, fields)
        hint = f"; did you mean \"{table}.{close}\"?" if close else ""
        return f"vary key {shown}: unknown key {key!r} in [{table}]{hint}"
    kind = numeric_kind(fields[key], key)
    if kind is None:
        numeric = [k for k, m in fields.items() if numeric_kind(m, k)]
        return (f"vary key {shown}: [{table}] {key} is not a number and cannot be varied; "
                f"numeric keys: {', '.join(numeric)}")
    if kind == "int" and (dist.choice is None or any(c != int(c) for c in dist.choice)):
        return f"vary key {shown}: [{table}] {key} is a whole number; vary it with choice = [...] of whole numbers"
    return None


def _listing(tables) -> str:
    return ", ".join(f"[{t}]" for t in tables)


class MonteCarloSpec(Config):
    """Monte Carlo over drawn parameters (``wmrtrack montecarlo``)."""

    samples: int = Field(1000, ge=1, description="number of robots (samples)")
    seed: int = Field(0, ge=0, description="root seed; sample s draws from SeedSequence(seed).spawn(samples)[s]")
    vary: dict[str, Distribution] = Field(
        default_factory=dict, description='"table.key" = { distribution } for each varied numeric key')

    @model_validator(mode="after")
    def _paths(self):
        problems = [p for p in (_path_problem(k, d) for k, d in self.vary.items()) if p]
        if problems:
            raise ValueError("\n".join(problems))
        return self


    @classmethod
    def of(cls, scenario: Scenario) -> "MonteCarloSpec":
        """The scenario's ``[montecarlo]`` table, parsed (defaults where it has none);
        raises :class:`ScenarioError` with one line per problem."""
        value = scenario.extras.get("montecarlo")
        if value is None or isinstance(value, cls):
            return value or cls()
        obj, problems = model_problems("montecarlo", cls, value)
        if problems:
            raise ScenarioError([p.text for p in problems])
        return obj


EXTRA_TABLES["montecarlo"] = MonteCarloSpec


def child_seed(seed: int, s: int) -> str:
    """How ``samples.csv`` writes sample ``s``'s seed: ``SeedSequence(seed, spawn_key=(s,))``."""
    return f"{seed}:{s}"


def draw_values(spec: MonteCarloSpec, samples: int | None = None, seed: int | None = None) -> np.ndarray:
    """The drawn values, (samples, len(spec.vary)), column q for the q-th key."""
    samples = spec.samples if samples is None else samples
    seed = spec.seed if seed is None else seed
    keys = list(spec.vary)
    U = np.empty((samples, len(keys)))
    for s, child in enumerate(np.random.SeedSequence(seed).spawn(samples)):
        U[s] = np.random.default_rng(child).random(len(keys))
    out = np.empty_like(U)
    for q, key in enumerate(keys):
        out[:, q] = spec.vary[key].ppf(U[:, q])
    return out


def _base_data(scenario: Scenario, table: str) -> dict:
    obj = getattr(scenario, table)
    return {} if obj is None else obj.model_dump(exclude_unset=True)


def _model_of(scenario: Scenario, table: str):
    return type(getattr(scenario, table)) if table in CORE_TABLES else OPTIONAL_TABLES[table]


def _check_against(scenario: Scenario, spec: MonteCarloSpec) -> None:
    """Problems only the scenario shows: a key its table's type lacks, a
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
            problems.append(f"[montecarlo] vary key {shown}: {label} has no key {key!r}; "
                            f"its numeric keys: {', '.join(numeric)}")
            continue
        base = _base_data(scenario, table)
        lo, hi = dist.support()
        tries = [dist.center()] + [v for v in ((dist.choice or []) + [lo, hi]) if math.isfinite(v)]
        for value in dict.fromkeys(tries):
            value = int(value) if numeric_kind(model, key) == "int" else float(value)
            _, errs = model_problems(table, model, {**base, key: value})
            if errs:
                problems.append(f"[montecarlo] vary key {shown} ({dist.text()}) reaches "
                                f"{value:g}: {errs[0].text}")
                break
    if problems:
        raise ScenarioError(problems)


class _Sampler:
    """Builds sample scenarios: ``scenario`` with ``keys`` (dotted paths) set to values."""

    def __init__(self, scenario: Scenario, keys):
        self.scenario = scenario
        self.tables: dict[str, tuple] = {}  # table -> (model, base data, [(column, key, kind)])
        for q, path in enumerate(keys):
            table, key = path.split(".")
            if table not in self.tables:
                self.tables[table] = (_model_of(scenario, table), _base_data(scenario, table), [])
            model = self.tables[table][0]
            self.tables[table][2].append((q, key, numeric_kind(model, key)))

    def __call__(self, values) -> Scenario:
        core, problems = {}, []
        for table, (model, base, items) in self.tables.items():
            data = dict(base)
            for q, key, kind in items:
                data[key] = int(values[q]) if kind == "int" else float(values[q])
            try:
                obj = model.model_validate(data)
            except ValidationError:
                _, errs = model_problems(table, model, data)
                problems += [e.text for e in errs]
                continue
            core[table] = obj
        if problems:
            raise ScenarioError(problems)
        return self.scenario.replace(**core) if core else self.scenario


def sample_scenario(scenario: Scenario, keys, values) -> Scenario:
    """The scenario of one sample: ``scenario`` with ``keys`` (dotted paths) set
    to ``values``.  Raises :class:`ScenarioError` for values a key refuses."""
    return _Sampler(scenario, keys)(values)


@dataclass
class MonteCarloResult:
    """Everything ``wmrtrack montecarlo`` writes.

    ``values[s, q]`` is sample s's value of ``keys[q]``; ``status[s]`` is
    "ok", "diverged", "singular" or "invalid" (not run); ``results[name][s]``
    for each of :data:`METRIC_COLUMNS` (NaN unless ok); ``band[s, r, c]`` the
    ``sim.BAND`` errors (position error [m], v_e [m/s], omega_e [rad/s]) at
    ``t_band[r]`` (float32, NaN unless ok); ``traces[s]`` the full
    ``sim.CHANNELS`` time series of the few kept samples.
    """

    scenario: Scenario
    samples: int
    seed: int
    keys: tuple[str, ...]
    distributions: dict
    values: np.ndarray
    status: list[str]
    messages: list[str]
    results: dict[str, np.ndarray]
    t_band: np.ndarray
    band: np.ndarray
    traces: dict[int, np.ndarray] = field(default_factory=dict)
    seconds: float = 0.0
    engine_seconds: float = 0.0
    version: str = __version__

    @property
    def ok(self) -> np.ndarray:
        return np.array([s == "ok" for s in self.status])

    def failures(self) -> dict[str, int]:
        """Samples per status other than "ok"."""
        out: dict[str, int] = {}
        for s in self.status:
            if s != "ok":
                out[s] = out.get(s, 0) + 1
        return out

    def percentiles(self) -> dict[str, dict[str, float | None]]:
        """:data:`PERCENTILES` of each metric over the ok samples (NaN values, such
        as an unsettled settling time, left out; None where nothing is left)."""
        ok = self.ok
        out = {}
        for name in METRIC_COLUMNS:
            x = self.results[name][ok]
            x = x[np.isfinite(x)]
            out[name] = {f"p{p}": (float(np.percentile(x, p)) if x.size else None) for p in PERCENTILES}
        return out

    def summary(self) -> dict:
        """What ``summary.json`` holds."""
        return {
            "count": self.samples,
            "ok": int(self.ok.sum()),
            "failures": self.failures(),
            "seed": self.seed,
            "vary": {k: self.distributions[k] for k in self.keys},
            "percentiles": self.percentiles(),
            "version": self.version,
        }

    def rows(self):
        """``samples.csv`` rows (dicts), one per sample."""
        for s in range(self.samples):
            row = {"sample": s, "child_seed": child_seed(self.seed, s)}
            row.update({k: float(self.values[s, q]) for q, k in enumerate(self.keys)})
            row["status"] = self.status[s]
            row["message"] = self.messages[s]
            ok = self.status[s] == "ok"
            row.update({m: (float(self.results[m][s]) if ok else "") for m in METRIC_COLUMNS})
            yield row

    def to_csv(self, path) -> Path:
        """samples.csv: sample, child_seed, the varied keys, status, message, :data:`METRIC_COLUMNS`."""
        path = Path(path)
        columns = ["sample", "child_seed", *self.keys, "status", "message", *METRIC_COLUMNS]
        with path.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=columns)
            w.writeheader()
            for row in self.rows():
                w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
        return path

    def save(self, folder, figures: bool = True) -> Path:
        """Write :data:`OUTPUT_FILES` into ``folder``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.to_csv(folder / "samples.csv")
        (folder / "summary.json").write_text(json.dumps(self.summary(), indent=2) + "\n")
        (folder / "scenario.toml").write_text(self.scenario.to_toml())
        if figures:
            self.plot(folder)
        return folder

    def plot(self, folder) -> list[Path]:
        """bands.png, hist.png and sensitivity.png into ``folder``."""
        return _figures(self, Path(folder))


def monte_carlo(scenario: Scenario, samples: int | None = None, seed: int | None = None, *,
                threads: int | None = None, chunk: int = 64, pieces: int | None = None,
                progress=None, block: int = BLOCK) -> MonteCarloResult:
    """Run the Monte Carlo of ``scenario``'s ``[montecarlo]`` table.

    ``samples`` and ``seed`` override the table's; ``threads``, ``chunk`` and
    ``pieces`` go to :func:`wmrtrack.engine.run.run_batch` (they change the speed,
    never the numbers); ``progress(done, total)`` counts finished samples.
    Raises :class:`ScenarioError` for a table that does not fit the scenario.
    """
    from wmrtrack.engine.batch import Batch
    from wmrtrack.engine.channels import CHANNELS
    from wmrtrack.engine.metrics import summarize
    from wmrtrack.engine.run import run_batch
    from wmrtrack.reference.table import reference_table

    start = time.perf_counter()
    spec = MonteCarloSpec.of(scenario)
    samples = spec.samples if samples is None else samples
    seed = spec.seed if seed is None else seed
    if not (isinstance(samples, int) and samples >= 1):
        raise ScenarioError([f"samples = {samples!r}: must be a whole number >= 1"])
    if not (isinstance(seed, int) and seed >= 0):
        raise ScenarioError([f"seed = {seed!r}: must be a whole number >= 0"])
    _check_against(scenario, spec)
    keys = tuple(spec.vary)
    sim = scenario.simulation
    with np.errstate(all="ignore"):
        table = reference_table(scenario.reference.build(), sim.n_steps, sim.dt)
    values = draw_values(spec, samples, seed)

    # sample scenarios and their batch rows; samples refused by a key are not run
    sampler = _Sampler(scenario, keys)
    center = sampler([spec.vary[k].center() for k in keys])
    status = ["ok"] * samples
    messages = ["completed"] * samples

    def refuse(s, err):
        status[s] = "singular" if any("singular" in p for p in err.problems) else "invalid"
        messages[s] = "; ".join(err.problems)

    drawn: list[int] = []
    scenarios = []
    for s in range(samples):
        try:
            scenarios.append(sampler(values[s]) if keys else center)
        except ScenarioError as err:
            refuse(s, err)
            continue
        drawn.append(s)
    batch, errors = Batch.build(scenarios, streams=drawn, ref=table) if drawn else (None, {})
    for n, err in errors.items():
        refuse(drawn[n], err)
    valid = [s for n, s in enumerate(drawn) if n not in errors]

    n_steps = sim.n_steps
    band_points = int(max(2, min(BAND_POINTS, BAND_BYTES / (12.0 * max(1, len(valid))))))
    band_every = max(1, math.ceil(n_steps / band_points))
    n_band = math.ceil(n_steps / band_every) + 1
    t_band = np.append(np.arange(0, n_steps, band_every), n_steps) * sim.dt
    band = np.full((samples, n_band, 3), np.nan, dtype=np.float32)
    results = {m: np.full(samples, np.nan) for m in METRIC_COLUMNS}
    traces: dict[int, np.ndarray] = {}
    trace_every = max(sim.record_every, math.ceil(n_steps / TRACE_POINTS))
    kept = set(valid[:TRACED])
    fin_ix = [CHANNELS.index(c) for c in FINAL_COLUMNS]
    threads = threads or os.cpu_count() or 1
    kernel = batch.kernel() if valid else None
    engine = 0.0
    done = samples - len(valid)
    if progress:
        progress(done, samples)
    for b0 in range(0, len(valid), block):
        idx = valid[b0:b0 + block]
        traced = [k for k, s in enumerate(idx) if s in kept]
        offset = done
        t0 = time.perf_counter()
        out = run_batch(batch[b0:b0 + len(idx)], kernel=kernel, traced=traced, trace_every=trace_every,
                        band_every=band_every, chunk=chunk, threads=threads,
                        pieces=pieces or max(threads, 8),
                        progress=(lambda d, n: progress(offset + d, samples)) if progress else None)
        engine += time.perf_counter() - t0
        done += len(idx)
        met = summarize(out.metrics, out.time.t_final, out.time.dt)
        for k, s in enumerate(idx):
            st = STATUS[int(out.status[k])]
            status[s], messages[s] = st, out.messages[k]
            if st != "ok":
                continue
            for name, q in zip(FINAL_COLUMNS, fin_ix):
                results[name][s] = out.final[k, q]
            for name in METRIC_COLUMNS[len(FINAL_COLUMNS):]:
                results[name][s] = met[name][k]
            band[s] = out.band[k]
        for slot, k in enumerate(traced):
            traces[idx[k]] = out.trace[slot]
    return MonteCarloResult(
        scenario=scenario, samples=samples, seed=seed, keys=keys,
        distributions={k: spec.vary[k].text() for k in keys}, values=values, status=status,
        messages=messages, results=results, t_band=t_band, band=band, traces=traces,
        seconds=time.perf_counter() - start, engine_seconds=engine)


_BAND_LABELS = ("position error |(e1, e2)| [m]", "v - v_c [m/s]", "omega - omega_c [rad/s]")


_SENSITIVITY = ("rms_pos_after", "max_pos_after", "settling_time", "peak_tau_l", "peak_tau_r", "effort")


_MAX_SCATTER = 2000


_SYMLOG_LINEAR = 1e-4  # velocity errors below this [m/s, rad/s] are drawn on a linear scale


_MAX_KEYS_SHOWN = 8


def _figures(result: MonteCarloResult, folder: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wmrtrack.engine.channels import CHANNELS

    def save(fig, name):
        path = folder / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path

    ok = result.ok
    n_ok = int(ok.sum())
    out = []
    # percentile bands of the errors against t
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    band = result.band[ok].astype(np.float64)
    t = result.t_band
    first_trace = next(iter(result.traces), None)

    def trace_values(tr, c):
        if c == 0:
            return np.hypot(tr[:, CHANNELS.index("e1")], tr[:, CHANNELS.index("e2")])
        return tr[:, CHANNELS.index(("v_e", "omega_e")[c - 1])]

    for c, (ax, label) in enumerate(zip(axes, _BAND_LABELS)):
        if n_ok:
            q = np.percentile(band[:, :, c], [1, 5, 25, 50, 75, 95, 99], axis=0)
            ax.fill_between(t, q[0], q[6], color="tab:blue", alpha=0.12, lw=0, label="1-99 %")
            ax.fill_between(t, q[1], q[5], color="tab:blue", alpha=0.25, lw=0, label="5-95 %")
            ax.fill_between(t, q[2], q[4], color="tab:blue", alpha=0.45, lw=0, label="25-75 %")
            ax.plot(t, q[3], color="tab:blue", lw=1.4, label="median")
        for s, tr in result.traces.items():
            ax.plot(tr[:, 0], trace_values(tr, c), color="0.3", lw=0.6, alpha=0.7,
                    label="kept samples" if s == first_trace else None)
        if c == 0:
            ax.set_yscale("log")
            ax.legend(loc="upper right", fontsize=7, ncol=3)
        else:  # linear near zero, so that the steady-state spread shows beside the transient
            ax.set_yscale("symlog", linthresh=_SYMLOG_LINEAR)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_title(f"Monte Carlo: {n_ok} of {result.samples} samples ok, percentile bands")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    out.append(save(fig, "bands.png"))

    # distributions of the final errors (and of the RMS error after settling)
    names = FINAL_COLUMNS + ("rms_pos_after",)
    fig, axes = plt.subplots(2, 3, figsize=(11, 6))
    for ax, name in zip(axes.ravel(), names):
        x = result.results[name][ok]
        x = x[np.isfinite(x)]
        if x.size:
            ax.hist(x, bins=min(60, max(10, int(np.sqrt(x.size)))), color="tab:blue", alpha=0.8)
        ax.set_title(name + (" at t_final" if name in FINAL_COLUMNS else ""), fontsize=9)
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 3))
    fig.suptitle(f"Distributions over {n_ok} ok samples")
    fig.tight_layout()
    out.append(save(fig, "hist.png"))

    # each metric against each varied quantity
    keys = result.keys[:_MAX_KEYS_SHOWN]
    if not keys:
        fig, ax = plt.subplots(figsize=(6, 2))
        ax.axis("off")
        ax.text(0.5, 0.5, "nothing varied ([montecarlo.vary] is empty)", ha="center", va="center")
        out.append(save(fig, "sensitivity.png"))
        return out
    rng = np.random.default_rng(0)
    pick = np.flatnonzero(ok)
    if pick.size > _MAX_SCATTER:
        pick = np.sort(rng.choice(pick, _MAX_SCATTER, replace=False))
    fig, axes = plt.subplots(len(_SENSITIVITY), len(keys), figsize=(2.6 * len(keys) + 1.2, 12),
                             squeeze=False, sharex="col")
    for r, metric in enumerate(_SENSITIVITY):
        y = result.results[metric][pick]
        for c, key in enumerate(keys):
            ax = axes[r, c]
            x = result.values[pick, result.keys.index(key)]
            ax.plot(x, y, ".", ms=2, alpha=0.5, color="tab:blue")
            rho = _spearman(x, y)
            ax.set_title(f"rho = {rho:+.2f}" if rho is not None else "", fontsize=7)
            ax.tick_params(labelsize=6)
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_ylabel(metric, fontsize=8)
            if r == len(_SENSITIVITY) - 1:
                ax.set_xlabel(key, fontsize=8)
    fig.suptitle("Each metric against each varied quantity (rho: Spearman rank correlation)", fontsize=10)
    fig.tight_layout()
    out.append(save(fig, "sensitivity.png"))
    return out


def _spearman(x, y) -> float | None:
    good = np.isfinite(x) & np.isfinite(y)
    x, y = x[good], y[good]
    if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return None
    rx = np.argsort(np.argsort(x)).astype(float)
    ry = np.argsort(np.argsort(y)).astype(float)
    return float(np.corrcoef(rx, ry)[0, 1])
