"""python-control export: a scenario as ``control.nlsys`` (extra ``control``).

:func:`to_nlsys` gives, from the engine's compiled components
(:mod:`wmrtrack.runtime.compiled`, the same ``evaluate`` the kernel runs):

* ``part="closed-loop"``: the continuous closed loop, states
  ``x, y, theta, v, omega, z1, z2`` (the engine's), no inputs, outputs the
  states and the wheel torques ``tau_l, tau_r``; the reference is the
  scenario's, at the solver's t (compiled, :mod:`wmrtrack.runtime.reference`).
  The controller is evaluated at every t, as ``simulate`` runs a scenario
  without ``control_period``;
* ``part="controller"``: the controller alone, states ``z1, z2`` (the velocity
  law's own), inputs the measured ``x, y, theta, v, omega`` and the reference
  ``x_d, y_d, theta_d, v_d, omega_d, v_d_dot, omega_d_dot``
  (:data:`~wmrtrack.reference.curves.REF_COLUMNS`), outputs ``tau_l, tau_r``;
* ``part="plant"``: the robot alone (Eq 2-3 with the plant's effects),
  states and outputs ``x, y, theta, v, omega``, inputs ``tau_l, tau_r``;
* ``part="reference"``: the scenario's reference as a static system, no
  states or inputs, outputs ``REF_COLUMNS`` at t.

Reference, controller and plant connect by signal name with
``control.interconnect`` into the closed loop (a test holds its response
equal to ``part="closed-loop"``'s).  :func:`initial_state` gives each part's
initial state.  Units: SI, as in
the scenario (m, rad, s, N m).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from wmrtrack.engine.channels import STATE
from wmrtrack.reference.curves import REF_COLUMNS

if TYPE_CHECKING:
    from control import NonlinearIOSystem

    from wmrtrack.runtime.robot import CompiledRobot
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["PARTS", "initial_state", "to_nlsys"]

PARTS = ("closed-loop", "controller", "plant", "reference")

POSE = STATE[:5]
TORQUES = ("tau_l", "tau_r")


def _compiled(source: Scenario | CompiledRobot, part: str) -> CompiledRobot:
    """The compiled robot for ``part``: the controller alone takes its inputs
    as measured (the exact sensor, the ``"controller"`` part), as
    :class:`wmrtrack.Controller` does; the others the whole robot."""
    from wmrtrack.runtime.robot import CompiledRobot

    want = "controller" if part == "controller" else "robot"
    if isinstance(source, CompiledRobot):
        if source.part != want:
            raise ValueError(f"part = {part!r} takes a CompiledRobot of part {want!r}, not {source.part!r}")
        return source
    return CompiledRobot.from_scenario(source, part=want)


def to_nlsys(
    scenario: Scenario | CompiledRobot, part: str = "closed-loop", name: str | None = None
) -> NonlinearIOSystem:
    """The ``control.nlsys`` of ``scenario``'s closed loop, controller or plant
    (see the module's docstring); ``name`` names the system (default: the part).
    ``scenario`` may be its :class:`~wmrtrack.runtime.robot.CompiledRobot`
    already made (part ``"controller"`` for ``part="controller"``, else ``"robot"``)."""
    import control

    from wmrtrack.runtime.robot import CompiledRobot

    if part not in PARTS:
        raise ValueError(f"part = {part!r}: one of {', '.join(PARTS)}")
    if isinstance(scenario, CompiledRobot):
        if scenario.scenario is None:
            raise ValueError("a CompiledRobot made without a scenario has no plant type to export")
        plant_spec = scenario.scenario.plant
    else:
        plant_spec = scenario.plant
    spec = scenario.scenario if isinstance(scenario, CompiledRobot) else scenario
    steering = getattr(spec, "steering", None)
    if steering is not None and steering.sample_period() > 0.0:
        raise ValueError(
            f"[steering] {getattr(steering, 'type', '')} is a sampled law (a discrete-time "
            "controller with state): to_nlsys writes continuous systems"
        )
    from wmrtrack.plants.registry import backend_for

    backend = backend_for(plant_spec)
    if part in ("closed-loop", "plant") and not backend.compiled:
        raise ValueError(
            f'part = {part!r}: a [plant] type = "{backend.name}" is simulated by {backend.label}, not '
            'by equations; its controller (part = "controller") exports'
        )
    from wmrtrack.runtime.reference import REF_WIDTH

    robot = _compiled(scenario, part)
    module, tables, ref_fn, ref_args = robot.module, robot.tables, robot.ref_fn, robot.ref_args
    H = np.zeros((1, 6))
    dX = np.zeros(len(STATE))
    X = np.zeros(len(STATE))
    ref = np.zeros(REF_WIDTH)
    tau = np.zeros(2)
    if part == "reference":

        def ref_out(t, x, u, params):
            ref_fn(float(t), *ref_args, ref)
            return ref[:7].copy()

        return control.nlsys(None, ref_out, inputs=0, outputs=list(REF_COLUMNS), name=name or part)
    if part == "closed-loop":

        def rates(t, x):
            X[:] = x
            ref_fn(float(t), *ref_args, ref)
            module.rates(ref, float(t), X, *tables, H, dX, tau)

        def updfcn(t, x, u, params):
            rates(t, x)
            return dX.copy()

        def outfcn(t, x, u, params):
            rates(t, x)
            return np.concatenate([x, tau])

        return control.nlsys(
            updfcn, outfcn, states=list(STATE), inputs=0, outputs=[*STATE, *TORQUES], name=name or part
        )
    if part == "controller":
        from wmrtrack.runtime.compiled import OUT_FIELDS, Z_FIELDS

        Z = np.zeros(len(Z_FIELDS))
        out = np.zeros(len(OUT_FIELDS))

        def evaluate(t, z, u):
            ref[:7] = u[5:12]
            ref[7] = math.cos(u[7])
            ref[8] = math.sin(u[7])
            Z[:] = 0.0  # not started: z as given, not advanced
            Z[0], Z[1] = z[0], z[1]
            module.update(ref, float(t), u[0], u[1], u[2], u[3], u[4], *tables, H, Z, out)

        def controller_upd(t, z, u, params):
            evaluate(t, z, u)
            return np.array([Z[3], Z[4]])

        def controller_out(t, z, u, params):
            evaluate(t, z, u)
            return np.array([out[0], out[1]])

        return control.nlsys(
            controller_upd,
            controller_out,
            states=["z1", "z2"],
            inputs=[*POSE, *REF_COLUMNS],
            outputs=list(TORQUES),
            name=name or part,
        )

    def plant_upd(t, x, u, params):
        X[:5] = x
        module.plant_rates(float(t), X, float(u[0]), float(u[1]), robot.table("plant"), dX)
        return dX[:5].copy()

    return control.nlsys(
        plant_upd,
        lambda t, x, u, params: np.asarray(x, dtype=float),
        states=list(POSE),
        inputs=list(TORQUES),
        outputs=list(POSE),
        name=name or part,
    )


def initial_state(scenario: Scenario, part: str = "closed-loop") -> np.ndarray:
    """The initial state of :func:`to_nlsys`'s system: ``[initial]`` (and z = 0)."""
    from wmrtrack.engine.rows import initial_state as engine_state

    x0 = engine_state(scenario)
    return {"closed-loop": x0, "controller": x0[5:], "plant": x0[:5], "reference": x0[:0]}[part]
