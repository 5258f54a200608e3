"""The runtime controller: the engine's steering law, velocity law and
actuator, one control update per call, for a physics engine or a robot."""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from wmrtrack.engine.rows import moves_at_commands
from wmrtrack.jit import dispatcher_of
from wmrtrack.runtime.compiled import G_FIELDS, OUT_FIELDS, Z_FIELDS, g_row
from wmrtrack.runtime.reference import REF_WIDTH
from wmrtrack.runtime.robot import CompiledRobot

if TYPE_CHECKING:
    from wmrtrack.reference.compiled import Evaluable
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["Controller"]

_CODE = OUT_FIELDS.index("code")
_G = {name: k for k, name in enumerate(G_FIELDS)}


class Controller:
    """A scenario's controller, stepped by the caller's loop: the ``"controller"``
    part of a :class:`~wmrtrack.runtime.robot.CompiledRobot`
    (:meth:`from_scenario` makes it).

    ``step(t, x, y, theta, v, omega) -> (tau_l, tau_r)`` [N m] (on a
    kinematic plant the command (v_c, omega_c): :attr:`returns`) runs one
    update at time t [s] (since the start of the reference) from the
    measured pose (x, y [m], theta [rad]) and velocities (forward speed v
    [m/s], yaw rate omega [rad/s]): the reference at t (compiled,
    :mod:`wmrtrack.runtime.reference`), the steering law, the velocity law
    with its own state (the ISMC integrals of Eq 11) and the actuator's
    torque limits with anti-windup, by the engine's own compiled
    evaluation (:mod:`wmrtrack.runtime.compiled`).  Call it once per
    :attr:`period` (``[simulation] control_period``, else ``dt``) and apply
    the torques until the next call: this is the engine's zero-order hold,
    and on the ideal plant the torques equal ``simulate``'s with that
    ``control_period``.  The integrals advance over the time between calls
    with the rates of the previous update, so t must not go back (call
    :meth:`reset` to start over).  The measurements are taken as given: a
    ``[sensor]``'s noise belongs to the plant, not to the controller.

    The gains are those the engine runs: the nominal ``[robot]``, rule gains
    (Eq 21-22) chosen from the scenario's ``[initial]`` state.  Nothing is
    allocated per step.

    On a ``path`` reference the step first does what the engine does before
    a step (``update_path`` of :mod:`wmrtrack.runtime.compiled`): a sampled
    law (``rpp``, ``mppi``) samples at the first step and then once per its
    ``period`` (:attr:`steer_period`; a step within half a control period
    of the instant counts as at it), on the path, its own state and working
    memory, and its commands are held in between; a continuous law's goal
    checker looks every ``[goal] period``.  From the goal on
    (:attr:`t_goal`) the command is (0, 0).  On a kinematic plant a sampled
    law's :attr:`period` is its own: its command changes only then.

    Engines (``$WMRTRACK_ENGINE`` when the Controller is made, as the batch
    engine's; :attr:`engine`): on C a step is one call of the reference and
    the update translated together to C (:mod:`wmrtrack.runtime.cstep`), on
    this Controller's own context (its arrays bound once), with numba's bits;
    else, and for a reference evaluated from Python, the two numba calls.
    Controllers are independent of each other, in one thread or several; one
    Controller is not to be stepped from two threads at once.  :meth:`record`
    runs on :meth:`step`'s engine.  On C, numba is not imported.
    """

    def __init__(self, robot: CompiledRobot):
        if robot.part != "controller":
            raise ValueError(
                'a Controller takes a CompiledRobot of part "controller" (the ideal plant, '
                f"the exact sensor), not {robot.part!r}"
            )
        self.robot: CompiledRobot = robot
        """The compiled robot this controller steps (:class:`~wmrtrack.runtime.robot.CompiledRobot`)."""
        self._module = robot.module
        self._update = robot.module.update
        self._tables = robot.tables
        self._ref_fn = robot.ref_fn
        self._ref_call = robot.ref_fn  # numba's calls: its dispatcher (_bind_c)
        self._ref_args = robot.ref_args
        self._ref = np.zeros(REF_WIDTH)
        self._ref_rec = np.zeros(REF_WIDTH)
        self._H = np.zeros((1, 6))
        self._Z = np.zeros(len(Z_FIELDS))
        self._out = np.zeros(len(OUT_FIELDS))
        self.dt: float = robot.dt
        """The step [s] by which the integrals advance between updates (the engine's dt)."""
        self.scenario: Scenario | None = robot.scenario
        self.returns: str = (
            "command" if robot.scenario is not None and moves_at_commands(robot.scenario) else "torques"
        )
        """What :meth:`step` returns: ``"torques"`` (tau_L, tau_R) [N m], or on a
        plant that moves at the commands (``[plant] type = "kinematic"``, no
        velocity law) ``"command"`` (v_c [m/s], omega_c [rad/s])."""
        steer = robot.steer
        self.on_path: bool = steer is not None and int(steer.spans[0, 1]) > 0
        """Whether the controller follows a path (a sampled law, or a goal checker)."""
        self.steer_period: float = float(steer.spans[0, 2]) * robot.dt if self.on_path else 0.0  # pyright: ignore[reportOptionalMemberAccess]
        """A sampled steering law's period [s]; 0.0 for a continuous law."""
        self.period: float = robot.period
        """The control period [s] the controller is designed to be called at."""
        if self.returns == "command" and self.steer_period > 0.0:
            self.period = self.steer_period
        self._path_arrays: tuple[np.ndarray, ...] = ()
        if self.on_path:
            assert steer is not None
            self._S0 = np.ascontiguousarray(steer.state[0], dtype=np.float64)
            # a call within half a period of an instant is at it
            self._G = g_row(self.steer_period, float(steer.spans[0, 3]) * robot.dt, 0.5 * self.period)
            self._G0 = self._G.copy()
            self._path_arrays = (
                np.ascontiguousarray(steer.paths, dtype=np.float64),
                self._S0.copy(),
                np.zeros(max(steer.scratch, 1)),
                np.zeros(4),  # the held commands
                self._G,
            )
            self._update = robot.module.update_path  # its numba call: update's, then the path's arrays
        if self.returns == "command":
            self.step = self._command_step  # the torques' step stays as lean as it was
        self._bind_c()
        self.reset()

    def _bind_c(self) -> None:
        """The C step (:mod:`wmrtrack.runtime.cstep`) on this controller's own
        context, or numba's two calls (:attr:`engine`)."""
        from wmrtrack.compile.native import engine_choice
        from wmrtrack.runtime.cstep import INPUTS, controller_step

        self._choice = engine_choice()  # record's library follows the step's choice
        self._cstep = controller_step(self._module, self._ref_fn, self._ref_args, self.on_path)
        self._crecord: Any = False  # record's C library: built at the first record (None: numba's)
        self._rec: tuple[Any, ...] | None = None  # the rows bound to it, and its call
        self._c_fn: Callable[..., None] | None = None
        self._ctx: Any = None
        self._c_address: Any = None
        if self._cstep is not None:
            arrays = [
                *self._ref_args,
                self._ref,
                *self._tables,
                self._H,
                self._Z,
                self._out,
                *self._path_arrays,
            ]
            # this controller's own context, pointing into its arrays (kept by self)
            self._ctx, self._c_address = self._cstep.bind(arrays)
            self._c_pack = INPUTS.pack_into
            self._c_fn = self._cstep.packed
        else:  # numba's two calls, straight to its dispatchers
            self._update = dispatcher_of(self._update)
            self._ref_call = dispatcher_of(self._ref_fn)

    @property
    def engine(self) -> str:
        """``"c"`` when :meth:`step` is one call of the C engine's step
        (:mod:`wmrtrack.runtime.cstep`), ``"numba"`` when it is numba's two calls
        (``$WMRTRACK_ENGINE``, no compiler, a reference evaluated from Python);
        the same bits either way."""
        return "numba" if self._c_fn is None else "c"

    @classmethod
    def from_scenario(cls, scenario: Scenario, reference: Evaluable | None = None) -> Controller:
        """The controller of ``scenario`` (``[steering]``, ``[velocity]`` on the
        nominal ``[robot]``, ``[actuator]``, ``[reference]`` or ``reference``,
        an object with ``evaluate(t)``; ``[simulation] control_period``)."""
        return cls(CompiledRobot.from_scenario(scenario, reference, part="controller"))

    def record(
        self, rows: np.ndarray, k: int, t: float, x: float, y: float, theta: float, v: float, omega: float
    ) -> None:
        """Write row ``k`` of ``rows`` (``channels.CHANNELS``) at t [s] with the
        engine's own row writer: the state given, the reference and the tracking
        errors at t, the outputs held since the last update and the integrals
        advanced to t.  For plants simulated elsewhere (:mod:`wmrtrack.plants.mujoco`).

        On the C engine (:attr:`engine`) one call of ``record_at``
        (:func:`~wmrtrack.runtime.cstep.controller_record`, built at the first
        record) for a C-contiguous float64 ``rows``, its pointer bound while
        the same array is passed; else numba's calls, with the same bits."""
        n = len(rows)
        if not -n <= k < n:  # compiled code does not check: it would write past the rows
            raise IndexError(f"row {k} of {n} rows")
        k %= n
        bound = self._bound_rows(rows) if self._c_fn is not None else None
        if bound is not None:
            pack, ctx, address, fn = bound
            pack(ctx, 0, k, t, x, y, theta, v, omega)
            fn(address)
            return
        ref = self._ref
        if t != self._Z[2]:  # else the last update's reference is at t already
            ref = self._ref_rec
            self._ref_call(t, *self._ref_args, ref)
        self._module.record(rows, k, ref, t, x, y, theta, v, omega, self._Z, self._out)

    def _bound_rows(self, rows: np.ndarray) -> tuple[Any, ...] | None:
        """(pack, context, address, call) of the C ``record_at`` on ``rows``
        (bound again when another array comes), or None: numba's calls."""
        if self._rec is not None and self._rec[0] is rows:
            return self._rec[1]
        if not (
            isinstance(rows, np.ndarray)
            and rows.ndim == 2
            and rows.dtype == np.float64
            and rows.flags.c_contiguous
            and rows.flags.writeable
        ):
            return None
        if self._crecord is False:
            from wmrtrack.runtime.cstep import controller_record

            self._crecord = controller_record(self._module, self._ref_fn, self._ref_args, self._choice)
        rec = self._crecord
        if rec is None:
            return None
        ctx, address = rec.bind([*self._ref_args, self._ref, self._ref_rec, rows, self._Z, self._out])
        self._rec = (rows, (rec.inputs.pack_into, ctx, address, rec.packed))
        return self._rec[1]

    def reset(self) -> None:
        """Back to the start: integrals zero, nothing held."""
        self._Z[:] = 0.0
        self._Z[Z_FIELDS.index("dt")] = self.dt
        self._H[:] = 0.0
        self._out[:] = 0.0
        if self.on_path:  # the law's state at the start, nothing held, no goal, not started
            _paths, S, _scratch, Hs, G = self._path_arrays
            S[:] = self._S0
            Hs[:] = 0.0
            G[:] = self._G0

    def step(self, t: float, x: float, y: float, theta: float, v: float, omega: float) -> tuple[float, float]:
        """One control update at t [s]; returns (tau_L, tau_R) [N m], or (v_c [m/s],
        omega_c [rad/s]) where :attr:`returns` is ``"command"``."""
        c_fn = self._c_fn
        if c_fn is not None:  # one C call on this controller's context (cstep.CStep.step)
            try:
                self._c_pack(self._ctx, 0, t, x, y, theta, v, omega)
            except struct.error as err:  # numba's dispatcher raises a TypeError
                raise TypeError(f"Controller.step takes six numbers: {err}") from None
            c_fn(self._c_address)
        else:
            ref = self._ref
            self._ref_call(t, *self._ref_args, ref)
            s, vl, p, a, n = self._tables
            self._update(
                ref, t, x, y, theta, v, omega, s, vl, p, a, n, self._H, self._Z, self._out, *self._path_arrays
            )
        out = self._out
        return out[0], out[1]

    def _command_step(
        self, t: float, x: float, y: float, theta: float, v: float, omega: float
    ) -> tuple[float, float]:
        """:meth:`step` where :attr:`returns` is ``"command"``: (v_c [m/s], omega_c [rad/s])."""
        Controller.step(self, t, x, y, theta, v, omega)
        out = self._out
        return out[6], out[7]

    @property
    def path(self) -> np.ndarray | None:
        """The (n, 3) path (x, y, yaw [m, rad]) the controller follows; None off a path."""
        return self.robot.path

    @property
    def t_goal(self) -> float | None:
        """The time [s] of the first update at which the goal held (a path's
        goal checker, Nav2's SimpleGoalChecker); None before, and off a path."""
        if not self.on_path:
            return None
        t = float(self._G[_G["t_goal"]])
        return t if t >= 0.0 else None

    @property
    def outputs(self) -> dict[str, float]:
        """The last update's :data:`~wmrtrack.runtime.compiled.OUT_FIELDS`."""
        return dict(zip(OUT_FIELDS, self._out.tolist()))

    @property
    def z(self) -> tuple[float, float]:
        """The velocity law's own states (z1, z2) as of the last update."""
        return float(self._Z[0]), float(self._Z[1])

    @property
    def singular(self) -> bool:
        """Whether the steering law was undefined at the last update (the
        engine stops a robot there; the torques returned are then not meaningful)."""
        return self._out[_CODE] != 0.0

    @property
    def reference(self) -> np.ndarray:
        """The reference at the last update: ``REF_COLUMNS``, cos and sin of theta_d."""
        return self._ref.copy()
