"""One interface for a plant stepped outside the batch engine, one control period at a time.

A run is a sequence of periods: :meth:`Stepper.measure` (the state as the
robot's odometry reports it), the controller's answer, then
:meth:`Stepper.advance` with the torques (effort mode) or
:meth:`Stepper.advance_velocity` with the commanded velocities (velocity
mode, through the wheel loop of :class:`~wmrtrack.plants.wheels.WheelLoop`),
or :meth:`Stepper.advance_held` (dt steps with the torques held), until
:attr:`Stepper.done`; :meth:`Stepper.result` is the run's
:class:`~wmrtrack.report.result.Result`, like ``simulate``'s.  Each plant
backend (:mod:`wmrtrack.plants.registry`) gives its stepper: the Eq 3 plant
:class:`~wmrtrack.plants.model_stepper.SimPlant`, MuJoCo
:class:`~wmrtrack.plants.mujoco_stepper.MujocoSimPlant`.  :class:`PeriodRows`
is what they share: the time base and the rows of the engine's own writer.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from wmrtrack.engine.channels import DIVERGED
from wmrtrack.plants.tracking import TRACKING, TRACKING_FIELDS
from wmrtrack.runtime.compiled import OUT_FIELDS

if TYPE_CHECKING:
    from wmrtrack.plants.wheels import WheelLoop
    from wmrtrack.report.result import Result
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["TRACKING", "TRACKING_FIELDS", "PeriodRows", "Stepper"]


class Stepper(Protocol):
    """A scenario's simulated robot, stepped period by period (see the module's docstring)."""

    scenario: Scenario
    dt: float
    """The plant step and the rows' spacing [s]."""
    n: int
    """Steps of the run (t_final / dt)."""
    period: float
    """The control period T [s]."""
    per_control: int
    """dt steps per control period."""
    k: int
    """The current step (t_k = k dt)."""
    status: int
    message: str
    wheels: WheelLoop
    """The velocity mode's wheel loop."""

    @property
    def t(self) -> float: ...

    @property
    def done(self) -> bool: ...

    @property
    def tau(self) -> tuple[float, float]:
        """(tau_L, tau_R) [N m]: the torques applied over the last step (held by :meth:`advance_held`)."""
        ...

    @tau.setter
    def tau(self, value: tuple[float, float]) -> None: ...

    def measure(self) -> tuple[float, float, float, float, float, float]:
        """(t [s], x, y [m], theta [rad], v [m/s], omega [rad/s]) at t_k, as the robot reports it."""
        ...

    def advance(self, tau_l: float, tau_r: float) -> None:
        """One control period (or what is left of the run) with the wheel torques [N m] held."""
        ...

    def advance_velocity(self, v_c: float, omega_c: float, steps: int | None = None) -> None:
        """``steps`` dt steps (default: one period) with the wheel loop tracking
        (v_c [m/s], omega_c [rad/s])."""
        ...

    def advance_held(self, steps: int = 1) -> None:
        """``steps`` dt steps with the current torques."""
        ...

    def wheel_angles(self) -> tuple[float, float, float, float]:
        """(phi_L, phi_R [rad], phi'_L, phi'_R [rad/s])."""
        ...

    def set_tracking(self, data: Sequence[float]) -> None:
        """The controller's report of this period (:data:`TRACKING_FIELDS`), for the rows."""
        ...

    def finish(self, effort: bool = True) -> None:
        """The final row again after the controller's update at t_final."""
        ...

    def fail(self, message: str) -> None:
        """End the run here as diverged with ``message``."""
        ...

    def result(self, extra: dict[str, Any] | None = None) -> Result:
        """The run so far as a Result."""
        ...


class PeriodRows:
    """What both steppers (:class:`~wmrtrack.plants.model_stepper.SimPlant`,
    :class:`~wmrtrack.plants.mujoco_stepper.MujocoSimPlant`) share: the time
    base, the controller's reported outputs and the rows the engine's own
    writer (``record`` of :func:`wmrtrack.runtime.compiled.module_for`) fills.
    A subclass sets ``_module, dt, n, per_control, k, tau, _ref_fn, _ref_args,
    _ref, _rows, _Z, _out, status, fail_t, message, controller_outputs``
    and gives :meth:`_pose` (x, y, theta, v, omega at t_k)."""

    _module: Any  # the generated module of module_for (its record)
    dt: float
    n: int
    per_control: int
    k: int
    tau: tuple[float, float]
    _ref_fn: Callable[..., None]  # fn(t, *args, out) of compiled_reference
    _ref_args: tuple[Any, ...]
    _ref: np.ndarray
    _rows: np.ndarray
    _Z: np.ndarray
    _out: np.ndarray
    status: int
    fail_t: float
    message: str
    controller_outputs: bool
    t_goal: float | None = None
    """On a path, the time [s] the controller reported its goal reached (None: not yet)."""

    def _pose(self) -> Sequence[float] | np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    @property
    def t(self) -> float:
        """The time of the current step, t_k = k dt [s]."""
        return self.k * self.dt

    @property
    def done(self) -> bool:
        """Whether t_final (or a failure) has been reached; the final row is then written."""
        return self.k >= self.n or self.status != 0

    def set_tracking(self, data: Sequence[float]) -> None:
        """The controller's outputs of this period, from a ``~/tracking`` message's
        data (:data:`TRACKING_FIELDS`), for the rows'
        commands, sliding variables and integrals."""
        g = TRACKING
        o = self._out
        for name in OUT_FIELDS:
            if name in g:
                o[OUT_FIELDS.index(name)] = data[g[name]]
        o[OUT_FIELDS.index("code")] = 0.0
        Z = self._Z
        Z[0], Z[1], Z[2] = data[g["z1"]], data[g["z2"]], data[g["t"]]
        Z[3], Z[4], Z[5], Z[6] = data[g["z1_dot"]], data[g["z2_dot"]], 1.0, self.dt
        self.controller_outputs = True
        if self.t_goal is None and len(data) > g["t_goal"] and math.isfinite(data[g["t_goal"]]):
            self.t_goal = float(data[g["t_goal"]])

    def _record_row(self, k: int, applied: bool = True) -> None:
        t = k * self.dt
        self._ref_fn(t, *self._ref_args, self._ref)
        if not self.controller_outputs:  # a controller that reports nothing of its own
            self._out[:] = math.nan
            self._Z[:] = math.nan
            applied = True
        o = self._out
        if applied:
            o[0], o[1] = self.tau
            o[2], o[3] = self.tau[0] + self.tau[1], self.tau[1] - self.tau[0]
        x, y, th, v, w = self._pose()
        self._module.record(self._rows, k, self._ref, t, x, y, th, v, w, self._Z, o)

    def _steps_left(self) -> int:
        return min(self.per_control, self.n - self.k)

    def finish(self, effort: bool = True) -> None:
        """Write the final row again after the controller's update at t_final
        (:meth:`set_tracking`): in effort mode with the torques of that update,
        as the engine's final row has them."""
        self._record_row(self.k, applied=not effort)

    def fail(self, message: str) -> None:
        """End the run here as diverged with ``message`` (e.g. a lost command)."""
        self.status, self.fail_t, self.message = DIVERGED, self.t, message
