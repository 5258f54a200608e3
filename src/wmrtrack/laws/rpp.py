"""Regulated Pure Pursuit: Nav2's RegulatedPurePursuitController for a diff-drive
robot, without its costmap heuristics (navigation2 commit a3a97043ee93).

One control cycle, :func:`rpp_sample`, is what Nav2's controller server and
the controller do at each period (20 Hz by default):

1. odometry thresholded (:func:`~wmrtrack.laws.path_follow.thresholded`);
2. the path handler prunes and the goal checker looks
   (:func:`~wmrtrack.laws.path_follow.path_update`); once the goal is reached
   the command is (0, 0);
3. the lookahead L: ``lookahead_dist``, or with
   ``use_velocity_scaled_lookahead_dist`` |v| ``lookahead_time`` clamped to
   [``min_lookahead_dist``, ``max_lookahead_dist``];
4. the carrot at L on the local plan (``lookahead_rule``: arc length from the
   nearest vertex, or straight-line distance), in the robot frame (x ahead,
   y left), and the curvature kappa = 2 y / (x^2 + y^2) (0 when x^2 + y^2 <=
   0.001 m^2); with ``use_fixed_curvature_lookahead`` kappa comes from a
   second carrot at ``curvature_lookahead_dist``;
5. rotate to the goal's heading once the XY goal test holds, else rotate to
   the path when the carrot's bearing exceeds ``rotate_to_heading_min_angle``
   (both with ``use_rotate_to_heading``): v = 0, omega =
   ±``rotate_to_heading_angular_vel`` within ``max_angular_accel`` · period of
   the measured omega, and at most sqrt(2 ``max_angular_accel`` |angle|);
6. otherwise v = ``max_linear_vel`` regulated: by curvature below radius
   ``regulated_linear_scaling_min_radius`` (v (1 - |r - r_min| / r_min)), not
   below ``regulated_linear_scaling_min_speed``, then on approach (when the
   local plan is shorter than ``approach_velocity_scaling_dist``, scaled by
   the distance to its last vertex over that distance, not below
   ``min_approach_linear_velocity``), clamped to [0, ``max_linear_vel``] and
   signed (``allow_reversing``: backwards when the carrot is behind); omega =
   v kappa, or, with ``use_dynamic_window``, the point of the velocity window
   around the last command (accelerations over one period) closest to the
   line omega = kappa v (Dynamic Window Pure Pursuit).

Parameters are one row of :data:`RPP` (Nav2's names and defaults,
:data:`DEFAULTS`; booleans 1.0 / 0.0, ``lookahead_rule`` 0.0 arc, 1.0
euclidean), state one row of :data:`RPP_STATE` (``params_row``,
``state_row``).  ``period`` [s] is Nav2's dt in the acceleration cap and in
the dynamic window.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from wmrtrack.compile import pmath
from wmrtrack.jit import njit
from wmrtrack.laws.path_follow import (
    ARC,
    EUCLIDEAN,
    PATH_FOLLOW,
    PATH_FOLLOW_DEFAULTS,
    PATH_STATE,
    carrot,
    initial_state,
    path_update,
    thresholded,
    to_robot,
)
from wmrtrack.model.angles import wrap
from wmrtrack.model.layout import layout, names, row

__all__ = [
    "DEFAULTS",
    "GOAL",
    "MODES",
    "ROTATE_TO_GOAL",
    "ROTATE_TO_PATH",
    "RPP",
    "RPP_STATE",
    "RULES",
    "TRACK",
    "apply_constraints",
    "approach_velocity_constraint",
    "curvature",
    "curvature_constraint",
    "dynamic_window",
    "dynamic_window_velocities",
    "lookahead_distance",
    "optimal_in_window",
    "params_row",
    "regulate_window",
    "rotate_to_heading",
    "rpp_command",
    "rpp_cycle",
    "rpp_sample",
    "should_rotate_to_path",
    "state_row",
]

_OWN = (
    "period max_linear_vel min_linear_vel max_angular_vel min_angular_vel "
    "max_linear_accel max_linear_decel max_angular_accel max_angular_decel "
    "lookahead_dist min_lookahead_dist max_lookahead_dist lookahead_time "
    "use_velocity_scaled_lookahead_dist lookahead_rule use_fixed_curvature_lookahead "
    "curvature_lookahead_dist interpolate_curvature_after_goal "
    "rotate_to_heading_angular_vel rotate_to_heading_min_angle use_rotate_to_heading "
    "approach_velocity_scaling_dist min_approach_linear_velocity "
    "use_regulated_linear_velocity_scaling regulated_linear_scaling_min_radius "
    "regulated_linear_scaling_min_speed allow_reversing use_dynamic_window"
)

RPP = layout("RppParams", [*names(PATH_FOLLOW), *_OWN.split()])
"""RPP's parameter row: the path follower's columns, then RPP's own."""

RPP_STATE = layout("RppState", [*names(PATH_STATE), "last_v", "last_w"])
"""RPP's state row: the path follower's columns, then the last command
(v [m/s], omega [rad/s]), which the dynamic window starts from."""

DEFAULTS: dict[str, float] = {
    **PATH_FOLLOW_DEFAULTS,
    "period": 0.05,  # [s], controller_frequency 20 Hz
    "max_linear_vel": 0.5,  # [m/s]
    "min_linear_vel": -0.5,  # [m/s]
    "max_angular_vel": 2.5,  # [rad/s]
    "min_angular_vel": -2.5,  # [rad/s]
    "max_linear_accel": 2.5,  # [m/s^2]
    "max_linear_decel": -2.5,  # [m/s^2]
    "max_angular_accel": 3.2,  # [rad/s^2]
    "max_angular_decel": -3.2,  # [rad/s^2]
    "lookahead_dist": 0.6,  # [m]
    "min_lookahead_dist": 0.3,  # [m]
    "max_lookahead_dist": 0.9,  # [m]
    "lookahead_time": 1.5,  # [s]
    "use_velocity_scaled_lookahead_dist": 0.0,
    "lookahead_rule": ARC,
    "use_fixed_curvature_lookahead": 0.0,
    "curvature_lookahead_dist": 0.6,  # [m]
    "interpolate_curvature_after_goal": 0.0,
    "rotate_to_heading_angular_vel": 1.8,  # [rad/s]
    "rotate_to_heading_min_angle": 0.785,  # [rad]
    "use_rotate_to_heading": 1.0,
    "approach_velocity_scaling_dist": 0.6,  # [m]
    "min_approach_linear_velocity": 0.05,  # [m/s]
    "use_regulated_linear_velocity_scaling": 1.0,
    "regulated_linear_scaling_min_radius": 0.9,  # [m]
    "regulated_linear_scaling_min_speed": 0.25,  # [m/s]
    "allow_reversing": 0.0,
    "use_dynamic_window": 0.0,
}
"""Nav2's defaults of every :data:`RPP` column."""

RULES = {"arc": ARC, "euclidean": EUCLIDEAN}
"""The values of ``lookahead_rule`` by name."""

TRACK, ROTATE_TO_PATH, ROTATE_TO_GOAL, GOAL = 0, 1, 2, 3
MODES = {TRACK: "track", ROTATE_TO_PATH: "rotate_to_path", ROTATE_TO_GOAL: "rotate_to_goal", GOAL: "goal"}
"""What a cycle did (the first value :func:`rpp_sample` returns)."""


def params_row(**values: Any) -> np.ndarray:
    """The :data:`RPP` row of :data:`DEFAULTS` with ``values`` in their place
    (booleans as bools or 0/1; ``lookahead_rule`` "arc" or "euclidean")."""
    merged: dict[str, float] = dict(DEFAULTS)
    for key, given in values.items():
        if key not in merged:
            raise ValueError(f"rpp: unknown parameter {key!r}")
        if key == "lookahead_rule" and isinstance(given, str):
            if given not in RULES:
                raise ValueError(f"rpp: lookahead_rule {given!r}: expected arc or euclidean")
            merged[key] = RULES[given]
        else:
            merged[key] = float(given)
    return row(RPP, merged)


def state_row() -> np.ndarray:
    """The :data:`RPP_STATE` row of a fresh run: nothing pruned, the goal test
    looking, at rest."""
    return row(RPP_STATE, {**initial_state(), "last_v": 0.0, "last_w": 0.0})


@njit(cache=True, inline="always", error_model="numpy")
def lookahead_distance(v, P, i):
    """The lookahead L [m] at the measured speed ``v`` [m/s] (getLookAheadDistance)."""
    dist = P[i, RPP.lookahead_dist]
    if P[i, RPP.use_velocity_scaled_lookahead_dist] != 0.0:
        dist = abs(v) * P[i, RPP.lookahead_time]
        lo = P[i, RPP.min_lookahead_dist]
        hi = P[i, RPP.max_lookahead_dist]
        if dist < lo:
            dist = lo
        elif hi < dist:
            dist = hi
    return dist


@njit(cache=True, inline="always", error_model="numpy")
def curvature(x, y):
    """kappa = 2 y / (x^2 + y^2) [1/m] toward the carrot (x, y) in the robot frame,
    0 when x^2 + y^2 <= 0.001 m^2."""
    d2 = x * x + y * y
    if d2 > 0.001:
        return 2.0 * y / d2
    return 0.0


@njit(cache=True, inline="always", error_model="numpy")
def should_rotate_to_path(cx, cy, sign, P, i):
    """(rotate, angle): the carrot's bearing [rad] (reversed when ``sign`` < 0)
    and whether it calls for a rotation in place."""
    angle = pmath.atan2(cy, cx)
    if sign < 0.0:
        angle = wrap(angle + math.pi)
    rotate = P[i, RPP.use_rotate_to_heading] != 0.0 and abs(angle) > P[i, RPP.rotate_to_heading_min_angle]
    return rotate, angle


@njit(cache=True, inline="always", error_model="numpy")
def rotate_to_heading(angle, w, P, i):
    """omega [rad/s] of a rotation in place by ``angle`` [rad] from the measured
    omega ``w`` [rad/s] (rotateToHeading; v is 0)."""
    sign = 1.0 if angle > 0.0 else -1.0
    wc = sign * P[i, RPP.rotate_to_heading_angular_vel]
    accel = P[i, RPP.max_angular_accel]
    dt = P[i, RPP.period]
    lo = w - accel * dt
    hi = w + accel * dt
    if wc < lo:
        wc = lo
    elif hi < wc:
        wc = hi
    stop = math.sqrt(2.0 * accel * abs(angle))
    if abs(wc) > stop:
        wc = sign * stop
    return wc


@njit(cache=True, inline="always", error_model="numpy")
def curvature_constraint(v, kappa, min_radius):
    """v [m/s] slowed on curvature ``kappa`` [1/m] tighter than ``min_radius`` [m]."""
    if kappa == 0.0:  # an infinite radius (spares Python's ZeroDivisionError)
        return v
    radius = abs(1.0 / kappa)
    if radius < min_radius:
        return v * (1.0 - abs(radius - min_radius) / min_radius)
    return v


@njit(cache=True, inline="always", error_model="numpy")
def approach_velocity_constraint(v, remaining, last_x, last_y, min_v, scaling_dist):
    """v [m/s] slowed on approach: when the local plan is shorter than
    ``scaling_dist`` (``remaining`` [m]), by the distance to its last vertex
    (``last_x``, ``last_y`` in the robot frame) over ``scaling_dist``, not below
    ``min_v`` (and never above v)."""
    scale = 1.0
    if remaining < scaling_dist:
        scale = pmath.hypot(last_x, last_y) / scaling_dist
    approach = v * scale
    if approach < min_v:
        approach = min_v
    return min(v, approach)


@njit(cache=True, inline="always", error_model="numpy")
def apply_constraints(kappa, v, remaining, last_x, last_y, sign, P, i):
    """The regulated linear velocity [m/s] from ``v`` on curvature ``kappa``, the
    local plan ``remaining`` [m] long ending at (``last_x``, ``last_y``) in the
    robot frame, direction ``sign`` (applyConstraints, no costmap)."""
    curv_v = v
    if P[i, RPP.use_regulated_linear_velocity_scaling] != 0.0:
        curv_v = curvature_constraint(v, kappa, P[i, RPP.regulated_linear_scaling_min_radius])
    v = min(v, curv_v)
    v = max(v, P[i, RPP.regulated_linear_scaling_min_speed])
    v = approach_velocity_constraint(
        v,
        remaining,
        last_x,
        last_y,
        P[i, RPP.min_approach_linear_velocity],
        P[i, RPP.approach_velocity_scaling_dist],
    )
    v = abs(v)
    vmax = P[i, RPP.max_linear_vel]
    if v < 0.0:
        v = 0.0
    elif vmax < v:
        v = vmax
    return sign * v


@njit(cache=True, inline="always", error_model="numpy")
def _window_1d(current, vmax, vmin, accel, decel, dt):
    eps = 1e-3
    if current > eps:  # speeding up means increasing
        hi = current + accel * dt
        lo = current + decel * dt
    elif current < -eps:  # speeding up means decreasing
        hi = current - decel * dt
        lo = current - accel * dt
    else:
        hi = current + accel * dt
        lo = current - accel * dt
    return min(hi, vmax), max(lo, vmin)


@njit(cache=True, inline="always", error_model="numpy")
def dynamic_window(v, w, vmax, vmin, wmax, wmin, accel, decel, w_accel, w_decel, dt):
    """(v_hi, v_lo, w_hi, w_lo): the velocities reachable in ``dt`` [s] from
    (v, w) within the limits (computeDynamicWindow; decelerations negative)."""
    v_hi, v_lo = _window_1d(v, vmax, vmin, accel, decel, dt)
    w_hi, w_lo = _window_1d(w, wmax, wmin, w_accel, w_decel, dt)
    return v_hi, v_lo, w_hi, w_lo


@njit(cache=True, inline="always", error_model="numpy")
def regulate_window(v_reg, v_hi, v_lo):
    """(v_hi, v_lo): the linear window intersected with [0, v_reg] (or [v_reg, 0]),
    collapsed to the nearer bound when empty (applyRegulationToDynamicWindow)."""
    r_lo = min(0.0, v_reg)
    r_hi = max(0.0, v_reg)
    v_lo = max(v_lo, r_lo)
    v_hi = min(v_hi, r_hi)
    if v_lo > v_hi:
        if v_lo > r_hi:
            v_hi = v_lo
        else:
            v_lo = v_hi
    return v_hi, v_lo


@njit(cache=True, error_model="numpy")
def optimal_in_window(v_hi, v_lo, w_hi, w_lo, kappa, sign):
    """(v, w) in the window closest to the line w = kappa v, the fastest in
    direction ``sign`` among equals (computeOptimalVelocityWithinDynamicWindow)."""
    if abs(kappa) < 1e-3:
        v = v_hi if sign >= 0.0 else v_lo
        if w_lo <= 0.0 and w_hi >= 0.0:
            w = 0.0
        elif abs(w_lo) <= abs(w_hi):
            w = w_lo
        else:
            w = w_hi
        return v, w
    big = 1.7976931348623157e308  # DBL_MAX
    none = -big * sign
    best_v = none
    best_w = 0.0
    for m in range(4):  # where the line crosses the window's edges
        if m == 0:
            cv = v_lo
            cw = kappa * v_lo
        elif m == 1:
            cv = v_hi
            cw = kappa * v_hi
        elif m == 2:
            cv = w_lo / kappa
            cw = w_lo
        else:
            cv = w_hi / kappa
            cw = w_hi
        inside = v_lo <= cv and cv <= v_hi and w_lo <= cw and cw <= w_hi
        if inside and cv * sign > best_v * sign:
            best_v = cv
            best_w = cw
    if best_v != none:
        return best_v, best_w
    # no crossing: the nearest corner (the window is convex)
    denom = math.sqrt(kappa * kappa + 1.0)
    closest = big
    best_v = none
    best_w = 0.0
    for m in range(4):
        cv = v_lo if m < 2 else v_hi
        cw = w_lo if m % 2 == 0 else w_hi
        dist = abs(kappa * cv - cw) / denom
        if dist < closest or (abs(dist - closest) <= 1e-3 and cv * sign > best_v * sign):
            closest = dist
            best_v = cv
            best_w = cw
    return best_v, best_w


@njit(cache=True, error_model="numpy")
def dynamic_window_velocities(v, w, v_reg, kappa, sign, P, i):
    """(v, w) by Dynamic Window Pure Pursuit from the last command (v, w) toward
    the regulated ``v_reg`` [m/s] on curvature ``kappa`` [1/m]."""
    v_hi, v_lo, w_hi, w_lo = dynamic_window(
        v,
        w,
        P[i, RPP.max_linear_vel],
        P[i, RPP.min_linear_vel],
        P[i, RPP.max_angular_vel],
        P[i, RPP.min_angular_vel],
        P[i, RPP.max_linear_accel],
        P[i, RPP.max_linear_decel],
        P[i, RPP.max_angular_accel],
        P[i, RPP.max_angular_decel],
        P[i, RPP.period],
    )
    v_hi, v_lo = regulate_window(v_reg, v_hi, v_lo)
    return optimal_in_window(v_hi, v_lo, w_hi, w_lo, kappa, sign)


@njit(cache=True, error_model="numpy")
def rpp_command(path, k, e, length, xy, x, y, th, v, w, P, i, S, j):
    """(mode, v_c, omega_c): RPP's command (computeVelocityCommands) for the robot
    at (x, y, th) [m, rad] with thresholded odometry (v, w), on the local plan
    vertices k .. e - 1 (``length`` [m] long) with the XY goal test ``xy``.
    Reads the last command from ``S[j]``; the caller stores the new one."""
    sn, cs = pmath.sincos(th)
    dist = lookahead_distance(v, P, i)
    rule = P[i, RPP.lookahead_rule]
    cx, cy = carrot(path, k, e, x, y, cs, sn, dist, rule, False)
    kappa = curvature(cx, cy)
    rx = cx
    ry = cy
    if P[i, RPP.use_fixed_curvature_lookahead] != 0.0:
        after = P[i, RPP.interpolate_curvature_after_goal] != 0.0
        rx, ry = carrot(path, k, e, x, y, cs, sn, P[i, RPP.curvature_lookahead_dist], rule, after)
        kappa = curvature(rx, ry)
    sign = 1.0
    if P[i, RPP.allow_reversing] != 0.0:
        sign = 1.0 if cx >= 0.0 else -1.0
    if P[i, RPP.use_rotate_to_heading] != 0.0 and xy:
        angle = wrap(path[e - 1, 2] - th)  # the local plan's last yaw, robot frame
        return ROTATE_TO_GOAL, 0.0, rotate_to_heading(angle, w, P, i)
    rotate, angle = should_rotate_to_path(rx, ry, sign, P, i)
    if rotate:
        return ROTATE_TO_PATH, 0.0, rotate_to_heading(angle, w, P, i)
    lx, ly = to_robot(path[e - 1, 0], path[e - 1, 1], x, y, cs, sn)
    vc = apply_constraints(kappa, P[i, RPP.max_linear_vel], length, lx, ly, sign, P, i)
    if P[i, RPP.use_dynamic_window] == 0.0:
        return TRACK, vc, vc * kappa
    v2, w2 = dynamic_window_velocities(S[j, RPP_STATE.last_v], S[j, RPP_STATE.last_w], vc, kappa, sign, P, i)
    return TRACK, v2, w2


@njit(cache=True, error_model="numpy")
def rpp_sample(path, n, x, y, th, v, w, P, i, S, j):
    """(mode, v_c, omega_c): one control cycle for the robot at (x, y, th)
    [m, rad] measuring (v, w) [m/s, rad/s], on the path's first ``n`` vertices,
    with parameter row ``P[i]`` and state row ``S[j]`` (updated: prune index,
    goal latch, last command).  After the goal the command is (0, 0)."""
    if S[j, RPP_STATE.goal] != 0.0:
        return GOAL, 0.0, 0.0
    vt = thresholded(v, P[i, RPP.min_x_velocity_threshold])
    wt = thresholded(w, P[i, RPP.min_theta_velocity_threshold])
    k, e, length, xy, reached = path_update(path, n, x, y, th, P, i, S, j)
    if reached:
        S[j, RPP_STATE.last_v] = 0.0
        S[j, RPP_STATE.last_w] = 0.0
        return GOAL, 0.0, 0.0
    mode, vc, wc = rpp_command(path, k, e, length, xy, x, y, th, vt, wt, P, i, S, j)
    S[j, RPP_STATE.last_v] = vc
    S[j, RPP_STATE.last_w] = wc
    return mode, vc, wc


@njit(cache=True, error_model="numpy")
def rpp_cycle(path, n, x, y, th, v, w, P, i, S, j, out):
    """:func:`rpp_sample` writing (mode, v_c, omega_c) to ``out[0:3]`` (the entry
    point for Python and for the C translation)."""
    mode, vc, wc = rpp_sample(path, n, x, y, th, v, w, P, i, S, j)
    out[0] = float(mode)
    out[1] = vc
    out[2] = wc
