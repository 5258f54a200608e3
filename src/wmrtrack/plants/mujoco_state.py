"""Reading a MuJoCo robot's state, compiled (one call per physics step)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from wmrtrack.engine.channels import LIMIT
from wmrtrack.jit import guard_numba_cache
from wmrtrack.model.angles import wrap

guard_numba_cache()  # a damaged entry of numba's cache is compiled again, not fatal

__all__ = ["SENSED", "sense"]

SENSED = ("x", "y", "theta", "v", "omega", "slip_l", "slip_r", "lateral")
"""What :func:`sense` writes."""


@njit(cache=True, error_model="numpy")
def sense(
    qpos: np.ndarray,
    qvel: np.ndarray,
    qa: int,
    va: int,
    ld: int,
    rd: int,
    r: float,
    L: float,
    th_prev: float,
    S: np.ndarray,
    k: int,
) -> tuple[bool, float, float, float, float, float]:
    """The robot's state from MuJoCo's ``qpos``, ``qvel`` (free joint at qpos
    ``qa``, qvel ``va``; wheel dofs ``ld``, ``rd``) into row ``k`` of ``S``
    (:data:`SENSED`), returned as (ok, x, y, theta, v, omega):
    theta the yaw of the free joint's quaternion (w, x, y, z), continued from
    ``th_prev`` [rad] (no jump of 2 pi); v = vx cos(theta) + vy sin(theta), the
    forward speed [m/s]; omega the yaw rate [rad/s]; the wheels' longitudinal
    slip r phi' - (v -/+ L omega) and the lateral speed -vx sin(theta) + vy
    cos(theta) [m/s].  ok: every value is finite and within ``channels.LIMIT``
    (the engine's divergence test)."""
    q0 = qpos[qa + 3]
    q1 = qpos[qa + 4]
    q2 = qpos[qa + 5]
    q3 = qpos[qa + 6]
    raw = math.atan2(2.0 * (q0 * q3 + q1 * q2), 1.0 - 2.0 * (q2 * q2 + q3 * q3))
    th = th_prev + wrap(raw - th_prev)
    vx = qvel[va]
    vy = qvel[va + 1]
    c = math.cos(th)
    s = math.sin(th)
    v = vx * c + vy * s
    w = qvel[va + 5]
    x = qpos[qa]
    y = qpos[qa + 1]
    S[k, 0] = x
    S[k, 1] = y
    S[k, 2] = th
    S[k, 3] = v
    S[k, 4] = w
    S[k, 5] = r * qvel[ld] - (v - L * w)
    S[k, 6] = r * qvel[rd] - (v + L * w)
    S[k, 7] = -vx * s + vy * c
    ok = True
    for q in range(8):
        if not abs(S[k, q]) <= LIMIT:
            ok = False
    return ok, x, y, th, v, w
