"""The result of one run: labelled time series, status, gains, metrics.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wmrtrack import __version__
from wmrtrack.engine.channels import CHANNELS, OK
from wmrtrack.engine.metrics import as_floats, summarize

STATUS_NAMES = {0: "ok", 1: "diverged", 2: "singular"}
FINAL_KEYS = ("x", "y", "theta", "v", "omega", "e1", "e2", "e3", "v_e", "omega_e")


@dataclass
class Result:
    """One closed-loop run.

    ``data`` maps each name of :data:`wmrtrack.engine.channels.CHANNELS` to its time
    series (``result["e1"]`` or ``result.data["e1"]``); ``final`` holds the
    values at t_final, ``gains`` the controller gains as run (rule-chosen
    gains resolved), ``metrics`` the run's metrics
    (:data:`wmrtrack.engine.metrics.METRIC_NAMES`).
    """

    data: dict
    status: str
    message: str
    scenario: object
    gains: dict
    final: dict
    metrics: dict
    version: str = __version__
    extra: dict = field(default_factory=dict)

    @classmethod
    def from_batch(cls, batch, out, index: int, slot: int = 0) -> "Result":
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
            gains=scenario.velocity.gains(),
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

    def summary(self) -> dict:
        """What ``metrics.json`` holds."""
        return {
            "status": self.status,
            "message": self.message,
            "final": self.final,
            "gains": self.gains,
            "metrics": self.metrics,
            "version": self.version,
        }

    def to_csv(self, path) -> Path:
        """Write the time series with a header row; returns the path."""
        path = Path(path)
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(CHANNELS)
            cols = np.column_stack([self.data[c] for c in CHANNELS])
            w.writerows(cols.tolist())
        return path

    def to_pandas(self):
        """The time series as a pandas DataFrame (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("to_pandas() needs pandas: pip install 'wmrtrack[pandas]'") from None
        return pd.DataFrame({c: self.data[c] for c in CHANNELS})

    def save(self, folder, figures: bool = True) -> Path:
        """Write timeseries.csv, metrics.json, scenario.toml (and figures) into ``folder``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.to_csv(folder / "timeseries.csv")
        (folder / "metrics.json").write_text(json.dumps(self.summary(), indent=2) + "\n")
        (folder / "scenario.toml").write_text(self.scenario.to_toml())
        if figures:
            self.plot(folder)
        return folder

    def plot(self, folder=None):
        """Draw the run's figures (path, states, errors, controls).

        With ``folder`` (created if needed), writes them as PNG files and
        returns their paths; without, returns the matplotlib figures by name.
        """
        from wmrtrack.report.plots import run_figures

        if folder is not None:
            Path(folder).mkdir(parents=True, exist_ok=True)
        return run_figures(self, folder)

    def animate(self, path="animation.gif", **options) -> Path:
        """Write an animated GIF of the run (see :func:`wmrtrack.report.animation.animate`
        for ``fps``, ``max_frames``, ``dpi``, ``size``, ``progress``)."""
        from wmrtrack.report.animation import animate

        return animate(self, path, **options)
