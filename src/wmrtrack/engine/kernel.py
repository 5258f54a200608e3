"""The RK4 kernel of :mod:`wmrtrack.engine.run`, written once for every combination.

This file is a template: :func:`wmrtrack.engine.codegen.kernel_for` copies it with the
five component imports below replaced, so that each combination of steering
law, velocity law, plant, actuator and sensor is a real module that numba compiles
once and caches on disk.  As it stands it is the paper's combination.

Layout and conventions are documented in :mod:`wmrtrack.engine.run`.  How it is made
fast (measured in ``benchmarks/bench_montecarlo.py``):

* robots go through one at a time, each robot's whole step loop innermost:
  its state, RK4 sums, held controls, metric accumulators and status are
  local variables (registers), and its rows of the five parameter tables
  are copied to a block on the stack (:func:`wmrtrack.engine.intrinsics.stack`), which the
  components read as a (1, m) table.  The compiler can tell that no store
  of the loop reaches that block, so it loads the parameters, and computes
  the reciprocals the components write out (``x * (1.0 / alpha)``), once
  per robot, outside the step loop; no fast-math flag is set (in the
  paper's kernel the only divisions left in the loop are by cos(theta), in Eq 7);
* the kernel runs without the reference-counting runtime, so its loops call
  nothing but the components and the portable math (:mod:`wmrtrack.compile.pmath`),
  never libm's transcendental functions;
* errors model "numpy" (a division by zero gives inf or nan, which the
  divergence check then reports, instead of raising); never ``nnan`` or
  ``ninf``, which would let the compiler drop the non-finite checks;
* the components are inlined at one place only, the loop over the RK4
  stages in :func:`kernel` (numba's compile time grows with every inlined
  copy and every level of inlining): stage 0 of a step also writes the
  trace and band rows at t_k from the outputs it has just computed, and the
  outputs at the final time come from one more stage-0 pass, the ``last``
  one (no metrics, no integration), to which a robot that has stopped goes
  at once.

Each robot's arithmetic is its own, whatever the slicing or thread count,
so results are bit-identical across them.  Components must not allocate
arrays.
"""

import math
from typing import Any

import numpy as np

from wmrtrack.engine.channels import (
    A_COEF,
    DIVERGED,
    GOAL_REACHED,
    LIMIT,
    NCH,
    OK,
    PARAM_SLOTS,
    REF_OFFSET,
    SINGULAR,
)
from wmrtrack.jit import intrinsic, njit
from wmrtrack.laws.path_follow import path_update
from wmrtrack.model.angles import wrap
from wmrtrack.model.kinematics import unicycle_rates, wheel_torques
from wmrtrack.model.plants import PLANT
from wmrtrack.reference.polyline import along_track, track_errors

# codegen replaces the components block as a unit: its imports stay as written
# isort: off
# --- components ---
from wmrtrack.laws.steering import _ailon as steer
from wmrtrack.laws.steering import no_sample as steer_sample
from wmrtrack.laws.velocity import _ismc as vel
from wmrtrack.model.plants import ideal_plant as plant
from wmrtrack.model.actuators import no_actuator as actuator
from wmrtrack.model.sensors import exact_sensor as sensor

PATHS = 1
KINEMATIC = 0
# --- end components ---
# isort: on

# No fast-math flags, ever (not even ``arcp``): every operation is the IEEE
# operation written, in the order written, without contraction, so that the
# runtime controller (``runtime.compiled``) and the C export
# (``wmrtrack.export``) get the kernel's bits (tests/test_determinism.py reads
# the kernel's LLVM IR for flags).  The components write out the reciprocals
# they divide by (``u1 * (1.0 / alpha)``), which the compiler may still hoist.

HALF_PI = 0.5 * math.pi
GOAL_PARAMS = 8  # laws.path_follow.PATH_FOLLOW's columns
GOAL_STATE = 3  # laws.path_follow.PATH_STATE's columns
PLANT_STREAM = int(PLANT.stream)  # the robot's random stream (its plant row's), for a sampled law's draws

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


# numba intrinsics of wmrtrack.engine.intrinsics, made when numba compiles (C: their c_form)
view_f: Any = intrinsic("wmrtrack.engine.intrinsics:view", "F")
view_c: Any = intrinsic("wmrtrack.engine.intrinsics:view", "C")


@njit(inline="always", cache=True, error_model="numpy")
def evaluate(
    ref,
    t,
    x,
    y,
    th,
    v,
    w,
    z1,
    z2,
    steer_table,
    vel_table,
    plant_table,
    actuator_table,
    sensor_table,
    i,
    H,
    j,
    control_now,
    hold_outputs,
    steer_held,
    Hs,
):
    """The closed loop at one state of robot ``i`` of the parameter tables:
    tracking errors, sensor, steering law (with ``steer_held``, a sampled
    law's commands held in ``Hs``: v_c, omega_c, v_c', omega_c'), then, with ``control_now``, the
    velocity law and the actuator (their outputs kept in row ``j`` of ``H``
    for the zero-order hold if ``hold_outputs``), else the outputs held in
    ``H``; and the plant's accelerations.  Returns the ``O_*`` fields."""
    e1 = x - ref[0]
    e2 = y - ref[1]
    e3 = wrap(th - ref[2])
    mx, my, mth, mv, mw = sensor(t, x, y, th, v, w, sensor_table, i)
    if PATHS == 1 and steer_held:
        code = 0
        vc = Hs[0]
        wc = Hs[1]
        vcd = Hs[2]
        wcd = Hs[3]
    else:
        code, vc, wc, vcd, wcd = steer(
            ref, mx, my, mth, mv, mw, mx - ref[0], my - ref[1], wrap(mth - ref[2]), steer_table, i
        )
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


@njit(inline="always", cache=True, error_model="numpy")
def cmd(state, command):
    """The robot's speed (v or omega): its state's, or on a kinematic plant
    (Eq 2 alone) the command it moves at."""
    return command if KINEMATIC == 1 else state


@njit(inline="always", cache=True, error_model="numpy")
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


stack_params: Any = intrinsic("wmrtrack.engine.intrinsics:stack", PARAM_SLOTS)  # a robot's parameter rows
stack_held: Any = intrinsic("wmrtrack.engine.intrinsics:stack", 6)  # the held controls
stack_steer: Any = intrinsic("wmrtrack.engine.intrinsics:stack", 4)  # a sampled steering law's command


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)  # pyright: ignore[reportCallIssue]  (_nrt: numba's own option)
def kernel(
    grid,
    dt,
    n_steps,
    hold,
    X0,
    steer_table,
    vel_table,
    plant_table,
    actuator_table,
    sensor_table,
    steer_state,
    paths,
    spans,
    scratch,
    trace_slot,
    trace_every,
    band_every,
    t_settle,
    settle_tol,
    X,
    final,
    trace,
    band,
    metrics,
    status,
    fail_t,
    fail_q,
):
    """One slice of a batch (:func:`wmrtrack.engine.run.run_batch`), robot by robot.

    For each robot its parameter rows are copied to a block on the stack
    and its whole step loop runs with the state, the RK4 sums, the held
    controls, the metric accumulators and the status in local variables.
    Step k runs the four RK4 stages (the only place the components are
    inlined); stage 0 also writes the trace and band rows at t_k.  After
    the last step, or as soon as the robot stops, one more stage-0 pass at
    t_final, the ``last`` pass, only evaluates the components at the state
    and writes the ``final`` row: no metric is accumulated and nothing is
    integrated.  Trace rows a stopped robot did not reach are NaN.

    A sampled steering law (``spans[i, 2]`` = m > 0 steps per sample) is
    evaluated (``steer_sample``) once every m steps, before the step's
    stages, on the sensor's reading at t_k, its path (``spans[i, 0]``:
    the offset in ``paths`` of its ``spans[i, 1]`` vertices, x, y, yaw
    each, vertex after vertex) and its state row (a copy of
    ``steer_state[i]``, advanced at samples only; ``scratch``, the slice's
    working memory, and the robot's random stream); its commands are held
    in between.  The first sample that reports the goal reached
    (:data:`~wmrtrack.laws.steering.GOAL_REACHED`) is ``t_goal``.  A
    continuous law on a path (``spans[i, 3]`` = m > 0) has the goal checker
    look every m steps (its parameters and state in the state row,
    :data:`GOAL_PARAMS` then :data:`GOAL_STATE` columns); from its
    ``t_goal`` on the command is (0, 0), held.

    On a kinematic plant (``KINEMATIC``, Eq 2 alone) every stage moves the
    robot at that stage's command (v_c, omega_c); its (v, omega) state is
    the command of the step before (what its odometry reads), the rows show
    the command it moves at, and the torque metrics are NaN.
    """
    N = X0.shape[0]
    n_trace_rows = trace.shape[1]
    n_band_rows = band.shape[1]
    h6 = dt / 6.0
    m1 = steer_table.shape[1]
    m2 = vel_table.shape[1]
    m3 = plant_table.shape[1]
    m4 = actuator_table.shape[1]
    m5 = sensor_table.shape[1]
    # each table's row on the stack, as the (1, m) table the components read (robot 0 of it)
    P1 = stack_params()
    P2 = stack_params()
    P3 = stack_params()
    P4 = stack_params()
    P5 = stack_params()
    steer_block = view_f(P1, 0, 1, m1)
    vel_block = view_f(P2, 0, 1, m2)
    plant_block = view_f(P3, 0, 1, m3)
    actuator_block = view_f(P4, 0, 1, m4)
    sensor_block = view_f(P5, 0, 1, m5)
    Hf = stack_held()
    H = view_f(Hf, 0, 1, 6)
    ms = steer_state.shape[1]
    PS = stack_params()
    S = view_f(PS, 0, 1, ms)
    Hs = stack_steer()
    sample_last = hold > 0 and n_steps % hold == 0  # the controller samples at t_final
    for i in range(N):
        for c in range(m1):
            P1[c] = steer_table[i, c]
        for c in range(m2):
            P2[c] = vel_table[i, c]
        for c in range(m3):
            P3[c] = plant_table[i, c]
        for c in range(m4):
            P4[c] = actuator_table[i, c]
        for c in range(m5):
            P5[c] = sensor_table[i, c]
        for q in range(6):
            Hf[q] = 0.0
        for c in range(ms):
            PS[c] = steer_state[i, c]
        for q in range(4):
            Hs[q] = 0.0
        n_path = spans[i, 1]
        path = view_c(paths, spans[i, 0], n_path, 3)
        steer_every = spans[i, 2]
        steer_held = steer_every > 0
        to_steer = 0
        goal_every = spans[i, 3]  # a continuous law's goal checker: its columns in the state row
        goal_params = view_f(PS, 0, 1, GOAL_PARAMS)
        goal_state = view_f(PS, GOAL_PARAMS, 1, GOAL_STATE)
        to_goal = 0
        t_goal = -1.0  # no goal yet
        seg = 0  # the path's nearest segment, for the path metrics
        ct_sq = ct_max = he_sq = lag_sq = n_path_samples = 0.0
        g_pos = g_e3 = g_ve = g_we = 0.0
        slot = trace_slot[i]
        # state, rates of the previous stage, RK4 sum k1 + 2 k2 + 2 k3
        sx, sy, sth, sv, sw, sz1, sz2 = X0[i, 0], X0[i, 1], X0[i, 2], X0[i, 3], X0[i, 4], X0[i, 5], X0[i, 6]
        kx = ky = kth = kv = kw = kz1 = kz2 = 0.0
        cv = cw = 0.0
        ax = ay = ath = av = aw = az1 = az2 = 0.0
        # metric accumulators (channels.METRICS), torques of the previous step
        ise = iae = itae = sq_after = max_after = peak_l = peak_r = effort = tv = settling = n_after = 0.0
        gap = HALF_PI  # smallest distance of the heading from +-pi/2, where Eq 7 divides by cos = 0
        prev_l = prev_r = 0.0
        stat = status[i]
        ft = np.nan
        fq = -1
        next_row = 0  # trace rows written
        # steps to the next controller sample, trace row and band row (counters, not k % m)
        to_sample = to_trace = to_band = 0
        band_row = 0
        running = True
        for k in range(n_steps + 1):
            last = k == n_steps or not running
            if last:  # the last pass records the state at step n_steps
                k = n_steps  # noqa: PLW2901
            t0 = k * dt
            after = t0 >= t_settle and (PATHS == 0 or t_goal < 0.0 or t0 <= t_goal)  # windows end at a goal
            sample = hold > 0 and (sample_last if last else to_sample == 0)
            rec_trace = not last and slot >= 0 and to_trace == 0
            rec_band = not last and n_band_rows > 0 and to_band == 0
            if PATHS == 1 and steer_held and not last and to_steer == 0 and stat == OK:
                # the sampled steering law's period: its sample at t_k, held until the next
                mx, my, mth, mv, mw = sensor(t0, sx, sy, sth, sv, sw, sensor_block, 0)
                scode, svc, swc = steer_sample(
                    path,
                    n_path,
                    mx,
                    my,
                    mth,
                    mv,
                    mw,
                    steer_block,
                    0,
                    S,
                    0,
                    scratch,
                    plant_block[0, PLANT_STREAM],
                )
                Hs[0] = svc
                Hs[1] = swc
                if scode == GOAL_REACHED:
                    if t_goal < 0.0:  # the first sample at the goal
                        t_goal = t0
                elif scode != 0:
                    stat = SINGULAR
                    ft = t0
                    fq = -1
            if PATHS == 1 and goal_every > 0 and not last and to_goal == 0 and stat == OK and t_goal < 0.0:
                # a continuous law on a path: the goal checker, then (0, 0) held from the goal on
                mx, my, mth, mv, mw = sensor(t0, sx, sy, sth, sv, sw, sensor_block, 0)
                _k, _e, _length, _xy, reached = path_update(
                    path, n_path, mx, my, mth, goal_params, 0, goal_state, 0
                )
                if reached:
                    t_goal = t0
                    steer_held = True
            for st in range(1 if last else 4):
                # RK4 stage st of step k
                ref = grid[2 * k + REF_OFFSET[st]]
                control_now = hold == 0 or (sample and st == 0)
                hold_outputs = sample and st == 0 and not last
                a = A_COEF[st] * dt
                ts = t0 + a
                if st == 0:
                    x, y, th, v, w, z1, z2 = sx, sy, sth, sv, sw, sz1, sz2
                else:
                    x = sx + a * kx
                    y = sy + a * ky
                    th = sth + a * kth
                    v = sv + a * kv
                    w = sw + a * kw
                    z1 = sz1 + a * kz1
                    z2 = sz2 + a * kz2
                o = evaluate(
                    ref,
                    ts,
                    x,
                    y,
                    th,
                    v,
                    w,
                    z1,
                    z2,
                    steer_block,
                    vel_block,
                    plant_block,
                    actuator_block,
                    sensor_block,
                    0,
                    H,
                    0,
                    control_now,
                    hold_outputs,
                    steer_held,
                    Hs,
                )
                ok = stat == OK
                if ok and o[O_CODE] != 0:
                    stat = SINGULAR
                    ft = ts
                    fq = -1
                    ok = False
                if last:
                    # the final row (the state is that of t_final, or the last good one)
                    write(final[i], ts, x, y, th, cmd(v, o[O_VC]), cmd(w, o[O_WC]), z1, z2, ref, o)
                    continue
                if ok and st == 0:
                    if rec_trace:
                        # the trace row at t_k (the state is still that of t_k)
                        write(
                            trace[slot, next_row],
                            ts,
                            x,
                            y,
                            th,
                            cmd(v, o[O_VC]),
                            cmd(w, o[O_WC]),
                            z1,
                            z2,
                            ref,
                            o,
                        )
                        next_row += 1
                    if rec_band:
                        band[i, band_row, 0] = math.sqrt(o[O_E1] * o[O_E1] + o[O_E2] * o[O_E2])
                        band[i, band_row, 1] = cmd(v, o[O_VC]) - o[O_VC]
                        band[i, band_row, 2] = cmd(w, o[O_WC]) - o[O_WC]
                # this stage's rates (Eq 2 at the commands on a kinematic plant)
                kx, ky, kth = unicycle_rates(th, cmd(v, o[O_VC]), cmd(w, o[O_WC]))
                kv = o[O_VDOT]
                kw = o[O_WDOT]
                kz1 = o[O_DZ1]
                kz2 = o[O_DZ2]
                if st == 0:
                    ax, ay, ath, av, aw, az1, az2 = kx, ky, kth, kv, kw, kz1, kz2
                    cv = o[O_VC]  # the step's command: a kinematic robot's speed from t_k on
                    cw = o[O_WC]
                    if ok:
                        # metrics, accumulated at the sample times t_k
                        # (sums of samples here, times dt at the end)
                        pp = o[O_E1] * o[O_E1] + o[O_E2] * o[O_E2]
                        p = math.sqrt(pp)
                        tl, tr = wheel_torques(o[O_U1], o[O_U2])
                        ise += pp
                        iae += p
                        itae += t0 * p
                        if after:
                            sq_after += pp
                            max_after = max(max_after, p)
                            n_after += 1.0
                        peak_l = max(peak_l, abs(tl))
                        peak_r = max(peak_r, abs(tr))
                        effort += tl * tl + tr * tr
                        if k > 0:
                            tv += abs(tl - prev_l) + abs(tr - prev_r)
                        prev_l = tl
                        prev_r = tr
                        if p > settle_tol and (PATHS == 0 or t_goal < 0.0 or t0 <= t_goal):
                            settling = t0
                        # |wrap(th)| is |th| while |th| <= pi (no division in the common case)
                        heading = abs(th) if abs(th) <= math.pi else abs(wrap(th))
                        gap = min(gap, abs(heading - HALF_PI))
                        if PATHS == 1 and n_path > 1:  # the nearest segment followed from t = 0
                            seg, ct, he = track_errors(path, n_path, seg, x, y, th)
                            if after and (t_goal < 0.0 or t0 <= t_goal):  # the path window ends at t_goal
                                ct_sq += ct * ct
                                ct_max = max(ct_max, ct)
                                he_sq += he * he
                                lag = along_track(path, seg, -o[O_E1], -o[O_E2])  # reference ahead: > 0
                                lag_sq += lag * lag
                                n_path_samples += 1.0
                            if t0 == t_goal:  # the errors at the goal: the steady state of a path run
                                g_pos = p
                                g_e3 = abs(o[O_E3])
                                g_ve = abs(cmd(v, o[O_VC]) - o[O_VC])
                                g_we = abs(cmd(w, o[O_WC]) - o[O_WC])
                elif st < 3:
                    ax += 2.0 * kx
                    ay += 2.0 * ky
                    ath += 2.0 * kth
                    av += 2.0 * kv
                    aw += 2.0 * kw
                    az1 += 2.0 * kz1
                    az2 += 2.0 * kz2
                else:
                    # the new state, unless one of its entries is non-finite or
                    # beyond LIMIT (the first such entry is reported)
                    nx = sx + h6 * (ax + kx)
                    ny = sy + h6 * (ay + ky)
                    nth = sth + h6 * (ath + kth)
                    nv = sv + h6 * (av + kv)
                    nw = sw + h6 * (aw + kw)
                    nz1 = sz1 + h6 * (az1 + kz1)
                    nz2 = sz2 + h6 * (az2 + kz2)
                    if ok:
                        if (
                            abs(nx) <= LIMIT
                            and abs(ny) <= LIMIT
                            and abs(nth) <= LIMIT
                            and abs(nv) <= LIMIT
                            and abs(nw) <= LIMIT
                            and abs(nz1) <= LIMIT
                            and abs(nz2) <= LIMIT
                        ):
                            sx, sy, sth, sv, sw, sz1, sz2 = nx, ny, nth, nv, nw, nz1, nz2
                            if KINEMATIC == 1:  # its (v, omega) are the command it moved at
                                sv = cv
                                sw = cw
                        else:
                            stat = DIVERGED
                            ft = t0 + dt
                            fq = (
                                0
                                if not abs(nx) <= LIMIT
                                else 1
                                if not abs(ny) <= LIMIT
                                else 2
                                if not abs(nth) <= LIMIT
                                else 3
                                if not abs(nv) <= LIMIT
                                else 4
                                if not abs(nw) <= LIMIT
                                else 5
                                if not abs(nz1) <= LIMIT
                                else 6
                            )
            running = stat == OK
            if last:
                break
            to_sample = hold - 1 if to_sample == 0 else to_sample - 1
            to_steer = steer_every - 1 if to_steer == 0 else to_steer - 1
            to_goal = goal_every - 1 if to_goal == 0 else to_goal - 1
            to_trace = trace_every - 1 if to_trace == 0 else to_trace - 1
            if to_band == 0:
                band_row += 1
                to_band = band_every - 1
            else:
                to_band -= 1
        # outputs at the final time (or at the last good state); the final row is written above
        metrics[i, 0] = ise * dt
        metrics[i, 1] = iae * dt
        metrics[i, 2] = itae * dt
        metrics[i, 3] = sq_after * dt
        metrics[i, 4] = max_after
        metrics[i, 5] = peak_l
        metrics[i, 6] = peak_r
        metrics[i, 7] = effort * dt
        metrics[i, 8] = tv
        metrics[i, 9] = settling
        metrics[i, 10] = n_after
        metrics[i, 11] = gap
        metrics[i, 12] = t_goal
        metrics[i, 13] = ct_sq
        metrics[i, 14] = ct_max
        metrics[i, 15] = he_sq
        metrics[i, 16] = n_path_samples
        metrics[i, 17] = np.nan if steer_every > 0 else lag_sq  # a path follower has no timed point
        metrics[i, 18] = g_pos
        metrics[i, 19] = g_e3
        metrics[i, 20] = g_ve
        metrics[i, 21] = g_we
        if KINEMATIC == 1:  # no torque on Eq 2 alone: its metrics are undefined, never 0
            for q in range(5, 9):
                metrics[i, q] = np.nan
        status[i] = stat
        if stat != OK:
            fail_t[i] = ft
            fail_q[i] = fq
        X[i, 0] = sx
        X[i, 1] = sy
        X[i, 2] = sth
        X[i, 3] = sv
        X[i, 4] = sw
        X[i, 5] = sz1
        X[i, 6] = sz2
        if slot >= 0:
            for r in range(next_row, n_trace_rows - 1):
                for q in range(NCH):
                    trace[slot, r, q] = np.nan
            for q in range(NCH):
                trace[slot, n_trace_rows - 1, q] = final[i, q]
        if n_band_rows > 0:
            band[i, n_band_rows - 1, 0] = math.sqrt(final[i, 11] ** 2 + final[i, 12] ** 2)
            band[i, n_band_rows - 1, 1] = final[i, 18]
            band[i, n_band_rows - 1, 2] = final[i, 19]
