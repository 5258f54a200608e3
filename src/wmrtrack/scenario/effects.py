"""Real-robot effects: the scenario tables and the engine components they pick.

Each effect is off unless its table is in the scenario (docs/effects.md):

* ``[actuator]``: per-wheel torque limits with anti-windup
  (:func:`wmrtrack.model.actuators.torque_limiter`);
* ``[friction]``: Coulomb and viscous friction, part of f_f and tau_f of
  Eq 3 (:func:`wmrtrack.model.plants.effects_plant`);
* ``[disturbance]``: a bounded external force and torque, also in f_f and
  tau_f (constant, sinusoidal or seeded random);
* ``[sensor]``: seeded Gaussian noise on the measured pose and velocities
  (:func:`wmrtrack.model.sensors.noisy_sensor`).

The controller's sampling period (zero-order hold) is ``[simulation]
control_period``.  Importing this module registers the tables in
``scenario.EXTRA_TABLES``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from wmrtrack.errors import ScenarioError
from wmrtrack.model import actuators, plants, sensors
from wmrtrack.model.config import Config
from wmrtrack.scenario.scenario import EXTRA_TABLES, Scenario

MAX_SEED = 2**32 - 1
"""Largest seed accepted (seeds travel in float64 parameter tables)."""


class ActuatorSpec(Config):
    """Per-wheel torque saturation between controller and plant."""

    torque_limit: float = Field(..., gt=0, description="|tau_L|, |tau_R| <= torque_limit [N m]")
    anti_windup: bool = Field(True, description="stop the controller's integral states "
                              "(z1, z2) while a wheel saturates (conditional integration)")


class FrictionSpec(Config):
    """Coulomb + viscous friction: f = -(coulomb sign(v) + viscous v), in f_f and tau_f of Eq 3."""

    coulomb_force: float = Field(0.0, ge=0, description="Coulomb friction force [N]")
    viscous_force: float = Field(0.0, ge=0, description="viscous friction coefficient on v [N s/m]")
    coulomb_torque: float = Field(0.0, ge=0, description="Coulomb friction torque [N m]")
    viscous_torque: float = Field(0.0, ge=0, description="viscous friction coefficient on omega [N m s/rad]")


class DisturbanceSpec(Config):
    """External force and torque on the body, in f_f and tau_f of Eq 3."""

    type: Literal["constant", "sine", "random"] = Field(
        "constant", description="constant; sine: amplitude * sin(2 pi f t + phase); random: "
        "seeded uniform values in [-amplitude, amplitude] every 1/f s, linearly interpolated")
    force: float = Field(0.0, description="force, or its amplitude / bound [N]")
    torque: float = Field(0.0, description="torque, or its amplitude / bound [N m]")
    frequency: float | None = Field(None, gt=0, description="f (sine, random) [Hz]")
    phase: float | None = Field(None, description="phase of the sine [rad]; omitted = 0")
    seed: int | None = Field(None, ge=0, le=MAX_SEED,
                             description="seed of the random disturbance; omitted = 0")

    @model_validator(mode="after")
    def _keys_of_type(self):
        if self.type != "constant" and self.frequency is None:
            raise ValueError(f"type = \"{self.type}\" needs frequency [Hz]")
        unused = {"constant": ("frequency", "phase", "seed"), "sine": ("seed",),
                  "random": ("phase",)}[self.type]
        given = [k for k in unused if getattr(self, k) is not None]
        if given:
            raise ValueError(f"{', '.join(given)} not used by type = \"{self.type}\"")
        return self


class SensorSpec(Config):
    """Seeded Gaussian measurement noise, held constant between sensor samples."""

    noise_position: float = Field(0.0, ge=0, description="standard deviation on x and y [m]")
    noise_heading: float = Field(0.0, ge=0, description="standard deviation on theta [rad]")
    noise_velocity: float = Field(0.0, ge=0, description="standard deviation on v [m/s]")
    noise_omega: float = Field(0.0, ge=0, description="standard deviation on omega [rad/s]")
    period: float | None = Field(None, gt=0, description="sensor sample period, a whole multiple "
                                 "of dt [s]; omitted = [simulation] control_period, else dt")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="seed of the noise")


EFFECT_TABLES: dict[str, type[Config]] = {
    "actuator": ActuatorSpec,
    "friction": FrictionSpec,
    "disturbance": DisturbanceSpec,
    "sensor": SensorSpec,
}


EXTRA_TABLES.update(EFFECT_TABLES)


def components(scenario: Scenario) -> tuple:
    """The (plant, actuator, sensor) that the scenario's effects need; the
    ideal ones where an effect is absent."""
    ex = scenario.extras
    plant = plants.effects_plant if ("friction" in ex or "disturbance" in ex) else plants.ideal_plant
    actuator = actuators.torque_limiter if "actuator" in ex else actuators.no_actuator
    sensor = sensors.noisy_sensor if "sensor" in ex else sensors.exact_sensor
    return plant, actuator, sensor


_DEFAULTS = (plants.ideal_plant, actuators.no_actuator, sensors.exact_sensor)


def union(choices) -> tuple:
    """One (plant, actuator, sensor) able to run every scenario of ``choices``
    (each a :func:`components` tuple): the effect component wherever one needs it.
    Every effect component with zero parameters is its ideal one, bit for bit."""
    out = list(_DEFAULTS)
    for choice in choices:
        for k, (comp, default) in enumerate(zip(choice, _DEFAULTS)):
            if comp is not default:
                out[k] = comp
    return tuple(out)


def plant_effects_row(scenario: Scenario, stream: int = 0) -> np.ndarray:
    """The :data:`plants.EFFECT_PLANT_FIELDS` columns (appended to ``Robot.plant_row``)."""
    fr = scenario.extras.get("friction", FrictionSpec())
    d = scenario.extras.get("disturbance")
    kind = plants.DISTURBANCE_KINDS["none" if d is None else d.type]
    d = d or DisturbanceSpec()
    return np.array([fr.coulomb_force, fr.viscous_force, fr.coulomb_torque, fr.viscous_torque,
                     kind, d.force, d.torque, d.frequency or 0.0, d.phase or 0.0, d.seed or 0,
                     stream],
                    dtype=np.float64)


def actuator_row(scenario: Scenario) -> np.ndarray:
    """The :data:`actuators.ACTUATOR_FIELDS` row (no limit = +inf)."""
    a = scenario.extras.get("actuator")
    if a is None:
        return np.array([np.inf, 0.0])
    return np.array([a.torque_limit, 1.0 if a.anti_windup else 0.0])


def sensor_row(scenario: Scenario, stream: int = 0) -> np.ndarray:
    """The :data:`sensors.SENSOR_FIELDS` row; checks the period against dt."""
    s = scenario.extras.get("sensor", SensorSpec())
    sim = scenario.simulation
    period = s.period or sim.control_period or sim.dt
    m = period / sim.dt
    if round(m) < 1 or abs(m - round(m)) > 1e-9 * max(1.0, m):
        raise ScenarioError([f"[sensor] period = {period} is not a whole multiple of "
                             f"[simulation] dt = {sim.dt}"])
    return np.array([s.noise_position, s.noise_heading, s.noise_velocity, s.noise_omega,
                     period, s.seed, stream], dtype=np.float64)
