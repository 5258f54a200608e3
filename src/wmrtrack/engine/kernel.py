"""The RK4 kernel of :mod:`wmrtrack.sim`, written once for every combination.

This file is a template: :func:`wmrtrack.sim.kernel_for` copies it with the
five component imports below replaced, so that each combination of steering
law, velocity law, plant, actuator and sensor is a real module that numba compiles
once and caches on disk.  As it stands it is the paper's combination.

Layout and conventions are documented in :mod:`wmrtrack.sim`.  How it is made
fast (measured in ``benchmarks/bench_montecarlo.py``):

* robots go through in chunks of at most ``sim.LANES``; a chunk's state, RK4
  sums, held controls, metric accumulators and status live in one workspace
  of ``LANES`` columns, one row per quantity (structure of arrays), and its
  rows of the parameter tables are copied into a second one, so the
  components read ``P[i, c]`` from a small column-major block (``i`` is the
  robot's row in that block, not a robot number);
* the kernel runs without the reference-counting runtime (``run_batch``
  hands it both workspaces), so its robot loops call nothing but the
  components and libm, and every workspace offset is a compile-time constant;
* the RK4 sum ``k1 + 2 k2 + 2 k3 (+ k4)`` is accumulated stage by stage and
  the last stage writes the new state, so each stage reads and writes each
  state row once;
* errors model "numpy" (a division by zero gives inf or nan, which the
  divergence check then reports, instead of raising) and the fast-math flag
  :data:`FASTMATH` (reciprocals); never ``nnan`` or ``ninf``, which would
  let the compiler drop the non-finite checks;
* the compiler may vectorise a robot loop across robots (it does with CTC,
  not with ISMC, whose switching function calls tanh); without contracted
  multiply-adds a vector lane does exactly the scalar arithmetic (and glibc's
  sincos equals its sin and cos), so the numbers never depend on it;
* the components are inlined at one place only, the robot loop of
  :func:`stage` (numba's compile time grows with every inlined copy): the
  first stage of a step also writes the trace and band rows at t_k from the
  outputs it has just computed, and the outputs at the final time come from
  one more first-stage pass in its ``last`` mode (no metrics, no
  integration); a chunk whose robots have all stopped goes straight to it.

Each robot's arithmetic is the same whatever the chunk size, slicing or
thread count, so results are bit-identical across them.  Components must
not allocate arrays.
"""

import math

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import populate_array

from wmrtrack.engine.channels import (
    A_COEF,
    DIVERGED,
    LANES,
    LIMIT,
    NCH,
    NM,
    NX,
    OK,
    REF_OFFSET,
    SINGULAR,
    WORK_ROWS,
)
from wmrtrack.model.angles import wrap
from wmrtrack.model.kinematics import unicycle_rates, wheel_torques

# --- components ---
from wmrtrack.laws.steering import _ailon as steer  # noqa: I001
from wmrtrack.laws.velocity import _ismc as vel
from wmrtrack.model.plants import ideal_plant as plant
from wmrtrack.model.actuators import no_actuator as actuator
from wmrtrack.model.sensors import exact_sensor as sensor
# --- end components ---

FASTMATH = {"arcp"}
"""Fast-math flags of the kernel: x / y may become x * (1 / y).  Not
"contract" (fused multiply-add): a vectorised loop body and its scalar
remainder could then fuse differently, and results would depend on the chunk."""


# workspace rows (each LANES long)
R_S = 0  # state, NX rows


R_KP = R_S + NX  # rates of the previous stage, NX rows


R_ACC = R_KP + NX  # k1 + 2 k2 + 2 k3, NX rows


R_H = R_ACC + NX  # held u1, u2, s1, s2, z1', z2' (zero-order hold), 6 rows


R_M = R_H + 6  # metric accumulators (sim.METRICS), NM rows


R_PREV = R_M + NM  # tau_L, tau_R at the previous step, 2 rows


R_STAT = R_PREV + 2  # status code


R_FT = R_STAT + 1  # time of failure


R_FQ = R_FT + 1  # quantity that failed


assert R_FQ + 1 == WORK_ROWS


# fields of the tuple returned by evaluate()
O_CODE = 0  # steering law's status (nonzero: singular)
O_E1 = 1  # e1, e2, e3: tracking errors
O_E2 = 2
O_E3 = 3
O_VC = 4  # v_c, omega_c and their derivatives (steering law)
O_WC = 5
O_VCD = 6
O_WCD = 7
O_U1 = 8  # u1, u2 as the plant receives them (after the actuator)
O_U2 = 9
O_S1 = 10  # the velocity law's s1, s2
O_S2 = 11
O_DZ1 = 12  # z1', z2'
O_DZ2 = 13
O_VDOT = 14  # v', omega' (plant)
O_WDOT = 15


def _view(layout):
    @intrinsic
    def view(typingctx, arr, off, rows, cols):
        """A (rows, cols) array on the data of 1-D ``arr`` from element ``off``,
        without a reference to its owner (strides from the shape, so constant
        shapes give constant strides)."""
        retty = types.Array(arr.dtype, 2, layout)

        def codegen(context, builder, sig, args):
            src = context.make_array(sig.args[0])(context, builder, args[0])
            _, start, n_rows, n_cols = args
            out = context.make_array(retty)(context, builder)
            size = context.get_abi_sizeof(context.get_data_type(arr.dtype))
            itemsize = context.get_constant(types.intp, size)
            if layout == "F":
                strides = [itemsize, builder.mul(itemsize, n_rows)]
            else:
                strides = [builder.mul(itemsize, n_cols), itemsize]
            populate_array(out, data=builder.gep(src.data, [start]),
                           shape=cgutils.pack_array(builder, [n_rows, n_cols]),
                           strides=cgutils.pack_array(builder, strides),
                           itemsize=itemsize, meminfo=None)
            return out._getvalue()

        return retty(arr, off, rows, cols), codegen

    return view


view_c = _view("C")


view_f = _view("F")


@njit(inline="always", cache=True, error_model="numpy", fastmath=FASTMATH)
def evaluate(ref, t, x, y, th, v, w, z1, z2, SP, VP, PP, AP, NP, i, H, j, fresh, store):
    e1 = x - ref[0]
    e2 = y - ref[1]
    e3 = wrap(th - ref[2])
    mx, my, mth, mv, mw = sensor(t, x, y, th, v, w, NP, i)
    code, vc, wc, vcd, wcd = steer(ref, mx, my, mth, mv, mw, mx - ref[0], my - ref[1], wrap(mth - ref[2]), SP, i)
    if fresh:
        u1, u2, s1, s2, dz1, dz2 = vel(ref, vc, wc, vcd, wcd, mv, mw, z1, z2, VP, i)
        u1, u2, dz1, dz2 = actuator(u1, u2, dz1, dz2, AP, i)
        if store:
            H[j, 0] = u1
            H[j, 1] = u2
            H[j, 2] = s1
            H[j, 3] = s2
            H[j, 4] = dz1
            H[j, 5] = dz2
    else:
        u1 = H[j, 0]
        u2 = H[j, 1]
        s1 = H[j, 2]
        s2 = H[j, 3]
        dz1 = H[j, 4]
        dz2 = H[j, 5]
    vdot, wdot = plant(t, th, v, w, u1, u2, PP, i)
    return code, e1, e2, e3, vc, wc, vcd, wcd, u1, u2, s1, s2, dz1, dz2, vdot, wdot


@njit(inline="always", cache=True, error_model="numpy", fastmath=FASTMATH)
def write(row, t, x, y, th, v, w, z1, z2, ref, o):
    tl, tr = wheel_torques(o[O_U1], o[O_U2])
    row[0] = t
    row[1] = x
    row[2] = y
    row[3] = th
    row[4] = v
    row[5] = w
    for q in range(5):
        row[6 + q] = ref[q]
    row[11] = o[O_E1]
    row[12] = o[O_E2]
    row[13] = o[O_E3]
    row[14] = o[O_VC]
    row[15] = o[O_WC]
    row[16] = o[O_VCD]
    row[17] = o[O_WCD]
    row[18] = v - o[O_VC]
    row[19] = w - o[O_WC]
    row[20] = o[O_S1]
    row[21] = o[O_S2]
    row[22] = z1
    row[23] = z2
    row[24] = o[O_U1]
    row[25] = o[O_U2]
    row[26] = tl
    row[27] = tr


@njit(inline="always", cache=True, error_model="numpy", fastmath=FASTMATH)
def stage(st, k, t0, dt, ref, n, W, H, SP, VP, PP, AP, NP, fresh, store, t_settle, settle_tol,
          last, rec_trace, rec_band, lo, trace_slot, trace_row, band_row, final, trace, band):
    """RK4 stage ``st`` of step ``k`` for the chunk's ``n`` robots (rows
    ``lo`` .. ``lo + n`` of the slice); returns how many are still running.

    Stage 0 also writes the trace row ``trace_row`` (``rec_trace``) and the
    band row ``band_row`` (``rec_band``) at t_k of the robots still running.
    With ``last`` (``st == 0``, ``t0`` the final time) it only evaluates
    the components at the state, marks the robots singular there and writes
    their ``final`` rows (slice rows ``lo`` ..); no metric is accumulated and
    nothing is integrated."""
    running = 0
    a = A_COEF[st] * dt
    ts = t0 + a
    h6 = dt / 6.0
    after = t0 >= t_settle
    for j in range(n):
        if st == 0:
            x = W[R_S, j]
            y = W[R_S + 1, j]
            th = W[R_S + 2, j]
            v = W[R_S + 3, j]
            w = W[R_S + 4, j]
            z1 = W[R_S + 5, j]
            z2 = W[R_S + 6, j]
        else:
            x = W[R_S, j] + a * W[R_KP, j]
            y = W[R_S + 1, j] + a * W[R_KP + 1, j]
            th = W[R_S + 2, j] + a * W[R_KP + 2, j]
            v = W[R_S + 3, j] + a * W[R_KP + 3, j]
            w = W[R_S + 4, j] + a * W[R_KP + 4, j]
            z1 = W[R_S + 5, j] + a * W[R_KP + 5, j]
            z2 = W[R_S + 6, j] + a * W[R_KP + 6, j]
        o = evaluate(ref, ts, x, y, th, v, w, z1, z2, SP, VP, PP, AP, NP, j, H, j, fresh, store)
        ok = W[R_STAT, j] == OK
        if ok and o[O_CODE] != 0:
            W[R_STAT, j] = SINGULAR
            W[R_FT, j] = ts
            W[R_FQ, j] = -1.0
            ok = False
        i = lo + j
        slot = trace_slot[i]
        if last or (ok and rec_trace and slot >= 0):
            # the final row, or the trace row at t_k (the state is still that of t_k)
            row = final[i] if last else trace[slot, trace_row]
            write(row, ts, x, y, th, v, w, z1, z2, ref, o)
        if last:
            continue
        if ok and rec_band:
            band[i, band_row, 0] = math.sqrt(o[O_E1] * o[O_E1] + o[O_E2] * o[O_E2])
            band[i, band_row, 1] = v - o[O_VC]
            band[i, band_row, 2] = w - o[O_WC]
        kx, ky, kth = unicycle_rates(th, v, w)
        kv = o[O_VDOT]
        kw = o[O_WDOT]
        kz1 = o[O_DZ1]
        kz2 = o[O_DZ2]
        if st < 3:
            W[R_KP, j] = kx
            W[R_KP + 1, j] = ky
            W[R_KP + 2, j] = kth
            W[R_KP + 3, j] = kv
            W[R_KP + 4, j] = kw
            W[R_KP + 5, j] = kz1
            W[R_KP + 6, j] = kz2
        if st == 0:
            W[R_ACC, j] = kx
            W[R_ACC + 1, j] = ky
            W[R_ACC + 2, j] = kth
            W[R_ACC + 3, j] = kv
            W[R_ACC + 4, j] = kw
            W[R_ACC + 5, j] = kz1
            W[R_ACC + 6, j] = kz2
            if ok:
                # metrics, accumulated at the sample times t_k
                p = math.sqrt(o[O_E1] * o[O_E1] + o[O_E2] * o[O_E2])
                tl, tr = wheel_torques(o[O_U1], o[O_U2])
                W[R_M, j] += p * p * dt
                W[R_M + 1, j] += p * dt
                W[R_M + 2, j] += t0 * p * dt
                if after:
                    W[R_M + 3, j] += p * p * dt
                    W[R_M + 4, j] = max(W[R_M + 4, j], p)
                    W[R_M + 10, j] += 1.0
                W[R_M + 5, j] = max(W[R_M + 5, j], abs(tl))
                W[R_M + 6, j] = max(W[R_M + 6, j], abs(tr))
                W[R_M + 7, j] += (tl * tl + tr * tr) * dt
                if k > 0:
                    W[R_M + 8, j] += abs(tl - W[R_PREV, j]) + abs(tr - W[R_PREV + 1, j])
                W[R_PREV, j] = tl
                W[R_PREV + 1, j] = tr
                if p > settle_tol:
                    W[R_M + 9, j] = t0
        elif st < 3:
            W[R_ACC, j] += 2.0 * kx
            W[R_ACC + 1, j] += 2.0 * ky
            W[R_ACC + 2, j] += 2.0 * kth
            W[R_ACC + 3, j] += 2.0 * kv
            W[R_ACC + 4, j] += 2.0 * kw
            W[R_ACC + 5, j] += 2.0 * kz1
            W[R_ACC + 6, j] += 2.0 * kz2
        else:
            n0 = W[R_S, j] + h6 * (W[R_ACC, j] + kx)
            n1 = W[R_S + 1, j] + h6 * (W[R_ACC + 1, j] + ky)
            n2 = W[R_S + 2, j] + h6 * (W[R_ACC + 2, j] + kth)
            n3 = W[R_S + 3, j] + h6 * (W[R_ACC + 3, j] + kv)
            n4 = W[R_S + 4, j] + h6 * (W[R_ACC + 4, j] + kw)
            n5 = W[R_S + 5, j] + h6 * (W[R_ACC + 5, j] + kz1)
            n6 = W[R_S + 6, j] + h6 * (W[R_ACC + 6, j] + kz2)
            bad = -1.0  # the first state that is non-finite or beyond LIMIT
            if not (abs(n6) <= LIMIT):
                bad = 6.0
            if not (abs(n5) <= LIMIT):
                bad = 5.0
            if not (abs(n4) <= LIMIT):
                bad = 4.0
            if not (abs(n3) <= LIMIT):
                bad = 3.0
            if not (abs(n2) <= LIMIT):
                bad = 2.0
            if not (abs(n1) <= LIMIT):
                bad = 1.0
            if not (abs(n0) <= LIMIT):
                bad = 0.0
            if ok:
                if bad >= 0.0:
                    W[R_STAT, j] = DIVERGED
                    W[R_FT, j] = t0 + dt
                    W[R_FQ, j] = bad
                else:
                    W[R_S, j] = n0
                    W[R_S + 1, j] = n1
                    W[R_S + 2, j] = n2
                    W[R_S + 3, j] = n3
                    W[R_S + 4, j] = n4
                    W[R_S + 5, j] = n5
                    W[R_S + 6, j] = n6
        if W[R_STAT, j] == OK:
            running += 1
    return running


@njit(inline="always", cache=True)
def copy_in(Pf, r, P, lo, n):
    """Rows lo .. lo+n of table P into rows r.. of the flat parameter block,
    transposed; returns the block's (LANES, columns) view and the next free row."""
    m = P.shape[1]
    for c in range(m):
        for j in range(n):
            Pf[(r + c) * LANES + j] = P[lo + j, c]
    return view_f(Pf, r * LANES, LANES, m), r + m


@njit(cache=True, nogil=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def kernel(grid, dt, n_steps, hold, X0, SP, VP, PP, AP, NP, chunk,
           trace_slot, trace_every, band_every, t_settle, settle_tol,
           X, final, trace, band, metrics, status, fail_t, fail_q, Wf, Pf):
    """One slice of a batch (:func:`wmrtrack.sim.run_batch`); ``Wf`` holds
    ``WORK_ROWS * LANES`` and ``Pf`` ``LANES`` times the columns of all five
    tables (at least ``LANES``), scratch of this call."""
    N = X0.shape[0]
    n_trace_rows = trace.shape[1]
    n_band_rows = band.shape[1]
    step = max(1, min(chunk, LANES))
    W = view_c(Wf, 0, WORK_ROWS, LANES)
    H = view_f(Wf, R_H * LANES, LANES, 6)
    for lo in range(0, N, step):
        hi = min(N, lo + step)
        n = hi - lo
        for q in range(WORK_ROWS):
            for j in range(LANES):
                W[q, j] = 0.0
        for j in range(n):
            for q in range(NX):
                W[R_S + q, j] = X0[lo + j, q]
            W[R_STAT, j] = status[lo + j]
        SPc, r = copy_in(Pf, 0, SP, lo, n)
        VPc, r = copy_in(Pf, r, VP, lo, n)
        PPc, r = copy_in(Pf, r, PP, lo, n)
        APc, r = copy_in(Pf, r, AP, lo, n)
        NPc, r = copy_in(Pf, r, NP, lo, n)
        n_traced = 0
        for j in range(n):
            if trace_slot[lo + j] >= 0:
                n_traced += 1
        running = 1
        # steps 0 .. n_steps - 1, then the outputs at t_final (step n_steps, first
        # stage only), to which a chunk whose robots have all stopped goes at once
        for k in range(n_steps + 1):
            last = k == n_steps or running == 0
            if last:
                k = n_steps
            t0 = k * dt
            sample = hold > 0 and k % hold == 0
            rec_trace = not last and n_traced > 0 and k % trace_every == 0
            rec_band = not last and n_band_rows > 0 and k % band_every == 0
            for st in range(1 if last else 4):
                ref = grid[2 * k + REF_OFFSET[st]]
                fresh = hold == 0 or (sample and st == 0)
                store = sample and st == 0 and not last
                trace_now = rec_trace and st == 0
                band_now = rec_band and st == 0
                running = stage(st, k, t0, dt, ref, n, W, H, SPc, VPc, PPc, APc, NPc, fresh, store,
                                t_settle, settle_tol, last, trace_now, band_now, lo, trace_slot,
                                k // trace_every, k // band_every, final, trace, band)
            if last:
                break
        # outputs at the final time (or at the last good state); final rows by stage
        for j in range(n):
            i = lo + j
            for q in range(NM):
                metrics[i, q] = W[R_M + q, j]
            status[i] = np.int64(W[R_STAT, j])
            if status[i] != OK:
                fail_t[i] = W[R_FT, j]
                fail_q[i] = np.int64(W[R_FQ, j])
            for q in range(NX):
                X[i, q] = W[R_S + q, j]
            slot = trace_slot[i]
            if slot >= 0:
                for q in range(NCH):
                    trace[slot, n_trace_rows - 1, q] = final[i, q]
            if n_band_rows > 0:
                band[i, n_band_rows - 1, 0] = math.sqrt(final[i, 11] ** 2 + final[i, 12] ** 2)
                band[i, n_band_rows - 1, 1] = final[i, 18]
                band[i, n_band_rows - 1, 2] = final[i, 19]
