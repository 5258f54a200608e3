"""Reference trajectories with exact derivatives (Eq 4-5)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from wmrtrack.reference.derivatives import derivative_code
from wmrtrack.reference.expressions import parse_path, require_path, require_smooth

if TYPE_CHECKING:
    import scipy.interpolate

REF_COLUMNS = ("x_d", "y_d", "theta_d", "v_d", "omega_d", "v_d_dot", "omega_d_dot")


class Reference:
    """Base class of references: subclasses implement :meth:`evaluate`.

    :meth:`evaluate` is NumPy code, for checks and figures; the engine and
    the runtime controller read a reference through :meth:`table`, the
    compiled code on the portable math of :mod:`wmrtrack.reference.compiled`
    (which a subclass known only by ``evaluate`` falls back to)."""

    def evaluate(self, t: ArrayLike) -> np.ndarray:  # pragma: no cover - interface
        """The reference at the times ``t`` [s]: (len(t), 7), the ``REF_COLUMNS``."""
        raise NotImplementedError

    def table(self, t: ArrayLike) -> np.ndarray:
        """The reference at the times ``t`` [s] as the engine reads it:
        (len(t), 9), ``REF_COLUMNS`` then cos, sin of theta_d, with theta_d
        in (-pi, pi] for the package's references
        (:func:`wmrtrack.reference.compiled.table_of`)."""
        from wmrtrack.reference.compiled import table_of

        return table_of(self, np.atleast_1d(np.asarray(t, dtype=float)))

    def min_speed(self, t: ArrayLike) -> float:
        """Smallest reference speed |v_d| on the times ``t`` [m/s]."""
        return float(np.min(np.abs(self.evaluate(np.asarray(t, dtype=float))[:, 3])))


def from_derivatives(
    x1: np.ndarray, x2: np.ndarray, x3: np.ndarray, y1: np.ndarray, y2: np.ndarray, y3: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eq 5 and its time derivative, from the curve's time derivatives.

    ``x1, x2, x3`` are x', x'', x''' (likewise for y).  Returns
    ``(v_d, omega_d, v_d', omega_d')``; where v_d = 0 the others are NaN
    (the engine refuses such a reference by name).
    """
    sq = x1 * x1 + y1 * y1
    vd = np.sqrt(sq)
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = y2 * x1 - x2 * y1  # v_d^2 * omega_d
        wd = cross / sq
        dot = x1 * x2 + y1 * y2  # v_d * v_d'
        vd_dot = dot / vd
        cross_dot = y3 * x1 - x3 * y1
        wd_dot = cross_dot / sq - 2.0 * cross * dot / (sq * sq)
    return vd, wd, vd_dot, wd_dot


class ParametricReference(Reference):
    """x_d(t), y_d(t) given as expressions in ``t``; derivatives by sympy.

    The derivatives' code (common subexpressions such as sin(0.5 t)
    evaluated once per call) is made once per path and kept on disk
    (:mod:`wmrtrack.reference.derivatives`): a path given as strings and
    seen before needs no sympy.  ``x_expr``, ``y_expr`` are its sympy
    expressions, parsed when first read.
    """

    def __init__(self, x: Any, y: Any):
        if isinstance(x, str) and isinstance(y, str):
            self._init(("parametric", x, y), lambda: (parse_path(x, "t"), parse_path(y, "t")))
            return
        import sympy as sp

        # a path without three derivatives, or one floats cannot compute, would
        # fail later, on evaluation (DiracDelta) or in the printed code (zoo)
        ex = parse_path(x, "t") if isinstance(x, str) else require_path(sp.sympify(x), "t")
        ey = parse_path(y, "t") if isinstance(y, str) else require_path(sp.sympify(y), "t")
        self._init(("sympy", sp.srepr(ex), sp.srepr(ey)), lambda: (ex, ey))

    @classmethod
    def of(cls, key: tuple[Any, ...], exprs: Callable[[], tuple[Any, Any]]) -> ParametricReference:
        """The path named ``key`` (strings and numbers that determine it) whose
        sympy expressions in t ``exprs()`` makes, called only when its
        derivatives' code is not known yet."""
        ref = cls.__new__(cls)
        ref._init(key, exprs)
        return ref

    derivative_source: str
    """The Python source of the derivatives' code (``_lambdifygenerated(t)``)."""

    def _init(self, key: tuple[Any, ...], exprs: Callable[[], tuple[Any, Any]]) -> None:
        """Set up from ``key`` (the path in strings and numbers, naming it in
        the disk cache) and ``exprs()`` (its smooth sympy expressions in t)."""
        self._exprs, self._parsed = exprs, None
        self._derivatives, self.derivative_source = derivative_code(key, self._expressions)

    def _expressions(self):
        if self._parsed is None:
            self._parsed = tuple(self._exprs())
        return self._parsed

    @property
    def x_expr(self) -> Any:
        """x_d(t), a sympy expression."""
        return self._expressions()[0]

    @property
    def y_expr(self) -> Any:
        """y_d(t), a sympy expression."""
        return self._expressions()[1]

    def evaluate(self, t: ArrayLike) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        x0, x1, x2, x3, y0, y1, y2, y3 = (
            np.broadcast_to(np.asarray(d, dtype=float), t.shape) for d in self._derivatives(t)
        )
        theta = np.arctan2(y1, x1)
        if theta.size > 1 and np.abs(np.diff(theta)).max() >= np.pi:
            theta = np.unwrap(theta)  # unwrap changes nothing when no step reaches pi
        vd, wd, vd_dot, wd_dot = from_derivatives(x1, x2, x3, y1, y2, y3)
        return np.column_stack([x0, y0, theta, vd, wd, vd_dot, wd_dot])


class GraphReference(ParametricReference):
    """The paper's form: y = g(x) with x = x0 + speed * t (Eq 4-5).

    ``g`` is an expression string in ``x``, e.g. ``"sin(0.5*x) + 0.5*x + 1"``.
    """

    def __init__(self, g: str, speed: float = 1.0, x0: float = 0.0):
        self.g: str = g
        self.speed: float = float(speed)
        self.x0: float = float(x0)
        self._init(("graph", g, self.speed, self.x0), self._graph_exprs)

    def _graph_exprs(self):
        import sympy as sp

        gx = parse_path(self.g, "x")
        t = sp.Symbol("t", real=True)
        xt = sp.Float(self.x0) + sp.Float(self.speed) * t
        return xt, require_smooth(gx.subs(sp.Symbol("x", real=True), xt), "t")


class WaypointReference(Reference):
    """A quintic spline through waypoints, parameterised by time.

    The waypoint times are the cumulative chord lengths over ``speed``, so
    the reference's speed is near ``speed`` (not equal to it: the spline
    bends).  A quintic B-spline with simple knots at the waypoints is C4, so
    the third derivative, hence omega_d', is continuous.  An open path has
    x'' = x''' = 0 at both ends and continues as a straight line at its end
    velocity (still C3) before the first and after the last waypoint; a
    ``closed`` path is periodic (C4 across the seam) and repeats.
    """

    def __init__(self, points: ArrayLike, speed: float, closed: bool = False):
        from scipy.interpolate import BSpline

        from wmrtrack.reference.spline import interpolate_open, interpolate_periodic

        P = np.asarray(points, dtype=float)
        if P.ndim != 2 or P.shape[1] != 2 or len(P) < 2:
            raise ValueError("needs at least 2 points [x, y]")
        if not speed > 0:
            raise ValueError("speed must be > 0")
        if closed and np.any(P[0] != P[-1]):
            P = np.vstack([P, P[:1]])
        step = np.diff(P, axis=0)
        chords = np.sqrt(step[:, 0] * step[:, 0] + step[:, 1] * step[:, 1])
        same = np.flatnonzero(chords == 0)
        if same.size:
            k = int(same[0])
            nxt = (k + 1) % (len(P) - 1) if closed else k + 1
            raise ValueError(f"points {k} and {nxt} coincide (consecutive points must differ)")
        if closed and len(P) < 4:
            raise ValueError("a closed path needs at least 3 distinct points")
        self.points: np.ndarray = P
        self.speed: float = float(speed)
        self.closed: bool = bool(closed)
        self.times: np.ndarray = np.concatenate([[0.0], np.cumsum(chords)]) / self.speed
        fit = interpolate_periodic if closed else interpolate_open
        self.knots: np.ndarray
        self.coefficients: np.ndarray
        self.knots, self.coefficients = fit(self.times, P)
        self.spline: scipy.interpolate.BSpline = BSpline(
            self.knots,
            self.coefficients,
            5,
            extrapolate="periodic" if closed else True,  # pyright: ignore[reportArgumentType]  (scipy's docs allow "periodic")
        )
        """The spline as scipy's :class:`~scipy.interpolate.BSpline` (for
        :meth:`evaluate`; the engine evaluates :meth:`pieces` by its own code)."""

    def pieces(self) -> list[tuple[np.ndarray, np.ndarray, int]]:
        """(knots, coefficients (n, 2), degree) of the spline and of its first
        three derivatives, by :func:`~wmrtrack.reference.spline.derivative`."""
        from wmrtrack.reference.spline import derivative

        out = [(self.knots, self.coefficients, 5)]
        for _ in range(3):
            out.append(derivative(*out[-1]))
        return out

    @property
    def duration(self) -> float:
        """Time at the last waypoint (one lap of a closed path) [s]."""
        return float(self.times[-1])

    def slowest(self) -> tuple[float, float]:
        """(min v_d [m/s], its time [s]) over the whole path, exactly: between
        waypoints x', y' are quartics, so v_d^2 is a polynomial whose critical
        points are roots.  (Outside an open path v_d is the end speed.)"""
        P = np.polynomial.polynomial
        best = (math.inf, 0.0)
        nodes = (1.0 - np.cos(np.linspace(0.0, math.pi, 5))) / 2.0  # 5 points fix a quartic
        for a, b in zip(self.times[:-1], self.times[1:]):
            d = self.spline(a + (b - a) * nodes, nu=1)
            cx, cy = P.polyfit(nodes, d[:, 0], 4), P.polyfit(nodes, d[:, 1], 4)
            crit = P.polyroots(P.polyder(P.polyadd(P.polymul(cx, cx), P.polymul(cy, cy))))
            u = np.concatenate(
                [[0.0, 1.0], crit.real[(abs(crit.imag) < 1e-9) & (crit.real > 0) & (crit.real < 1)]]
            )
            ts = a + (b - a) * u
            speed = np.hypot(*self.spline(ts, nu=1).T)
            k = int(np.argmin(speed))
            if speed[k] < best[0]:
                best = (float(speed[k]), float(ts[k]))
        return best

    def evaluate(self, t: ArrayLike) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        tc = t if self.closed else np.clip(t, 0.0, self.duration)
        d = [self.spline(tc, nu=k) for k in range(4)]  # each (len(t), 2)
        pos = d[0] + d[1] * (t - tc)[:, None]  # straight on outside an open path
        theta = np.unwrap(np.arctan2(d[1][:, 1], d[1][:, 0]))
        vd, wd, vd_dot, wd_dot = from_derivatives(
            d[1][:, 0], d[2][:, 0], d[3][:, 0], d[1][:, 1], d[2][:, 1], d[3][:, 1]
        )
        return np.column_stack([pos[:, 0], pos[:, 1], theta, vd, wd, vd_dot, wd_dot])
