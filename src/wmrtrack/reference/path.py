"""A planner's polyline as a reference (``[reference] type = "path"``).

Path followers read the vertices as they are (:attr:`PathReference.vertices`).
Time-parametrized laws track :class:`PathReference`, a quintic smoothing
spline of the polyline over arc length at ``speed``, made here:

1. the polyline is resampled at equal arc-length steps (a tenth of the
   knot spacing, at most :data:`MAX_SAMPLES` samples), so that a dense planner path and a sparse one weigh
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
MAX_SAMPLES = 4000
"""At most about this many samples of the polyline are fitted (a long path's are further apart)."""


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


def _basis(knots: np.ndarray, nc: int, sites: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(spans m (n,), values (n, K + 1) of the basis functions B_{m-K} .. B_m)
    at the sites: the Cox-de Boor triangle (Piegl and Tiller A2.2), every
    site at once, with the operations of ``spline._basis_derivatives``."""
    x = np.asarray(sites, dtype=np.float64)
    m = np.array([_span(knots, K, nc, float(v)) for v in x], dtype=np.int64)
    N = np.zeros((len(x), K + 1))
    N[:, 0] = 1.0
    left = np.zeros((len(x), K + 1))
    right = np.zeros((len(x), K + 1))
    for j in range(1, K + 1):
        left[:, j] = x - knots[m + 1 - j]
        right[:, j] = knots[m + j] - x
        saved = np.zeros(len(x))
        for r in range(j):
            temp = N[:, r] / (right[:, r + 1] + left[:, j - r])
            N[:, r] = saved + right[:, r + 1] * temp
            saved = left[:, j - r] * temp
        N[:, j] = saved
    return m, N


def _knots(T: float, intervals: int, closed: bool) -> tuple[np.ndarray, int, int]:
    """(knots, number of coefficients, number of free ones: c[j] = c[j + intervals] when closed)."""
    if closed:
        return _periodic_knots(T, intervals), intervals + K, intervals
    return _open_knots(T, intervals), intervals + K, intervals + K


def _fit(knots, nc, m_free, basis, Q: np.ndarray, T: float, closed: bool, ends: np.ndarray) -> np.ndarray:
    """The coefficients of the least-squares quintic (see the module's
    docstring), the normal equations summed site by site in order
    (``np.add.at`` adds in the order of its indices)."""
    spans, B = basis
    cols = (spans[:, None] - K + np.arange(K + 1)[None, :]) % m_free  # (n, K + 1)
    N = np.zeros((m_free, m_free))
    R = np.zeros((m_free, 2))
    np.add.at(R, cols.ravel(), (B[:, :, None] * Q[:, None, :]).reshape(-1, 2))
    rows = np.repeat(cols, K + 1, axis=1).ravel()
    np.add.at(N, (rows, np.tile(cols, (1, K + 1)).ravel()), (B[:, :, None] * B[:, None, :]).ravel())
    if closed:
        c = _solve(N, R)
        return np.concatenate([c, c[np.arange(K) % m_free]])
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
    return _solve(A, np.vstack([2.0 * R, E]))[:nc]


def _curve(coef: np.ndarray, basis: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The spline at the sites of ``basis`` (terms added in order)."""
    spans, B = basis
    out = B[:, 0, None] * coef[spans - K]
    for i in range(1, K + 1):
        out = out + B[:, i, None] * coef[spans - K + i]
    return out


def _arc_lengths(on: np.ndarray, end: np.ndarray | None) -> tuple[np.ndarray, float]:
    """The arc length [m] at each of the points ``on`` of the fitted curve (its
    chords between them) and the whole length (to ``end``, or back to the first)."""
    ring = np.vstack([on, on[:1] if end is None else end[None]])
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
        ring = np.vstack([xy, xy[:1]]) if closed else xy
        total = float(np.sum(np.hypot(*np.diff(ring, axis=0).T)))
        s, Q = _resample(xy, closed, max(knot_spacing / 10.0, total / MAX_SAMPLES))
        # the polyline's arc length first, then the fitted curve's own (see the module's docstring)
        knots, coef, intervals, basis = self._fit(s, Q, total, ends)
        on = _curve(coef, basis)
        s, total = _arc_lengths(on, None if closed else ends[1])
        knots, coef, intervals, _ = self._fit(s, Q, total, ends)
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
        """Knots, coefficients, the number of knot intervals and the basis at the
        samples of the fit of the samples Q at arc lengths s [m] (a path
        ``total`` [m] long)."""
        least = K + 1 if self.closed else 1  # a periodic basis needs more intervals than its degree
        intervals = max(least, round(total / self.knot_spacing))
        T = total / self.speed
        knots, nc, m_free = _knots(T, intervals, self.closed)
        basis = _basis(knots, nc, s / self.speed)
        coef = _fit(knots, nc, m_free, basis, Q, T, self.closed, ends)
        return knots, coef, intervals, basis

    @property
    def points(self) -> np.ndarray:  # pyright: ignore[reportIncompatibleVariableOverride]
        """The vertices' (x, y) [m]."""
        return self.vertices[:, :2]
