"""Reference trajectories with exact derivatives up to third order (Eq 4-5).

``expressions`` screens path formulas, ``curves`` evaluates references,
``specs`` holds the ``[reference]`` table types, ``table`` tabulates a
reference on the engine's stage grid.
"""

from wmrtrack.reference.curves import (
    REF_COLUMNS,
    GraphReference,
    ParametricReference,
    Reference,
    WaypointReference,
    from_derivatives,
)
from wmrtrack.reference.expressions import ExpressionError, parse_expression
from wmrtrack.reference.specs import (
    REFERENCES,
    CircleSpec,
    Figure8Spec,
    GraphSpec,
    LineSpec,
    ParametricSpec,
    PathSpec,
    ReferenceSpec,
    WaypointsSpec,
    register,
)

__all__ = [
    "REFERENCES",
    "REF_COLUMNS",
    "CircleSpec",
    "ExpressionError",
    "Figure8Spec",
    "GraphReference",
    "GraphSpec",
    "LineSpec",
    "ParametricReference",
    "ParametricSpec",
    "PathSpec",
    "Reference",
    "ReferenceSpec",
    "WaypointReference",
    "WaypointsSpec",
    "from_derivatives",
    "parse_expression",
    "register",
]
