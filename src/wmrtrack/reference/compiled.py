"""The reference by compiled code with the portable math: one function per path,
for the engine's stage grid and for the runtime controller at any t alike.

Every number the engine and :class:`~wmrtrack.runtime.Controller` read of a
reference comes from here, so the two get the same bits, on any CPU:

* curves given by expressions in t (``graph``, ``line``, ``circle``,
  ``figure8``, ``parametric``): the derivative code sympy prints
  (:mod:`wmrtrack.reference.derivatives`), rewritten by :func:`numba_source`
  to call :mod:`wmrtrack.compile.pmath` (powers with a whole exponent by
  :func:`powi`, x**0.5 by the square root), in a generated module cached on
  disk like the kernels;
* ``waypoints``: the spline's B-spline coefficients, evaluated by de Boor's
  recurrence (:func:`bspline_at`) for the curve and its first three derivatives;
* then Eq 5 at that time (:func:`eq5`).

A row holds :data:`REF_WIDTH` columns: ``REF_COLUMNS`` (x_d, y_d, theta_d,
v_d, omega_d, v_d', omega_d') then cos(theta_d), sin(theta_d).  theta_d is
atan2(y', x') in (-pi, pi]: the laws read it only through cos, sin and the
wrapped heading error, and a value that does not depend on the times asked
before is the same for the grid and for the controller.

The functions compile on first use (numba), never at import.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable
from typing import Any, Protocol, cast

import numpy as np

from wmrtrack.compile import pmath
from wmrtrack.jit import njit
from wmrtrack.reference.columns import cos_sin_columns

__all__ = ["REF_WIDTH", "at_function", "bspline_at", "eq5", "numba_source", "powi", "table_of"]


class Evaluable(Protocol):
    """A reference given as an object: ``evaluate(t)`` -> (len(t), 7) array of
    the ``REF_COLUMNS`` at the times ``t`` [s]
    (:class:`~wmrtrack.reference.curves.Reference` is one)."""

    def evaluate(self, t: np.ndarray) -> np.ndarray: ...


class Spline(Evaluable, Protocol):
    """A waypoint path (:class:`~wmrtrack.reference.curves.WaypointReference`):
    its spline and the spline's first three derivatives as (knots, coefficients,
    degree) pieces."""

    closed: bool

    @property
    def duration(self) -> float: ...

    def pieces(self) -> list[tuple[np.ndarray, np.ndarray, int]]: ...


REF_WIDTH = 9
"""Columns of a compiled reference row: ``REF_COLUMNS`` then cos, sin of theta_d."""


@njit(cache=True, error_model="numpy")
def powi(x, n):
    """x**n for a whole n, by repeated squaring in a fixed order (result times
    the square of the base for each set bit of |n|, lowest first); 1 / x**|n|
    for n < 0.  Exact operation order, so its C translation gives the same bits."""
    m = n if n >= 0 else -n
    result = 1.0
    base = x
    while m > 0:
        if m % 2 == 1:
            result = result * base
        m = m // 2
        if m > 0:
            base = base * base
    if n < 0:
        return 1.0 / result
    return result


@njit(cache=True, error_model="numpy")
def sign(x):
    """-1, 0 or 1 as the sign of x (NaN for NaN), as NumPy's and sympy's sign."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x * 0.0 if x != x else 0.0


@njit(cache=True, inline="always", error_model="numpy")
def eq5(x1, x2, x3, y1, y2, y3, out):
    """Eq 5 and its time derivative at one time, from x', x'', x''' and y', y'', y''':
    the scalar form of :func:`wmrtrack.reference.curves.from_derivatives`,
    written into ``out[2:9]`` with cos, sin of theta_d."""
    sq = x1 * x1 + y1 * y1
    vd = math.sqrt(sq)
    cross = y2 * x1 - x2 * y1  # v_d^2 omega_d
    dot = x1 * x2 + y1 * y2  # v_d v_d'
    theta = pmath.atan2(y1, x1)
    s, c = pmath.sincos(theta)
    out[2] = theta
    out[3] = vd
    out[4] = cross / sq
    out[5] = dot / vd
    out[6] = (y3 * x1 - x3 * y1) / sq - 2.0 * cross * dot / (sq * sq)
    out[7] = c
    out[8] = s


# --- expression paths -----------------------------------------------------------------

_NAMES = {
    "sin": "pmath.sin",
    "cos": "pmath.cos",
    "tan": "pmath.tan",
    "exp": "pmath.exp",
    "log": "pmath.log",
    "sinh": "pmath.sinh",
    "cosh": "pmath.cosh",
    "tanh": "pmath.tanh",
    "arctan": "pmath.atan",
    "arcsin": "pmath.asin",
    "arccos": "pmath.acos",
    "sqrt": "math.sqrt",
    "abs": "abs",
    "absolute": "abs",
    "sign": "sign",
}
"""What each name of the derivative code (sympy's NumPy printing, screened by
:func:`wmrtrack.reference.derivatives.screen`) calls in compiled code."""

_CONSTANTS = {"pi": math.pi, "e": math.e}


_ARITHMETIC = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
}


def _constant(node) -> float | None:
    """The value of an exponent made of numbers and + - * / only, else None."""
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
        return float(node.value)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _constant(node.operand)
        return None if v is None else (-v if isinstance(node.op, ast.USub) else v)
    if isinstance(node, ast.BinOp) and type(node.op) in _ARITHMETIC:
        a, b = _constant(node.left), _constant(node.right)
        if a is None or b is None or (isinstance(node.op, ast.Div) and b == 0.0):
            return None
        return _ARITHMETIC[type(node.op)](a, b)
    return None


class _Portable(ast.NodeTransformer):
    """Names to the portable functions; powers to :func:`powi`, the square root
    or ``pmath.pow``; the returned list to a tuple of floats."""

    def visit_Name(self, node):
        if node.id in _NAMES:
            return ast.copy_location(ast.parse(_NAMES[node.id], mode="eval").body, node)
        if node.id in _CONSTANTS:
            return ast.copy_location(ast.Constant(_CONSTANTS[node.id]), node)
        return node

    def visit_BinOp(self, node):
        self.generic_visit(node)
        if not isinstance(node.op, ast.Pow):
            return node
        p = _constant(node.right)
        if p is not None and p == int(p) and abs(p) <= 64:
            call = ast.Call(ast.Name("powi", ast.Load()), [node.left, ast.Constant(int(p))], [])
        elif p == 0.5:
            call = ast.Call(ast.parse("math.sqrt", mode="eval").body, [node.left], [])
        else:
            call = ast.Call(ast.parse("pmath.pow", mode="eval").body, [node.left, node.right], [])
        return ast.copy_location(call, node)

    def visit_Return(self, node):
        self.generic_visit(node)
        assert isinstance(node.value, (ast.Tuple, ast.List))  # lambdify returns the derivatives
        items: list[ast.expr] = [ast.Call(ast.Name("float", ast.Load()), [e], []) for e in node.value.elts]
        node.value = ast.Tuple(items, ast.Load())
        return node


def numba_source(derivative_source: str) -> str:
    """The module compiled for an expression path, from its derivative code
    (``_lambdifygenerated(t)`` returning x, x', x'', x''', y, y', y'', y'''):
    ``derivatives_at(t)`` (that function on the portable math),
    ``reference_at(t, out)`` (one row) and ``reference_grid(times, out)``."""
    tree = ast.parse(derivative_source)
    fn = tree.body[0]
    assert isinstance(fn, ast.FunctionDef)  # sympy's lambdify writes one function
    fn.name = "derivatives_at"
    fn = _Portable().visit(fn)
    ast.fix_missing_locations(fn)
    body = ast.unparse(fn)
    return "\n".join(
        [
            '"""Generated by wmrtrack.reference.compiled from a path\'s derivative code."""',
            "",
            "import math",
            "",
            "from wmrtrack.compile import pmath",
            "from wmrtrack.jit import njit",
            "from wmrtrack.reference.compiled import eq5, powi, sign",
            "",
            "",
            '@njit(cache=True, error_model="numpy")',
            body,
            "",
            "",
            '@njit(cache=True, error_model="numpy")',
            "def reference_at(t, out):",
            "    x0, x1, x2, x3, y0, y1, y2, y3 = derivatives_at(t)",
            "    out[0] = x0",
            "    out[1] = y0",
            "    eq5(x1, x2, x3, y1, y2, y3, out)",
            "",
            "",
            '@njit(cache=True, error_model="numpy")',
            "def reference_grid(times, out):",
            "    for k in range(times.shape[0]):",
            "        reference_at(times[k], out[k])",
            "",
        ]
    )


def _expression_module(reference):
    from wmrtrack.compile.modules import load_generated

    return load_generated("reference", numba_source(reference.derivative_source))


# --- waypoint paths -------------------------------------------------------------------


@njit(cache=True, inline="always")
def bspline_at(knots, coef, k, t, work, out, col):
    """De Boor's recurrence: the B-spline (``knots``, ``coef`` (n, 2), degree
    ``k``) at t, x into ``out[col]`` and y into ``out[col + 4]``; ``work`` is
    (k + 1, 2) scratch.  t outside the knots uses the end polynomials."""
    n = coef.shape[0]
    lo = k
    hi = n
    # the interval knots[m] <= t < knots[m + 1], k <= m < n
    m = lo
    if t >= knots[hi]:
        m = hi - 1
    elif t > knots[lo]:
        a, b = lo, hi
        while b - a > 1:
            mid = (a + b) // 2
            if knots[mid] <= t:
                a = mid
            else:
                b = mid
        m = a
    for j in range(k + 1):
        work[j, 0] = coef[m - k + j, 0]
        work[j, 1] = coef[m - k + j, 1]
    for r in range(1, k + 1):
        for j in range(k, r - 1, -1):
            left = knots[j + m - k]
            right = knots[j + 1 + m - r]
            w = (t - left) / (right - left)
            work[j, 0] = (1.0 - w) * work[j - 1, 0] + w * work[j, 0]
            work[j, 1] = (1.0 - w) * work[j - 1, 1] + w * work[j, 1]
    out[col] = work[k, 0]
    out[col + 4] = work[k, 1]


@njit(cache=True, error_model="numpy")
def waypoints_at(t, knots, coefs, degrees, shape, work, d, out):
    """The waypoint spline at t: ``knots``/``coefs`` hold the spline and its
    first three derivatives one after the other (``shape[q]``: start of q's
    knots, start of its coefficients, number of coefficients), ``shape[4]``
    the period (closed) or the duration (open, shape[5] = 0) [s]."""
    t0 = knots[int(shape[0, 0]) + int(degrees[0])]
    span = shape[4, 0]
    if shape[5, 0] != 0.0:  # closed: periodic
        tc = t0 + (t - t0) - span * math.floor((t - t0) / span)
        beyond = 0.0
    else:  # open: straight on at the end velocity outside the path
        tc = min(max(t, t0), t0 + span)
        beyond = t - tc
    for q in range(4):
        ko = int(shape[q, 0])
        co = int(shape[q, 1])
        nc = int(shape[q, 2])
        k = int(degrees[q])
        bspline_at(knots[ko : ko + nc + k + 1], coefs[co : co + nc], k, tc, work, d, q)
    out[0] = d[0] + d[1] * beyond
    out[1] = d[4] + d[5] * beyond
    eq5(d[1], d[2], d[3], d[5], d[6], d[7], out)


@njit(cache=True, error_model="numpy")
def waypoints_grid(times, knots, coefs, degrees, shape, work, d, out):
    """:func:`waypoints_at` at each of ``times``, into the rows of ``out``."""
    for k in range(times.shape[0]):
        waypoints_at(times[k], knots, coefs, degrees, shape, work, d, out[k])


def waypoint_args(ref: Spline) -> tuple[np.ndarray, ...]:
    """The arrays :func:`waypoints_at` reads for a
    :class:`~wmrtrack.reference.curves.WaypointReference` (its spline and the
    spline's first three derivatives, :meth:`~WaypointReference.pieces`)."""
    pieces = ref.pieces()
    shape = np.zeros((6, 3))
    knots, coefs = [], []
    nk = nc = 0
    for q, (t, c, k) in enumerate(pieces):
        n = len(t) - k - 1
        shape[q] = (nk, nc, n)
        knots.append(t)
        coefs.append(c[:n])
        nk += len(t)
        nc += n
    shape[4, 0] = ref.duration
    shape[5, 0] = 1.0 if ref.closed else 0.0
    degrees = np.array([k for _, _, k in pieces], dtype=np.float64)
    k0 = pieces[0][2]
    return (
        np.concatenate(knots),
        np.ascontiguousarray(np.concatenate(coefs)),
        degrees,
        shape,
        np.zeros((k0 + 1, 2)),
        np.zeros(8),
    )


# --- any reference --------------------------------------------------------------------


def _python_at(t, reference, out):
    row = np.asarray(reference.evaluate(np.array([t], dtype=np.float64)), dtype=np.float64)[0]
    out[:7] = row[:7]
    s, c = pmath.sincos(float(row[2]))
    out[7] = c
    out[8] = s


def _kind(reference) -> str:
    """``"expression"`` for a :class:`~wmrtrack.reference.curves.ParametricReference`
    (it has ``derivative_source``), ``"waypoints"`` for a
    :class:`~wmrtrack.reference.curves.WaypointReference` (``pieces``), else
    ``"python"`` (known by its ``evaluate`` only)."""
    if isinstance(getattr(reference, "derivative_source", None), str):
        return "expression"
    if callable(getattr(reference, "pieces", None)) and hasattr(reference, "closed"):
        return "waypoints"
    return "python"


def at_function(reference: Evaluable) -> tuple[Callable[..., None], tuple[Any, ...], bool]:
    """``(fn, args, compiled)``: ``fn(t, *args, out)`` writes the reference at
    t [s] into ``out`` (:data:`REF_WIDTH` floats); ``compiled`` says whether
    fn is numba code (else it calls ``reference.evaluate`` from Python)."""
    kind = _kind(reference)
    if kind == "expression":
        return _expression_module(reference).reference_at, (), True
    if kind == "waypoints":
        return waypoints_at, waypoint_args(cast("Spline", reference)), True
    return _python_at, (reference,), False


def table_of(reference: Evaluable, times: np.ndarray) -> np.ndarray:
    """The reference at each of ``times`` [s], (len(times), :data:`REF_WIDTH`),
    by the same compiled function as :func:`at_function`'s (one call per time,
    compiled); a reference known only by its ``evaluate`` is evaluated by
    it, with cos, sin of its theta_d added by the portable math."""
    times = np.ascontiguousarray(times, dtype=np.float64)
    out = np.empty((times.shape[0], REF_WIDTH))
    kind = _kind(reference)
    if kind == "expression":
        grid(_expression_module(reference).reference_grid, "expression")(times, out)
    elif kind == "waypoints":
        grid(waypoints_grid, "waypoints")(times, *waypoint_args(cast("Spline", reference)), out)
    else:
        table = np.ascontiguousarray(reference.evaluate(times), dtype=np.float64)
        if table.ndim != 2 or table.shape[0] != times.shape[0] or table.shape[1] < 7:
            return table  # the caller names the wrong shape
        grid(cos_sin_columns, "columns")(table, out)
    return out


def grid(fn: Any, kind: str) -> Callable[..., None]:
    """The function that fills a reference grid, ``fn`` (``reference_grid`` of an
    expression path's module, :func:`waypoints_grid` or :func:`cos_sin_columns`,
    by ``kind``) as the engine runs it: built as C by the C engine, else numba's
    (:func:`wmrtrack.compile.native.native_function`; the same bits)."""
    from wmrtrack.compile.native import native_function
    from wmrtrack.compile.translate import arr

    A1, A2 = arr(1), arr(2)
    types = {
        "expression": [A1, A2],
        "waypoints": [A1, A1, A2, A1, A2, A2, A1, A2],
        "columns": [A2, A2],
    }[kind]
    return native_function(fn, types)
