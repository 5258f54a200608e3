"""Errors of a pose against a polyline path: the path metrics of every law.

A path is an (n, 3) array of vertices (x, y, yaw [m, rad]); its segments
join consecutive vertices.  :func:`track_errors` finds the nearest segment
in a window that only moves forward (from the last nearest segment, at most
:data:`WINDOW` of arc length on), so a path that crosses itself (a
figure-8) is followed in order, and returns the distance to it and the
heading error to its direction; :func:`along_track` the component of an
error along a segment.
"""

from __future__ import annotations

import math

from wmrtrack.compile import pmath
from wmrtrack.jit import njit
from wmrtrack.model.angles import wrap

__all__ = ["WINDOW", "along_track", "track_errors"]

WINDOW = 2.0
"""The arc length [m] ahead of the last nearest segment's start that the search covers."""


@njit(cache=True, inline="always", error_model="numpy")
def track_errors(path, n, seg, x, y, th):
    """(seg, cross_track, heading_error) of the pose (x, y, th) [m, rad]: the
    nearest segment (index of its first vertex, searched from ``seg`` over
    :data:`WINDOW` [m] of the path), the distance to it [m] and
    wrap(th - its direction) [rad]."""
    best = seg
    best_d2 = math.inf
    run = 0.0
    k = seg
    while k < n - 1 and run <= WINDOW:
        ax = path[k, 0]
        ay = path[k, 1]
        dx = path[k + 1, 0] - ax
        dy = path[k + 1, 1] - ay
        ll = dx * dx + dy * dy
        u = ((x - ax) * dx + (y - ay) * dy) / ll
        u = min(max(u, 0.0), 1.0)
        ex = x - (ax + u * dx)
        ey = y - (ay + u * dy)
        d2 = ex * ex + ey * ey
        if d2 < best_d2:
            best_d2 = d2
            best = k
        run += math.sqrt(ll)
        k += 1
    dx = path[best + 1, 0] - path[best, 0]
    dy = path[best + 1, 1] - path[best, 1]
    return best, math.sqrt(best_d2), wrap(th - pmath.atan2(dy, dx))


@njit(cache=True, inline="always", error_model="numpy")
def along_track(path, seg, ex, ey):
    """The component of the vector (ex, ey) [m] along segment ``seg``'s direction [m]."""
    dx = path[seg + 1, 0] - path[seg, 0]
    dy = path[seg + 1, 1] - path[seg, 1]
    return (ex * dx + ey * dy) / math.sqrt(dx * dx + dy * dy)
