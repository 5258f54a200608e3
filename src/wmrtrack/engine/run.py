"""Closed-loop engine: fixed-step RK4 of robot + controller, batch-first.

:func:`run_batch` runs a :class:`~wmrtrack.engine.batch.Batch` through the
compiled kernel of its components (:mod:`wmrtrack.engine.codegen`, template
:mod:`wmrtrack.engine.kernel`).  A single run is a batch of one.

Layout (all float64, C order): robot state ``X[i] = (x, y, theta, v, omega,
z1, z2)`` (``z`` is the velocity law's own state, the integrals of Eq 11 for
ISMC); one parameter table per component kind with one row per robot; the
reference evaluated once, before the run, on the grid of RK4 stage times
``t = k dt / 2`` and shared by all robots.

The kernel runs robot by robot, each robot's whole step loop innermost with
its state, sums and metric accumulators in registers (:mod:`wmrtrack.engine.kernel`).
Large batches are cut into slices run on threads (the compiled kernel
releases the GIL).  Each robot's arithmetic is its own, whatever its
neighbours, the slicing or the thread count, so results are bit-identical
across them.

By default the controller is evaluated at every RK4 stage (the continuous
closed loop, as a fixed-step ode4 runs it).  With ``hold = m > 0`` the
controller is sampled every ``m`` steps and its outputs (u1, u2 and the
rates of its own states) are held in between (zero-order hold).

A robot whose state becomes non-finite or leaves ``|value| <= LIMIT``, or
whose steering law is undefined (singular), stops with a status; the others
go on.
"""

from __future__ import annotations

import itertools
import math
import os
import weakref
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from wmrtrack.engine.channels import (
    BAND,
    LIMIT,
    NCH,
    NM,
    OK,
    PARAM_SLOTS,
    SINGULAR,
    STATE,
)
from wmrtrack.engine.rows import KINDS
from wmrtrack.reference.table import REMEMBERED_BYTES

if TYPE_CHECKING:
    from wmrtrack.engine.batch import Batch, TimeBase


@dataclass
class BatchOutput:
    """What :func:`run_batch` returns; arrays are labelled by the module's tuples.

    ``trace[s]`` is the full ``CHANNELS`` time series of robot
    ``traced[s]``; ``band[i]`` the ``BAND`` errors of robot ``i`` on the
    band grid ``t_band``; ``final[i]`` the ``CHANNELS`` at t_final (or at the
    last good state of a failed robot).
    """

    time: TimeBase
    """The :class:`~wmrtrack.engine.batch.TimeBase` of the run."""
    X: np.ndarray
    final: np.ndarray
    metrics: np.ndarray
    status: np.ndarray
    fail_t: np.ndarray
    fail_q: np.ndarray
    traced: np.ndarray
    trace: np.ndarray
    t_band: np.ndarray
    band: np.ndarray
    messages: list[str] = field(default_factory=list)


def describe_failure(status: int, t: float, q: int) -> str:
    """The message of a robot's status, naming the time and the quantity."""
    from wmrtrack.laws.steering import COS_MIN

    if status == OK:
        return "completed"
    if status == SINGULAR:
        return f"steering law singular (|cos theta| < {COS_MIN:g}) at t = {t:.4f} s"
    return f"state {STATE[q]} became non-finite or exceeded {LIMIT:g} at t = {t:.4f} s"


_GRIDS: dict = {}
_GRIDS_KEPT = 8


def stage_table(ref: np.ndarray) -> np.ndarray:
    """The kernel's reference grid: the 7 columns of ``ref`` (the reference on
    the RK4 stage grid) then cos(theta_d), sin(theta_d) by the portable math
    (the bits :func:`wmrtrack.reference.compiled.eq5` gives the controller).  Remembered for the
    last few read-only tables (``reference.table.spec_table``'s) of at most
    ``REMEMBERED_BYTES``, so repeated runs on one reference compute the sines
    and cosines once."""
    remember = not ref.flags.writeable and ref.nbytes <= REMEMBERED_BYTES
    if remember:
        hit = _GRIDS.get(id(ref))
        if hit is not None and hit[0]() is ref:
            return hit[1]
    from wmrtrack.reference.columns import cos_sin_columns
    from wmrtrack.reference.compiled import grid as grid_function

    grid = np.empty((ref.shape[0], 9))
    grid_function(cos_sin_columns, "columns")(np.ascontiguousarray(ref, dtype=np.float64), grid)
    if remember:
        if len(_GRIDS) >= _GRIDS_KEPT:
            _GRIDS.pop(next(iter(_GRIDS)))
        _GRIDS[id(ref)] = (weakref.ref(ref), grid)
    return grid


def _split(N: int, pieces: int) -> list[tuple[int, int]]:
    bounds = np.linspace(0, N, pieces + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in itertools.pairwise(bounds) if b > a]


def run_batch(
    batch: Batch,
    *,
    traced: Sequence[int] = (0,),
    trace_every: int | None = None,
    band_every: int = 0,
    chunk: int = 64,
    threads: int | None = None,
    pieces: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    kernel: Any = None,
) -> BatchOutput:
    """Run a :class:`~wmrtrack.engine.batch.Batch` of N robots.

    ``traced`` lists the robots whose full ``CHANNELS`` time series is kept,
    every ``trace_every`` steps (default: the time base's ``record_every``);
    ``band_every > 0`` keeps the ``BAND`` errors of every robot every
    ``band_every`` steps.  The batch is cut into ``pieces`` contiguous
    slices run on ``threads`` threads (the kernel releases the GIL);
    ``progress(done, N)`` is called as slices finish.  ``chunk`` is
    accepted and ignored (the kernel advances one robot at a time; results
    never depended on it).  ``kernel`` overrides the batch's compiled kernel.
    """
    time = batch.time
    kernel = batch.kernel() if kernel is None else kernel
    tables = batch.engine_tables()
    dt, n_steps, hold = time.dt, time.n_steps, time.hold
    trace_every = time.record_every if trace_every is None else trace_every
    t_settle, settle_tol = time.t_settle, time.settle_tolerance
    grid = stage_table(batch.ref)
    X0 = np.ascontiguousarray(batch.X0, dtype=np.float64)
    N = X0.shape[0]
    steer = batch.steer_data()
    steer_state = np.ascontiguousarray(steer.state, dtype=np.float64)
    paths = np.ascontiguousarray(steer.paths, dtype=np.float64)
    spans = np.ascontiguousarray(steer.spans, dtype=np.int64)
    if steer_state.shape[1] > PARAM_SLOTS:
        raise ValueError(f"the steering state has {steer_state.shape[1]} columns; at most {PARAM_SLOTS}")
    # one row per robot of each kind's table, in the kernel's argument order (rows.KINDS)
    params = [
        np.ascontiguousarray(np.broadcast_to(P, (N, P.shape[-1])), dtype=np.float64)
        for P in (np.atleast_2d(tables[k]) for k in KINDS)
    ]
    traced_ix = np.asarray(traced, dtype=np.int64)
    slot = np.full(N, -1, dtype=np.int64)
    slot[traced_ix] = np.arange(len(traced_ix))
    n_trace = math.ceil(n_steps / trace_every) + 1
    n_band = math.ceil(n_steps / band_every) + 1 if band_every > 0 else 0
    X = np.empty_like(X0)
    final = np.zeros((N, NCH))
    # not zeroed here (that would touch every page twice): the kernel writes
    # every row, NaN after a robot stops
    trace = np.empty((len(traced_ix), n_trace, NCH))
    band = np.zeros((N, n_band, len(BAND)))
    metrics = np.zeros((N, NM))
    status = np.zeros(N, dtype=np.int64)
    fail_t = np.full(N, np.nan)
    fail_q = np.full(N, -1, dtype=np.int64)
    threads = max(1, min(threads or os.cpu_count() or 1, N))
    pieces = max(threads, pieces or threads)

    for kind, P in zip(KINDS, params):
        if P.shape[1] > PARAM_SLOTS:
            raise ValueError(
                f"the {kind} parameter table has {P.shape[1]} columns; the kernel holds at most {PARAM_SLOTS}"
            )

    def run(bounds):
        a, b = bounds
        scratch = np.zeros(max(steer.scratch, 1))  # this slice's working memory (one thread's)
        kernel(
            grid,
            float(dt),
            int(n_steps),
            int(hold),
            X0[a:b],
            *(P[a:b] for P in params),
            steer_state[a:b],
            paths,
            spans[a:b],
            scratch,
            slot[a:b],
            int(trace_every),
            int(max(band_every, 1)),
            float(t_settle),
            float(settle_tol),
            X[a:b],
            final[a:b],
            trace,
            band[a:b],
            metrics[a:b],
            status[a:b],
            fail_t[a:b],
            fail_q[a:b],
        )
        return b - a

    parts = _split(N, pieces)
    if threads == 1:
        done = 0
        for part in parts:
            done += run(part)
            if progress:
                progress(done, N)
    else:
        with ThreadPoolExecutor(threads) as pool:
            done = 0
            for n in pool.map(run, parts):
                done += n
                if progress:
                    progress(done, N)
    t_band = (np.append(np.arange(0, n_steps, band_every), n_steps) * dt) if n_band else np.zeros(0)
    messages = [describe_failure(int(s), float(t), int(q)) for s, t, q in zip(status, fail_t, fail_q)]
    return BatchOutput(
        time, X, final, metrics, status, fail_t, fail_q, traced_ix, trace, t_band, band, messages
    )
