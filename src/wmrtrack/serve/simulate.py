"""The page's requests: request -> validated scenario -> simulate -> compact payload.

A request names a reference (among :func:`~wmrtrack.serve.controls.references`) and
gives whole tables of :data:`~wmrtrack.serve.controls.EDITABLE`; the other tables are
the served scenario's.  The resulting tables are validated by
:func:`~wmrtrack.scenario.scenario.parse_scenario`, the rules of scenario files, so a
bad value gets the one-line message ``wmrtrack check`` prints for it.

Payloads are binary: a little-endian uint32 n, n bytes of JSON (the header, padded
with spaces to a multiple of 4), then float32 arrays, one after the other, in the
order and lengths the header lists.
"""

from __future__ import annotations

import contextlib
import json
import math
import struct
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from wmrtrack.model.config import Config
    from wmrtrack.reference.specs import ReferenceSpec
    from wmrtrack.scenario.scenario import Scenario

import numpy as np

from wmrtrack.errors import Problem, ScenarioError
from wmrtrack.serve.controls import EDITABLE, default_laws, references, sliders

SERIES = ("t", "x", "y", "x_d", "y_d", "e1", "e2", "e3", "v_e", "omega_e", "tau_l", "tau_r")
"""The channels a run's payload carries (engine.channels.CHANNELS names)."""

POINTS = 1500
"""About this many points per series (:func:`decimation`)."""

MAX_STEPS = 300_000
"""Most RK4 steps of one run (t_final / dt): 300 s at the paper's 1 ms."""

BAND_SAMPLES = 100
"""Monte Carlo samples of the band."""

MAX_BAND_STEPS = 20_000_000
"""Most robot-steps of one band (samples x steps)."""

BAND_PERCENTILES = (5, 50, 95)

MAX_BODY = 32 * 1024
"""Largest request body [bytes]."""


def stride(n_steps: int, points: int = POINTS) -> int:
    """Steps between two points of a payload: ``ceil(n_steps / points)``."""
    return max(1, math.ceil(n_steps / points))


def decimation(n_steps: int, points: int = POINTS) -> np.ndarray:
    """The steps a payload carries of a run of ``n_steps`` steps: every
    :func:`stride`-th from 0, and the last (``n_steps``)."""
    idx = np.arange(0, n_steps + 1, stride(n_steps, points))
    if idx[-1] != n_steps:
        idx = np.append(idx, n_steps)
    return idx


def _finite(value: Any) -> Any:
    """JSON-safe: non-finite floats become None (JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def encode(header: Mapping[str, Any], arrays: Iterable[ArrayLike]) -> bytes:
    """The binary payload of ``header`` and float32 ``arrays`` (module docstring)."""
    head = json.dumps(_finite(header), separators=(",", ":")).encode()
    head += b" " * (-len(head) % 4)
    return (
        struct.pack("<I", len(head))
        + head
        + b"".join(np.ascontiguousarray(a, dtype="<f4").tobytes() for a in arrays)
    )


def decode(payload: bytes) -> tuple[dict[str, Any], np.ndarray]:
    """(header, the float32 data) of an :func:`encode` payload."""
    (n,) = struct.unpack_from("<I", payload)
    return json.loads(payload[4 : 4 + n]), np.frombuffer(payload, dtype="<f4", offset=4 + n)


def _problem(loc: tuple[str | int, ...], text: str) -> ScenarioError:
    return ScenarioError([Problem(loc, text)])


class Session:
    """The served scenario, the law pairs offered and their kernels.

    ``laws`` lists (steering type, velocity type) pairs (default: every
    registered pair; the scenario's own pair is always offered, first); their
    kernels are compiled or loaded by :meth:`warm`.  Raises ScenarioError for a
    scenario that ``wmrtrack check`` refuses or that runs more than
    :data:`MAX_STEPS` steps.
    Requests are independent of each other (no state is kept between them),
    so two tabs cannot mix results.
    """

    def __init__(self, scenario: Scenario, laws: Iterable[tuple[str, str]] | None = None):
        from wmrtrack.laws.steering import STEERING_LAWS
        from wmrtrack.laws.velocity import VELOCITY_LAWS
        from wmrtrack.scenario.check import check_scenario
        from wmrtrack.studies.montecarlo import MonteCarloSpec

        own = (
            scenario.steering.type,  # pyright: ignore[reportAttributeAccessIssue]  (registered laws declare it)
            scenario.velocity.type,  # pyright: ignore[reportAttributeAccessIssue]  (registered laws declare it)
        )
        laws = list(laws or default_laws())
        self.laws: list[tuple[str, str]] = [own] + [p for p in laws if p != own]
        self.base: Scenario = scenario
        steps = scenario.simulation.n_steps
        if steps > MAX_STEPS:
            raise _problem(
                ("simulation", "t_final"),
                (
                    f"[simulation] t_final / dt = {steps:,} steps: the page runs at most "
                    f"{MAX_STEPS:,} per move (shorten t_final or lengthen dt)"
                ),
            )
        check_scenario(scenario)  # the served file passes ``wmrtrack check``
        if "montecarlo" in scenario.extras:
            MonteCarloSpec.of(scenario)  # refused at start, not on the first band
        self.references: dict[str, tuple[str, ReferenceSpec]] = references(scenario)
        self.law_tables: dict[str, Mapping[str, type[Config]]] = {
            "steering": STEERING_LAWS,
            "velocity": VELOCITY_LAWS,
        }
        self.warmed: int = 0
        self.warming: str = ""
        self.warm_error: str = ""
        self.ready: threading.Event = threading.Event()

    # -- what the page starts from -------------------------------------------------

    def _table_defaults(self, table: str, kind: str) -> dict[str, Any]:
        own = getattr(self.base, table)
        model = self.law_tables[table][kind]
        obj = own if own.type == kind else model()
        return {k: v for k, v in obj.model_dump(mode="json").items() if v is not None}

    def state(self) -> dict[str, Any]:
        """What the page is built from: the editable tables, the choices, the sliders."""
        from wmrtrack.scenario.tables import Initial, PlantSpec

        base = self.base.to_dict()
        laws: dict[str, dict[str, Any]] = {}
        for table in ("steering", "velocity"):
            kinds = list(dict.fromkeys(p[0 if table == "steering" else 1] for p in self.laws))
            laws[table] = {
                k: {
                    "values": self._table_defaults(table, k),
                    "sliders": sliders(table, self.law_tables[table][k]),
                }
                for k in kinds
            }
        return {
            "tables": {t: base[t] for t in EDITABLE},
            "laws": laws,
            "pairs": [list(p) for p in self.laws],
            "sliders": {"plant": sliders("plant", PlantSpec), "initial": sliders("initial", Initial)},
            "references": {k: label for k, (label, _) in self.references.items()},
            "t_final": self.base.simulation.t_final,
            "band_samples": BAND_SAMPLES,
            "band_spread": "the scenario's [montecarlo]"
            if "montecarlo" in self.base.extras
            else "default spread",
        }

    def progress(self) -> dict[str, Any]:
        """Kernels ready (``done`` of ``total``), the pair loading, whether all are."""
        return {
            "done": self.warmed,
            "total": len(self.laws),
            "current": self.warming,
            "ready": self.ready.is_set(),
            "error": self.warm_error,
        }

    # -- requests ------------------------------------------------------------------

    def scenario_of(self, request: object) -> Scenario:
        """The validated scenario of a request ``{"reference": name, "tables": {...}}``.

        Validated as a scenario file is read (``wmrtrack run``); rule gains that
        cannot be computed are refused when the run's batch is built, and an initial
        pose where the steering law is singular is the run's status, as with
        ``wmrtrack run``.  The served scenario passed ``check_scenario`` at start.
        """
        from wmrtrack.scenario.scenario import parse_scenario

        if not isinstance(request, dict):
            raise _problem((), "the request must be a JSON object")
        tables = request.get("tables", {})
        if not isinstance(tables, dict):
            raise _problem((), "tables: must be an object of tables")
        unknown = sorted(set(tables) - set(EDITABLE))
        if unknown:
            raise _problem(
                (unknown[0],),
                f"[{unknown[0]}] cannot be changed from the page; "
                f"the page changes {', '.join(f'[{t}]' for t in EDITABLE)}",
            )
        name = request.get("reference", "scenario")
        if name not in self.references:
            raise _problem(
                ("reference",), f"reference {name!r}: not offered; one of {', '.join(self.references)}"
            )
        data = self.base.to_dict()
        data.update(tables)
        data["reference"] = self.references[name][1].model_dump(mode="json")
        sc = parse_scenario(data)
        pair = (
            sc.steering.type,  # pyright: ignore[reportAttributeAccessIssue]  (registered laws declare it)
            sc.velocity.type,  # pyright: ignore[reportAttributeAccessIssue]  (registered laws declare it)
        )
        if pair not in self.laws:
            raise _problem(
                ("velocity", "type"),
                (
                    f"[steering] type = {json.dumps(pair[0])} with [velocity] type = "
                    f"{json.dumps(pair[1])}: not offered by this server; offered: "
                    f"{', '.join('+'.join(p) for p in self.laws)}"
                ),
            )
        return sc

    def run(self, sc: Scenario, points: int = POINTS) -> bytes:
        """One run of ``sc``: header (status, message, metrics, final values, series
        names, point count) and one float32 array per :data:`SERIES`, at the steps
        of :func:`decimation` (the engine records only those; the values are
        those of ``simulate(sc)`` there, the metrics those of every step)."""
        from wmrtrack.engine.batch import Batch
        from wmrtrack.engine.run import run_batch
        from wmrtrack.report.result import Result

        t0 = time.perf_counter()
        every = stride(sc.simulation.n_steps, points)
        with np.errstate(all="ignore"):
            batch = Batch.from_scenario(sc)
            result = Result.from_batch(batch, run_batch(batch, traced=(0,), trace_every=every), 0)
        header = {
            "status": result.status,
            "message": result.message,
            "n": len(result.t),
            "every": every,
            "series": list(SERIES),
            "metrics": result.metrics,
            "final": result.final,
            "gains": result.gains,
            "seconds": time.perf_counter() - t0,
        }
        return encode(header, [result[c] for c in SERIES])

    def band_table(self, sc: Scenario) -> dict[str, Any]:
        """The ``[montecarlo]`` table of the band: the scenario's, else plant mass and
        inertia +-10 % and the start +-0.1 m, +-0.1 rad around the page's values."""
        if "montecarlo" in sc.extras:
            table = dict(sc.extras["montecarlo"])
        else:
            p, i = sc.plant, sc.initial
            table = {
                "seed": 1,
                "vary": {
                    "plant.mass_scale": {"uniform": [0.9 * p.mass_scale, 1.1 * p.mass_scale]},
                    "plant.inertia_scale": {"uniform": [0.9 * p.inertia_scale, 1.1 * p.inertia_scale]},
                    "initial.x": {"uniform": [i.x - 0.1, i.x + 0.1]},
                    "initial.y": {"uniform": [i.y - 0.1, i.y + 0.1]},
                    "initial.theta": {"uniform": [i.theta - 0.1, i.theta + 0.1]},
                },
            }
        table["samples"] = BAND_SAMPLES
        return table

    def band(self, sc: Scenario) -> bytes:
        """The Monte Carlo band of ``sc`` (:data:`BAND_SAMPLES` samples): header
        (samples, ok, failures, percentiles) and t, then for each of position error,
        v_e, omega_e the :data:`BAND_PERCENTILES` (float32 arrays)."""
        from wmrtrack.engine.channels import BAND
        from wmrtrack.studies.montecarlo import monte_carlo

        steps = sc.simulation.n_steps * BAND_SAMPLES
        if steps > MAX_BAND_STEPS:
            raise _problem(
                ("simulation", "t_final"),
                f"the band would run {steps:,} robot-steps; at most {MAX_BAND_STEPS:,}",
            )
        t0 = time.perf_counter()
        sc = sc.replace(extras={**sc.extras, "montecarlo": self.band_table(sc)})
        with np.errstate(all="ignore"):
            res = monte_carlo(sc)
            ok = res.ok
            pct = (
                np.nanpercentile(res.band[ok], BAND_PERCENTILES, axis=0)
                if ok.any()
                else np.full((len(BAND_PERCENTILES), *res.band.shape[1:]), np.nan)
            )
        arrays = [res.t_band] + [pct[k, :, c] for c in range(len(BAND)) for k in range(len(pct))]
        header = {
            "samples": res.samples,
            "ok": int(ok.sum()),
            "failures": res.failures(),
            "n": int(res.t_band.size),
            "channels": list(BAND),
            "percentiles": list(BAND_PERCENTILES),
            "seconds": time.perf_counter() - t0,
        }
        return encode(header, arrays)

    # -- kernels -------------------------------------------------------------------

    def _short(self, pair: tuple[str, str]) -> Scenario:
        """The served scenario with ``pair``'s laws (its values, or the law's
        defaults), one step long: what compiles or loads that pair's kernel."""
        sim = self.base.simulation
        steer = self.law_tables["steering"][pair[0]](**self._table_defaults("steering", pair[0]))
        vel = self.law_tables["velocity"][pair[1]](**self._table_defaults("velocity", pair[1]))
        return self.base.replace(
            steering=steer, velocity=vel, simulation=sim.model_copy(update={"t_final": sim.dt})
        )

    def warm(self, report: Callable[[int, int, tuple[str, str]], object] | None = None) -> None:
        """Compile or load the kernel of every law pair offered, the served
        scenario's first, one after the other; ``report(done, total, pair)`` after
        each.  (Two at a time, the second in another process, was slower on this
        2-core machine under load: 45 s against 39 s for five cold kernels.)"""
        from wmrtrack.studies.single import simulate

        try:
            for k, pair in enumerate(self.laws):
                self.warming = "+".join(pair)
                # ScenarioError: e.g. rule gains not computable for this pair's defaults;
                # its kernel compiles on the first run that can be built
                with np.errstate(all="ignore"), contextlib.suppress(ScenarioError):
                    simulate(self._short(pair))
                self.warmed = k + 1
                if report:
                    report(k + 1, len(self.laws), pair)
        except Exception as err:  # shown on the page; the server keeps running
            self.warm_error = f"{type(err).__name__}: {err}"
            raise
        finally:
            self.warming = ""
            self.ready.set()
