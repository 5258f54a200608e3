"""The RK4 kernel of :mod:`wmrtrack.sim`, written once for every combination.

This file is a template: :func:`wmrtrack.sim.kernel_for` copies it with the
five component imports below replaced, so that each combination of steering
law, velocity law, plant, actuator and sensor is a real module that numba compiles
once and caches on disk.  As it stands it is the paper's combination.

Layout and conventions are documented in :mod:`wmrtrack.sim`.
"""

import math

import numpy as np
from numba import njit

from wmrtrack._numeric import wrap
from wmrtrack.models import unicycle_rates, wheel_torques
from wmrtrack.sim import A_COEF, DIVERGED, LIMIT, NCH, NX, OK, REF_OFFSET, SINGULAR

# --- components ---
from wmrtrack.steering import _ailon as steer
from wmrtrack.velocity import _ismc as vel
from wmrtrack.plants import ideal_plant as plant
from wmrtrack.plants import no_actuator as actuator
from wmrtrack.plants import exact_sensor as sensor
# --- end components ---


@njit(inline="always", cache=True)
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

@njit(inline="always", cache=True)
def write(row, t, x, y, th, v, w, z1, z2, ref, o):
    tl, tr = wheel_torques(o[8], o[9])
    row[0] = t
    row[1] = x
    row[2] = y
    row[3] = th
    row[4] = v
    row[5] = w
    for q in range(5):
        row[6 + q] = ref[q]
    row[11] = o[1]
    row[12] = o[2]
    row[13] = o[3]
    row[14] = o[4]
    row[15] = o[5]
    row[16] = o[6]
    row[17] = o[7]
    row[18] = v - o[4]
    row[19] = w - o[5]
    row[20] = o[10]
    row[21] = o[11]
    row[22] = z1
    row[23] = z2
    row[24] = o[8]
    row[25] = o[9]
    row[26] = tl
    row[27] = tr

@njit(cache=True, nogil=True)
def kernel(grid, dt, n_steps, hold, X0, SP, VP, PP, AP, NP, chunk,
           trace_slot, trace_every, band_every, t_settle, settle_tol,
           X, final, trace, band, metrics, status, fail_t, fail_q):
    N = X0.shape[0]
    n_chunks = (N + chunk - 1) // chunk
    n_trace_rows = trace.shape[1]
    n_band_rows = band.shape[1]
    for c in range(n_chunks):
        lo = c * chunk
        hi = min(N, lo + chunk)
        n = hi - lo
        S = np.empty((n, NX))
        for j in range(n):
            for q in range(NX):
                S[j, q] = X0[lo + j, q]
        K = np.zeros((4, n, NX))
        H = np.zeros((n, 6))
        prev = np.zeros((n, 2))
        for k in range(n_steps):
            t0 = k * dt
            sample = hold > 0 and k % hold == 0
            for st in range(4):
                a = A_COEF[st] * dt
                ts = t0 + a
                ref = grid[2 * k + REF_OFFSET[st]]
                fresh = hold == 0 or (sample and st == 0)
                store = sample and st == 0
                for j in range(n):
                    i = lo + j
                    if status[i] != OK:
                        continue
                    if st == 0:
                        x = S[j, 0]
                        y = S[j, 1]
                        th = S[j, 2]
                        v = S[j, 3]
                        w = S[j, 4]
                        z1 = S[j, 5]
                        z2 = S[j, 6]
                    else:
                        x = S[j, 0] + a * K[st - 1, j, 0]
                        y = S[j, 1] + a * K[st - 1, j, 1]
                        th = S[j, 2] + a * K[st - 1, j, 2]
                        v = S[j, 3] + a * K[st - 1, j, 3]
                        w = S[j, 4] + a * K[st - 1, j, 4]
                        z1 = S[j, 5] + a * K[st - 1, j, 5]
                        z2 = S[j, 6] + a * K[st - 1, j, 6]
                    o = evaluate(ref, ts, x, y, th, v, w, z1, z2, SP, VP, PP, AP, NP, i, H, j, fresh, store)
                    if o[0] != 0:
                        status[i] = SINGULAR
                        fail_t[i] = ts
                        fail_q[i] = -1
                        continue
                    xd, yd, thd = unicycle_rates(th, v, w)
                    K[st, j, 0] = xd
                    K[st, j, 1] = yd
                    K[st, j, 2] = thd
                    K[st, j, 3] = o[14]
                    K[st, j, 4] = o[15]
                    K[st, j, 5] = o[12]
                    K[st, j, 6] = o[13]
                    if st == 0:
                        # metrics, accumulated at the sample times t_k
                        p = math.sqrt(o[1] * o[1] + o[2] * o[2])
                        tl, tr = wheel_torques(o[8], o[9])
                        m = metrics[i]
                        m[0] += p * p * dt
                        m[1] += p * dt
                        m[2] += t0 * p * dt
                        if t0 >= t_settle:
                            m[3] += p * p * dt
                            m[4] = max(m[4], p)
                            m[10] += 1.0
                        m[5] = max(m[5], abs(tl))
                        m[6] = max(m[6], abs(tr))
                        m[7] += (tl * tl + tr * tr) * dt
                        if k > 0:
                            m[8] += abs(tl - prev[j, 0]) + abs(tr - prev[j, 1])
                        prev[j, 0] = tl
                        prev[j, 1] = tr
                        if p > settle_tol:
                            m[9] = t0
                        slot = trace_slot[i]
                        if slot >= 0 and k % trace_every == 0:
                            write(trace[slot, k // trace_every], t0, x, y, th, v, w, z1, z2, ref, o)
                        if n_band_rows > 0 and k % band_every == 0:
                            r = k // band_every
                            band[i, r, 0] = p
                            band[i, r, 1] = v - o[4]
                            band[i, r, 2] = w - o[5]
            h6 = dt / 6.0
            for j in range(n):
                i = lo + j
                if status[i] != OK:
                    continue
                bad = -1
                for q in range(NX):
                    val = S[j, q] + h6 * (K[0, j, q] + 2.0 * K[1, j, q] + 2.0 * K[2, j, q] + K[3, j, q])
                    if not (abs(val) <= LIMIT):
                        bad = q
                        break
                if bad >= 0:
                    status[i] = DIVERGED
                    fail_t[i] = t0 + dt
                    fail_q[i] = bad
                    continue
                for q in range(NX):
                    S[j, q] += h6 * (K[0, j, q] + 2.0 * K[1, j, q] + 2.0 * K[2, j, q] + K[3, j, q])
        # outputs at the final time (or at the last good state)
        t_end = n_steps * dt
        ref = grid[2 * n_steps]
        fresh = hold == 0 or n_steps % hold == 0
        for j in range(n):
            i = lo + j
            for q in range(NX):
                X[i, q] = S[j, q]
            o = evaluate(ref, t_end, S[j, 0], S[j, 1], S[j, 2], S[j, 3], S[j, 4], S[j, 5], S[j, 6],
                         SP, VP, PP, AP, NP, i, H, j, fresh, False)
            write(final[i], t_end, S[j, 0], S[j, 1], S[j, 2], S[j, 3], S[j, 4], S[j, 5], S[j, 6], ref, o)
            if status[i] == OK and o[0] != 0:
                status[i] = SINGULAR
                fail_t[i] = t_end
                fail_q[i] = -1
            slot = trace_slot[i]
            if slot >= 0:
                for q in range(NCH):
                    trace[slot, n_trace_rows - 1, q] = final[i, q]
            if n_band_rows > 0:
                band[i, n_band_rows - 1, 0] = math.sqrt(final[i, 11] ** 2 + final[i, 12] ** 2)
                band[i, n_band_rows - 1, 1] = final[i, 18]
                band[i, n_band_rows - 1, 2] = final[i, 19]

