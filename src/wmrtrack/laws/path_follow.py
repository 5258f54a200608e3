"""Path handling and goal checking for path followers, as Nav2's controller server does it.

Compiled, scalar functions on a path stored as a float64 array ``path`` of
shape (rows, 3), columns x [m], y [m], yaw [rad], of which the first ``n``
rows are used.  They restate, without costmaps and frames:

* the controller server's path handler (nav2_controller's
  FeasiblePathHandler, navigation2 commit a3a97043ee93): each control cycle
  the nearest vertex to the robot is looked for from the previous one on,
  along at most ``max_robot_pose_search_dist`` of path; ties go to the later
  vertex; the last vertex is never chosen (the one before it is), so two
  vertices always remain; the local plan is the vertices from the nearest one
  up to, and excluding, the first one farther than ``prune_distance`` along
  the path.  The nearest vertex is kept across cycles (the prune index), so
  progress is monotonic;
* SimpleGoalChecker: the goal is the last vertex; it looks only once the
  local plan is at most ``path_length_tolerance`` long; the XY test
  (distance <= ``xy_goal_tolerance``) latches when ``stateful``; the yaw test
  is |wrap(yaw_goal - theta)| <= ``yaw_goal_tolerance``;
* the odometry thresholds: a measured v or omega whose magnitude is at most
  ``min_x_velocity_threshold`` / ``min_theta_velocity_threshold`` reads 0;
* the lookahead point of nav2_util's ``getLookAheadPoint``: ``arc`` (that
  commit): the first vertex whose arc length from the nearest vertex reaches
  L, the carrot interpolated within its segment; ``euclidean`` (Jazzy,
  Kilted): the first vertex at straight-line distance >= L from the robot,
  the carrot where the circle of radius L meets its segment.  Past the end of
  the local plan the carrot is its last vertex, or, with ``after_goal``, the
  last segment's extension.

A path follower's parameter row starts with the columns of
:data:`PATH_FOLLOW`, and its state row with those of :data:`PATH_STATE`, so
that these functions read any follower's rows (``P[i, ...]``, ``S[j, ...]``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from wmrtrack.compile import pmath
from wmrtrack.jit import njit
from wmrtrack.model.angles import wrap
from wmrtrack.model.layout import layout

__all__ = [
    "ARC",
    "EUCLIDEAN",
    "PATH_FOLLOW",
    "PATH_FOLLOW_DEFAULTS",
    "PATH_STATE",
    "carrot",
    "circle_segment_intersection",
    "fill_yaws",
    "first_after_distance",
    "goal_reached",
    "goal_xy_reached",
    "initial_state",
    "linear_interpolation",
    "path_array",
    "path_update",
    "plan_length",
    "prune",
    "thresholded",
    "to_robot",
]

PATH_FOLLOW = layout(
    "PathFollowParams",
    "max_robot_pose_search_dist prune_distance xy_goal_tolerance yaw_goal_tolerance "
    "path_length_tolerance stateful min_x_velocity_threshold min_theta_velocity_threshold",
)
"""The first columns of a path follower's parameter row (Nav2's names)."""

PATH_FOLLOW_DEFAULTS: dict[str, float] = {
    "max_robot_pose_search_dist": 1.5,  # [m], half the 3 m local costmap of Nav2's bringup
    "prune_distance": 2.0,  # [m]
    "xy_goal_tolerance": 0.25,  # [m]
    "yaw_goal_tolerance": 0.25,  # [rad]
    "path_length_tolerance": 1.0,  # [m]
    "stateful": 1.0,  # bool
    "min_x_velocity_threshold": 1e-4,  # [m/s]
    "min_theta_velocity_threshold": 1e-4,  # [rad/s]
}
"""Nav2's defaults of :data:`PATH_FOLLOW` (booleans are 1.0 / 0.0)."""

PATH_STATE = layout("PathFollowState", "begin check_xy goal")
"""The first columns of a path follower's state row: ``begin``, the prune
index (the nearest vertex of the last cycle, a whole number); ``check_xy``,
1.0 while the XY goal test still looks (0.0 once it latched); ``goal``, 1.0
once the goal was reached."""

ARC, EUCLIDEAN = 0.0, 1.0
"""The two lookahead rules (the ``rule`` argument of :func:`carrot`)."""


def initial_state() -> dict[str, float]:
    """The :data:`PATH_STATE` columns of a fresh run (a new path)."""
    return {"begin": 0.0, "check_xy": 1.0, "goal": 0.0}


def path_array(points: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """The (n, 3) float64 path of ``points``, [[x, y], ...] or [[x, y, yaw], ...]
    [m, rad]; without yaw, each vertex takes its outgoing segment's direction
    and the last vertex the last segment's."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or pts.shape[0] < 2:
        raise ValueError("a path needs at least 2 points of [x, y] or [x, y, yaw]")
    if not np.isfinite(pts).all():
        raise ValueError("a path point is not a finite number")
    if (np.hypot(*np.diff(pts[:, :2], axis=0).T) == 0.0).any():
        raise ValueError("a path repeats a point (consecutive points must differ)")
    out = np.zeros((pts.shape[0], 3))
    out[:, : pts.shape[1]] = pts
    if pts.shape[1] == 2:
        with np.errstate(divide="ignore"):  # the portable atan2 tells -0.0 by 1 / x
            fill_yaws(out, out.shape[0])
    return out


@njit(cache=True, error_model="numpy", pure=True)
def fill_yaws(path, n):
    """Column 2 of ``path``: each vertex's outgoing segment direction [rad], the
    last vertex the last segment's (``path_array``)."""
    for k in range(n - 1):
        path[k, 2] = pmath.atan2(path[k + 1, 1] - path[k, 1], path[k + 1, 0] - path[k, 0])
    path[n - 1, 2] = path[n - 2, 2]


@njit(cache=True, inline="always", error_model="numpy")
def thresholded(value, threshold):
    """``value``, or 0.0 where |value| <= threshold (the controller server's odometry)."""
    if abs(value) > threshold:
        return value
    return 0.0


@njit(cache=True, inline="always", error_model="numpy")
def segment(path, k):
    """The length of the segment from vertex k to k + 1 [m]."""
    return pmath.hypot(path[k + 1, 0] - path[k, 0], path[k + 1, 1] - path[k, 1])


@njit(cache=True, error_model="numpy")
def first_after_distance(path, begin, end, dist):
    """The first vertex after ``begin`` whose arc length from ``begin`` exceeds
    ``dist`` [m], else ``end`` (nav2_util's first_after_integrated_distance)."""
    if begin >= end:
        return end
    s = 0.0
    for k in range(begin, end - 1):
        s += segment(path, k)
        if s > dist:
            return k + 1
    return end


@njit(cache=True, error_model="numpy")
def plan_length(path, begin, end):
    """The arc length of vertices begin .. end - 1 [m] (0 for fewer than 2)."""
    s = 0.0
    for k in range(begin, end - 1):
        s += segment(path, k)
    return s


@njit(cache=True, error_model="numpy")
def prune(path, n, begin, x, y, search_dist, prune_dist):
    """(nearest, end): the path handler's local plan, vertices nearest .. end - 1,
    for the robot at (x, y) [m] and the previous nearest vertex ``begin``.

    A negative ``search_dist`` searches the whole remaining path."""
    upper = n if search_dist < 0.0 else first_after_distance(path, begin, n, search_dist)
    k = begin
    lowest = pmath.hypot(x - path[begin, 0], y - path[begin, 1])
    for m in range(begin + 1, upper):
        d = pmath.hypot(x - path[m, 0], y - path[m, 1])
        if d <= lowest:  # ties to the later vertex
            lowest = d
            k = m
    if n - begin > 1 and k == n - 1:  # keep two vertices for the end direction
        k = n - 2
    return k, first_after_distance(path, k, n, prune_dist)


@njit(cache=True, inline="always", error_model="numpy")
def goal_xy_reached(x, y, gx, gy, length, P, i, S, j):
    """SimpleGoalChecker's XY test at (x, y) for the goal (gx, gy) [m] with a local
    plan ``length`` [m] long; latches ``S[j, check_xy]`` when stateful."""
    if length > P[i, PATH_FOLLOW.path_length_tolerance]:
        return False
    if S[j, PATH_STATE.check_xy] != 0.0:
        tol = P[i, PATH_FOLLOW.xy_goal_tolerance]
        dx = x - gx
        dy = y - gy
        if dx * dx + dy * dy > tol * tol:
            return False
        if P[i, PATH_FOLLOW.stateful] != 0.0:
            S[j, PATH_STATE.check_xy] = 0.0
    return True


@njit(cache=True, inline="always", error_model="numpy")
def goal_reached(x, y, th, gx, gy, gyaw, length, P, i, S, j):
    """(xy, reached): SimpleGoalChecker at the pose (x, y, th) [m, rad] for the goal
    (gx, gy, gyaw) with a local plan ``length`` [m] long: the XY test
    (:func:`goal_xy_reached`), and it with |wrap(gyaw - th)| <= ``yaw_goal_tolerance``."""
    xy = goal_xy_reached(x, y, gx, gy, length, P, i, S, j)
    reached = False
    if xy:
        reached = abs(wrap(gyaw - th)) <= P[i, PATH_FOLLOW.yaw_goal_tolerance]
    return xy, reached


@njit(cache=True, error_model="numpy")
def path_update(path, n, x, y, th, P, i, S, j):
    """One control cycle of the controller server before its controller runs: the
    path handler prunes (``S[j, begin]`` advances), then the goal checker looks.

    Returns (nearest, end, length, xy, reached): the local plan (vertices
    nearest .. end - 1, ``length`` [m] long), the XY test's result (which
    rotate-to-goal reads) and whether the goal is reached (then
    ``S[j, goal]`` is 1.0)."""
    begin = int(S[j, PATH_STATE.begin])
    k, e = prune(
        path,
        n,
        begin,
        x,
        y,
        P[i, PATH_FOLLOW.max_robot_pose_search_dist],
        P[i, PATH_FOLLOW.prune_distance],
    )
    S[j, PATH_STATE.begin] = float(k)
    length = plan_length(path, k, e)
    xy, reached = goal_reached(x, y, th, path[n - 1, 0], path[n - 1, 1], path[n - 1, 2], length, P, i, S, j)
    if reached:
        S[j, PATH_STATE.goal] = 1.0
    return k, e, length, xy, reached


@njit(cache=True, inline="always", error_model="numpy")
def to_robot(px, py, x, y, c, s):
    """The point (px, py) [m] in the frame of the robot at (x, y) with heading
    cos ``c``, sin ``s``."""
    dx = px - x
    dy = py - y
    return c * dx + s * dy, c * dy - s * dx


@njit(cache=True, inline="always", error_model="numpy")
def linear_interpolation(x1, y1, x2, y2, dist):
    """The point ``dist`` [m] from (x1, y1) towards (x2, y2) (nav2_util's linearInterpolation)."""
    dx = x2 - x1
    dy = y2 - y1
    ratio = dist / pmath.hypot(dx, dy)
    return x1 + ratio * dx, y1 + ratio * dy


@njit(cache=True, inline="always", error_model="numpy")
def circle_segment_intersection(x1, y1, x2, y2, r):
    """Where the segment (x1, y1)-(x2, y2) meets the circle of radius ``r`` [m]
    about the origin, taking the root toward the endpoint farther from the
    origin (nav2_util's circleSegmentIntersection; NaN where they do not meet)."""
    dx = x2 - x1
    dy = y2 - y1
    dr2 = dx * dx + dy * dy
    cross = x1 * y2 - x2 * y1
    dd = (x2 * x2 + y2 * y2) - (x1 * x1 + y1 * y1)
    root = math.sqrt(r * r * dr2 - cross * cross)
    sgn = math.copysign(1.0, dd)
    return (cross * dy + sgn * dx * root) / dr2, (-cross * dx + sgn * dy * root) / dr2


@njit(cache=True, error_model="numpy")
def carrot(path, k, e, x, y, c, s, dist, rule, after_goal):
    """The lookahead point at ``dist`` [m] on the local plan (vertices k .. e - 1),
    in the frame of the robot at (x, y) with heading cos ``c``, sin ``s``:
    ``rule`` :data:`ARC` or :data:`EUCLIDEAN`; ``after_goal`` projects the last
    segment past the end instead of stopping at the last vertex."""
    found = -1
    bx = 0.0
    by = 0.0
    ax, ay = to_robot(path[k, 0], path[k, 1], x, y, c, s)
    travelled = 0.0
    if rule == EUCLIDEAN:
        if pmath.hypot(ax, ay) >= dist:
            return ax, ay
        for m in range(k + 1, e):
            bx, by = to_robot(path[m, 0], path[m, 1], x, y, c, s)
            if pmath.hypot(bx, by) >= dist:
                found = m
                break
            ax = bx
            ay = by
        if found >= 0:
            return circle_segment_intersection(ax, ay, bx, by, dist)
    else:
        for m in range(k + 1, e):
            bx, by = to_robot(path[m, 0], path[m, 1], x, y, c, s)
            d = pmath.hypot(bx - ax, by - ay)
            if travelled + d >= dist:
                found = m
                break
            travelled += d
            ax = bx
            ay = by
        if found >= 0:
            return linear_interpolation(ax, ay, bx, by, dist - travelled)
    # past the end: ax, ay is the last vertex
    if after_goal and e - k >= 2:
        qx, qy = to_robot(path[e - 2, 0], path[e - 2, 1], x, y, c, s)
        sn, cs = pmath.sincos(pmath.atan2(ay - qy, ax - qx))
        fx = ax + cs * dist
        fy = ay + sn * dist
        if rule == EUCLIDEAN:
            return circle_segment_intersection(ax, ay, fx, fy, dist)
        return linear_interpolation(ax, ay, fx, fy, dist - travelled)
    return ax, ay
