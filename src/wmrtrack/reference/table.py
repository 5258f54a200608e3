"""The reference on the engine's RK4 stage grid, checked and remembered."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from wmrtrack.errors import Problem, ScenarioError

if TYPE_CHECKING:
    from wmrtrack.reference.compiled import Evaluable
    from wmrtrack.reference.specs import ReferenceSpec


def stage_grid(n_steps: int, dt: float) -> np.ndarray:
    """Times of the RK4 stages, t = k dt / 2 for k = 0 .. 2 n_steps."""
    return np.arange(2 * n_steps + 1) * (0.5 * dt)


MIN_REFERENCE_SPEED = 1e-9


def reference_table(
    reference: Evaluable,
    n_steps: int,
    dt: float,
    where: tuple[str, ...] = ("reference",),
    shown: str | None = None,
    portable: bool = True,
) -> np.ndarray:
    """The reference on the RK4 stage grid (``REF_COLUMNS``), checked to be
    finite and moving; ``where`` is the table its problems are at (e.g.
    ``("reference", "circle")``), written ``[shown]`` (default: the parts of
    ``where`` joined by dots).  ``portable``: by the compiled code the engine
    and the controller share (:meth:`~wmrtrack.reference.curves.Reference.table`),
    else by NumPy (``evaluate``, for checks that need no compiler)."""
    name = shown or ".".join(where)
    times = stage_grid(n_steps, dt)
    tabulate = getattr(reference, "table", None)  # a Reference's; an object's own evaluate otherwise
    if portable and tabulate is not None:
        table = np.asarray(tabulate(times), dtype=np.float64)
        if table.ndim == 2 and table.shape[1] > 7:
            table = np.ascontiguousarray(table[:, :7])
    else:
        table = np.asarray(reference.evaluate(times), dtype=np.float64)
    if table.shape != (2 * n_steps + 1, 7):
        raise ScenarioError(
            [
                Problem(
                    where,
                    f"[{name}] evaluate() returned shape {table.shape}, expected ({2 * n_steps + 1}, 7)",
                )
            ]
        )
    # a speed through zero shows as v_d ~ 0 on a grid point (where omega_d is
    # 0/0) or, between grid points, as a reversal of the heading theta_d
    slow = np.abs(table[:, 3]) < MIN_REFERENCE_SPEED
    turn = np.diff(table[:, 2])
    slow[1:] |= np.abs(turn - 2.0 * np.pi * np.round(turn / (2.0 * np.pi))) > np.pi / 2
    if slow.any():
        k = int(np.argmax(slow))
        raise ScenarioError(
            [Problem(where, f"[{name}] the reference speed v_d reaches zero at t = {k * dt / 2:.4f} s")]
        )
    bad = ~np.isfinite(table).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise ScenarioError([Problem(where, f"[{name}] is not finite at t = {k * dt / 2:.4f} s")])
    return table


_SPEC_TABLES: dict = {}

_SPEC_TABLES_KEPT = 8

REMEMBERED_BYTES = 64 * 2**20
"""The largest table remembered between runs (here and in
:func:`wmrtrack.engine.run.stage_table`): a 30 s run at 1 ms is 3.4 MB, while
a 3,000 s run's 336 MB is used once and must not outlive its run."""


def spec_table(spec: ReferenceSpec, n_steps: int, dt: float) -> np.ndarray:
    """:func:`reference_table` of a reference spec, remembered for the last few
    (spec, n_steps, dt): specs are immutable, and repeated runs on one
    reference (tuning loops, comparisons) then skip evaluating it; tables
    above :data:`REMEMBERED_BYTES` are not kept.  The table returned is read-only."""
    try:
        key = (spec, int(n_steps), float(dt))
        table = _SPEC_TABLES.get(key)
    except TypeError:  # a spec holding lists is not hashable
        key, table = None, None
    if table is None:
        table = reference_table(spec.build(), n_steps, dt)
        table.flags.writeable = False
        if key is not None and table.nbytes <= REMEMBERED_BYTES:
            if len(_SPEC_TABLES) >= _SPEC_TABLES_KEPT:
                _SPEC_TABLES.pop(next(iter(_SPEC_TABLES)))
            _SPEC_TABLES[key] = table
    return table
