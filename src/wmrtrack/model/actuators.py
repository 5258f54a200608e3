"""Actuators between controller and plant: identity, per-wheel torque limits."""

from wmrtrack.jit import LazyKernel, njit
from wmrtrack.model.layout import layout

# kinematics imports numba itself: its functions are taken when the limiter compiles
wheel_torques: LazyKernel = njit(cache=True, inline="always")("wmrtrack.model.kinematics:wheel_torques")

ACTUATOR_FIELDS = ("torque_limit", "anti_windup")
ACTUATOR = layout("ActuatorParams", ACTUATOR_FIELDS)
"""Columns of :func:`torque_limiter`'s table (limit +inf = none; anti_windup 0 or 1)."""


@njit(cache=True, inline="always")
def no_actuator(u1, u2, dz1, dz2, AP, i):
    """Identity actuator: the plant receives the controller's (u1, u2)."""
    return u1, u2, dz1, dz2


_sum_difference = njit(cache=True, inline="always")("wmrtrack.model.kinematics:torque_sum_difference")


@njit(cache=True, inline="always")
def torque_limiter(u1, u2, dz1, dz2, AP, i):
    """Per-wheel saturation |tau_L|, |tau_R| <= limit (``AP`` in :data:`ACTUATOR_FIELDS`).

    tau = wheel_torques(u1, u2) is clipped wheel by wheel and mapped back to
    (u1, u2); unsaturated commands pass unchanged.  Anti-windup (conditional
    integration): while either wheel saturates, the controller's integral
    states stop (z1' = z2' = 0).
    """
    limit = AP[i, ACTUATOR.torque_limit]
    tl, tr = wheel_torques(u1, u2)
    if abs(tl) <= limit and abs(tr) <= limit:
        return u1, u2, dz1, dz2
    tl = min(max(tl, -limit), limit)
    tr = min(max(tr, -limit), limit)
    u1, u2 = _sum_difference(tl, tr)
    if AP[i, ACTUATOR.anti_windup] != 0.0:
        return u1, u2, 0.0, 0.0
    return u1, u2, dz1, dz2
