"""Plants (what is simulated) and actuators (between controller and plant).

A plant kernel ``plant(t, theta, v, omega, u1, u2, PP, i) -> (v', omega')``
gives the body accelerations of robot ``i`` of plant table ``PP``; the
kinematics (Eq 2) are the engine's.  An actuator kernel
``actuator(u1, u2, z1_dot, z2_dot, AP, i) -> (u1, u2, z1_dot, z2_dot)``
maps the controller's torques to those the plant receives (and may stop the
controller's integrators while it saturates: anti-windup).  A sensor kernel
``sensor(t, x, y, theta, v, omega, NP, i) -> (x, y, theta, v, omega)`` gives
what the controller measures of the true state.

The real-robot effects (configured by :mod:`wmrtrack.effects`) are one
component per seam, each a no-op where its parameters are zero:

* :func:`effects_plant`: Eq 3 with Coulomb + viscous friction and an
  external disturbance added to the constant f_f, tau_f;
* :func:`torque_limiter`: per-wheel torque saturation with anti-windup;
* :func:`noisy_sensor`: seeded Gaussian noise, held between sensor samples.

Random numbers are counter-based (:func:`uniform`, :func:`gauss`): a draw is a
hash of (seed, stream, sample index, channel), with no generator state, so it
is the same whatever the batch slicing, chunking or thread count.  ``stream``
is a per-robot column of the parameter table (0 unless a batch sets it), not
the kernel's ``i``, which is an index inside a slice.
"""

import math

import numpy as np
from numba import njit

from .models import PLANT_FIELDS, torque_sum_difference, wheel_torques

__all__ = [
    "ideal_plant", "no_actuator", "exact_sensor", "effects_plant", "torque_limiter",
    "noisy_sensor", "EFFECT_PLANT_FIELDS", "ACTUATOR_FIELDS", "SENSOR_FIELDS",
    "DISTURBANCE_KINDS", "splitmix64", "uniform", "gauss", "friction", "disturbance",
    "sample_index",
]

EFFECT_PLANT_FIELDS = (
    "coulomb_force", "viscous_force", "coulomb_torque", "viscous_torque",
    "disturbance_kind", "disturbance_force", "disturbance_torque",
    "disturbance_frequency", "disturbance_phase", "disturbance_seed", "stream",
)
"""Columns of :func:`effects_plant`'s table after ``models.PLANT_FIELDS``."""
ACTUATOR_FIELDS = ("torque_limit", "anti_windup")
"""Columns of :func:`torque_limiter`'s table (limit +inf = none; anti_windup 0 or 1)."""
SENSOR_FIELDS = ("noise_position", "noise_heading", "noise_velocity", "noise_omega",
                 "period", "seed", "stream")
"""Columns of :func:`noisy_sensor`'s table."""
DISTURBANCE_KINDS = {"none": 0.0, "constant": 1.0, "sine": 2.0, "random": 3.0}

_P0 = len(PLANT_FIELDS)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2^-53
_SAMPLE_EPS = 1e-9
"""Slack in the sample index, so that t = k * period lands in sample k despite rounding."""


@njit(cache=True, inline="always")
def ideal_plant(t, th, v, w, u1, u2, PP, i):
    """Eq 3 with ``PP`` in ``models.PLANT_FIELDS`` order:
    v' = (u1/r + f_f)/M, omega' = (L u2/r + tau_f)/I."""
    mass = PP[i, 0]
    inertia = PP[i, 1]
    r = PP[i, 2]
    half_axle = PP[i, 3]
    return (u1 / r + PP[i, 4]) / mass, (half_axle * u2 / r + PP[i, 5]) / inertia


@njit(cache=True, inline="always")
def no_actuator(u1, u2, dz1, dz2, AP, i):
    """Identity actuator: the plant receives the controller's (u1, u2)."""
    return u1, u2, dz1, dz2


@njit(cache=True, inline="always")
def exact_sensor(t, x, y, th, v, w, NP, i):
    """Perfect measurement: the controller sees the true state."""
    return x, y, th, v, w


# --- counter-based random numbers -------------------------------------------

@njit(cache=True)
def splitmix64(z):
    """The splitmix64 finaliser of a uint64 (Steele, Lea and Flood 2014)."""
    z = z + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def _hash(seed, stream, n, channel):
    z = splitmix64(np.uint64(seed))
    z = splitmix64(z ^ np.uint64(stream))
    z = splitmix64(z ^ np.uint64(n))
    return splitmix64(z ^ np.uint64(channel))


@njit(cache=True)
def uniform(seed, stream, n, channel):
    """A uniform draw in (0, 1] from (seed, stream, sample n >= 0, channel)."""
    return ((_hash(seed, stream, n, channel) >> np.uint64(11)) + np.uint64(1)) * _TO_UNIT


@njit(cache=True)
def gauss(seed, stream, n, channel):
    """A standard normal draw (Box-Muller on the uniforms of channels 2c, 2c+1)."""
    u1 = uniform(seed, stream, n, 2 * channel)
    u2 = uniform(seed, stream, n, 2 * channel + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True)
def sample_index(t, period):
    """floor(t / period), the sample that time t [s] falls in (t >= 0)."""
    return np.int64(math.floor(t / period + _SAMPLE_EPS))


# --- plant: friction and disturbance (Eq 3) ---------------------------------

@njit(cache=True)
def friction(speed, coulomb, viscous):
    """Coulomb + viscous friction, -(coulomb sign(speed) + viscous speed); sign(0) = 0."""
    sgn = 1.0 if speed > 0.0 else (-1.0 if speed < 0.0 else 0.0)
    return -(coulomb * sgn + viscous * speed)


@njit(cache=True)
def disturbance(t, PP, i):
    """External force [N] and torque [N m] on robot ``i`` at time t [s].

    kind 1 constant: (F, T); 2 sine: (F, T) sin(2 pi f t + phase);
    3 random: each of F, T times a uniform draw in [-1, 1] at the knots
    t = n / f, linearly interpolated (continuous, |d| <= |F|, |T|).
    """
    kind = PP[i, _P0 + 4]
    force = PP[i, _P0 + 5]
    torque = PP[i, _P0 + 6]
    if kind == 1.0:
        return force, torque
    if kind == 2.0:
        s = math.sin(2.0 * math.pi * PP[i, _P0 + 7] * t + PP[i, _P0 + 8])
        return force * s, torque * s
    if kind == 3.0:
        seed = PP[i, _P0 + 9]
        stream = PP[i, _P0 + 10]
        tf = t * PP[i, _P0 + 7]
        n = sample_index(tf, 1.0)
        frac = tf - n
        d0 = 2.0 * uniform(seed, stream, n, 0) - 1.0
        d1 = 2.0 * uniform(seed, stream, n + 1, 0) - 1.0
        e0 = 2.0 * uniform(seed, stream, n, 1) - 1.0
        e1 = 2.0 * uniform(seed, stream, n + 1, 1) - 1.0
        return force * (d0 + frac * (d1 - d0)), torque * (e0 + frac * (e1 - e0))
    return 0.0, 0.0


@njit(cache=True, inline="always")
def effects_plant(t, th, v, w, u1, u2, PP, i):
    """Eq 3 with f_f = f_const - (F_c sign(v) + F_v v) + d_f(t) and
    tau_f = tau_const - (T_c sign(omega) + T_v omega) + d_tau(t).

    ``PP`` columns: ``models.PLANT_FIELDS`` then :data:`EFFECT_PLANT_FIELDS`.
    The constant part goes through :func:`ideal_plant`; with the extra
    columns zero the result is :func:`ideal_plant`'s, bit for bit.
    """
    vdot, wdot = ideal_plant(t, th, v, w, u1, u2, PP, i)
    d_f, d_tau = disturbance(t, PP, i)
    f = friction(v, PP[i, _P0], PP[i, _P0 + 1]) + d_f
    tau = friction(w, PP[i, _P0 + 2], PP[i, _P0 + 3]) + d_tau
    return vdot + f / PP[i, 0], wdot + tau / PP[i, 1]


# --- actuator: per-wheel torque limits ---------------------------------------

_sum_difference = njit(cache=True, inline="always")(torque_sum_difference)


@njit(cache=True, inline="always")
def torque_limiter(u1, u2, dz1, dz2, AP, i):
    """Per-wheel saturation |tau_L|, |tau_R| <= limit (``AP`` in :data:`ACTUATOR_FIELDS`).

    tau = wheel_torques(u1, u2) is clipped wheel by wheel and mapped back to
    (u1, u2); unsaturated commands pass unchanged.  Anti-windup (conditional
    integration): while either wheel saturates, the controller's integral
    states stop (z1' = z2' = 0).
    """
    limit = AP[i, 0]
    tl, tr = wheel_torques(u1, u2)
    if abs(tl) <= limit and abs(tr) <= limit:
        return u1, u2, dz1, dz2
    tl = min(max(tl, -limit), limit)
    tr = min(max(tr, -limit), limit)
    u1, u2 = _sum_difference(tl, tr)
    if AP[i, 1] != 0.0:
        return u1, u2, 0.0, 0.0
    return u1, u2, dz1, dz2


# --- sensor: seeded noise, held between samples ------------------------------

@njit(cache=True, inline="always")
def noisy_sensor(t, x, y, th, v, w, NP, i):
    """x, y + N(0, s_p^2), theta + N(0, s_h^2), v + N(0, s_v^2), omega + N(0, s_w^2)
    (``NP`` in :data:`SENSOR_FIELDS`), the draws of sample floor(t / period),
    held constant in between."""
    n = sample_index(t, NP[i, 4])
    seed = NP[i, 5]
    stream = NP[i, 6]
    return (x + NP[i, 0] * gauss(seed, stream, n, 0),
            y + NP[i, 0] * gauss(seed, stream, n, 1),
            th + NP[i, 1] * gauss(seed, stream, n, 2),
            v + NP[i, 2] * gauss(seed, stream, n, 3),
            w + NP[i, 3] * gauss(seed, stream, n, 4))
