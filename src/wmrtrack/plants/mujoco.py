"""Closed-loop runs on the MuJoCo plant (extra ``mujoco``; its backend:
:class:`wmrtrack.plants.registry.MujocoBackend`).

:func:`simulate_mujoco` steps MuJoCo at its physics step h (``[simulation]
dt`` for the generated robot, the MJCF's timestep for ``mjcf``) and, every
control period T (``[simulation] control_period``, else dt; a whole multiple
of h), reads the robot's state as a robot's own estimator would report it
and applies :meth:`wmrtrack.runtime.Controller.step`'s torques, held until
the next period: the very object a real robot runs.  The state read:

* x, y: the free joint's position; theta: the yaw of its quaternion
  (continuous, unwrapped from step to step);
* v = vx cos(theta) + vy sin(theta), the forward speed; omega = the yaw rate.

Every dt a row of the usual ``channels.CHANNELS`` is recorded (the engine's
own row writer), so the result is a :class:`~wmrtrack.report.result.Result`
like any run, with the same metrics (accumulated on the same samples t_k =
k dt, k < n, as the engine's kernel accumulates them) and three more
channels, the wheel slip [m/s] (:data:`SLIP`, also columns of
the time-series file after the usual ones, :class:`MujocoResult`):
``slip_l = r phi'_L - (v - L omega)``, ``slip_r = r phi'_R - (v + L omega)``
(surface speed of the wheel minus the ground speed of its centre along the
heading) and ``lateral = -vx sin(theta) + vy cos(theta)`` (Eq 3's
nonholonomic constraint), with their RMS and peaks in the metrics.  MuJoCo
runs single-threaded and deterministically: the same scenario gives the
same time series bit for bit.

:func:`simulate_mujoco_many` runs a list of scenarios here;
:func:`mujoco_summaries` (:func:`wmrtrack.plants.summaries.run_summaries`)
runs them on an executor (:mod:`wmrtrack.execute`) and returns their
summaries, for studies over MuJoCo robots.  :class:`MujocoRobot` is one
MuJoCo robot (model, data, where its state is); the period-by-period
stepper is :class:`wmrtrack.plants.mujoco_stepper.MujocoSimPlant`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from wmrtrack.engine.channels import DIVERGED, LIMIT, NCH
from wmrtrack.errors import Problem, ScenarioError
from wmrtrack.model.mujoco_model import physics_steps
from wmrtrack.plants.mujoco_state import SENSED, sense
from wmrtrack.plants.summaries import SUMMARY_KEYS, run_summaries
from wmrtrack.plants.summaries import summaries_task as _summaries_task
from wmrtrack.report.result import Result

if TYPE_CHECKING:
    from distributed import Client

    from wmrtrack.execute import Executor
    from wmrtrack.model.mujoco_model import MujocoHandles
    from wmrtrack.model.mujoco_spec import MujocoPlant
    from wmrtrack.reference.compiled import Evaluable
    from wmrtrack.scenario.scenario import Scenario

__all__ = [
    "SLIP",
    "SUMMARY_KEYS",
    "MujocoResult",
    "MujocoRobot",
    "mujoco_summaries",
    "simulate_mujoco",
    "simulate_mujoco_many",
    "summaries_task",
]

SLIP = SENSED[5:]
"""Wheel slip channels of a :class:`MujocoResult` [m/s]."""


class MujocoResult(Result):
    """A run on the MuJoCo plant: a :class:`~wmrtrack.report.result.Result`
    whose time series also hold the wheel slip channels (:data:`SLIP`),
    written after the usual columns of the time-series file."""


class MujocoRobot:
    """One MuJoCo robot: model, data, where its state is, how torques go in."""

    def __init__(self, scenario: Scenario):
        from wmrtrack.model.mujoco_model import MujocoError, _mujoco, load_model

        mujoco = _mujoco()
        spec = cast("MujocoPlant", scenario.plant)  # a MuJoCo [plant]
        self.spec: MujocoPlant = spec
        self.model: Any  # mujoco.MjModel
        self.h: MujocoHandles
        try:
            self.model, self.h = load_model(spec, scenario.simulation.dt)
        except MujocoError as err:
            raise ScenarioError([Problem(("plant",), f"[plant] {err}")]) from None
        self.mj: Any = mujoco
        self.data: Any = mujoco.MjData(self.model)  # mujoco.MjData
        eff = spec.resolve(scenario.robot)
        self.r: float = eff.wheel_radius
        self.L: float = eff.half_axle

    def place(self, x: float, y: float, th: float, v: float, w: float) -> None:
        """The initial state: pose, body velocity, wheels rolling without slip."""
        m, d, h = self.model, self.data, self.h
        self.mj.mj_resetData(m, d)
        q = h.qpos
        d.qpos[q] = x
        d.qpos[q + 1] = y
        d.qpos[q + 3 : q + 7] = (math.cos(th / 2), 0.0, 0.0, math.sin(th / 2))
        d.qvel[h.qvel] = v * math.cos(th)
        d.qvel[h.qvel + 1] = v * math.sin(th)
        d.qvel[h.qvel + 5] = w
        d.qvel[h.left_dof] = (v - self.L * w) / self.r
        d.qvel[h.right_dof] = (v + self.L * w) / self.r
        self.mj.mj_forward(m, d)


def simulate_mujoco(scenario: Scenario, reference: Evaluable | None = None) -> MujocoResult:
    """Run ``scenario`` (a MuJoCo ``[plant]``) on MuJoCo with its
    :class:`~wmrtrack.runtime.Controller`; returns a :class:`~wmrtrack.report.result.Result`.
    ``reference`` (an object with ``evaluate(t)``) overrides ``[reference]``."""
    from wmrtrack.engine.channels import SINGULAR
    from wmrtrack.engine.run import describe_failure
    from wmrtrack.report.result import result_from_rows
    from wmrtrack.runtime.controller import Controller

    sim = scenario.simulation
    robot = MujocoRobot(scenario)
    h, per_control, per_dt = physics_steps(robot.spec, scenario.simulation, robot.model)
    ctl = Controller.from_scenario(scenario, reference)
    record = ctl.record
    n = sim.n_steps
    rows = np.zeros((n + 1, NCH))
    sensed = np.zeros((n + 2, len(SENSED)))  # a row per record, then one for the other steps
    mj, model, data, hd = robot.mj, robot.model, robot.data, robot.h
    qpos, qvel, ctrl, qfrc = data.qpos, data.qvel, data.ctrl, data.qfrc_applied
    qa, va, ld, rd = hd.qpos, hd.qvel, hd.left_dof, hd.right_dof
    lc, rc, lg, rg = hd.left_ctrl, hd.right_ctrl, hd.left_gear, hd.right_gear
    r, L = robot.r, robot.L
    robot.place(*scenario.initial.state())
    th = scenario.initial.theta
    status, fail_t = 0, math.nan
    message = "completed"
    last = 0
    total = n * per_dt
    # MuJoCo resets an unstable simulation and goes on: here that ends the run as
    # diverged, and its warning (stderr, MUJOCO_LOG.TXT) is the run's message instead
    unstable = data.warning[mj.mjtWarning.mjWARN_BADQACC]
    previous = mj.get_mju_user_warning()
    mj.set_mju_user_warning(lambda text: None)
    try:
        for step in range(total + 1):
            t = step * h
            recorded = step % per_dt == 0
            k = step // per_dt if recorded else n + 1
            ok, x, y, th, v, w = sense(qpos, qvel, qa, va, ld, rd, r, L, th, sensed, k)
            if not ok:
                status, fail_t = DIVERGED, t
                message = f"the MuJoCo state became non-finite or exceeded {LIMIT:g} at t = {t:.4f} s"
                break
            control = step % per_control == 0
            if control:
                tl, tr = ctl.step(t, x, y, th, v, w)
                if ctl.singular:
                    status, fail_t = SINGULAR, t
                    message = describe_failure(SINGULAR, t, -1)
                if lc >= 0:
                    ctrl[lc] = tl / lg
                    ctrl[rc] = tr / rg
                else:
                    qfrc[ld] = tl
                    qfrc[rd] = tr
            if recorded:
                last = k
                record(rows, k, t, x, y, th, v, w)
            if status:
                break
            if step < total:
                mj.mj_step(model, data)
                if unstable.number:
                    status, fail_t = DIVERGED, t + h
                    message = (
                        f"MuJoCo found the simulation unstable (NaN, Inf or huge acceleration) "
                        f"at t = {t + h:.4f} s"
                    )
                    break
    finally:
        mj.set_mju_user_warning(previous)
    sc = ctl.scenario
    assert sc is not None  # a controller from_scenario has its scenario
    slip = sensed[: last + 1, 5:]
    result = result_from_rows(
        rows[: last + 1],
        sc,
        status,
        message,
        stopped=status != 0,
        extra_channels={name: slip[:, q] for q, name in enumerate(SLIP)},
        kind=MujocoResult,
        path=ctl.path,
        t_goal=ctl.t_goal,
    )
    result.extra["plant"] = {"physics_step": h, "fail_t": fail_t}
    return result


def simulate_mujoco_many(scenarios: Iterable[Scenario]) -> list[MujocoResult]:
    """:func:`simulate_mujoco` of each scenario, in order, in this process
    (whole :class:`~wmrtrack.report.result.Result` objects)."""
    return [simulate_mujoco(sc) for sc in scenarios]


def summaries_task(scenarios: Iterable[Scenario], threads: int = 1) -> list[dict[str, Any]]:
    """:func:`simulate_mujoco` of each of ``scenarios``, as its summary
    (:data:`SUMMARY_KEYS`; :func:`wmrtrack.plants.summaries.summaries_task`)."""
    return _summaries_task(scenarios, simulate_mujoco, threads)


def mujoco_summaries(
    scenarios: Iterable[Scenario],
    executor: Executor | Client | None = None,
    per_task: int = 4,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Run MuJoCo scenarios on an executor (:mod:`wmrtrack.execute`: None = this
    process; local worker processes or Dask), ``per_task`` runs per task; the
    summaries (status, message, final values, metrics with wheel slip, gains)
    in the order of ``scenarios``, the same whatever the executor;
    ``progress(done, total)`` counts finished runs
    (:func:`wmrtrack.plants.summaries.run_summaries` of :func:`simulate_mujoco`)."""
    return run_summaries(scenarios, simulate_mujoco, executor, per_task, progress)
