"""The paper's uncertain closed loop as one hand-fused numba loop, independently
of wmrtrack's code: the peer of the batch engine in ``bench_montecarlo.py``.

The same equations as :func:`peer_loop.closed_loop` (reference y_d =
sin(0.5 x_d) + 0.5 x_d + 1, x_d = t; Eq 7 steering with v_c' (NOTES item 4);
ISMC Eq 17 with sat (Eq 18); plant Eq 3 without friction), written for
speed and nothing else: the reference tabulated once on the RK4 stage grid
(t = k dt / 2) with cos and sin of its heading, the gains as constants,
each robot's state in local variables and its whole step loop innermost
(scalar RK4, controller at every stage), no metrics, no recording, no
failure checks.  Robots are split in contiguous slices run on threads (the
loop releases the GIL).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from peer_loop import CONTROLLER

C = CONTROLLER
GAMMA, A, B = C["gamma"], C["a"], C["b"]
C1, C2, K1, K2 = C["c1"], C["c2"], C["k1"], C["k2"]
EPS1, EPS2 = C["eps1"], C["eps2"]
ALPHA = 1.0 / (C["mass"] * C["r"])
BETA = C["half_axle"] / (C["inertia"] * C["r"])
R, HALF_AXLE = C["r"], C["half_axle"]
TWO_PI = 2.0 * math.pi


def reference_grid(n_steps: int, dt: float) -> np.ndarray:
    """(2 n_steps + 1, 9): x_d, y_d, theta_d, v_d, omega_d, v_d', omega_d',
    cos(theta_d), sin(theta_d) at t = k dt / 2 (Eq 4-5, exact derivatives)."""
    t = np.arange(2 * n_steps + 1) * (0.5 * dt)
    sh, ch = np.sin(0.5 * t), np.cos(0.5 * t)
    y1, y2, y3 = 0.5 * ch + 0.5, -0.25 * sh, -0.125 * ch
    sq = 1.0 + y1 * y1
    vd = np.sqrt(sq)
    g = np.empty((t.size, 9))
    g[:, 0] = t
    g[:, 1] = sh + 0.5 * t + 1.0
    g[:, 2] = np.arctan2(y1, 1.0)
    g[:, 3] = vd
    g[:, 4] = y2 / sq
    g[:, 5] = y1 * y2 / vd
    g[:, 6] = y3 / sq - 2.0 * y2 * (y1 * y2) / (sq * sq)
    g[:, 7] = 1.0 / vd
    g[:, 8] = y1 / vd
    return g


@njit(inline="always", fastmath={"arcp"})
def _rates(g, x, y, th, v, w, z1, z2, inv_m, inv_i):
    e1 = x - g[0]
    e2 = y - g[1]
    e3 = th - g[2]
    e3 = e3 - TWO_PI * math.floor((e3 + math.pi) * (1.0 / TWO_PI))
    vd, wd, cd, sd = g[3], g[4], g[7], g[8]
    cs = math.cos(th)
    sn = math.sin(th)
    num = vd * cd - GAMMA * e1
    rc = 1.0 / cs
    vc = num * rc
    wc = wd - A * e2 - B * e3
    e1_dot = v * cs - vd * cd
    e2_dot = v * sn - vd * sd
    vc_dot = ((g[5] * cd - vd * sd * wd - GAMMA * e1_dot) * cs + num * sn * w) * (rc * rc)
    wc_dot = g[6] - A * e2_dot - B * (w - wd)
    ve = v - vc
    we = w - wc
    sat1 = min(1.0, max(-1.0, (ve + C1 * z1) * (1.0 / EPS1)))
    sat2 = min(1.0, max(-1.0, (we + C2 * z2) * (1.0 / EPS2)))
    u1 = (vc_dot - C1 * ve - K1 * sat1) * (1.0 / ALPHA)
    u2 = (wc_dot - C2 * we - K2 * sat2) * (1.0 / BETA)
    return v * cs, v * sn, w, u1 * (1.0 / R) * inv_m, HALF_AXLE * u2 * (1.0 / R) * inv_i, ve, we


@njit(nogil=True, fastmath={"arcp"})
def fused(grid, dt, n_steps, X0, plant_mass, plant_inertia, X):
    """RK4 of robots ``X0`` (N, 7) with plant masses and inertias (N,) over
    ``n_steps`` steps of ``dt``; the final states into ``X``."""
    h = 0.5 * dt
    h6 = dt / 6.0
    for i in range(X0.shape[0]):
        inv_m = 1.0 / plant_mass[i]
        inv_i = 1.0 / plant_inertia[i]
        x, y, th, v, w, z1, z2 = X0[i, 0], X0[i, 1], X0[i, 2], X0[i, 3], X0[i, 4], X0[i, 5], X0[i, 6]
        for k in range(n_steps):
            g0 = grid[2 * k]
            g1 = grid[2 * k + 1]
            g2 = grid[2 * k + 2]
            a0, a1, a2, a3, a4, a5, a6 = _rates(g0, x, y, th, v, w, z1, z2, inv_m, inv_i)
            b0, b1, b2, b3, b4, b5, b6 = _rates(g1, x + h * a0, y + h * a1, th + h * a2, v + h * a3,
                                                w + h * a4, z1 + h * a5, z2 + h * a6, inv_m, inv_i)
            c0, c1, c2, c3, c4, c5, c6 = _rates(g1, x + h * b0, y + h * b1, th + h * b2, v + h * b3,
                                                w + h * b4, z1 + h * b5, z2 + h * b6, inv_m, inv_i)
            d0, d1, d2, d3, d4, d5, d6 = _rates(g2, x + dt * c0, y + dt * c1, th + dt * c2, v + dt * c3,
                                                w + dt * c4, z1 + dt * c5, z2 + dt * c6, inv_m, inv_i)
            x += h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
            y += h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
            th += h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
            v += h6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
            w += h6 * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
            z1 += h6 * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
            z2 += h6 * (a6 + 2.0 * b6 + 2.0 * c6 + d6)
        X[i, 0], X[i, 1], X[i, 2], X[i, 3], X[i, 4], X[i, 5], X[i, 6] = x, y, th, v, w, z1, z2


def run_fused(grid, dt, n_steps, X0, plant_mass, plant_inertia, threads=2):
    """:func:`fused` on ``threads`` contiguous slices of the robots; the final states."""
    X0 = np.ascontiguousarray(X0, dtype=np.float64)
    X = np.empty_like(X0)
    bounds = np.linspace(0, X0.shape[0], threads + 1).round().astype(int)

    def part(ab):
        a, b = ab
        fused(grid, dt, n_steps, X0[a:b], plant_mass[a:b], plant_inertia[a:b], X[a:b])

    with ThreadPoolExecutor(threads) as pool:
        list(pool.map(part, zip(bounds[:-1], bounds[1:])))
    return X
