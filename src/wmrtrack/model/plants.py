"""Plants: the body accelerations of Eq 3, ideal or with friction and disturbances."""

import math

from wmrtrack.compile import pmath
from wmrtrack.jit import njit
from wmrtrack.model.layout import layout
from wmrtrack.model.random import sample_index, uniform
from wmrtrack.model.robot import PLANT_FIELDS

EFFECT_PLANT_FIELDS = (
    "coulomb_force",
    "viscous_force",
    "coulomb_torque",
    "viscous_torque",
    "disturbance_kind",
    "disturbance_force",
    "disturbance_torque",
    "disturbance_frequency",
    "disturbance_phase",
    "disturbance_seed",
    "stream",
)
"""Columns of :func:`effects_plant`'s table after ``model.robot.PLANT_FIELDS``."""
PLANT = layout("PlantParams", PLANT_FIELDS + EFFECT_PLANT_FIELDS)
"""The plant table: the robot (Eq 3), then friction, disturbance and the random stream."""

DISTURBANCE_KINDS = {"none": 0.0, "constant": 1.0, "sine": 2.0, "random": 3.0}


@njit(cache=True, inline="always")
def ideal_plant(t, th, v, w, u1, u2, PP, i):
    """Eq 3 with ``PP`` in ``model.robot.PLANT_FIELDS`` order:
    v' = (u1/r + f_f)/M, omega' = (L u2/r + tau_f)/I."""
    mass = PP[i, PLANT.mass]
    inertia = PP[i, PLANT.inertia]
    r = PP[i, PLANT.wheel_radius]
    half_axle = PP[i, PLANT.half_axle]
    inv_r = 1.0 / r  # reciprocals written out (laws.velocity)
    return (
        (u1 * inv_r + PP[i, PLANT.friction_force]) * (1.0 / mass),
        (half_axle * u2 * inv_r + PP[i, PLANT.friction_torque]) * (1.0 / inertia),
    )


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
    kind = PP[i, PLANT.disturbance_kind]
    force = PP[i, PLANT.disturbance_force]
    torque = PP[i, PLANT.disturbance_torque]
    if kind == 1.0:
        return force, torque
    if kind == 2.0:
        s = pmath.sin(2.0 * math.pi * PP[i, PLANT.disturbance_frequency] * t + PP[i, PLANT.disturbance_phase])
        return force * s, torque * s
    if kind == 3.0:
        seed = PP[i, PLANT.disturbance_seed]
        stream = PP[i, PLANT.stream]
        tf = t * PP[i, PLANT.disturbance_frequency]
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

    ``PP`` columns: ``model.robot.PLANT_FIELDS`` then :data:`EFFECT_PLANT_FIELDS`.
    The constant part goes through :func:`ideal_plant`; with the extra
    columns zero the result is :func:`ideal_plant`'s, bit for bit.
    """
    vdot, wdot = ideal_plant(t, th, v, w, u1, u2, PP, i)
    d_f, d_tau = disturbance(t, PP, i)
    f = friction(v, PP[i, PLANT.coulomb_force], PP[i, PLANT.viscous_force]) + d_f
    tau = friction(w, PP[i, PLANT.coulomb_torque], PP[i, PLANT.viscous_torque]) + d_tau
    return vdot + f * (1.0 / PP[i, PLANT.mass]), wdot + tau * (1.0 / PP[i, PLANT.inertia])


@njit(cache=True, inline="always")
def kinematic_plant(t, th, v, w, u1, u2, PP, i):
    """Eq 2 alone (``[plant] type = "kinematic"``): no body dynamics, so no
    accelerations; the kernel moves the robot at the commanded (v_c, omega_c)
    (its ``KINEMATIC`` constant, set by :attr:`moves_at_commands`)."""
    return 0.0, 0.0


kinematic_plant.moves_at_commands = True  # pyright: ignore[reportAttributeAccessIssue]  (read by engine.codegen)


@njit(cache=True, inline="always")
def no_torque(ref, vc, wc, vcd, wcd, v, w, z1, z2, P, i):
    """The velocity-law place of a kinematic plant: no torque (u1, u2, s1, s2
    NaN: a kinematic robot has none), no integrator (z' = 0)."""
    return math.nan, math.nan, math.nan, math.nan, 0.0, 0.0
