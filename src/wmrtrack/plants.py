"""Plants (what is simulated) and actuators (between controller and plant).

A plant kernel ``plant(t, theta, v, omega, u1, u2, PP, i) -> (v', omega')``
gives the body accelerations of robot ``i`` of plant table ``PP``; the
kinematics (Eq 2) are the engine's.  An actuator kernel
``actuator(u1, u2, z1_dot, z2_dot, AP, i) -> (u1, u2, z1_dot, z2_dot)``
maps the controller's torques to those the plant receives (and may stop the
controller's integrators while it saturates: anti-windup).  A sensor kernel
``sensor(t, x, y, theta, v, omega, NP, i) -> (x, y, theta, v, omega)`` gives
what the controller measures of the true state.
"""

from numba import njit

__all__ = ["ideal_plant", "no_actuator", "exact_sensor"]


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
