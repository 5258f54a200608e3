"""run_batch: one compiled batch of robots, cut into slices run on threads."""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from wmrtrack.engine.channels import (
    BAND,
    LANES,
    LIMIT,
    NCH,
    NM,
    OK,
    SINGULAR,
    STATE,
    WORK_ROWS,
)


@dataclass
class BatchOutput:
    """What :func:`run_batch` returns; arrays are labelled by the module's tuples.

    ``trace[s]`` is the full ``CHANNELS`` time series of robot
    ``traced[s]``; ``band[i]`` the ``BAND`` errors of robot ``i`` on the
    band grid ``t_band``; ``final[i]`` the ``CHANNELS`` at t_final (or at the
    last good state of a failed robot).
    """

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


def _split(N: int, pieces: int) -> list[tuple[int, int]]:
    bounds = np.linspace(0, N, pieces + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def run_batch(kernel, ref_table, dt, n_steps, X0, SP, VP, PP, AP=None, NP=None, *, hold=0,
              traced=(0,), trace_every=1, band_every=0, t_settle=0.0, settle_tol=0.01,
              chunk=64, threads=None, pieces=None, progress=None) -> BatchOutput:
    """Run ``kernel`` on a batch of N robots.

    ``ref_table`` is the reference on :func:`stage_grid` (``REF_COLUMNS``);
    ``X0`` is (N, 7); ``SP, VP, PP, AP, NP`` are parameter tables with one row
    per robot (or one row shared by all); ``traced`` lists the robots whose
    full ``CHANNELS`` time series is kept, every ``trace_every`` steps;
    ``band_every > 0`` keeps the ``BAND`` errors of every robot every
    ``band_every`` steps.  The batch is cut into ``pieces`` contiguous
    slices run on ``threads`` threads (the kernel releases the GIL);
    ``progress(done, N)`` is called as slices finish.  ``chunk`` robots
    are advanced together in the kernel's inner loop (at most :data:`LANES`).
    """
    ref_table = np.asarray(ref_table, dtype=np.float64)
    grid = np.empty((ref_table.shape[0], 9))
    grid[:, :7] = ref_table[:, :7]
    grid[:, 7] = np.cos(ref_table[:, 2])
    grid[:, 8] = np.sin(ref_table[:, 2])
    X0 = np.ascontiguousarray(X0, dtype=np.float64)
    N = X0.shape[0]
    AP = np.zeros((1, 1)) if AP is None else AP
    NP = np.zeros((1, 1)) if NP is None else NP
    SP, VP, PP, AP, NP = (np.ascontiguousarray(np.broadcast_to(P, (N, P.shape[-1])), dtype=np.float64)
                          for P in map(np.atleast_2d, (SP, VP, PP, AP, NP)))
    traced = np.asarray(traced, dtype=np.int64)
    slot = np.full(N, -1, dtype=np.int64)
    slot[traced] = np.arange(len(traced))
    n_trace = int(math.ceil(n_steps / trace_every)) + 1
    n_band = int(math.ceil(n_steps / band_every)) + 1 if band_every > 0 else 0
    X = np.empty_like(X0)
    final = np.zeros((N, NCH))
    trace = np.zeros((len(traced), n_trace, NCH))
    band = np.zeros((N, n_band, len(BAND)))
    metrics = np.zeros((N, NM))
    status = np.zeros(N, dtype=np.int64)
    fail_t = np.full(N, np.nan)
    fail_q = np.full(N, -1, dtype=np.int64)
    threads = max(1, min(threads or os.cpu_count() or 1, N))
    pieces = max(threads, pieces or threads)

    columns = sum(P.shape[1] for P in (SP, VP, PP, AP, NP))

    def run(bounds):
        a, b = bounds
        work = np.zeros(WORK_ROWS * LANES)  # the kernel's scratch, one per slice
        block = np.zeros(max(1, columns) * LANES)
        kernel(grid, float(dt), int(n_steps), int(hold), X0[a:b], SP[a:b], VP[a:b], PP[a:b], AP[a:b], NP[a:b],
               int(chunk), slot[a:b], int(trace_every), int(max(band_every, 1)), float(t_settle),
               float(settle_tol), X[a:b], final[a:b], trace, band[a:b], metrics[a:b],
               status[a:b], fail_t[a:b], fail_q[a:b], work, block)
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
    messages = [describe_failure(s, t, q) for s, t, q in zip(status, fail_t, fail_q)]
    return BatchOutput(X, final, metrics, status, fail_t, fail_q, traced, trace, t_band, band, messages)
