"""Named parameter layouts: the columns of a component's parameter table.

Each engine component (steering law, velocity law, plant, actuator, sensor)
reads its parameters from one row of a table, ``P[i, column]``.  The columns
are declared once, as an :class:`~enum.IntEnum` made by :func:`layout`, and
both sides use the names: the compiled component reads ``P[i, Ailon.gamma]``
(numba treats the members as integer constants) and the row builder writes
``row(Ailon, gamma=1.0, a=2.0, b=6.0)``, which refuses a missing or an
unknown name.
"""

from __future__ import annotations

import functools
from enum import IntEnum
from typing import Any

import numpy as np

__all__ = ["PARAM_SLOTS", "Layout", "layout", "names", "row"]

PARAM_SLOTS = 128
"""Most columns of a parameter table (of each of the five) that the kernel
holds for one robot (a layout longer than this does not run)."""


Layout = Any
"""The type of a layout: an IntEnum class made at run time, so its members
(the column names) are not known to a type checker."""


def layout(name: str, fields: str | list[str] | tuple[str, ...]) -> Layout:
    """An IntEnum ``name`` whose members are ``fields`` (a sequence of names or
    one space-separated string), numbered 0, 1, ... in that order."""
    cols = fields.split() if isinstance(fields, str) else list(fields)
    if len(set(cols)) != len(cols):
        raise ValueError(f"layout {name}: a column is named twice in {cols}")
    return IntEnum(name, cols, start=0)


@functools.cache
def names(lay: Layout) -> tuple[str, ...]:
    """The column names of a layout, in order."""
    return tuple(m.name for m in lay)


def row(lay: Layout, values: dict[str, float] | None = None, **kw: float) -> np.ndarray:
    """The float64 row of ``lay`` with the given values, every column named once."""
    values = {**values, **kw} if values is not None else kw
    cols = names(lay)
    if len(values) == len(cols):
        try:
            return np.array([float(values[n]) for n in cols], dtype=np.float64)
        except KeyError:
            pass
    missing = [n for n in cols if n not in values]
    unknown = [n for n in values if n not in cols]
    raise ValueError(
        f"layout {lay.__name__}: "
        + "; ".join(
            ([f"missing {', '.join(missing)}"] if missing else [])
            + ([f"unknown {', '.join(unknown)}"] if unknown else [])
        )
    )
