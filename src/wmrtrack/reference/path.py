"""A planner's polyline as a reference (``[reference] type = "path"``).

Path followers read the vertices as they are (:attr:`PathReference.vertices`).
Time-parametrized laws track :class:`PathReference`, a quintic smoothing
spline of the polyline over arc length at ``speed``, made here:

1. the polyline is resampled at equal arc-length steps (about a tenth of
   the knot spacing), so that a dense planner path and a sparse one weigh
   alike;
2. a quintic B-spline with uniform knots, ``knot_spacing`` [m] apart in
   arc length, is fitted to those samples by least squares, the samples at
   their arc length over ``speed``.  An open path is held to its first and
   last vertex, with x'' = x''' = 0 (and for y) at both ends, so that past
   the end the reference goes straight on along the last tangent at its
   end speed (v_d never falls to 0); a closed path is periodic.  Detail
   shorter than the knot spacing (a grid planner's staircase) is smoothed
   out;
3. the fit is made again with the samples at the fitted curve's own arc
   length over ``speed`` (measured by its chords at the samples), so that
   v_d is close to ``speed`` along the whole path.

The arithmetic is the package's own (:mod:`wmrtrack.reference.spline`: the
Cox-de Boor basis, Gaussian elimination in a fixed order, sums in a fixed
order), so the spline has the same bits on every CPU.  The engine evaluates
it as it evaluates a waypoint spline (:meth:`PathReference.pieces`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from wmrtrack.reference.curves import WaypointReference
from wmrtrack.reference.spline import _basis_derivatives, _solve, _span

__all__ = ["PathReference", "check_polyline"]

K = 5  # quintic: omega_d' (a third derivative) is continuous


def check_polyline(points: ArrayLike) -> np.ndarray:
    """The (n, 2) or (n, 3) vertices [m] (and yaw [rad]) as float64; a
    ValueError naming the first problem: fewer than 2 points, a non-finite
    value, or two consecutive points that coincide."""
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] not in (2, 3):
        raise ValueError("points: a list of [x, y] or [x, y, yaw]")
    if len(P) < 2:
        raise ValueError(f"points: a path needs at least 2 points, got {len(P)}")
    bad = np.flatnonzero(~np.isfinite(P).all(axis=1))
    if bad.size:
        raise ValueError(f"points: point {int(bad[0])} is not finite ({P[bad[0]].tolist()})")
    same = np.flatnonzero((P[1:, 0] == P[:-1, 0]) & (P[1:, 1] == P[:-1, 1]))
    if same.size:
        k = int(same[0])
        raise ValueError(f"points: points {k} and {k + 1} coincide (consecutive points must differ)")
    return P


def _resample(P: np.ndarray, closed: bool, step: float) -> tuple[np.ndarray, np.ndarray]:
    """(s, Q): points Q along the polyline (closed: back to the first vertex)
    at equal arc-length steps of at most ``step``, with their arc lengths s."""
    if closed:
        P = np.vstack([P, P[:1]])
    d = np.diff(P, axis=0)
    chords = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    s_vertex = np.concatenate([[0.0], np.cumsum(chords)])
    total = float(s_vertex[-1])
    n = max(2, math.ceil(total / step)) + 1
    s = np.arange(n) * (total / (n - 1))
    s[-1] = total
    if closed:
        s = s[:-1]  # the first point stands for the last
    x = np.interp(s, s_vertex, P[:, 0])
    y = np.interp(s, s_vertex, P[:, 1])
    return s, np.column_stack([x, y])


def _open_knots(T: float, intervals: int) -> np.ndarray:
    inner = np.arange(1, intervals) * (T / intervals)
    return np.concatenate([[0.0] * (K + 1), inner, [T] * (K + 1)])


def _periodic_knots(T: float, intervals: int) -> np.ndarray:
    h = T / intervals
    return np.arange(-K, intervals + K + 1) * h


def _rows(knots: np.ndarray, nc: int, sites: np.ndarray, nd: int = 0) -> list[tuple[int, np.ndarray]]:
    """Per site (its span m, the derivatives 0..nd of the K + 1 basis
    functions B_{m-K} .. B_m there)."""
    out = []
    for x in sites:
        m = _span(knots, K, nc, float(x))
        out.append((m, _basis_derivatives(knots, K, m, float(x), nd)))
    return out


def _fit(sites: np.ndarray, Q: np.ndarray, T: float, intervals: int, closed: bool, ends: np.ndarray):
    """Knots and coefficients of the least-squares quintic (see the module's
    docstring), the normal equations summed site by site in order."""
    if closed:
        knots = _periodic_knots(T, intervals)
        m_free = intervals  # c[j] = c[j + intervals]
        nc = intervals + K
    else:
        knots = _open_knots(T, intervals)
        m_free = nc = intervals + K
    N = np.zeros((m_free, m_free))
    R = np.zeros((m_free, 2))
    for (m, d), q in zip(_rows(knots, nc, sites), Q):
        cols = [(m - K + i) % m_free for i in range(K + 1)]
        b = d[0]
        for i, ci in enumerate(cols):
            R[ci] = R[ci] + b[i] * q
            for j, cj in enumerate(cols):
                N[ci, cj] = N[ci, cj] + b[i] * b[j]
    if closed:
        c = _solve(N, R)
        return knots, np.concatenate([c, c[np.arange(K) % m_free]])
    # the end conditions as equality constraints (Lagrange multipliers)
    C = np.zeros((6, nc))
    E = np.zeros((6, 2))
    row = 0
    for site, end in ((0.0, ends[0]), (T, ends[1])):
        m = _span(knots, K, nc, site)
        d = _basis_derivatives(knots, K, m, site, 3)
        for q in (0, 2, 3):
            C[row, m - K : m + 1] = d[q]
            E[row] = end if q == 0 else 0.0
            row += 1
    A = np.zeros((nc + 6, nc + 6))
    A[:nc, :nc] = 2.0 * N
    A[:nc, nc:] = C.T
    A[nc:, :nc] = C
    B = np.vstack([2.0 * R, E])
    return knots, _solve(A, B)[:nc]


def _curve(knots: np.ndarray, coef: np.ndarray, nc: int, sites: np.ndarray) -> np.ndarray:
    out = np.zeros((len(sites), 2))
    for r, (m, d) in enumerate(_rows(knots, nc, sites)):
        acc = np.zeros(2)
        for i in range(K + 1):
            acc = acc + d[0][i] * coef[m - K + i]
        out[r] = acc
    return out


def _arc_lengths(knots, coef, nc, sites, T, closed) -> tuple[np.ndarray, float]:
    """The fitted curve's arc length [m] at each site (by its chords between the
    sites) and its whole length (closed: back to the first site; open: to T)."""
    on = _curve(knots, coef, nc, sites)
    ring = np.vstack([on, on[:1]]) if closed else np.vstack([on, _curve(knots, coef, nc, np.array([T]))])
    d = np.diff(ring, axis=0)
    arc = np.concatenate([[0.0], np.cumsum(np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]))])
    return arc[: len(on)], float(arc[-1])


class PathReference(WaypointReference):
    """A polyline's smoothing spline at ``speed`` [m/s] (see the module's docstring).

    ``points`` (n, 2) [m] or (n, 3) with a yaw [rad] per vertex;
    ``knot_spacing`` [m] is the smoothing scale.  :attr:`vertices` keeps the
    polyline as given (a closed path without its repeated first point).
    """

    def __init__(self, points: ArrayLike, speed: float, closed: bool = False, knot_spacing: float = 0.5):
        from scipy.interpolate import BSpline

        P = check_polyline(points)
        if not speed > 0:
            raise ValueError("speed must be > 0")
        if not knot_spacing > 0:
            raise ValueError("knot_spacing must be > 0")
        if closed and len(P) > 2 and P[0, 0] == P[-1, 0] and P[0, 1] == P[-1, 1]:
            P = P[:-1]
        if closed and len(P) < 3:
            raise ValueError("points: a closed path needs at least 3 distinct points")
        self.vertices: np.ndarray = P
        self.speed: float = float(speed)
        self.closed: bool = bool(closed)
        self.knot_spacing: float = float(knot_spacing)
        xy = P[:, :2]
        ends = np.vstack([xy[0], xy[-1]])
        s, Q = _resample(xy, closed, knot_spacing / 10.0)
        ring = np.vstack([xy, xy[:1]]) if closed else xy
        total = float(np.sum(np.hypot(*np.diff(ring, axis=0).T)))
        # the polyline's arc length first, then the fitted curve's own (see the module's docstring)
        knots, coef, intervals = self._fit(s, Q, total, ends)
        s, total = _arc_lengths(knots, coef, intervals + K, s / self.speed, total / self.speed, closed)
        knots, coef, intervals = self._fit(s, Q, total, ends)
        self.knots: np.ndarray = knots
        self.coefficients: np.ndarray = coef
        self.times: np.ndarray = knots[K : K + intervals + 1]
        """The knot sites [s]: the spline is one polynomial between consecutive ones."""
        self.spline = BSpline(
            self.knots,
            self.coefficients,
            K,
            extrapolate="periodic" if closed else True,  # pyright: ignore[reportArgumentType]  (scipy's docs allow "periodic")
        )

    def _fit(self, s: np.ndarray, Q: np.ndarray, total: float, ends: np.ndarray):
        """Knots, coefficients and the number of knot intervals of the fit of the
        samples Q at arc lengths s [m] (a path ``total`` [m] long)."""
        least = K + 1 if self.closed else 1  # a periodic basis needs more intervals than its degree
        intervals = max(least, round(total / self.knot_spacing))
        knots, coef = _fit(s / self.speed, Q, total / self.speed, intervals, self.closed, ends)
        return knots, coef, intervals

    @property
    def points(self) -> np.ndarray:  # pyright: ignore[reportIncompatibleVariableOverride]
        """The vertices' (x, y) [m]."""
        return self.vertices[:, :2]

    @property
    def goal_yaw(self) -> float:
        """The yaw [rad] the path ends with: the last vertex's, or the last segment's direction."""
        P = self.vertices
        if P.shape[1] == 3:
            return float(P[-1, 2])
        d = (P[0] - P[-1]) if self.closed else (P[-1] - P[-2])
        return math.atan2(float(d[1]), float(d[0]))
