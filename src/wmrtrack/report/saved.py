"""A saved run's folder read back: :func:`read_result` (the public
:func:`wmrtrack.load_result`, :mod:`wmrtrack.plants.saved`, gives it the
kind of result of the run's plant backend).

A run's folder (``wmrtrack run --out DIR``, :meth:`Result.save
<wmrtrack.report.result.Result.save>`) holds ``timeseries.parquet`` or
``timeseries.csv``, ``metrics.json`` and ``scenario.toml``; the figures are
not read.  Every way a folder can fail to be a run's (missing, unreadable or
inconsistent files) is a :class:`~wmrtrack.errors.ScenarioError` of one line
naming the file.
"""

from __future__ import annotations

import json
import math
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wmrtrack.errors import ScenarioError
from wmrtrack.report.timeseries import FILE_NAMES, TimeseriesError, file_in, read_timeseries

if TYPE_CHECKING:
    from collections.abc import Callable

    from wmrtrack.report.result import Result
    from wmrtrack.scenario.scenario import Scenario

SUMMARY_KEYS = ("status", "message", "final", "gains", "metrics", "version")
"""Keys every run's metrics.json holds."""


def _bad(path: str | PathLike[str], what: str) -> ScenarioError:
    return ScenarioError([f"{path}: {what}"], str(path))


def _summary(folder: Path) -> dict[str, Any]:
    path = folder / "metrics.json"
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise _bad(folder, "not a run's folder (no metrics.json)") from None
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise _bad(path, f"not readable JSON ({' '.join(str(err).split())})") from None
    missing = [k for k in SUMMARY_KEYS if not isinstance(summary, dict) or k not in summary]
    if missing:
        raise _bad(path, f"not a run's metrics.json (no {', '.join(missing)})")
    return summary


def read_result(
    folder: str | PathLike[str], kind_of: Callable[[Scenario], type[Result]] | None = None
) -> Result:
    """The :class:`~wmrtrack.report.result.Result` saved in ``folder``, equal
    (``==``, every channel bit for bit) to the one that was saved, of the
    class ``kind_of(scenario)`` (default :class:`~wmrtrack.report.result.Result`).
    Raises :class:`~wmrtrack.errors.ScenarioError` (one line) for a folder
    that is not a run's.
    """
    from wmrtrack.engine.channels import CHANNELS
    from wmrtrack.scenario.scenario import load_scenario

    folder = Path(folder)
    if not folder.is_dir():
        raise _bad(folder, "no such folder" if not folder.exists() else "not a folder")
    summary = _summary(folder)
    if not (folder / "scenario.toml").is_file():
        raise _bad(folder, "not a run's folder (no scenario.toml)")
    scenario = load_scenario(folder / "scenario.toml")
    path = file_in(folder)
    if path is None:
        raise _bad(folder, f"not a run's folder (no {' or '.join(FILE_NAMES.values())})")
    try:
        data, _ = read_timeseries(path)
    except TimeseriesError as err:
        raise ScenarioError([str(err)], str(path)) from None
    missing = [c for c in CHANNELS if c not in data]
    if missing:
        raise _bad(
            path,
            f"not a run's time series (no column {', '.join(missing[:3])}"
            f"{' ...' if len(missing) > 3 else ''})",
        )
    t = data["t"]
    t_final = scenario.simulation.t_final
    if summary["status"] == "ok" and (len(t) < 2 or not math.isclose(t[-1], t_final, rel_tol=1e-9)):
        end = f"ends at t = {t[-1]:g} s" if len(t) else "has no rows"
        raise _bad(path, f"cut short: it {end}, the run ran to t_final = {t_final:g} s")
    from wmrtrack.report.result import Result

    cls = Result if kind_of is None else kind_of(scenario)
    return cls(
        data=data,
        status=summary["status"],
        message=summary["message"],
        scenario=scenario,
        gains=summary["gains"],
        final=summary["final"],
        metrics=summary["metrics"],
        version=summary["version"],
        extra=summary.get("extra", {}),
    )
