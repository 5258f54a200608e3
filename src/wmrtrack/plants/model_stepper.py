"""The Eq 3 plant's stepper: the scenario's plant stepped one control period at a time, and its run's Result.

:class:`SimPlant` integrates the scenario's plant (Eq 3 with its effects:
the ``plant`` component of the scenario's kernel, with the batch's plant
table, so the true robot of an uncertain scenario) exactly as the engine's
kernel does in its sampled-data mode (``[simulation] control_period``):
one RK4 step per ``dt``, the controls held over all four stages, the plant
evaluated at t_k + a_s dt.  A whole period (its dt steps, the velocity
mode's wheel loop, the wheel angles and the rows) is one compiled call,
``period`` of the runtime module on the scenario's components
(:mod:`wmrtrack.runtime.compiled`), so nothing of the dynamics is written
here and no Python runs per ``dt``; the rows are the engine's own row writer's
(``record``), with the reference at t_k taken from a grid of the run's step
times computed once, and the measurements go through the scenario's sensor
component (``measure``).

A run is a sequence of periods (:class:`~wmrtrack.plants.stepper.Stepper`):
:meth:`SimPlant.measure` (the state as the robot's odometry reports it), the
controller's answer, then :meth:`SimPlant.advance` with the torques (effort
mode) or :meth:`SimPlant.advance_velocity` with the commanded velocities
(velocity mode, through the wheel loop of
:class:`~wmrtrack.plants.wheels.WheelLoop`), until :attr:`SimPlant.done`;
:meth:`SimPlant.result` is the run's :class:`~wmrtrack.report.result.Result`,
like ``simulate``'s.  A MuJoCo plant has the same interface in
:mod:`wmrtrack.plants.mujoco_stepper`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from wmrtrack.engine.channels import DIVERGED, LIMIT, NCH, STATE
from wmrtrack.plants.stepper import PeriodRows
from wmrtrack.plants.wheels import WheelLoop
from wmrtrack.runtime.compiled import OUT_FIELDS, Z_FIELDS
from wmrtrack.runtime.cstep import INPUTS
from wmrtrack.runtime.reference import REF_WIDTH

if TYPE_CHECKING:
    from wmrtrack.report.result import Result
    from wmrtrack.runtime.robot import CompiledRobot
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["SimPlant"]


def _reference_grid(
    reference: Any, ref_fn: Callable[..., None], ref_args: tuple[Any, ...], compiled: bool, n: int, dt: float
) -> np.ndarray:
    """The reference at t_k = k dt [s], k = 0 .. n, (n + 1, REF_WIDTH): the rows'
    reference, by the very function ``ref_fn`` (``compiled_reference``'s) that
    gives it at any t: one compiled call over the grid where it is numba code,
    else ``ref_fn`` at each t_k (a reference known only by its ``evaluate``)."""
    from wmrtrack.reference.compiled import table_of

    if compiled:
        return np.ascontiguousarray(table_of(reference, np.arange(n + 1) * dt))
    grid = np.empty((n + 1, REF_WIDTH))
    for k in range(n + 1):
        ref_fn(k * dt, *ref_args, grid[k])
    return grid


_PERIODS: dict = {}


def _c_period(module: Any) -> Any:
    """The C build of ``period_packed`` of a runtime module (a
    :class:`~wmrtrack.runtime.cstep.CStep`: its context binds the arrays once,
    a call packs the six numbers), by ``$WMRTRACK_ENGINE`` as
    :func:`wmrtrack.compile.native.native_function` chooses: None (numba's
    ``period`` is called) under ``numba``, or under ``auto`` where no compiler
    works or a component is outside the translator's subset (one notice), which
    under ``c`` is a :class:`~wmrtrack.errors.ScenarioError`.  Remembered per process."""
    from wmrtrack.compile import native
    from wmrtrack.compile.translate import F, I, arr
    from wmrtrack.runtime.cstep import CStep, c_source

    choice = native.engine_choice()
    if choice == "numba":
        return None
    A1, A2 = arr(1), arr(2)
    types = [F] * 6 + [A1, A1, A1, A2, A2, A2, A1, A1, A1, arr(1, I)]
    key = (choice, module.__name__)
    with native._LOCK:
        if key in _PERIODS:
            return _PERIODS[key]
        fn = module.period_packed
        try:
            made = native.native_library(
                "cperiod",
                [module.__name__, "period_packed", repr(types)],
                lambda: c_source(fn, types),
                lambda lib, info: CStep(lib, types, info),
                {"module": module.__name__, "function": "period_packed"},
            )
        except native.EngineError as err:
            if choice == "c":
                from wmrtrack.errors import ScenarioError

                raise ScenarioError([f"WMRTRACK_ENGINE=c: {err}"]) from None
            native.notice(f"{err}; the numba engine is used")
            made = None
        _PERIODS[key] = made
        return made


class SimPlant(PeriodRows):
    """A scenario's robot, stepped period by period (see the module's docstring).

    ``wheel_bandwidth`` [rad/s] sets the velocity mode's wheel loop.
    """

    def __init__(self, scenario: Scenario | CompiledRobot, wheel_bandwidth: float = 50.0):
        from wmrtrack.engine.rows import KINDS
        from wmrtrack.runtime.robot import CompiledRobot

        # the robot: the runtime module on the scenario's components, its tables, the reference
        if isinstance(scenario, CompiledRobot):
            if scenario.part != "robot" or scenario.scenario is None:
                raise ValueError('a SimPlant takes the "robot" part of a scenario\'s CompiledRobot')
            compiled = scenario
        else:
            compiled = CompiledRobot.from_scenario(scenario)
        self.compiled: CompiledRobot = compiled
        self._module = compiled.module
        self._tables = dict(zip(KINDS, compiled.tables))
        self.scenario: Scenario = cast("Scenario", compiled.scenario)
        reference = compiled.reference
        self._ref_fn, self._ref_args = compiled.ref_fn, compiled.ref_args

        sim = self.scenario.simulation
        self.dt: float = sim.dt
        self.n: int = sim.n_steps
        self.period: float = sim.control_period or sim.dt
        self.per_control: int = round(self.period / self.dt)
        self._ref = np.zeros(REF_WIDTH)
        self._ref_grid = _reference_grid(
            reference, self._ref_fn, self._ref_args, compiled.ref_compiled, self.n, self.dt
        )
        self._rows = np.zeros((self.n + 1, NCH))
        self._Z = np.zeros(len(Z_FIELDS))
        self._out = np.zeros(len(OUT_FIELDS))
        robot = self.scenario.robot
        self.wheels: WheelLoop = WheelLoop(
            robot.mass, robot.inertia, robot.wheel_radius, robot.half_axle, wheel_bandwidth
        )
        self.X: np.ndarray = np.array(self.scenario.initial.state()[:5], dtype=np.float64)
        self.k: int = 0
        self._phi = np.zeros(2)  # wheel angles [rad], by the trapezoidal rule
        self._tau = np.zeros(2)  # the torques applied [N m]
        self._res = np.zeros(2, dtype=np.int64)  # period's steps done, failed state entry
        self.status: int = 0
        self.fail_t: float = math.nan
        self.message: str = "completed"
        self.controller_outputs: bool = False
        self._period = self._module.period
        self._sensor = self._module.measure
        self._c = _c_period(self._module)
        self.engine: str = "numba" if self._c is None else "c"
        """Which engine runs the periods: ``c`` (the C build of ``period``) or ``numba``."""
        self._bound: np.ndarray | None = None  # the wheel loop's array the C context points into
        self._ctx: Any = None  # the C context (bytes) and its address
        self._address: Any = None
        self._sensor(0.0, self.X, self._tables["sensor"])  # compile (or load) before the first period
        self._run(0, 0, 0.0, 0.0)  # row 0

    # --- one period -------------------------------------------------------------------------

    def _pose(self) -> np.ndarray:
        return self.X

    @property
    def tau(self) -> tuple[float, float]:  # pyright: ignore[reportIncompatibleVariableOverride]
        """(tau_L, tau_R) [N m]: the torques applied over the last step (held by
        :meth:`advance_held`)."""
        return float(self._tau[0]), float(self._tau[1])

    @tau.setter
    def tau(self, value: Sequence[float]) -> None:  # pyright: ignore[reportIncompatibleVariableOverride]
        self._tau[0], self._tau[1] = value

    def measure(self) -> tuple[float, float, float, float, float, float]:
        """(t, x, y, theta, v, omega): the state at t_k through the scenario's sensor."""
        t = self.t
        x, y, th, v, w = self._sensor(t, self.X, self._tables["sensor"])
        return t, x, y, th, v, w

    def wheel_speeds(self) -> tuple[float, float]:
        """(phi'_L, phi'_R) [rad/s] of the rolling wheels at the current state."""
        r, L = self.wheels.wheel_radius, self.wheels.half_axle
        v, w = self.X[3], self.X[4]
        return (v - L * w) / r, (v + L * w) / r

    def wheel_angles(self) -> tuple[float, float, float, float]:
        """(phi_L, phi_R [rad], phi'_L, phi'_R [rad/s]) for ``/joint_states``."""
        wl, wr = self.wheel_speeds()
        return self._phi[0], self._phi[1], wl, wr

    def _run(self, steps: int, velocity: int, v_c: float, omega_c: float) -> None:
        """``steps`` plant steps and their rows in one compiled call (``period`` of
        :mod:`wmrtrack.runtime.compiled`), then the row at the end (none after a failure)."""
        res = self._res
        if self._c is not None:
            if self.wheels.array is not self._bound:  # bind once (again for another wheel loop)
                self._bind()
            flags = velocity + (2 if self.controller_outputs else 0)
            INPUTS.pack_into(self._ctx, 0, self.k, steps, self.dt, v_c, omega_c, flags)
            self._c.packed(self._address)
        else:
            self._numba_period(steps, velocity, v_c, omega_c)
        self.k += int(res[0])
        q = int(res[1])
        if q >= 0:
            self.status, self.fail_t = DIVERGED, (self.k + 1) * self.dt
            self.message = (
                f"state {STATE[q]} became non-finite or exceeded {LIMIT:g} at t = {self.fail_t:.4f} s"
            )

    def _bind(self) -> None:
        """The C context on this plant's arrays (``period_packed``'s, in order)."""
        assert self._c is not None
        self._bound = self.wheels.array
        arrays = [self.X, self._bound, self._tau, self._tables["plant"], self._ref_grid]
        arrays += [self._rows, self._Z, self._out, self._phi, self._res]
        self._ctx, self._address = self._c.bind(arrays)

    def _numba_period(self, steps: int, velocity: int, v_c: float, omega_c: float) -> None:
        self._period(
            self.k,
            steps,
            self.dt,
            self.X,
            velocity,
            v_c,
            omega_c,
            self.wheels.array,
            self._tau,
            self._tables["plant"],
            self._ref_grid,
            self._rows,
            self._Z,
            self._out,
            1 if self.controller_outputs else 0,
            self._phi,
            self._res,
        )

    def advance(self, tau_l: float, tau_r: float) -> None:
        """One control period (or what is left of the run) with the wheel torques held."""
        self._tau[0], self._tau[1] = tau_l, tau_r
        self._run(self._steps_left(), 0, 0.0, 0.0)

    def advance_velocity(self, v_c: float, omega_c: float, steps: int | None = None) -> None:
        """``steps`` plant steps (default: one control period) with the wheel loop
        tracking (v_c [m/s], omega_c [rad/s]); the rows record the loop's torques."""
        n = self._steps_left() if steps is None else min(steps, self.n - self.k)
        self._run(n, 1, v_c, omega_c)

    def advance_held(self, steps: int = 1) -> None:
        """``steps`` plant steps with the current torques (the real-time loop's dt steps)."""
        self._run(min(steps, self.n - self.k), 0, 0.0, 0.0)

    # --- the run ----------------------------------------------------------------------------

    def result(self, extra: dict[str, Any] | None = None) -> Result:
        """The run as a :class:`~wmrtrack.report.result.Result` (the rows up to
        the current step; metrics as the engine accumulates them)."""
        from wmrtrack.report.result import Result, result_from_rows

        last = self.k
        result = result_from_rows(
            self._rows[: last + 1],
            self.scenario,
            self.status,
            self.message,
            stopped=self.status != 0 or last < self.n,
            kind=Result,
            path=self.compiled.path,
            t_goal=self.t_goal,
        )
        if extra:
            result.extra.update(extra)
        return result
