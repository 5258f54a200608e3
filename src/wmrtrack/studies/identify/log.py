"""A recorded run as identification reads it: :class:`Log`, and its checks.

Two clocks, as on a robot: the **motion** samples (times ``t``, the body
velocities v [m/s] and omega [rad/s], or the pose x, y [m], theta [rad] only)
and the **torque** samples (times ``t_torque``, the wheel torques tau_L,
tau_R [N m] that were applied).  In a run folder both are the engine's one
time base; in a rosbag2 they are the stamps of two topics.

Torques follow the project's convention (``model.kinematics``):
u1 = tau_L + tau_R, u2 = tau_R - tau_L (omega > 0 counter-clockwise).
``hold`` says what the torque did between its samples: ``"zoh"``, held
until the next sample (a digital controller, ``[simulation] control_period``,
a ROS 2 effort command), or ``"linear"``, linear between samples (the
continuous closed loop, controller at every RK4 stage).

Every way a log can be unusable (missing columns, too few samples, NaN,
time not increasing, clocks that do not overlap, no torques) is a
:class:`~wmrtrack.errors.ScenarioError` of one line naming it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from wmrtrack.errors import ScenarioError

Hold = Literal["zoh", "linear"]

MIN_SAMPLES = 20
"""Fewest motion samples (inside the torques' time span) a log must have."""


@dataclass(frozen=True)
class Log:
    """Motion and torque samples of one run (SI units, see the module).

    ``v`` and ``omega`` are None for a log of poses only; ``x``, ``y``,
    ``theta`` are None for a log of velocities only.  ``source`` names the
    log in messages.  Build with :meth:`checked` to have it validated.
    """

    t: np.ndarray
    t_torque: np.ndarray
    tau_l: np.ndarray
    tau_r: np.ndarray
    v: np.ndarray | None = None
    omega: np.ndarray | None = None
    x: np.ndarray | None = None
    y: np.ndarray | None = None
    theta: np.ndarray | None = None
    hold: Hold = "zoh"
    source: str = "log"

    @property
    def has_velocities(self) -> bool:
        return self.v is not None and self.omega is not None

    @property
    def u1(self) -> np.ndarray:
        """tau_L + tau_R [N m] at ``t_torque``."""
        return self.tau_l + self.tau_r

    @property
    def u2(self) -> np.ndarray:
        """tau_R - tau_L [N m] at ``t_torque``."""
        return self.tau_r - self.tau_l

    @classmethod
    def checked(cls, **fields) -> Log:
        """A :class:`Log` of ``fields`` (arrays converted to float64), after
        :func:`check`; the motion samples outside the torques' time span are dropped."""
        source = fields.get("source", "log")
        arrays = {}
        for name, value in fields.items():
            if name in ("hold", "source") or value is None:
                continue
            arrays[name] = np.asarray(value, dtype=np.float64)
        log = cls(**arrays, hold=fields.get("hold", "zoh"), source=source)
        return check(log)


def _bad(log: Log, what: str) -> ScenarioError:
    return ScenarioError([f"{log.source}: {what}"], log.source)


def _check_times(log: Log, t: np.ndarray, what: str) -> None:
    if t.ndim != 1 or len(t) < 2:
        raise _bad(log, f"{what}: {len(t) if t.ndim == 1 else 0} samples; at least {MIN_SAMPLES} needed")
    if not np.all(np.isfinite(t)):
        k = int(np.flatnonzero(~np.isfinite(t))[0])
        raise _bad(log, f"{what}: time is not finite at sample {k}")
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        k = int(np.flatnonzero(steps <= 0.0)[0])
        raise _bad(
            log,
            f"{what}: time does not increase at sample {k + 1} (t = {t[k]:.9g} s, then {t[k + 1]:.9g} s)",
        )


def _check_finite(log: Log, name: str, a: np.ndarray, t: np.ndarray) -> None:
    if a.shape != t.shape:
        raise _bad(log, f"column {name} has {a.size} samples, its time {t.size}")
    bad = ~np.isfinite(a)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise _bad(log, f"{name} is not finite (NaN or infinite) at t = {t[k]:.9g} s (sample {k})")


def check(log: Log) -> Log:
    """``log`` with its motion samples cut to the torques' time span; raises
    :class:`~wmrtrack.errors.ScenarioError` (one line) if it cannot be identified from."""
    has_v = log.v is not None and log.omega is not None
    has_pose = log.x is not None and log.y is not None and log.theta is not None
    if not has_v and not has_pose:
        raise _bad(log, "no motion: needs the columns v and omega, or x, y and theta")
    _check_times(log, log.t, "motion samples")
    _check_times(log, log.t_torque, "torque samples")
    for name in ("v", "omega", "x", "y", "theta"):
        a = getattr(log, name)
        if a is not None:
            _check_finite(log, name, a, log.t)
    for name in ("tau_l", "tau_r"):
        _check_finite(log, name, getattr(log, name), log.t_torque)
    if not np.any(log.tau_l) and not np.any(log.tau_r):
        raise _bad(
            log,
            "the wheel torques are zero throughout: a velocity-mode log (or one without "
            "torques) cannot identify M and I; record the applied torques",
        )
    lo, hi = log.t_torque[0], log.t_torque[-1]
    inside = (log.t >= lo) & (log.t <= hi)
    n = int(inside.sum())
    if n == 0:
        raise _bad(
            log,
            f"the torques (t = {lo:.9g} .. {hi:.9g} s) and the motion "
            f"(t = {log.t[0]:.9g} .. {log.t[-1]:.9g} s) do not overlap in time: "
            "are they on the same clock?",
        )
    if n < MIN_SAMPLES:
        raise _bad(
            log,
            f"too few samples: {n} motion samples inside the torques' time span; "
            f"at least {MIN_SAMPLES} needed",
        )
    if n == len(log.t):
        return log
    keep = {
        name: getattr(log, name)[inside]
        for name in ("t", "v", "omega", "x", "y", "theta")
        if getattr(log, name) is not None
    }
    return Log(
        t_torque=log.t_torque, tau_l=log.tau_l, tau_r=log.tau_r, hold=log.hold, source=log.source, **keep
    )


def from_columns(columns: dict[str, np.ndarray], source: str, hold: Hold) -> Log:
    """A :class:`Log` of a run's time series (``engine.channels.CHANNELS``
    names: t, v, omega or x, y, theta, and tau_l, tau_r on the same clock).

    A log of poses only is read as such when v or omega is missing.
    """
    missing_t = [c for c in ("t", "tau_l", "tau_r") if c not in columns]
    if missing_t:
        raise ScenarioError([f"{source}: no column {', '.join(missing_t)}"], source)
    has_v = "v" in columns and "omega" in columns
    has_pose = all(c in columns for c in ("x", "y", "theta"))
    if not has_v and not has_pose:
        absent = [c for c in ("v", "omega", "x", "y", "theta") if c not in columns]
        raise ScenarioError(
            [f"{source}: no column {', '.join(absent)}: needs v and omega, or x, y and theta"], source
        )
    t = columns["t"]
    return Log.checked(
        t=t,
        t_torque=t,
        tau_l=columns["tau_l"],
        tau_r=columns["tau_r"],
        v=columns["v"] if has_v else None,
        omega=columns["omega"] if has_v else None,
        x=columns.get("x") if has_pose else None,
        y=columns.get("y") if has_pose else None,
        theta=columns.get("theta") if has_pose else None,
        hold=hold,
        source=source,
    )
