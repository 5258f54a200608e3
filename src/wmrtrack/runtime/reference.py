"""The reference at any time t, by compiled code (for :class:`~wmrtrack.runtime.Controller`).

The engine evaluates a reference once, vectorised, on its RK4 stage grid
(:mod:`wmrtrack.reference.table`); a controller running beside a physics
engine or on a robot needs it at whatever time the loop calls it.
:func:`compiled_reference` gives ``(fn, args)`` with ``fn(t, *args, out)``
a numba function writing the seven ``REF_COLUMNS`` and cos, sin of theta_d
(the nine columns the engine's components read) into ``out``, without
allocating:

* curves given by expressions in t (``graph``, ``line``, ``circle``,
  ``figure8``, ``parametric``): the expressions and their first three
  derivatives, printed as Python by sympy, in a generated module cached on
  disk like the kernels (:func:`wmrtrack.engine.codegen.load_generated`),
  then Eq 5 by :func:`eq5`;
* ``waypoints``: the spline's B-spline coefficients, evaluated by de Boor's
  recurrence (:func:`bspline_at`) for the curve and its three derivatives;
* any other reference object: its own ``evaluate([t])``, from Python.

theta_d is atan2(y', x') in (-pi, pi]: the engine's is unwrapped, which
changes neither cos, sin nor the wrapped heading error e3 that the laws use.
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp
from numba import njit
from sympy.printing.pycode import PythonCodePrinter

from wmrtrack.reference.curves import ParametricReference, WaypointReference

__all__ = ["REF_WIDTH", "bspline_at", "compiled_reference", "eq5"]

REF_WIDTH = 9
"""Columns written: ``REF_COLUMNS`` then cos(theta_d), sin(theta_d)."""


@njit(cache=True, inline="always", error_model="numpy")
def eq5(x1, x2, x3, y1, y2, y3, out):
    """Eq 5 and its time derivative at one time, from x', x'', x''' and y', y'', y''':
    the scalar form of :func:`wmrtrack.reference.curves.from_derivatives`
    (a test holds them equal), written into ``out[2:9]`` with cos, sin of theta_d."""
    sq = x1 * x1 + y1 * y1
    vd = math.sqrt(sq)
    cross = y2 * x1 - x2 * y1  # v_d^2 omega_d
    dot = x1 * x2 + y1 * y2  # v_d v_d'
    theta = math.atan2(y1, x1)
    out[2] = theta
    out[3] = vd
    out[4] = cross / sq
    out[5] = dot / vd
    out[6] = (y3 * x1 - x3 * y1) / sq - 2.0 * cross * dot / (sq * sq)
    out[7] = math.cos(theta)  # as the engine's grid has them (engine.run)
    out[8] = math.sin(theta)


_T = sp.Symbol("t", real=True)


def _expression_source(ref: ParametricReference) -> str:
    exprs = [sp.diff(e, _T, k) for e in (ref.x_expr, ref.y_expr) for k in range(4)]
    subs, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("c_"))
    printer = PythonCodePrinter({"fully_qualified_modules": True})
    lines = ["import math", "", "from numba import njit", "",
             "from wmrtrack.runtime.reference import eq5", "", "",
             '@njit(cache=True, error_model="numpy")', "def reference_at(t, out):"]
    lines += [f"    {sym} = {printer.doprint(value)}" for sym, value in subs]
    names = ("x0", "x1", "x2", "x3", "y0", "y1", "y2", "y3")
    lines += [f"    d_{n} = float({printer.doprint(value)})" for n, value in zip(names, reduced)]
    lines += ["    out[0] = d_x0", "    out[1] = d_y0",
              "    eq5(d_x1, d_x2, d_x3, d_y1, d_y2, d_y3, out)", ""]
    return "\n".join(lines)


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
def _waypoints_at(t, knots, coefs, degrees, shape, work, d, out):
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
        bspline_at(knots[ko:ko + nc + k + 1], coefs[co:co + nc], k, tc, work, d, q)
    out[0] = d[0] + d[1] * beyond
    out[1] = d[4] + d[5] * beyond
    eq5(d[1], d[2], d[3], d[5], d[6], d[7], out)


def _waypoint_args(ref: WaypointReference):
    splines = [ref.spline] + [ref.spline.derivative(nu) for nu in (1, 2, 3)]
    shape = np.zeros((6, 3))
    knots, coefs = [], []
    nk = nc = 0
    for q, s in enumerate(splines):
        c = np.asarray(s.c, dtype=np.float64).reshape(-1, 2)
        n = len(s.t) - s.k - 1
        c = c[:n]
        shape[q] = (nk, nc, n)
        knots.append(np.asarray(s.t, dtype=np.float64))
        coefs.append(c)
        nk += len(s.t)
        nc += n
    shape[4, 0] = ref.duration
    shape[5, 0] = 1.0 if ref.closed else 0.0
    degrees = np.array([s.k for s in splines], dtype=np.float64)
    k0 = splines[0].k
    return (np.concatenate(knots), np.ascontiguousarray(np.concatenate(coefs)), degrees, shape,
            np.zeros((k0 + 1, 2)), np.zeros(8))


def _python_at(t, reference, out):
    row = np.asarray(reference.evaluate(np.array([t], dtype=np.float64)), dtype=np.float64)[0]
    out[:7] = row[:7]
    out[7] = math.cos(row[2])
    out[8] = math.sin(row[2])


def compiled_reference(reference):
    """``(fn, args, compiled)`` for a built reference (``spec.build()``):
    ``fn(t, *args, out)`` writes the reference at t [s] into ``out``
    (:data:`REF_WIDTH` floats); ``compiled`` says whether fn is numba code."""
    if isinstance(reference, ParametricReference):
        from wmrtrack.engine.codegen import load_generated

        module = load_generated("reference", _expression_source(reference))
        return module.reference_at, (), True
    if isinstance(reference, WaypointReference):
        return _waypoints_at, _waypoint_args(reference), True
    return _python_at, (reference,), False
