"""A planner's ``nav_msgs/Path`` as the controller's reference, without rclpy.

:func:`path_reference` turns the poses of a path (x, y [m], in its frame)
into the package's path reference (``[reference] type = "path"``,
:class:`~wmrtrack.reference.path.PathReference`: a quintic least-squares
spline of the polyline over arc length at ``speed`` [m/s], knots
``spacing`` [m] apart), or raises :class:`PathError` naming why the path
cannot be followed.  Dense or jagged planner output (a grid planner's
staircase, a pose every cell) is smoothed by that fit: detail shorter than
the knot spacing is averaged out.

Frames: a path in ``odom_frame`` is used as it is; in ``path_frame`` (e.g.
Nav2's ``map``) it is moved into odom by the static transform
``map_to_odom = (X, Y, YAW)``: tf's map -> odom transform, the odom frame's
origin and heading in map coordinates, so p_odom = R(-YAW) (p_map - (X, Y)).
There is no tf2 among the PyPI wheels: the transform is fixed for the run.

Refused (:class:`PathError`): another frame; fewer than 2 poses; a
coordinate that is NaN or inf; two consecutive poses at the same point (a
zero-length segment); a stamp more than ``future_tolerance`` [s] ahead of
the node's clock; and, under the ``ailon`` steering law (Eq 7, singular at
cos theta = 0), a path whose heading comes within :data:`AILON_MIN_COS` of
cos theta_d = 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wmrtrack.reference.path import PathReference

__all__ = [
    "AILON_MIN_COS",
    "PathError",
    "PathSettings",
    "cross_track",
    "path_reference",
    "to_odom",
]

AILON_MIN_COS = 0.1
"""Under ``ailon``, a path whose |cos theta_d| falls below this (within 5.7 deg of +-90 deg) is refused."""


class PathError(ValueError):
    """A path that cannot be followed (the message names why); ``kind``:
    ``"frame"`` for a frame with no known transform, else ``"path"``."""

    def __init__(self, message: str, kind: str = "path"):
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class PathSettings:
    """How paths become references (the controller's ``path_*`` parameters)."""

    speed: float = 0.5
    """Speed along the path [m/s] (the waypoint reference's chord length per unit time)."""
    spacing: float = 0.5
    """Knot spacing of the path's spline along the path [m]: its smoothing scale."""
    odom_frame: str = "odom"
    path_frame: str = ""
    """A second frame accepted through ``map_to_odom`` ('' : none)."""
    map_to_odom: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """tf's path_frame -> odom transform: X, Y [m], YAW [rad]."""
    future_tolerance: float = 1.0
    """A stamp further ahead of the node's clock than this [s] is refused."""
    steering: str = ""
    """The steering law's type (``ailon``: the heading check)."""


def to_odom(points: np.ndarray, map_to_odom: Sequence[float]) -> np.ndarray:
    """``points`` (n, 2) of the map frame in the odom frame: R(-YAW) (p - (X, Y))."""
    x, y, yaw = (float(v) for v in map_to_odom)
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(points, dtype=np.float64) - np.array([x, y])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


def path_reference(
    points: np.ndarray,
    frame: str,
    stamp_s: float,
    now_s: float,
    settings: PathSettings,
) -> PathReference:
    """The reference of a path's poses ``points`` (n, 2) [m] in ``frame``,
    stamped ``stamp_s`` [s] and received at ``now_s`` [s] on the node's
    clock; :class:`PathError` for a path that cannot be followed."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if frame == settings.odom_frame:
        pass
    elif settings.path_frame and frame == settings.path_frame:
        P = to_odom(P, settings.map_to_odom)
    else:
        accepted = settings.odom_frame + (f" or {settings.path_frame}" if settings.path_frame else "")
        raise PathError(f"its frame {frame!r} is not {accepted} (no transform is known for it)", "frame")
    if len(P) < 2:
        raise PathError(f"it has {len(P)} pose{'s' if len(P) != 1 else ''}; at least 2 are needed")
    bad = np.flatnonzero(~np.isfinite(P).all(axis=1))
    if bad.size:
        raise PathError(f"pose {int(bad[0])} is not finite ({P[bad[0], 0]}, {P[bad[0], 1]})")
    same = np.flatnonzero(np.all(P[1:] == P[:-1], axis=1))
    if same.size:
        k = int(same[0])
        raise PathError(f"poses {k} and {k + 1} are the same point (a zero-length segment)")
    if stamp_s - now_s > settings.future_tolerance:
        raise PathError(
            f"its stamp is {stamp_s - now_s:.3g} s ahead of this node's clock "
            f"(tolerance {settings.future_tolerance:g} s)"
        )
    try:
        ref = PathReference(P, settings.speed, knot_spacing=settings.spacing)
    except ValueError as err:
        raise PathError(str(err)) from None
    if settings.steering == "ailon":
        t = np.linspace(
            0.0, ref.duration, max(200, round(40 * ref.duration * settings.speed / settings.spacing))
        )
        cos = np.abs(np.cos(ref.evaluate(t)[:, 2]))
        k = int(np.argmin(cos))
        if cos[k] < AILON_MIN_COS:
            raise PathError(
                f"its heading reaches {math.degrees(ref.evaluate(t[k : k + 1])[0, 2]):.0f} deg "
                f"(cos theta = {cos[k]:.2g}): Eq 7 (steering ailon) is singular at cos theta = 0; "
                f"follow it with steering kanayama"
            )
    return ref


def cross_track(points: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Distance [m] from each (x, y) to the polyline ``points`` (n, 2)."""
    P = np.asarray(points, dtype=np.float64)
    a, b = P[:-1], P[1:]
    d = b - a
    L2 = np.maximum((d * d).sum(axis=1), 1e-300)
    q = np.column_stack([np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)])
    out = np.full(len(q), np.inf)
    for i in range(0, len(q), 2048):  # bounded memory
        qq = q[i : i + 2048, None, :]
        u = np.clip(((qq - a) * d).sum(axis=2) / L2, 0.0, 1.0)
        near = a + u[..., None] * d
        out[i : i + 2048] = np.sqrt(((qq - near) ** 2).sum(axis=2)).min(axis=1)
    return out
