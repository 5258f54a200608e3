"""Reference trajectories with exact derivatives (Eq 4-5).

A reference is any object with ``evaluate(t) -> ndarray`` of shape
``(len(t), 7)`` whose columns are ``REF_COLUMNS``:

    x_d [m], y_d [m], theta_d [rad, continuous], v_d [m/s], omega_d [rad/s],
    v_d' [m/s^2], omega_d' [rad/s^2]

The engine evaluates it once, vectorised, on the integration grid (every RK4
stage time), so a user's own reference needs only NumPy, not numba.

Curves given by position and its first three time derivatives all go through
:func:`from_derivatives`, the one place Eq 5 and its time derivatives are
written.
"""

from __future__ import annotations

import ast
import functools
import math
from typing import Literal

import numpy as np
import sympy as sp
from pydantic import Field, field_validator, model_validator
from sympy.core.function import AppliedUndef

from .models import Config

__all__ = [
    "REF_COLUMNS",
    "Reference",
    "ParametricReference",
    "GraphReference",
    "from_derivatives",
    "parse_expression",
    "ExpressionError",
    "REFERENCES",
    "ReferenceSpec",
    "GraphSpec",
    "LineSpec",
    "CircleSpec",
    "Figure8Spec",
    "ParametricSpec",
    "WaypointsSpec",
    "WaypointReference",
]

REF_COLUMNS = ("x_d", "y_d", "theta_d", "v_d", "omega_d", "v_d_dot", "omega_d_dot")


class ExpressionError(ValueError):
    """An expression string that does not parse or uses unknown names."""


class Reference:
    """Base class of references: subclasses implement :meth:`evaluate`."""

    def evaluate(self, t) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def min_speed(self, t) -> float:
        """Smallest reference speed |v_d| on the times ``t`` [m/s]."""
        return float(np.min(np.abs(self.evaluate(np.asarray(t, dtype=float))[:, 3])))


def from_derivatives(x1, x2, x3, y1, y2, y3):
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


_ALLOWED_FUNCS = {
    name: getattr(sp, name)
    for name in (
        "sin", "cos", "tan", "exp", "log", "sqrt", "sinh", "cosh", "tanh",
        "atan", "asin", "acos", "Abs", "sign",
    )
}
_ALLOWED_FUNCS.update({"abs": sp.Abs, "pi": sp.pi, "E": sp.E})


_SAFE_NODES = (
    ast.Expression, ast.BinOp, ast.UnaryOp, ast.Call, ast.Name, ast.Load, ast.Constant,
    ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.UAdd, ast.USub,
)


MAX_CONSTANT_DIGITS = 4000
"""Most digits of a constant an expression may build (sympy would compute 9**9**9**9
exactly; Python refuses to print integers of more than 4300 digits)."""


def _digits(node, variable: str):
    """Upper bound of log10(|value| + 1) of a constant subtree; None if it uses ``variable``."""
    if isinstance(node, ast.Constant):
        return math.log10(abs(node.value) + 1.0)
    if isinstance(node, ast.Name):
        return None if node.id == variable else 1.0
    if isinstance(node, ast.UnaryOp):
        return _digits(node.operand, variable)
    if isinstance(node, ast.Call):
        args = [_digits(a, variable) for a in node.args]
        return None if any(a is None for a in args) else 1.0 + sum(args)
    if isinstance(node, ast.BinOp):
        left, right = _digits(node.left, variable), _digits(node.right, variable)
        if left is None or right is None:
            return None
        if isinstance(node.op, ast.Pow):
            return left * 10.0 ** min(right, 300.0)
        if isinstance(node.op, ast.Mult):
            return left + right
        if isinstance(node.op, ast.Div):
            return left + right  # a bound for 1/tiny too
        return max(left, right) + 1.0
    return None


def _screen(text: str, variable: str) -> None:
    """Refuse anything but arithmetic on numbers, ``variable`` and the allowed
    functions, before sympy (whose parser evaluates Python code) sees ``text``."""
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"cannot parse {text!r}: {exc.msg} at column {exc.offset}") from None
    for node in ast.walk(tree):
        if isinstance(node, ast.BitXor):
            raise ExpressionError(f"cannot parse {text!r}: write powers as **, not ^")
        if isinstance(node, ast.Name) and node.id != variable and node.id not in _ALLOWED_FUNCS:
            raise ExpressionError(f"{text!r} uses {node.id}; only {variable} is allowed")
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.keywords:
                raise ExpressionError(f"cannot parse {text!r}: only calls like sin(...) are allowed")
            if node.func.id not in _ALLOWED_FUNCS:
                raise ExpressionError(f"{text!r} calls unknown function {node.func.id}")
        if isinstance(node, ast.Constant) and (
                isinstance(node.value, bool) or not isinstance(node.value, (int, float))):
            raise ExpressionError(f"cannot parse {text!r}: {node.value!r} is not a number")
        if not isinstance(node, _SAFE_NODES):
            raise ExpressionError(f"cannot parse {text!r}: {type(node).__name__} is not allowed")
    digits = _digits(tree.body, variable)
    if digits is not None and digits > MAX_CONSTANT_DIGITS:
        raise ExpressionError(f"{text!r} builds a constant of more than {MAX_CONSTANT_DIGITS} digits")
    for node in ast.walk(tree):
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            d = _digits(node, variable)
            if d is not None and d > MAX_CONSTANT_DIGITS:
                raise ExpressionError(f"{text!r} builds a constant of more than "
                                      f"{MAX_CONSTANT_DIGITS} digits")


def parse_expression(text: str, variable: str) -> sp.Expr:
    """Parse ``text`` as an expression in the single variable ``variable``.

    Only numbers, ``variable``, + - * / **, parentheses and the functions of
    ``_ALLOWED_FUNCS`` are accepted (checked on the syntax tree first, so no
    Python code in a scenario file is ever run).  Raises
    :class:`ExpressionError` naming what is wrong.
    """
    if not isinstance(text, str) or not text.strip():
        raise ExpressionError("expression is empty")
    _screen(text, variable)
    sym = sp.Symbol(variable, real=True)
    local = dict(_ALLOWED_FUNCS)
    local[variable] = sym
    try:
        expr = sp.parse_expr(text, local_dict=local, evaluate=True)
    except Exception as exc:  # sympy raises many types for bad syntax
        raise ExpressionError(f"cannot parse {text!r}: {type(exc).__name__}") from None
    if not isinstance(expr, sp.Expr):
        raise ExpressionError(f"{text!r} is not a numeric expression")
    others = sorted(str(s) for s in expr.free_symbols if s != sym)
    if others:
        raise ExpressionError(f"{text!r} uses {', '.join(others)}; only {variable} is allowed")
    undef = sorted({str(f.func) for f in expr.atoms(AppliedUndef)})
    if undef:
        raise ExpressionError(f"{text!r} calls unknown function {', '.join(undef)}")
    return expr


@functools.lru_cache(maxsize=64)
def _derivatives_function(ex: sp.Expr, ey: sp.Expr):
    """One NumPy function of t returning x_d, y_d and their first three derivatives.

    Order: (x, x', x'', x''', y, y', y'', y''').  Differentiated and generated
    once per pair of expressions (sympy's code generation costs milliseconds
    and a reference is built for every run), with common subexpressions such
    as sin(0.5 t) evaluated once per call.
    """
    t = sp.Symbol("t", real=True)
    exprs = [sp.diff(e, t, k) for e in (ex, ey) for k in range(4)]
    return sp.lambdify(t, exprs, modules="numpy", cse=True)


class ParametricReference(Reference):
    """x_d(t), y_d(t) given as expressions in ``t``; derivatives by sympy."""

    def __init__(self, x: str | sp.Expr, y: str | sp.Expr):
        ex = parse_expression(x, "t") if isinstance(x, str) else sp.sympify(x)
        ey = parse_expression(y, "t") if isinstance(y, str) else sp.sympify(y)
        self.x_expr, self.y_expr = ex, ey
        self._derivatives = _derivatives_function(ex, ey)

    def evaluate(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        x0, x1, x2, x3, y0, y1, y2, y3 = (np.broadcast_to(np.asarray(d, dtype=float), t.shape)
                                          for d in self._derivatives(t))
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
        self.g = g
        self.speed = float(speed)
        self.x0 = float(x0)
        gx = parse_expression(g, "x")
        t = sp.Symbol("t", real=True)
        xt = sp.Float(self.x0) + sp.Float(self.speed) * t
        super().__init__(xt, gx.subs(sp.Symbol("x", real=True), xt))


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

    def __init__(self, points, speed: float, closed: bool = False):
        from scipy.interpolate import make_interp_spline

        P = np.asarray(points, dtype=float)
        if P.ndim != 2 or P.shape[1] != 2 or len(P) < 2:
            raise ValueError("needs at least 2 points [x, y]")
        if not speed > 0:
            raise ValueError("speed must be > 0")
        if closed and np.any(P[0] != P[-1]):
            P = np.vstack([P, P[:1]])
        chords = np.hypot(*np.diff(P, axis=0).T)
        same = np.flatnonzero(chords == 0)
        if same.size:
            k = int(same[0])
            nxt = (k + 1) % (len(P) - 1) if closed else k + 1
            raise ValueError(f"points {k} and {nxt} coincide (consecutive points must differ)")
        if closed and len(P) < 4:
            raise ValueError("a closed path needs at least 3 distinct points")
        self.points, self.speed, self.closed = P, float(speed), bool(closed)
        self.times = np.concatenate([[0.0], np.cumsum(chords)]) / self.speed
        if closed:
            bc = "periodic"
        else:
            flat = [(2, np.zeros(2)), (3, np.zeros(2))]
            bc = (flat, flat)
        self.spline = make_interp_spline(self.times, P, k=5, bc_type=bc)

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
            u = np.concatenate([[0.0, 1.0], crit.real[(abs(crit.imag) < 1e-9) & (crit.real > 0)
                                                      & (crit.real < 1)]])
            ts = a + (b - a) * u
            speed = np.hypot(*self.spline(ts, nu=1).T)
            k = int(np.argmin(speed))
            if speed[k] < best[0]:
                best = (float(speed[k]), float(ts[k]))
        return best

    def evaluate(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        tc = t if self.closed else np.clip(t, 0.0, self.duration)
        d = [self.spline(tc, nu=k) for k in range(4)]  # each (len(t), 2)
        pos = d[0] + d[1] * (t - tc)[:, None]  # straight on outside an open path
        theta = np.unwrap(np.arctan2(d[1][:, 1], d[1][:, 0]))
        vd, wd, vd_dot, wd_dot = from_derivatives(d[1][:, 0], d[2][:, 0], d[3][:, 0],
                                                  d[1][:, 1], d[2][:, 1], d[3][:, 1])
        return np.column_stack([pos[:, 0], pos[:, 1], theta, vd, wd, vd_dot, wd_dot])


# --- configuration of references (scenario ``[reference]`` table) -----------

REFERENCES: dict[str, type["ReferenceSpec"]] = {}


def register(cls):
    """Class decorator: make a reference spec available by its ``type`` name."""
    REFERENCES[cls.model_fields["type"].default] = cls
    return cls


class ReferenceSpec(Config):
    """Base of reference configurations; :meth:`build` makes the reference."""

    def build(self) -> Reference:  # pragma: no cover - interface
        raise NotImplementedError


@register
class GraphSpec(ReferenceSpec):
    """y = g(x), x = x0 + speed * t (the paper's path by default)."""

    type: Literal["graph"] = "graph"
    g: str = Field("sin(0.5*x) + 0.5*x + 1", description="y as an expression in x [m]")
    speed: float = Field(1.0, description="x' [m/s], non-zero")
    x0: float = Field(0.0, description="x at t = 0 [m]")

    @field_validator("g")
    @classmethod
    def _parses(cls, value):
        parse_expression(value, "x")
        return value

    @field_validator("speed")
    @classmethod
    def _nonzero(cls, value):
        if value == 0:
            raise ValueError("must be non-zero (the reference speed would be zero)")
        return value

    def build(self):
        return GraphReference(self.g, self.speed, self.x0)


def _positive_speed(value):
    if not value > 0:
        raise ValueError("must be > 0 (the reference speed v_d would be zero or reversed)")
    return value


def _positive(value):
    if not value > 0:
        raise ValueError("must be > 0")
    return value


_T = sp.Symbol("t", real=True)


@register
class LineSpec(ReferenceSpec):
    """A straight line from ``start`` along ``heading`` at constant ``speed``:
    x_d = x0 + speed cos(heading) t, y_d = y0 + speed sin(heading) t."""

    type: Literal["line"] = "line"
    start: tuple[float, float] = Field((0.0, 0.0), description="(x, y) at t = 0 [m]")
    heading: float = Field(0.0, description="direction of travel, from the x axis [rad]")
    speed: float = Field(1.0, description="v_d [m/s], > 0")

    _speed = field_validator("speed")(_positive_speed)

    def build(self):
        x0, y0 = self.start
        vx, vy = self.speed * math.cos(self.heading), self.speed * math.sin(self.heading)
        return ParametricReference(sp.Float(x0) + sp.Float(vx) * _T, sp.Float(y0) + sp.Float(vy) * _T)


@register
class CircleSpec(ReferenceSpec):
    """A circle at constant speed: x_d = cx + R cos(phi), y_d = cy + R sin(phi),
    phi = start_angle + s (speed/R) t with s = +1 counter-clockwise, -1
    clockwise; so v_d = speed and omega_d = s speed/R."""

    type: Literal["circle"] = "circle"
    radius: float = Field(2.0, description="R [m], > 0")
    speed: float = Field(1.0, description="v_d [m/s], > 0")
    center: tuple[float, float] = Field((0.0, 0.0), description="(cx, cy) [m]")
    direction: Literal["ccw", "cw"] = Field("ccw", description="sense of travel")
    start_angle: float = Field(-math.pi / 2, description="phi at t = 0: where the start point is, "
                               "seen from the centre [rad] (default: below the centre)")

    _speed = field_validator("speed")(_positive_speed)
    _radius = field_validator("radius")(_positive)

    def build(self):
        cx, cy = self.center
        rate = (1.0 if self.direction == "ccw" else -1.0) * self.speed / self.radius
        phi = sp.Float(self.start_angle) + sp.Float(rate) * _T
        R = sp.Float(self.radius)
        return ParametricReference(sp.Float(cx) + R * sp.cos(phi), sp.Float(cy) + R * sp.sin(phi))


@register
class Figure8Spec(ReferenceSpec):
    """A figure-eight, the lemniscate of Gerono: x_d = cx + a sin(W t),
    y_d = cy + (a/2) sin(2 W t), W = 2 pi / period.

    v_d = a W sqrt(cos^2(W t) + cos^2(2 W t)) >= a W sqrt(7)/4 > 0, so the
    speed never reaches zero.  The heading sweeps more than pi (it passes
    theta = -pi/2), so a law singular at cos(theta) = 0 (``ailon``) cannot
    follow it.
    """

    type: Literal["figure8"] = "figure8"
    size: float = Field(2.0, description="a: x spans cx +/- a, y spans cy +/- a/2 [m], > 0")
    period: float = Field(20.0, description="time of one figure-eight [s], > 0")
    center: tuple[float, float] = Field((0.0, 0.0), description="(cx, cy), the crossing point [m]")

    _positive = field_validator("size", "period")(_positive)

    @property
    def min_speed(self) -> float:
        """The smallest v_d along the curve, a W sqrt(7)/4 [m/s]."""
        return self.size * 2 * math.pi / self.period * math.sqrt(7.0) / 4.0

    def build(self):
        cx, cy = self.center
        u = sp.Float(2 * math.pi / self.period) * _T
        a = sp.Float(self.size)
        return ParametricReference(sp.Float(cx) + a * sp.sin(u), sp.Float(cy) + a / 2 * sp.sin(2 * u))


@register
class ParametricSpec(ReferenceSpec):
    """x_d(t) and y_d(t) as expression strings in ``t`` [s]; derivatives by sympy.

    Refused when the curve cannot move (x' and y' identically zero) or is
    not finite or at rest at t = 0; the run checks v_d on its whole grid.
    """

    type: Literal["parametric"] = "parametric"
    x: str = Field("t", description="x_d as an expression in t [m]")
    y: str = Field("sin(t)", description="y_d as an expression in t [m]")

    @field_validator("x", "y")
    @classmethod
    def _parses(cls, value):
        parse_expression(value, "t")
        return value

    @model_validator(mode="after")
    def _moves(self):
        ref = self.build()
        speed2 = sp.diff(ref.x_expr, _T) ** 2 + sp.diff(ref.y_expr, _T) ** 2
        if sp.simplify(speed2) == 0:
            raise ValueError("x and y do not change with t: the reference speed v_d is zero")
        with np.errstate(all="ignore"):
            row = ref.evaluate(np.zeros(1))[0]
        if abs(row[3]) < 1e-9:
            raise ValueError("the reference speed v_d is zero at t = 0")
        if not np.isfinite(row).all():
            raise ValueError("the reference or its derivatives are not finite at t = 0")
        return self

    def build(self):
        return ParametricReference(self.x, self.y)


@register
class WaypointsSpec(ReferenceSpec):
    """A quintic spline through ``points`` at about ``speed`` (:class:`WaypointReference`).

    Refused when two consecutive points coincide or the spline nearly stops
    (its smallest v_d, found exactly, is below 0.001 speed).
    """

    type: Literal["waypoints"] = "waypoints"
    points: list[tuple[float, float]] = Field(
        [(0.0, 0.0), (4.0, 1.0), (8.0, -1.0), (12.0, 0.0)],
        min_length=2, description="[[x, y], ...] waypoints [m], at least 2, consecutive ones distinct")
    speed: float = Field(1.0, description="chord length per unit time between waypoints [m/s], > 0")
    closed: bool = Field(False, description="a periodic loop back to the first point")

    _speed = field_validator("speed")(_positive_speed)

    @model_validator(mode="after")
    def _spline_moves(self):
        ref = self.build()  # ValueError for coinciding points
        vmin, at = ref.slowest()
        if vmin < 1e-3 * self.speed:
            raise ValueError(f"the spline through the points almost stops (v_d = {vmin:.2g} m/s "
                             f"at t = {at:.3g} s): the path turns back on itself")
        return self

    def build(self):
        return WaypointReference(self.points, self.speed, self.closed)
