"""The stage table's cos and sin columns (Eq 5's heading terms), compiled.

:func:`cos_sin_columns` completes a reference's stage grid known only by its
``evaluate`` (seven ``REF_COLUMNS``) with the cos and sin of theta_d, by the
portable math.  Its own module, so that the C engine
(:func:`wmrtrack.engine.native.kernel_riders`, which puts it in every kernel
library) and :mod:`wmrtrack.reference.compiled` both import it without
importing each other.
"""

from __future__ import annotations

from wmrtrack.compile import pmath
from wmrtrack.jit import njit

__all__ = ["cos_sin_columns"]


@njit(cache=True, error_model="numpy")
def cos_sin_columns(table, out):
    """``out[:, :7] = table[:, :7]`` and columns 7, 8 = cos, sin of column 2
    (the stage grid of a reference known only by its ``evaluate``)."""
    for k in range(table.shape[0]):
        for q in range(7):
            out[k, q] = table[k, q]
        s, c = pmath.sincos(table[k, 2])
        out[k, 7] = c
        out[k, 8] = s
