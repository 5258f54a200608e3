"""MonteCarloResult: values, statuses, metrics, bands and traces of every sample; samples.csv."""

from __future__ import annotations

import csv
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wmrtrack.provenance import __version__
from wmrtrack.scenario.scenario import Scenario
from wmrtrack.studies.montecarlo.columns import METRIC_COLUMNS, PERCENTILES
from wmrtrack.studies.montecarlo.draw import child_seed


def metric_percentiles(results: dict[str, np.ndarray], ok: np.ndarray) -> dict[str, dict[str, float | None]]:
    """:data:`PERCENTILES` of each of :data:`METRIC_COLUMNS` in ``results`` over the
    samples where ``ok`` (NaN values left out; None where nothing is left)."""
    out: dict[str, dict[str, float | None]] = {}
    for name in METRIC_COLUMNS:
        x = np.asarray(results[name])[ok]
        x = x[np.isfinite(x)]
        out[name] = {f"p{p}": (float(np.percentile(x, p)) if x.size else None) for p in PERCENTILES}
    return out


@dataclass
class MonteCarloResult:
    """Everything ``wmrtrack montecarlo`` writes.

    ``values[s, q]`` is sample s's value of ``keys[q]``; ``status[s]`` is
    "ok", "diverged", "singular" or "invalid" (not run); ``results[name][s]``
    for each of :data:`METRIC_COLUMNS` (NaN unless ok); ``band[s, r, c]`` the
    ``channels.BAND`` errors (position error [m], v_e [m/s], omega_e [rad/s]) at
    ``t_band[r]`` (float32, NaN unless ok); ``traces[s]`` the full
    ``channels.CHANNELS`` time series of the few kept samples.
    """

    scenario: Scenario
    samples: int
    seed: int
    keys: tuple[str, ...]
    distributions: dict[str, str]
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
        return metric_percentiles(self.results, self.ok)

    def summary(self) -> dict[str, Any]:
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

    def rows(self) -> Iterator[dict[str, Any]]:
        """``samples.csv`` rows (dicts), one per sample."""
        for s in range(self.samples):
            row: dict[str, Any] = {"sample": s, "child_seed": child_seed(self.seed, s)}
            row.update({k: float(self.values[s, q]) for q, k in enumerate(self.keys)})
            row["status"] = self.status[s]
            row["message"] = self.messages[s]
            ok = self.status[s] == "ok"
            row.update({m: (float(self.results[m][s]) if ok else "") for m in METRIC_COLUMNS})
            yield row

    def to_csv(self, path: str | Path) -> Path:
        """samples.csv: the header, then one row per sample: sample, child_seed,
        the varied keys, status, message, :data:`METRIC_COLUMNS` (the
        environment is in summary.json)."""
        path = Path(path)
        columns = ["sample", "child_seed", *self.keys, "status", "message", *METRIC_COLUMNS]
        with path.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=columns)
            w.writeheader()
            for row in self.rows():
                w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
        return path

    def save(self, folder: str | Path, figures: bool = True) -> Path:
        """Write :data:`OUTPUT_FILES` into ``folder``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.to_csv(folder / "samples.csv")
        from wmrtrack.provenance import environment

        summary = {**self.summary(), "environment": environment()}
        (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        (folder / "scenario.toml").write_text(self.scenario.to_toml())
        if figures:
            self.plot(folder)
        return folder

    def plot(self, folder: str | Path) -> list[Path]:
        """bands.png, hist.png and sensitivity.png into ``folder``."""
        from wmrtrack.studies.montecarlo.figures import _figures

        return _figures(self, Path(folder))
