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
control_period``.  Each table is an optional field of
:class:`~wmrtrack.scenario.scenario.Scenario`; the engine rows they feed are
built in :mod:`wmrtrack.engine.rows`.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from wmrtrack.model.config import Config

MAX_SEED = 2**32 - 1
"""Largest seed accepted (seeds travel in float64 parameter tables)."""


class ActuatorSpec(Config):
    """Per-wheel torque saturation between controller and plant."""

    torque_limit: float = Field(..., gt=0, description="|tau_L|, |tau_R| <= torque_limit [N m]")
    anti_windup: bool = Field(
        default=True,
        description="stop the controller's integral states "
        "(z1, z2) while a wheel saturates (conditional integration)",
    )


class FrictionSpec(Config):
    """Coulomb + viscous friction: f = -(coulomb sign(v) + viscous v), in f_f and tau_f of Eq 3."""

    coulomb_force: float = Field(default=0.0, ge=0, description="Coulomb friction force [N]")
    viscous_force: float = Field(default=0.0, ge=0, description="viscous friction coefficient on v [N s/m]")
    coulomb_torque: float = Field(default=0.0, ge=0, description="Coulomb friction torque [N m]")
    viscous_torque: float = Field(
        default=0.0, ge=0, description="viscous friction coefficient on omega [N m s/rad]"
    )


class DisturbanceSpec(Config):
    """External force and torque on the body, in f_f and tau_f of Eq 3."""

    type: Literal["constant", "sine", "random"] = Field(
        default="constant",
        description="constant; sine: amplitude * sin(2 pi f t + phase); random: "
        "seeded uniform values in [-amplitude, amplitude] every 1/f s, linearly interpolated",
    )
    force: float = Field(default=0.0, description="force, or its amplitude / bound [N]")
    torque: float = Field(default=0.0, description="torque, or its amplitude / bound [N m]")
    frequency: float | None = Field(default=None, gt=0, description="f (sine, random) [Hz]")
    phase: float | None = Field(default=None, description="phase of the sine [rad]; omitted = 0")
    seed: int | None = Field(
        default=None, ge=0, le=MAX_SEED, description="seed of the random disturbance; omitted = 0"
    )

    @model_validator(mode="after")
    def _keys_of_type(self):
        if self.type != "constant" and self.frequency is None:
            raise ValueError(f'type = "{self.type}" needs frequency [Hz]')
        unused = {"constant": ("frequency", "phase", "seed"), "sine": ("seed",), "random": ("phase",)}[
            self.type
        ]
        given = [k for k in unused if getattr(self, k) is not None]
        if given:
            raise ValueError(f'{", ".join(given)} not used by type = "{self.type}"')
        return self


class SensorSpec(Config):
    """Seeded Gaussian measurement noise, held constant between sensor samples."""

    noise_position: float = Field(default=0.0, ge=0, description="standard deviation on x and y [m]")
    noise_heading: float = Field(default=0.0, ge=0, description="standard deviation on theta [rad]")
    noise_velocity: float = Field(default=0.0, ge=0, description="standard deviation on v [m/s]")
    noise_omega: float = Field(default=0.0, ge=0, description="standard deviation on omega [rad/s]")
    period: float | None = Field(
        default=None,
        gt=0,
        description="sensor sample period, a whole multiple "
        "of dt [s]; omitted = [simulation] control_period, else dt",
    )
    seed: int = Field(default=0, ge=0, le=MAX_SEED, description="seed of the noise")


EFFECT_TABLES: dict[str, type[Config]] = {
    "actuator": ActuatorSpec,
    "friction": FrictionSpec,
    "disturbance": DisturbanceSpec,
    "sensor": SensorSpec,
}
