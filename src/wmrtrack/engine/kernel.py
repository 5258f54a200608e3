"""The RK4 kernel of :mod:`wmrtrack.engine.run`, written once for every combination.

This file is a template: :func:`wmrtrack.engine.codegen.kernel_for` copies it with the
five component imports below replaced, so that each combination of steering
law, velocity law, plant, actuator and sensor is a real module that numba compiles
once and caches on disk.  As it stands it is the paper's combination.

Layout and conventions are documented in :mod:`wmrtrack.engine.run`.  How it is made
fast (measured in ``benchmarks/bench_montecarlo.py``):

* robots go through in chunks of at most ``channels.LANES``; a chunk's state, RK4
  sums, held controls, metric accumulators and status live in one workspace
  of ``LANES`` columns, one row per quantity (structure of arrays), and its
  rows of the parameter tables are copied into a second one, so the
  components read ``P[i, c]`` from a small column-major block (``i`` is the
  robot's row in that block, not a robot number);
* the kernel runs without the reference-counting runtime (``run_batch``
  hands it both workspaces), so its robot loops call nothing but the
  components and libm, and every workspace offset is a compile-time constant;
* the RK4 sum ``k1 + 2 k2 + 2 k3 (+ k4)`` is accumulated stage by stage in
  the workspace (each stage stores its rates, which the next stage and the
  sum read back) and the last stage writes the new state;
* errors model "numpy" (a division by zero gives inf or nan, which the
  divergence check then reports, instead of raising) and the fast-math flag
  :data:`FASTMATH` (reciprocals); never ``nnan`` or ``ninf``, which would
  let the compiler drop the non-finite checks;
* the compiler may vectorise a robot loop across robots (it does not with
  the present stage loop, for any law); without contracted multiply-adds a
  vector lane would do exactly the scalar arithmetic (and glibc's sincos
  equals its sin and cos), so the numbers never depend on it;
* the components are inlined at one place only, the robot loop of the
  stages in :func:`kernel` (numba's compile time grows with every inlined
  copy and every level of inlining, so that loop is written in the kernel
  itself, and :func:`copy_in` is compiled once, not inlined): stage 0 of a
  step also writes the trace and band rows at t_k from the outputs it has
  just computed, and the outputs at the final time come from one more
  stage-0 pass, the ``last`` one (no metrics, no integration), to which a
  chunk whose robots have all stopped goes at once.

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
R_M = R_H + 6  # metric accumulators (channels.METRICS), NM rows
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
def evaluate(ref, t, x, y, th, v, w, z1, z2, steer_table, vel_table, plant_table, actuator_table,
             sensor_table, i, H, j, control_now, hold_outputs):
    """The closed loop at one state of robot ``i`` of the parameter tables:
    tracking errors, sensor, steering law, then, with ``control_now``, the
    velocity law and the actuator (their outputs kept in row ``j`` of ``H``
    for the zero-order hold if ``hold_outputs``), else the outputs held in
    ``H``; and the plant's accelerations.  Returns the ``O_*`` fields."""
    e1 = x - ref[0]
    e2 = y - ref[1]
    e3 = wrap(th - ref[2])
    mx, my, mth, mv, mw = sensor(t, x, y, th, v, w, sensor_table, i)
    code, vc, wc, vcd, wcd = steer(ref, mx, my, mth, mv, mw, mx - ref[0], my - ref[1], wrap(mth - ref[2]),
                                   steer_table, i)
    if control_now:
        u1, u2, s1, s2, dz1, dz2 = vel(ref, vc, wc, vcd, wcd, mv, mw, z1, z2, vel_table, i)
        u1, u2, dz1, dz2 = actuator(u1, u2, dz1, dz2, actuator_table, i)
        if hold_outputs:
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
    vdot, wdot = plant(t, th, v, w, u1, u2, plant_table, i)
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


@njit(cache=True, nogil=True, _nrt=False)
def copy_in(Pf, r, P, lo, n):
    """Rows lo .. lo+n of table P into rows r.. of the flat parameter block,
    transposed; returns the next free row.  Compiled once (not inlined): the
    five tables share one signature."""
    m = P.shape[1]
    for c in range(m):
        for j in range(n):
            Pf[(r + c) * LANES + j] = P[lo + j, c]
    return r + m


@njit(cache=True, nogil=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def kernel(grid, dt, n_steps, hold, X0, steer_table, vel_table, plant_table, actuator_table,
           sensor_table, chunk,
           trace_slot, trace_every, band_every, t_settle, settle_tol,
           X, final, trace, band, metrics, status, fail_t, fail_q, Wf, Pf):
    """One slice of a batch (:func:`wmrtrack.engine.run.run_batch`); ``Wf`` holds
    ``WORK_ROWS * LANES`` and ``Pf`` ``LANES`` times the columns of all five
    tables (at least ``LANES``), scratch of this call.

    Step k runs the four RK4 stages, each a loop over the chunk's robots
    (the only place the components are inlined).  Stage 0 also writes the
    trace and band rows at t_k of the robots still running.  After the last
    step (or once every robot of the chunk has stopped) one more stage-0
    pass at t_final, the ``last`` pass, only evaluates the components at the
    state and writes the ``final`` rows: no metric is accumulated and nothing
    is integrated.
    """
    N = X0.shape[0]
    n_trace_rows = trace.shape[1]
    n_band_rows = band.shape[1]
    step = max(1, min(chunk, LANES))
    h6 = dt / 6.0
    W = view_c(Wf, 0, WORK_ROWS, LANES)
    S = view_c(Wf, R_S * LANES, NX, LANES)  # blocks of W: state,
    K = view_c(Wf, R_KP * LANES, NX, LANES)  # rates of the previous stage,
    A = view_c(Wf, R_ACC * LANES, NX, LANES)  # RK4 sum,
    M = view_c(Wf, R_M * LANES, NM, LANES)  # metric accumulators
    H = view_f(Wf, R_H * LANES, LANES, 6)
    # each table's block of the parameter rows (the same for every chunk)
    r1 = steer_table.shape[1]
    r2 = r1 + vel_table.shape[1]
    r3 = r2 + plant_table.shape[1]
    r4 = r3 + actuator_table.shape[1]
    steer_block = view_f(Pf, 0, LANES, r1)
    vel_block = view_f(Pf, r1 * LANES, LANES, r2 - r1)
    plant_block = view_f(Pf, r2 * LANES, LANES, r3 - r2)
    actuator_block = view_f(Pf, r3 * LANES, LANES, r4 - r3)
    sensor_block = view_f(Pf, r4 * LANES, LANES, sensor_table.shape[1])
    for lo in range(0, N, step):
        hi = min(N, lo + step)
        n = hi - lo
        for q in range(WORK_ROWS):
            for j in range(LANES):
                W[q, j] = 0.0
        n_traced = 0
        for j in range(n):
            for q in range(NX):
                S[q, j] = X0[lo + j, q]
            W[R_STAT, j] = status[lo + j]
            if trace_slot[lo + j] >= 0:
                n_traced += 1
        copy_in(Pf, 0, steer_table, lo, n)
        copy_in(Pf, r1, vel_table, lo, n)
        copy_in(Pf, r2, plant_table, lo, n)
        copy_in(Pf, r3, actuator_table, lo, n)
        copy_in(Pf, r4, sensor_table, lo, n)
        running = 1
        for k in range(n_steps + 1):
            last = k == n_steps or running == 0
            if last:
                k = n_steps
            t0 = k * dt
            after = t0 >= t_settle
            sample = hold > 0 and k % hold == 0
            rec_trace = not last and n_traced > 0 and k % trace_every == 0
            rec_band = not last and n_band_rows > 0 and k % band_every == 0
            trace_row = k // trace_every
            band_row = k // band_every
            for st in range(1 if last else 4):
                # RK4 stage st of step k, robot by robot
                ref = grid[2 * k + REF_OFFSET[st]]
                control_now = hold == 0 or (sample and st == 0)
                hold_outputs = sample and st == 0 and not last
                trace_now = rec_trace and st == 0
                band_now = rec_band and st == 0
                a = A_COEF[st] * dt
                ts = t0 + a
                running = 0
                for j in range(n):
                    if st == 0:
                        x = S[0, j]
                        y = S[1, j]
                        th = S[2, j]
                        v = S[3, j]
                        w = S[4, j]
                        z1 = S[5, j]
                        z2 = S[6, j]
                    else:
                        x = S[0, j] + a * K[0, j]
                        y = S[1, j] + a * K[1, j]
                        th = S[2, j] + a * K[2, j]
                        v = S[3, j] + a * K[3, j]
                        w = S[4, j] + a * K[4, j]
                        z1 = S[5, j] + a * K[5, j]
                        z2 = S[6, j] + a * K[6, j]
                    o = evaluate(ref, ts, x, y, th, v, w, z1, z2, steer_block, vel_block, plant_block,
                                 actuator_block, sensor_block, j, H, j,
                                 control_now, hold_outputs)
                    ok = W[R_STAT, j] == OK
                    if ok and o[O_CODE] != 0:
                        W[R_STAT, j] = SINGULAR
                        W[R_FT, j] = ts
                        W[R_FQ, j] = -1.0
                        ok = False
                    i = lo + j
                    slot = trace_slot[i]
                    if last or (ok and trace_now and slot >= 0):
                        # the final row, or the trace row at t_k (the state is still that of t_k)
                        row = final[i] if last else trace[slot, trace_row]
                        write(row, ts, x, y, th, v, w, z1, z2, ref, o)
                    if last:
                        continue
                    if ok and band_now:
                        band[i, band_row, 0] = math.sqrt(o[O_E1] * o[O_E1] + o[O_E2] * o[O_E2])
                        band[i, band_row, 1] = v - o[O_VC]
                        band[i, band_row, 2] = w - o[O_WC]
                    # this stage's rates (read back by the next stage and by the sums below)
                    kx, ky, kth = unicycle_rates(th, v, w)
                    K[0, j] = kx
                    K[1, j] = ky
                    K[2, j] = kth
                    K[3, j] = o[O_VDOT]
                    K[4, j] = o[O_WDOT]
                    K[5, j] = o[O_DZ1]
                    K[6, j] = o[O_DZ2]
                    if st == 0:
                        for q in range(NX):
                            A[q, j] = K[q, j]
                        if ok:
                            # metrics, accumulated at the sample times t_k
                            p = math.sqrt(o[O_E1] * o[O_E1] + o[O_E2] * o[O_E2])
                            tl, tr = wheel_torques(o[O_U1], o[O_U2])
                            M[0, j] += p * p * dt
                            M[1, j] += p * dt
                            M[2, j] += t0 * p * dt
                            if after:
                                M[3, j] += p * p * dt
                                M[4, j] = max(M[4, j], p)
                                M[10, j] += 1.0
                            M[5, j] = max(M[5, j], abs(tl))
                            M[6, j] = max(M[6, j], abs(tr))
                            M[7, j] += (tl * tl + tr * tr) * dt
                            if k > 0:
                                M[8, j] += abs(tl - W[R_PREV, j]) + abs(tr - W[R_PREV + 1, j])
                            W[R_PREV, j] = tl
                            W[R_PREV + 1, j] = tr
                            if p > settle_tol:
                                M[9, j] = t0
                    elif st < 3:
                        for q in range(NX):
                            A[q, j] += 2.0 * K[q, j]
                    else:
                        # the new state, unless one of its entries is non-finite or
                        # beyond LIMIT (the first such entry is reported)
                        bad = -1.0
                        for q in range(NX):
                            nq = S[q, j] + h6 * (A[q, j] + K[q, j])
                            if bad < 0.0 and not (abs(nq) <= LIMIT):
                                bad = float(q)
                        if ok:
                            if bad >= 0.0:
                                W[R_STAT, j] = DIVERGED
                                W[R_FT, j] = t0 + dt
                                W[R_FQ, j] = bad
                            else:
                                for q in range(NX):
                                    S[q, j] = S[q, j] + h6 * (A[q, j] + K[q, j])
                    if W[R_STAT, j] == OK:
                        running += 1
            if last:
                break
        # outputs at the final time (or at the last good state); the final rows are written above
        for j in range(n):
            i = lo + j
            for q in range(NM):
                metrics[i, q] = M[q, j]
            status[i] = np.int64(W[R_STAT, j])
            if status[i] != OK:
                fail_t[i] = W[R_FT, j]
                fail_q[i] = np.int64(W[R_FQ, j])
            for q in range(NX):
                X[i, q] = S[q, j]
            slot = trace_slot[i]
            if slot >= 0:
                for q in range(NCH):
                    trace[slot, n_trace_rows - 1, q] = final[i, q]
            if n_band_rows > 0:
                band[i, n_band_rows - 1, 0] = math.sqrt(final[i, 11] ** 2 + final[i, 12] ** 2)
                band[i, n_band_rows - 1, 1] = final[i, 18]
                band[i, n_band_rows - 1, 2] = final[i, 19]
