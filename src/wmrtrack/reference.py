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
from typing import Literal

import numpy as np
import sympy as sp
from pydantic import Field, field_validator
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
    ``(v_d, omega_d, v_d', omega_d')``.
    """
    sq = x1 * x1 + y1 * y1
    vd = np.sqrt(sq)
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


def _lambdify(t, expr):
    f = sp.lambdify(t, expr, modules="numpy")

    def g(tt):
        return np.broadcast_to(np.asarray(f(tt), dtype=float), tt.shape).astype(float)

    return g


class ParametricReference(Reference):
    """x_d(t), y_d(t) given as expressions in ``t``; derivatives by sympy."""

    def __init__(self, x: str | sp.Expr, y: str | sp.Expr):
        t = sp.Symbol("t", real=True)
        ex = parse_expression(x, "t") if isinstance(x, str) else sp.sympify(x)
        ey = parse_expression(y, "t") if isinstance(y, str) else sp.sympify(y)
        self.x_expr, self.y_expr = ex, ey
        self._fx = [_lambdify(t, sp.diff(ex, t, k)) for k in range(4)]
        self._fy = [_lambdify(t, sp.diff(ey, t, k)) for k in range(4)]

    def evaluate(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        xs = [f(t) for f in self._fx]
        ys = [f(t) for f in self._fy]
        theta = np.unwrap(np.arctan2(ys[1], xs[1]))
        vd, wd, vd_dot, wd_dot = from_derivatives(xs[1], xs[2], xs[3], ys[1], ys[2], ys[3])
        return np.column_stack([xs[0], ys[0], theta, vd, wd, vd_dot, wd_dot])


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
