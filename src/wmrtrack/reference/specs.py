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

import math
from typing import Literal, TypeVar

import numpy as np
from pydantic import Field, PrivateAttr, field_validator, model_validator

from wmrtrack.compile import pmath
from wmrtrack.model.config import Config, register_type
from wmrtrack.reference.curves import (
    GraphReference,
    ParametricReference,
    Reference,
    WaypointReference,
)
from wmrtrack.reference.derivatives import PAPER_PATH, known, remember
from wmrtrack.reference.expressions import parse_path

REFERENCES: dict[str, type[ReferenceSpec]] = {}


_R = TypeVar("_R", bound="ReferenceSpec")


def register(cls: type[_R]) -> type[_R]:
    """Class decorator: make a reference spec available by its ``type`` name (a
    name taken by another class is refused)."""
    return register_type(REFERENCES, cls, "reference")


class ReferenceSpec(Config):
    """Base of reference configurations; :meth:`build` makes the reference."""

    def build(self) -> Reference:  # pragma: no cover - interface
        raise NotImplementedError


@register
class GraphSpec(ReferenceSpec):
    """y = g(x), x = x0 + speed * t (the paper's path by default)."""

    type: Literal["graph"] = "graph"
    g: str = Field(default=PAPER_PATH, description="y as an expression in x [m]")
    speed: float = Field(default=1.0, description="x' [m/s], non-zero")
    x0: float = Field(default=0.0, description="x at t = 0 [m]")

    @field_validator("g")
    @classmethod
    def _parses(cls, value):
        _check_path(value, "x")
        return value

    @field_validator("speed")
    @classmethod
    def _nonzero(cls, value):
        if value == 0:
            raise ValueError("must be non-zero (the reference speed would be zero)")
        return value

    def build(self) -> GraphReference:
        return GraphReference(self.g, self.speed, self.x0)


def _positive_speed(value):
    if not value > 0:
        raise ValueError("must be > 0 (the reference speed v_d would be zero or reversed)")
    return value


def _positive(value):
    if not value > 0:
        raise ValueError("must be > 0")
    return value


def _check_path(text: str, variable: str) -> None:
    """:func:`~wmrtrack.reference.expressions.parse_path`'s checks of ``text``,
    remembered on disk once passed (no sympy for a path seen before)."""
    key = ("path", variable, text)
    if not known(key):
        parse_path(text, variable)
        remember(key)


def _t():
    import sympy as sp

    return sp.Symbol("t", real=True)


@register
class LineSpec(ReferenceSpec):
    """A straight line from ``start`` along ``heading`` at constant ``speed``:
    x_d = x0 + speed cos(heading) t, y_d = y0 + speed sin(heading) t."""

    type: Literal["line"] = "line"
    start: tuple[float, float] = Field(default=(0.0, 0.0), description="(x, y) at t = 0 [m]")
    heading: float = Field(default=0.0, description="direction of travel, from the x axis [rad]")
    speed: float = Field(default=1.0, description="v_d [m/s], > 0")

    _speed = field_validator("speed")(_positive_speed)

    def build(self) -> ParametricReference:
        x0, y0 = self.start
        sin_h, cos_h = pmath.sincos(float(self.heading))
        vx, vy = self.speed * cos_h, self.speed * sin_h

        def exprs():
            import sympy as sp

            return sp.Float(x0) + sp.Float(vx) * _t(), sp.Float(y0) + sp.Float(vy) * _t()

        return ParametricReference.of(("line", x0, y0, vx, vy), exprs)


@register
class CircleSpec(ReferenceSpec):
    """A circle at constant speed: x_d = cx + R cos(phi), y_d = cy + R sin(phi),
    phi = start_angle + s (speed/R) t with s = +1 counter-clockwise, -1
    clockwise; so v_d = speed and omega_d = s speed/R."""

    type: Literal["circle"] = "circle"
    radius: float = Field(default=2.0, description="R [m], > 0")
    speed: float = Field(default=1.0, description="v_d [m/s], > 0")
    center: tuple[float, float] = Field(default=(0.0, 0.0), description="(cx, cy) [m]")
    direction: Literal["ccw", "cw"] = Field(default="ccw", description="sense of travel")
    start_angle: float = Field(
        default=-math.pi / 2,
        description="phi at t = 0: where the start point is, "
        "seen from the centre [rad] (default: below the centre)",
    )

    _speed = field_validator("speed")(_positive_speed)
    _radius = field_validator("radius")(_positive)

    def build(self) -> ParametricReference:
        cx, cy = self.center
        rate = (1.0 if self.direction == "ccw" else -1.0) * self.speed / self.radius
        phi0, radius = self.start_angle, self.radius

        def exprs():
            import sympy as sp

            phi = sp.Float(phi0) + sp.Float(rate) * _t()
            R = sp.Float(radius)
            return sp.Float(cx) + R * sp.cos(phi), sp.Float(cy) + R * sp.sin(phi)

        return ParametricReference.of(("circle", cx, cy, radius, phi0, rate), exprs)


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
    size: float = Field(default=2.0, description="a: x spans cx +/- a, y spans cy +/- a/2 [m], > 0")
    period: float = Field(default=20.0, description="time of one figure-eight [s], > 0")
    center: tuple[float, float] = Field(default=(0.0, 0.0), description="(cx, cy), the crossing point [m]")

    _positive = field_validator("size", "period")(_positive)

    @property
    def min_speed(self) -> float:
        """The smallest v_d along the curve, a W sqrt(7)/4 [m/s]."""
        return self.size * 2 * math.pi / self.period * math.sqrt(7.0) / 4.0

    def build(self) -> ParametricReference:
        cx, cy = self.center
        rate, size = 2 * math.pi / self.period, self.size

        def exprs():
            import sympy as sp

            u = sp.Float(rate) * _t()
            a = sp.Float(size)
            return sp.Float(cx) + a * sp.sin(u), sp.Float(cy) + a / 2 * sp.sin(2 * u)

        return ParametricReference.of(("figure8", cx, cy, size, rate), exprs)


@register
class ParametricSpec(ReferenceSpec):
    """x_d(t) and y_d(t) as expression strings in ``t`` [s]; derivatives by sympy.

    Refused when the curve cannot move (x' and y' identically zero) or is
    not finite or at rest at t = 0; the run checks v_d on its whole grid.
    """

    type: Literal["parametric"] = "parametric"
    x: str = Field(default="t", description="x_d as an expression in t [m]")
    y: str = Field(default="sin(t)", description="y_d as an expression in t [m]")

    @field_validator("x", "y")
    @classmethod
    def _parses(cls, value):
        _check_path(value, "t")
        return value

    @model_validator(mode="after")
    def _moves(self):
        ref = self.build()
        key = ("moves", self.x, self.y)
        if not known(key):
            import sympy as sp

            # as sympy writes them (simplify can take minutes and gigabytes): a
            # path still at rest is refused at t = 0 below
            if sp.diff(ref.x_expr, _t()) == 0 and sp.diff(ref.y_expr, _t()) == 0:
                raise ValueError("x and y do not change with t: the reference speed v_d is zero")
            remember(key)
        with np.errstate(all="ignore"):
            row = ref.evaluate(np.zeros(1))[0]
        if abs(row[3]) < 1e-9:
            raise ValueError("the reference speed v_d is zero at t = 0")
        if not np.isfinite(row).all():
            raise ValueError("the reference or its derivatives are not finite at t = 0")
        return self

    def build(self) -> ParametricReference:
        return ParametricReference(self.x, self.y)


@register
class WaypointsSpec(ReferenceSpec):
    """A quintic spline through ``points`` at about ``speed`` (:class:`WaypointReference`).

    Refused when two consecutive points coincide or the spline nearly stops
    (its smallest v_d, found exactly, is below 0.001 speed).
    """

    type: Literal["waypoints"] = "waypoints"
    points: list[tuple[float, float]] = Field(
        default=[(0.0, 0.0), (4.0, 1.0), (8.0, -1.0), (12.0, 0.0)],
        min_length=2,
        description="[[x, y], ...] waypoints [m], at least 2, consecutive ones distinct",
    )
    speed: float = Field(default=1.0, description="chord length per unit time between waypoints [m/s], > 0")
    closed: bool = Field(default=False, description="a periodic loop back to the first point")

    _speed = field_validator("speed")(_positive_speed)

    @model_validator(mode="after")
    def _spline_moves(self):
        ref = self.build()  # ValueError for coinciding points
        vmin, at = ref.slowest()
        if vmin < 1e-3 * self.speed:
            raise ValueError(
                f"the spline through the points almost stops (v_d = {vmin:.2g} m/s "
                f"at t = {at:.3g} s): the path turns back on itself"
            )
        return self

    def build(self) -> WaypointReference:
        return WaypointReference(self.points, self.speed, self.closed)


def _read_polyline(file: str) -> list[list[float]]:
    """The rows of a CSV with a header naming columns x, y and optionally yaw."""
    import csv

    try:
        with open(file, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as err:
        raise ValueError(f"file: cannot read {file}: {err.strerror or err}") from None
    if not rows:
        raise ValueError(f"file: {file} has no rows under its header")
    names = [n.strip() for n in rows[0]]
    if "x" not in names or "y" not in names:
        raise ValueError(f"file: {file} needs columns x and y (optionally yaw), has {', '.join(names)}")
    cols = ["x", "y", "yaw"] if "yaw" in names else ["x", "y"]
    out = []
    for n, row in enumerate(rows, start=2):
        clean = {k.strip(): v for k, v in row.items() if k is not None}
        try:
            out.append([float(clean[c]) for c in cols])
        except (TypeError, ValueError):
            raise ValueError(f"file: {file}:{n}: not a number in {', '.join(cols)}") from None
    return out


@register
class PathSpec(ReferenceSpec):
    """A polyline as a planner gives it (:class:`~wmrtrack.reference.path.PathReference`):
    path followers use its vertices, time-parametrized laws track its
    smoothing spline at ``speed``."""

    type: Literal["path"] = "path"
    points: list[list[float]] | None = Field(
        default=None,
        description="[[x, y], ...] or [[x, y, yaw], ...] vertices [m, rad], at least 2, "
        "consecutive ones distinct (or file)",
    )
    file: str | None = Field(
        default=None,
        description="a CSV with columns x, y and optionally yaw (relative to the scenario file's folder)",
    )
    speed: float = Field(default=0.5, description="speed along the path of the timed spline [m/s], > 0")
    closed: bool = Field(default=False, description="a loop: the last vertex joins the first")
    knot_spacing: float = Field(
        default=0.5,
        description="knot spacing of the timed spline along the path [m], > 0: "
        "detail shorter than it (a grid planner's staircase) is smoothed out",
    )

    _speed = field_validator("speed")(_positive_speed)
    _knots = field_validator("knot_spacing")(_positive)
    _vertices: list[list[float]] = PrivateAttr(default_factory=list)

    @model_validator(mode="after")
    def _one_source(self):
        from wmrtrack.reference.path import check_polyline

        if (self.points is None) == (self.file is None):
            raise ValueError("give the path's points or a file, one of the two")
        vertices = _read_polyline(self.file) if self.file is not None else self.points or []
        if any(len(p) not in (2, 3) for p in vertices):
            raise ValueError("points: each point is [x, y] or [x, y, yaw]")
        check_polyline(vertices)
        self._vertices = vertices
        return self

    def vertices(self) -> list[list[float]]:
        """The path's vertices [[x, y (, yaw)], ...]: ``points``, or the file's rows."""
        return self._vertices

    def build(self) -> Reference:
        from wmrtrack.reference.path import PathReference

        return PathReference(self.vertices(), self.speed, self.closed, self.knot_spacing)
