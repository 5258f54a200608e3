"""From a scenario to one robot's engine inputs: its initial state, one
parameter row per component kind and the components that read them.

Each kind is built by one :class:`RowBuilder`, which names the scenario
tables it reads (so a batch of many scenarios rebuilds a row only where one
of those tables differs) and the component the scenario needs.  The five
kinds and their layouts:

* ``steering``: the steering law's own layout (``laws.steering``), its
  :meth:`~wmrtrack.laws.steering.SteeringLaw.scenario_row` (``lqr``'s gain
  schedule spans the scenario's reference);
* ``velocity``: the velocity law's layout, designed with the nominal
  ``[robot]``, switching gains chosen by the rule (Eq 21-22) resolved (on a
  kinematic plant none: :func:`~wmrtrack.model.plants.no_torque`);
* ``plant``: :data:`wmrtrack.model.plants.PLANT` (the plant's robot, then
  ``[friction]`` and ``[disturbance]``);
* ``actuator``: :data:`wmrtrack.model.actuators.ACTUATOR` (``[actuator]``);
* ``sensor``: :data:`wmrtrack.model.sensors.SENSOR` (``[sensor]``).

Plant, actuator and sensor tables have the same columns whatever the
component: an effect component whose parameters are zero is the ideal one
bit for bit, so a batch mixing them runs the effect component
(:data:`PROMOTE`).  Steering and velocity laws differ in layout: a batch
mixing them dispatches robot by robot (:mod:`wmrtrack.engine.codegen`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from wmrtrack.scenario.effects import SensorSpec
    from wmrtrack.scenario.scenario import Scenario
    from wmrtrack.scenario.tables import Simulation

from wmrtrack.errors import Problem, ScenarioError
from wmrtrack.model import actuators, plants, sensors
from wmrtrack.model.layout import row
from wmrtrack.scenario.gains import resolve_velocity

__all__ = [
    "BUILDERS",
    "KINDS",
    "PROMOTE",
    "RowBuilder",
    "initial_state",
    "moves_at_commands",
    "promoted",
    "resolve_velocity",
]

KINDS = ("steering", "velocity", "plant", "actuator", "sensor")
"""The component kinds, in the kernel's argument order."""

PROMOTE = {
    "plant": (plants.ideal_plant, plants.effects_plant),
    "actuator": (actuators.no_actuator, actuators.torque_limiter),
    "sensor": (sensors.exact_sensor, sensors.noisy_sensor),
}
"""Components of one table layout, each able to run the rows of those before it."""


def promoted(kind: str, funcs: list) -> Callable:
    """The one component of ``kind`` (a :data:`PROMOTE` kind) that runs the rows
    of all of ``funcs``; a ValueError for components no one of them runs
    (a kinematic plant beside Eq 3: separate batches)."""
    if len(funcs) == 1:
        return funcs[0]
    order = PROMOTE[kind]
    if all(f in order for f in funcs):
        return max(funcs, key=order.index)
    shown = ", ".join(getattr(f, "__name__", repr(f)) for f in funcs)
    raise ValueError(
        f"one batch cannot run the {kind} components {shown} together; run them as separate batches"
    )


@dataclass(frozen=True)
class RowBuilder:
    """How one kind's row is made from a scenario.

    ``reads(sc)`` names the scenario tables the row depends on;
    ``build(sc, ref_row0)`` returns the row (random-draw stream columns 0; the
    batch numbers them, :data:`STREAM_COLUMNS`); ``component(sc)`` the
    compiled component that reads it.
    """

    reads: Callable
    build: Callable
    component: Callable


def initial_state(scenario: Scenario) -> np.ndarray:
    """The engine state (x, y, theta, v, omega, z1, z2) at t = 0; z = 0."""
    return np.array([*scenario.initial.state(), 0.0, 0.0])


def _plant_row(sc, ref_row0):
    robot = sc.plant.resolve(sc.robot)
    fr = sc.friction
    d = sc.disturbance
    values = {
        **robot.plant_values(),
        "coulomb_force": fr.coulomb_force if fr else 0.0,
        "viscous_force": fr.viscous_force if fr else 0.0,
        "coulomb_torque": fr.coulomb_torque if fr else 0.0,
        "viscous_torque": fr.viscous_torque if fr else 0.0,
        "disturbance_kind": plants.DISTURBANCE_KINDS["none" if d is None else d.type],
        "disturbance_force": d.force if d else 0.0,
        "disturbance_torque": d.torque if d else 0.0,
        "disturbance_frequency": (d.frequency or 0.0) if d else 0.0,
        "disturbance_phase": (d.phase or 0.0) if d else 0.0,
        "disturbance_seed": (d.seed or 0) if d else 0,
        "stream": 0.0,
    }
    return row(plants.PLANT, values)


def _actuator_row(sc, ref_row0):
    a = sc.actuator
    if a is None:
        return row(actuators.ACTUATOR, torque_limit=np.inf, anti_windup=0.0)
    return row(actuators.ACTUATOR, torque_limit=a.torque_limit, anti_windup=float(a.anti_windup))


def sensor_period(
    sensor: SensorSpec | None,
    simulation: Simulation,
    where: tuple[str, ...] = ("sensor",),
    shown: str | None = None,
) -> float:
    """The sensor's sample period [s]: its own, else the control period, else
    dt; a whole multiple of dt (else ScenarioError at the table ``where``,
    written ``[shown]``)."""
    sim = simulation
    period = (sensor.period if sensor else None) or sim.control_period or sim.dt
    m = period / sim.dt
    if round(m) < 1 or abs(m - round(m)) > 1e-9 * max(1.0, m):
        raise ScenarioError(
            [
                Problem(
                    (*where, "period"),
                    f"[{shown or '.'.join(where)}] period = {period} is not "
                    f"a whole multiple of [simulation] dt = {sim.dt}",
                )
            ]
        )
    return period


def _sensor_row(sc, ref_row0):
    s = sc.sensor
    period = sensor_period(s, sc.simulation)
    if s is None:
        return row(
            sensors.SENSOR,
            noise_position=0.0,
            noise_heading=0.0,
            noise_velocity=0.0,
            noise_omega=0.0,
            period=period,
            seed=0,
            stream=0.0,
        )
    return row(
        sensors.SENSOR,
        noise_position=s.noise_position,
        noise_heading=s.noise_heading,
        noise_velocity=s.noise_velocity,
        noise_omega=s.noise_omega,
        period=period,
        seed=s.seed,
        stream=0.0,
    )


def moves_at_commands(sc) -> bool:
    """Whether ``sc``'s plant is Eq 2 alone, moving at the commands (its table's
    ``moves_at_commands``, ``[plant] type = "kinematic"``): no velocity law, no torque."""
    return getattr(type(sc.plant), "moves_at_commands", False)


NO_TORQUE_ROW = np.zeros(1)
"""The velocity-law row of a kinematic plant (:func:`~wmrtrack.model.plants.no_torque` reads none)."""


def _velocity_reads(sc):
    if moves_at_commands(sc):
        return ("plant",)
    if not sc.velocity.uses_rule:
        return ("velocity", "robot")
    return ("velocity", "robot", "initial", *type(sc.steering).reads)


BUILDERS: dict[str, RowBuilder] = {
    "steering": RowBuilder(
        lambda sc: type(sc.steering).reads,
        lambda sc, r0: sc.steering.scenario_row(sc),
        lambda sc: type(sc.steering).kernel,
    ),
    "velocity": RowBuilder(
        _velocity_reads,
        lambda sc, r0: (
            NO_TORQUE_ROW if moves_at_commands(sc) else resolve_velocity(sc, r0).params_row(sc.robot)
        ),
        lambda sc: plants.no_torque if moves_at_commands(sc) else type(sc.velocity).kernel,
    ),
    "plant": RowBuilder(
        lambda sc: ("robot", "plant", "friction", "disturbance"),
        _plant_row,
        lambda sc: (
            plants.kinematic_plant
            if moves_at_commands(sc)
            else PROMOTE["plant"][sc.friction is not None or sc.disturbance is not None]
        ),
    ),
    "actuator": RowBuilder(
        lambda sc: ("actuator",), _actuator_row, lambda sc: PROMOTE["actuator"][sc.actuator is not None]
    ),
    "sensor": RowBuilder(
        lambda sc: ("sensor", "simulation"), _sensor_row, lambda sc: PROMOTE["sensor"][sc.sensor is not None]
    ),
}
"""One builder per kind of :data:`KINDS`."""

STREAM_COLUMNS = {"plant": int(plants.PLANT.stream), "sensor": int(sensors.SENSOR.stream)}
"""Columns that number a robot's random draws (counter-based, per robot)."""
