"""The result of one run: labelled time series, status, gains, metrics."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar, overload

import numpy as np

from wmrtrack.engine.channels import CHANNELS, OK
from wmrtrack.engine.metrics import as_floats, summarize
from wmrtrack.provenance import __version__

if TYPE_CHECKING:
    import matplotlib.figure
    import pandas

    from wmrtrack.engine.batch import Batch
    from wmrtrack.engine.run import BatchOutput
    from wmrtrack.scenario.scenario import Scenario


def law_gains(scenario: Scenario) -> dict[str, float]:
    """The velocity law's gains, resolved (none on a kinematic plant, which has no velocity law)."""
    from wmrtrack.engine.rows import moves_at_commands

    return {} if moves_at_commands(scenario) else scenario.velocity.gains()


STATUS_NAMES = {0: "ok", 1: "diverged", 2: "singular"}
FINAL_KEYS = ("x", "y", "theta", "v", "omega", "e1", "e2", "e3", "v_e", "omega_e")
REPR_METRICS = ("rms_pos_after", "max_pos_after", "settling_time", "peak_torque")
"""The metrics ``repr(result)`` shows."""


def _bits_equal(a, b) -> bool:
    """Same shape, dtype and bits (so -0.0 differs from 0.0); NaN equals NaN
    whatever its sign and payload (CSV text keeps neither)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype != np.float64:
        return bool(np.array_equal(a, b))
    differ = a.view(np.uint64) != b.view(np.uint64)
    return not differ.any() or bool(np.all(np.isnan(a[differ]) & np.isnan(b[differ])))


def _same(a, b) -> bool:
    """Equal, NaN equal to NaN, through dicts, lists and tuples."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def _read_only(a: np.ndarray) -> np.ndarray:
    view = np.asarray(a).view()
    view.flags.writeable = False
    return view


@dataclass(eq=False, repr=False)
class Result:
    """One closed-loop run.

    ``data`` maps each name of :data:`wmrtrack.engine.channels.CHANNELS` to its time
    series (``result["e1"]`` or ``result.data["e1"]``); ``final`` holds the
    values at t_final, ``gains`` the controller gains as run (rule-chosen
    gains resolved), ``metrics`` the run's metrics
    (:data:`wmrtrack.engine.metrics.METRIC_NAMES`).

    :meth:`save` writes a run's folder (the time series as Parquet or CSV,
    metrics.json, scenario.toml, figures) and :func:`wmrtrack.load_result`
    reads it back; ``==`` compares everything, the channels bit for bit.
    """

    data: dict[str, np.ndarray]
    status: str
    message: str
    scenario: Scenario
    gains: dict[str, float]
    final: dict[str, float]
    metrics: dict[str, float]
    version: str = __version__
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_batch(cls, batch: Batch, out: BatchOutput, index: int, slot: int = 0) -> Result:
        """Robot ``index`` of a :class:`~wmrtrack.engine.batch.Batch` run into
        ``out``, whose time series is ``out.trace[slot]``."""
        trace = out.trace[slot]
        status = int(out.status[index])
        if status != OK:
            keep = trace[:-1, 0] < out.fail_t[index]
            keep[0] = True
            trace = trace[:-1][keep]
        data = {name: trace[:, q] for q, name in enumerate(CHANNELS)}  # views, no copy
        fin = dict(zip(CHANNELS, out.final[index]))
        scenario = batch.scenarios[index]
        metrics = as_floats(summarize(out.metrics[index], out.time.t_final, out.time.dt))
        return cls(
            data=data,
            status=STATUS_NAMES[status],
            message=out.messages[index],
            scenario=scenario,
            gains=law_gains(scenario),
            final={k: float(fin[k]) for k in FINAL_KEYS},
            metrics=metrics,
        )

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    @property
    def t(self) -> np.ndarray:
        return self.data["t"]

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def at(self, t: float) -> dict[str, float]:
        """Every channel at the recorded sample nearest to time ``t``."""
        k = int(np.argmin(np.abs(self.t - t)))
        return {name: float(v[k]) for name, v in self.data.items()}

    @property
    def columns(self) -> tuple[str, ...]:
        """The channel names, in the order the time-series files hold them."""
        return tuple(self.data)

    def __len__(self) -> int:
        """Recorded samples per channel."""
        return len(self.t)

    def __repr__(self) -> str:
        m = self.metrics
        shown = ", ".join(f"{k}={m[k]:.4g}" for k in REPR_METRICS if isinstance(m.get(k), float))
        t = self.t
        span = f"t = {t[0]:g} .. {t[-1]:g} s" if len(t) else "no samples"
        return (
            f"<Result {self.status}: {span}, {len(t):,} samples x {len(self.data)} channels"
            f"{', ' + shown if shown else ''}>"
        )

    def __eq__(self, other: object) -> bool:
        """Same status, scenario, gains, finals, metrics and version, and every
        channel equal bit for bit (any NaN equal to any NaN)."""
        if not isinstance(other, Result):
            return NotImplemented
        return (
            self.status == other.status
            and self.message == other.message
            and self.scenario == other.scenario
            and self.version == other.version
            and all(
                _same(getattr(self, k), getattr(other, k)) for k in ("gains", "final", "metrics", "extra")
            )
            and self.columns == other.columns
            and all(_bits_equal(self.data[c], other.data[c]) for c in self.columns)
        )

    __hash__: ClassVar[None] = None  # pyright: ignore[reportIncompatibleMethodOverride]  (unhashable: results are mutable)

    def summary(self) -> dict[str, Any]:
        """What ``metrics.json`` holds (with the environment, see :mod:`wmrtrack.provenance`)."""
        from wmrtrack.provenance import environment

        out = {
            "status": self.status,
            "message": self.message,
            "final": self.final,
            "gains": self.gains,
            "metrics": self.metrics,
            "version": self.version,
            "environment": environment(),
        }
        if self.extra:
            out["extra"] = self.extra
        return out

    def to_parquet(self, path: str | Path) -> Path:
        """Write the time series as Parquet, the environment in its metadata;
        returns the path (:func:`wmrtrack.report.timeseries.write_parquet`)."""
        from wmrtrack.provenance import environment
        from wmrtrack.report.timeseries import write_parquet

        return write_parquet(path, self.data, environment())

    def to_csv(self, path: str | Path) -> Path:
        """Write the time series as CSV: the header row, then shortest
        round-trip floats; returns the path.  (The environment goes in
        metrics.json, written by :meth:`save`.)"""
        from wmrtrack.report.timeseries import write_csv

        return write_csv(path, self.data)

    def to_pandas(self) -> pandas.DataFrame:
        """The time series as a pandas DataFrame (needs pandas).

        Without a copy when the channels are columns of one 2-D array (a run
        of the engine: ``Batch`` traces are (samples, channels) row-major, so
        the frame is one block viewing it); otherwise (a result read back by
        :func:`wmrtrack.load_result`) each channel stays its own array, also
        without a copy.  The frame is read-only (it views the result's
        arrays): ``.copy()`` it to edit.
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("to_pandas() needs pandas: pip install 'wmrtrack[pandas]'") from None
        from wmrtrack.report.timeseries import column_block

        base = column_block(self.data)
        if base is not None:
            return pd.DataFrame(base, columns=list(self.columns), copy=False)
        return pd.DataFrame({c: _read_only(v) for c, v in self.data.items()}, copy=False)

    def save(self, folder: str | Path, figures: bool = True, format: str = "parquet") -> Path:
        """Write the time series (timeseries.parquet, or timeseries.csv with
        ``format="csv"``), metrics.json, scenario.toml and the figures into
        ``folder``; :func:`wmrtrack.load_result` reads it back."""
        from wmrtrack.report.timeseries import FILE_NAMES

        if format not in FILE_NAMES:
            raise ValueError(f"format {format!r}: expected one of {', '.join(FILE_NAMES)}")
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        writer = self.to_parquet if format == "parquet" else self.to_csv
        writer(folder / FILE_NAMES[format])
        (folder / "metrics.json").write_text(json.dumps(self.summary(), indent=2) + "\n")
        (folder / "scenario.toml").write_text(self.scenario.to_toml())
        if figures:
            self.plot(folder)
        return folder

    @overload
    def plot(self, folder: None = None) -> dict[str, matplotlib.figure.Figure]: ...
    @overload
    def plot(self, folder: str | Path) -> list[Path]: ...
    def plot(self, folder: str | Path | None = None) -> list[Path] | dict[str, matplotlib.figure.Figure]:
        """Draw the run's figures (path, states, errors, controls).

        With ``folder`` (created if needed), writes them as PNG files and
        returns their paths; without, returns the matplotlib figures by name.
        """
        from wmrtrack.report.plots import run_figures

        if folder is not None:
            Path(folder).mkdir(parents=True, exist_ok=True)
        return run_figures(self, folder)

    def animate(self, path: str | Path = "animation.gif", **options: Any) -> Path:
        """Write an animated GIF of the run (see :func:`wmrtrack.report.animation.animate`
        for ``fps``, ``max_frames``, ``dpi``, ``size``, ``progress``)."""
        from wmrtrack.report.animation import animate

        return animate(self, path, **options)


_R = TypeVar("_R", bound=Result)


def result_from_rows(
    rows: np.ndarray,
    scenario: Scenario,
    status: int,
    message: str,
    *,
    stopped: bool,
    kind: type[_R],
    extra_channels: dict[str, np.ndarray] | None = None,
    path: np.ndarray | None = None,
    t_goal: float | None = None,
) -> _R:
    """A ``kind`` (:class:`Result` or a subclass) of rows recorded outside the kernel
    (``channels.CHANNELS``, row k at t_k = k dt, up to the last step reached)
    by a plant stepped elsewhere: metrics accumulated from the rows
    (:func:`~wmrtrack.engine.metrics.accumulate_rows`; when ``stopped``, the
    run ended before t_final and its last row counts as a sample, as the
    kernel counts it), every ``record_every``-th row and the last, the final
    row's values.  ``extra_channels`` (name -> (len(rows),) series) are kept
    beside the channels, with their RMS and max |.| as ``rms_<name>`` and
    ``max_<name>`` metrics.  On a path, ``path`` (its (n, 3) vertices) and
    ``t_goal`` [s] (None: not reached) give the path metrics and end the windows."""
    from wmrtrack.engine.metrics import accumulate_rows

    sim = scenario.simulation
    acc = accumulate_rows(
        np.vstack([rows, rows[-1:]]) if stopped else rows,
        sim.t_settle,
        sim.settle_tolerance,
        sim.dt,
        path,
        t_goal,
        scenario.steering.sample_period() > 0.0,
    )
    metrics = as_floats(summarize(acc, sim.t_final, sim.dt))
    extra = extra_channels or {}
    for name, series in extra.items():
        metrics[f"rms_{name}"] = float(np.sqrt(np.mean(series**2)))
        metrics[f"max_{name}"] = float(np.abs(series).max())
    keep = np.arange(0, len(rows), sim.record_every)
    if keep[-1] != len(rows) - 1:
        keep = np.append(keep, len(rows) - 1)
    data = {name: rows[keep, q].copy() for q, name in enumerate(CHANNELS)}
    data.update({name: series[keep].copy() for name, series in extra.items()})
    fin = dict(zip(CHANNELS, rows[-1]))
    return kind(
        data=data,
        status=STATUS_NAMES[status],
        message=message,
        scenario=scenario,
        gains=law_gains(scenario),
        final={key: float(fin[key]) for key in FINAL_KEYS},
        metrics=metrics,
    )
