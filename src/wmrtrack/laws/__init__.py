"""Control laws: steering (kinematic) laws, velocity (dynamic) laws, switching functions.

A law is a config class (its TOML keys, validated) with a compiled
``kernel`` and a ``params`` layout (:func:`wmrtrack.model.layout.layout`)
naming the columns of its parameter row.  Register a law of your own, from
your own module, with :func:`register_steering_law` or
:func:`register_velocity_law` (class decorators); its ``type`` name then
works in scenario files, ``wmrtrack run``, ``compare`` and ``montecarlo``.
"""

from wmrtrack.laws.steering import STEERING_LAWS, SteeringLaw
from wmrtrack.laws.steering import register as register_steering_law
from wmrtrack.laws.velocity import VELOCITY_LAWS, VelocityLaw
from wmrtrack.laws.velocity import register as register_velocity_law

__all__ = [
    "STEERING_LAWS",
    "VELOCITY_LAWS",
    "SteeringLaw",
    "VelocityLaw",
    "register_steering_law",
    "register_velocity_law",
]
