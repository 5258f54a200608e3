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
    ReferenceSpec,
    WaypointsSpec,
    register,
)

__all__ = [
    "REF_COLUMNS",
    "Reference",
    "ParametricReference",
    "GraphReference",
    "WaypointReference",
    "from_derivatives",
    "ExpressionError",
    "parse_expression",
    "REFERENCES",
    "ReferenceSpec",
    "GraphSpec",
    "LineSpec",
    "CircleSpec",
    "Figure8Spec",
    "ParametricSpec",
    "WaypointsSpec",
    "register",
]
