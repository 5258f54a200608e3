"""The reference at any time t, for :class:`~wmrtrack.runtime.Controller`.

:func:`compiled_reference` gives ``(fn, args, compiled)`` with
``fn(t, *args, out)`` writing the seven ``REF_COLUMNS`` and cos, sin of
theta_d (the nine columns the engine's components read) into ``out``,
without allocating.  It is the very function whose values at the RK4 stage
times make the engine's reference grid
(:func:`wmrtrack.reference.compiled.at_function`), so a controller and the
engine read the same bits at the same t.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from wmrtrack.reference.compiled import (
    REF_WIDTH,
    _python_at,  # noqa: F401  (tests use it)
    at_function,
    bspline_at,
    eq5,
)

if TYPE_CHECKING:
    from wmrtrack.reference.compiled import Evaluable

__all__ = ["REF_WIDTH", "bspline_at", "compiled_reference", "eq5"]


def compiled_reference(reference: Evaluable) -> tuple[Callable[..., None], tuple[Any, ...], bool]:
    """``(fn, args, compiled)`` for a built reference (``spec.build()``):
    ``fn(t, *args, out)`` writes the reference at t [s] into ``out``
    (:data:`REF_WIDTH` floats); ``compiled`` says whether fn is numba code."""
    return at_function(reference)
