"""``wmrtrack.identify``: the plant of Eq 3 from a run, a run's folder, a time-series file or a rosbag2."""

from __future__ import annotations

from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from wmrtrack.errors import ScenarioError
from wmrtrack.scenario.scenario import Scenario
from wmrtrack.studies.identify.fit import OMEGA_TERMS, TERM_OF, V_TERMS, Windows, regression, solve
from wmrtrack.studies.identify.log import Log, from_columns
from wmrtrack.studies.identify.result import Identification, Motion
from wmrtrack.studies.identify.spec import IdentifySpec

if TYPE_CHECKING:
    from wmrtrack.report.result import Result

BAG_SUFFIXES = (".mcap", ".db3")
"""Files read as a rosbag2 (a folder with metadata.yaml is one too)."""


def is_bag(path: Path) -> bool:
    """A rosbag2: a folder holding metadata.yaml, or an .mcap or .db3 file."""
    return (path.is_dir() and (path / "metadata.yaml").is_file()) or path.suffix in BAG_SUFFIXES


def _scenario_hold(scenario: Scenario | None) -> str:
    """How a run's torques behaved between samples: held, except in the continuous
    loop of Eq 3 (no control_period), where the controller acts at every RK4 stage;
    a plant stepped from outside (MuJoCo) holds each torque for its period."""
    from wmrtrack.plants.registry import backend_of

    if scenario is None or not backend_of(scenario).compiled:
        return "zoh"
    return "linear" if scenario.simulation.control_period is None else "zoh"


def load_log(
    source: Result | Log | str | PathLike[str], spec: IdentifySpec | None = None
) -> tuple[Log, Scenario | None]:
    """(the :class:`~wmrtrack.studies.identify.log.Log`, the scenario it
    records or None) of a :class:`~wmrtrack.report.result.Result`, a run's
    folder (timeseries.parquet or .csv, with its scenario.toml when there is
    one), a time-series file, or a rosbag2 (:mod:`~wmrtrack.studies.identify.bag`)."""
    from wmrtrack.report.result import Result

    spec = spec or IdentifySpec()
    if isinstance(source, Log):
        return source, None
    if isinstance(source, Result):
        sc = source.scenario
        hold = spec.hold if spec.hold != "auto" else _scenario_hold(sc)
        return from_columns(dict(source.data), "the run", hold), sc  # type: ignore[arg-type]
    path = Path(source)
    if not path.exists():
        raise ScenarioError([f"{path}: no such file or folder"], str(path))
    if is_bag(path):
        from wmrtrack.studies.identify.bag import read_bag

        return read_bag(path, spec), None
    from wmrtrack.report.timeseries import TimeseriesError, file_in, read_timeseries

    scenario = None
    if path.is_dir():
        file = file_in(path)
        if file is None:
            raise ScenarioError(
                [
                    f"{path}: not a run's folder nor a rosbag2 "
                    "(no timeseries.parquet, timeseries.csv or metadata.yaml)"
                ],
                str(path),
            )
        if (path / "scenario.toml").is_file():
            from wmrtrack.scenario.scenario import load_scenario

            scenario = load_scenario(path / "scenario.toml")
    else:
        file = path
        if path.suffix not in (".parquet", ".csv"):
            raise ScenarioError(
                [f"{path}: not a log wmrtrack reads (a run's folder, .parquet, .csv, .mcap, .db3)"], str(path)
            )
    try:
        columns, _ = read_timeseries(file)
    except TimeseriesError as err:
        raise ScenarioError([str(err)], str(file)) from None
    hold = spec.hold if spec.hold != "auto" else _scenario_hold(scenario)
    return from_columns(columns, str(file), hold), scenario  # type: ignore[arg-type]


def _known_geometry(
    scenario: Scenario, wheel_radius: float | None, half_axle: float | None
) -> tuple[float, float]:
    """r and L [m]: given, else the simulated robot's (``[plant]`` resolved on ``[robot]``)."""
    if wheel_radius is not None and half_axle is not None:
        return wheel_radius, half_axle
    robot = scenario.plant.resolve(scenario.robot)
    return (
        wheel_radius if wheel_radius is not None else robot.wheel_radius,
        half_axle if half_axle is not None else robot.half_axle,
    )


def identify(
    source: Result | Log | str | PathLike[str],
    *,
    friction: tuple[str, ...] | list[str] | None = None,
    window: float | None = None,
    holdout: float | None = None,
    hold: str | None = None,
    velocities: str | None = None,
    confidence: float | None = None,
    wheel_radius: float | None = None,
    half_axle: float | None = None,
    scenario: Scenario | None = None,
    **options: Any,
) -> Identification:
    """Fit M, I (and the ``friction`` terms asked for) of Eq 3 to a log.

    ``source``: a :class:`~wmrtrack.report.result.Result`, a run's folder, a
    timeseries file, a rosbag2 (folder, .mcap, .db3) or a
    :class:`~wmrtrack.studies.identify.log.Log`.  ``scenario`` supplies r, L
    (unless ``wheel_radius``, ``half_axle`` [m] are given), the ``[identify]``
    table, and the tables :meth:`Identification.to_scenario` keeps; default:
    the scenario the log records, else the defaults.  The other keywords, and
    ``options`` (the other ``[identify]`` keys), override ``[identify]``.

    Raises :class:`~wmrtrack.errors.ScenarioError` (one line per problem) for a
    log that cannot be read or does not excite a fitted parameter.

    >>> ident = wmrtrack.identify("results/run")  # doctest: +SKIP
    >>> ident.estimates["mass"], ident.intervals["mass"]  # doctest: +SKIP
    """
    overrides = {
        "friction": tuple(friction) if friction is not None else None,
        "window": window,
        "holdout": holdout,
        "hold": hold,
        "velocities": velocities,
        "confidence": confidence,
        **options,
    }
    spec = IdentifySpec.of(scenario, **overrides)
    log, recorded = load_log(source, spec)
    given_table = scenario is not None and "identify" in scenario.extras
    if recorded is not None and not given_table:  # the run's own [identify] (a design's)
        spec = IdentifySpec.of(recorded, **overrides)
    base = scenario or recorded or Scenario()
    r, L = _known_geometry(base, wheel_radius, half_axle)
    return fit_log(log, spec, r, L, base)


def fit_log(log: Log, spec: IdentifySpec, r: float, L: float, base: Scenario) -> Identification:
    """The fit of :func:`identify` on a checked ``log`` with known r, L [m]."""
    from wmrtrack.studies.identify.integrals import torque_integral

    notes: list[str] = []
    use_measured = spec.velocities == "measured" or (spec.velocities == "auto" and log.has_velocities)
    if use_measured:
        if not log.has_velocities:
            raise ScenarioError([f'{log.source}: velocities = "measured" but the log has no v and omega'])
        assert log.v is not None and log.omega is not None
        v, w, how = log.v, log.omega, "measured"
    else:
        if log.x is None or log.y is None or log.theta is None:
            raise ScenarioError([f"{log.source}: no x, y and theta to derive the velocities from"])
        from wmrtrack.studies.identify.smoothing import velocities_from_poses

        v, w = velocities_from_poses(log.t, log.x, log.y, log.theta, spec.cutoff)
        how = "positions"
        notes.append(
            "v and omega were derived from x, y, theta by smoothing splines: their errors are "
            "correlated, so the intervals are approximate"
        )
    t = log.t
    U1 = torque_integral(t, log.t_torque, log.u1, log.hold) / r
    U2 = torque_integral(t, log.t_torque, log.u2, log.hold) * (L / r)
    n = len(t)
    t_split = t[0] + (1.0 - spec.holdout) * (t[-1] - t[0])
    split = int(np.searchsorted(t, t_split, side="right")) if spec.holdout > 0 else n
    split = min(max(split, 2), n)
    fit_end = split - 1
    if spec.holdout > 0 and n - split < 2:
        raise ScenarioError([f"{log.source}: too few samples to hold {spec.holdout:g} of the log out"])
    wins = Windows.of(t, 0, fit_end, spec.window)
    chosen = sorted(TERM_OF[f] for f in spec.friction)
    v_names = (V_TERMS[0], *(V_TERMS[j] for j in chosen))
    w_names = (OMEGA_TERMS[0], *(OMEGA_TERMS[j] for j in chosen))
    problems: list[str] = []
    fits = []
    for eq, names, gain, speed in (("v", v_names, U1, v), ("omega", w_names, U2, w)):
        try:
            fits.append(solve(regression(eq, names, gain, t, speed, wins), spec.confidence, log.source))
        except ScenarioError as err:
            problems.extend(err.problems)
    if problems:
        raise ScenarioError(problems, log.source)
    ident = Identification(
        v_fit=fits[0],
        omega_fit=fits[1],
        wheel_radius=r,
        half_axle=L,
        spec=spec,
        source=log.source,
        base=base,
        motion=Motion(t, v, w, U1, U2, split if spec.holdout > 0 else n, how),
        hold=log.hold,
        notes=tuple(notes),
    )
    return _with_notes(ident)


def _with_notes(ident: Identification) -> Identification:
    """Notes on estimates the scenario schema cannot hold (a negative Coulomb or viscous term)."""
    from dataclasses import replace

    notes = list(ident.notes)
    for name in ("coulomb_force", "viscous_force", "coulomb_torque", "viscous_torque"):
        if name not in ident.names:
            continue
        est = ident.value(name)
        hi = ident.intervals[name][1]
        if est < 0.0:
            strength = (
                "its interval excludes 0, so the model misses something (friction that is not "
                "of this form, a torque offset, a sign convention)"
                if hi < 0.0
                else "its interval includes 0, so the data are consistent with no such friction"
            )
            notes.append(
                f"{name} = {est:.4g} < 0: the schema requires >= 0, so identified.toml "
                f"holds 0 and the [montecarlo.vary] box starts at 0; {strength}"
            )
    return replace(ident, notes=tuple(notes))
