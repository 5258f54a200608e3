"""The MuJoCo plant's stepper (extra ``mujoco``).

:class:`MujocoSimPlant` has the stepper interface
(:class:`~wmrtrack.plants.stepper.Stepper`) and steps the MuJoCo robot exactly as
:func:`wmrtrack.plants.mujoco.simulate_mujoco` does: its physics step h, the
state read by :func:`~wmrtrack.plants.mujoco_state.sense`, the torques
applied through the wheel actuators (or as generalised forces) and held
until the next command, a row every dt by the engine's row writer, so that
a lockstep run over DDS is the in-process MuJoCo run.  The result is a
:class:`~wmrtrack.plants.mujoco.MujocoResult` (wheel slip channels and their
metrics included).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from wmrtrack.engine.channels import DIVERGED, LIMIT, NCH
from wmrtrack.plants.stepper import PeriodRows
from wmrtrack.plants.wheels import WheelLoop
from wmrtrack.runtime.compiled import OUT_FIELDS, Z_FIELDS

if TYPE_CHECKING:
    from wmrtrack.plants.mujoco import MujocoResult, MujocoRobot
    from wmrtrack.runtime.robot import CompiledRobot
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["MujocoSimPlant"]


class MujocoSimPlant(PeriodRows):
    """A MuJoCo scenario's robot, stepped period by period (see the module's docstring)."""

    def __init__(self, scenario: Scenario | CompiledRobot, wheel_bandwidth: float = 50.0):
        from wmrtrack.model.mujoco_model import physics_steps
        from wmrtrack.plants.mujoco import MujocoRobot
        from wmrtrack.plants.mujoco_state import SENSED
        from wmrtrack.runtime.reference import REF_WIDTH
        from wmrtrack.runtime.robot import CompiledRobot

        # the controller's part: its row writer (record) on the ideal plant, the exact sensor
        if isinstance(scenario, CompiledRobot):
            compiled = scenario
            if compiled.part != "controller" or compiled.scenario is None:
                raise ValueError('a MuJoCo plant takes the "controller" part of a scenario\'s CompiledRobot')
        else:
            compiled = CompiledRobot.from_scenario(scenario, part="controller")
        self.compiled: CompiledRobot = compiled
        self._module = compiled.module
        self._ref_fn, self._ref_args = compiled.ref_fn, compiled.ref_args
        self.scenario: Scenario = cast("Scenario", compiled.scenario)
        sim = self.scenario.simulation
        self.robot: MujocoRobot = MujocoRobot(self.scenario)
        steps = physics_steps(self.robot.spec, sim, self.robot.model)
        self.h: float = steps[0]
        self.per_control_h: int = steps[1]
        self.per_dt: int = steps[2]
        self.dt: float = sim.dt
        self.n: int = sim.n_steps
        self.period: float = sim.control_period or sim.dt
        self.per_control: int = round(self.period / self.dt)
        self._ref = np.zeros(REF_WIDTH)
        self._rows = np.zeros((self.n + 1, NCH))
        self._sensed = np.zeros((self.n + 2, len(SENSED)))
        self._Z = np.zeros(len(Z_FIELDS))
        self._out = np.zeros(len(OUT_FIELDS))
        robot = self.scenario.robot
        self.wheels: WheelLoop = WheelLoop(
            robot.mass, robot.inertia, robot.wheel_radius, robot.half_axle, wheel_bandwidth
        )
        self.robot.place(*self.scenario.initial.state())
        self._th: float = self.scenario.initial.theta
        self.k: int = 0
        self.status: int = 0
        self.fail_t: float = math.nan
        self.message: str = "completed"
        self.controller_outputs: bool = False
        self.tau: tuple[float, float] = (0.0, 0.0)
        self._state = self._sense(0)
        mj = self.robot.mj
        self._unstable: Any = self.robot.data.warning[mj.mjtWarning.mjWARN_BADQACC]
        mj.set_mju_user_warning(lambda text: None)  # an unstable step ends the run instead

    # --- state ----------------------------------------------------------------------------

    def _sense(self, k: int) -> tuple[float, float, float, float, float]:
        from wmrtrack.plants.mujoco_state import sense

        d, hd, r = self.robot.data, self.robot.h, self.robot
        ok, x, y, th, v, w = sense(
            d.qpos, d.qvel, hd.qpos, hd.qvel, hd.left_dof, hd.right_dof, r.r, r.L, self._th, self._sensed, k
        )
        self._th = th
        if not ok:
            self.status, self.fail_t = DIVERGED, k * self.dt
            self.message = (
                f"the MuJoCo state became non-finite or exceeded {LIMIT:g} at t = {self.fail_t:.4f} s"
            )
        return x, y, th, v, w

    def _pose(self) -> Sequence[float]:
        return self._state

    def measure(self) -> tuple[float, float, float, float, float, float]:
        """(t, x, y, theta, v, omega): the state at t_k as MuJoCo's robot reports it."""
        return (self.t, *self._state)

    def wheel_angles(self) -> tuple[float, float, float, float]:
        """(phi_L, phi_R [rad], phi'_L, phi'_R [rad/s]) for ``/joint_states``."""
        d, hd = self.robot.data, self.robot.h
        m = self.robot.model
        ql, qr = m.jnt_qposadr[m.dof_jntid[hd.left_dof]], m.jnt_qposadr[m.dof_jntid[hd.right_dof]]
        return (float(d.qpos[ql]), float(d.qpos[qr]), float(d.qvel[hd.left_dof]), float(d.qvel[hd.right_dof]))

    def _apply_torques(self) -> None:
        d, hd = self.robot.data, self.robot.h
        tl, tr = self.tau
        if hd.left_ctrl >= 0:
            d.ctrl[hd.left_ctrl] = tl / hd.left_gear
            d.ctrl[hd.right_ctrl] = tr / hd.right_gear
        else:
            d.qfrc_applied[hd.left_dof] = tl
            d.qfrc_applied[hd.right_dof] = tr

    def _one(self) -> bool:
        """One dt: per_dt physics steps with the torques held, then the state read."""
        mj, m, d = self.robot.mj, self.robot.model, self.robot.data
        self._apply_torques()
        for _ in range(self.per_dt):
            mj.mj_step(m, d)
            if self._unstable.number:
                self.status, self.fail_t = DIVERGED, (self.k + 1) * self.dt
                self.message = (
                    f"MuJoCo found the simulation unstable (NaN, Inf or huge "
                    f"acceleration) at t = {self.fail_t:.4f} s"
                )
                return False
        self.k += 1
        self._state = self._sense(self.k)
        return self.status == 0

    def advance(self, tau_l: float, tau_r: float) -> None:
        """One control period (or what is left of the run) with the wheel torques held."""
        self.tau = (float(tau_l), float(tau_r))
        self.advance_held(self._steps_left())

    def advance_held(self, steps: int = 1) -> None:
        """``steps`` dt steps with the current torques (the real-time loop's dt steps)."""
        for _ in range(min(steps, self.n - self.k)):
            self._record_row(self.k)
            if not self._one():
                return
        self._record_row(self.k)

    def advance_velocity(self, v_c: float, omega_c: float, steps: int | None = None) -> None:
        """``steps`` dt steps (default: one control period) with the wheel loop
        tracking (v_c, omega_c); the rows record the loop's torques."""
        n = self._steps_left() if steps is None else min(steps, self.n - self.k)
        for _ in range(n):
            v, w = self._state[3], self._state[4]
            self.tau = self.wheels.torques(v_c, omega_c, v, w, self.dt)
            self._record_row(self.k)
            if not self._one():
                return
        self._record_row(self.k)

    def result(self, extra: dict[str, Any] | None = None) -> MujocoResult:
        """The run as a :class:`~wmrtrack.plants.mujoco.MujocoResult` (the rows up to
        the current step; metrics as the engine accumulates them, with wheel slip)."""
        from wmrtrack.plants.mujoco import SLIP, MujocoResult
        from wmrtrack.report.result import result_from_rows

        last = self.k
        slip = self._sensed[: last + 1, 5:]
        result = result_from_rows(
            self._rows[: last + 1],
            self.scenario,
            self.status,
            self.message,
            stopped=self.status != 0 or last < self.n,
            kind=MujocoResult,
            extra_channels={name: slip[:, q] for q, name in enumerate(SLIP)},
            path=self.compiled.path,
            t_goal=self.t_goal,
        )
        result.extra["plant"] = {"physics_step": self.h, "fail_t": self.fail_t}
        if extra:
            result.extra.update(extra)
        return result
