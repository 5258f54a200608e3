"""The paper's closed loop written once in plain NumPy / Python, independently
of wmrtrack's code: the peers of the benchmarks integrate it.

Reference y_d = sin(0.5 x_d) + 0.5 x_d + 1, x_d = t (Eq 4-5, exact
derivatives); Eq 7 steering with v_c' (NOTES item 4); ISMC Eq 17 with sat
(Eq 18); plant Eq 3 without friction.
"""

from __future__ import annotations

import math

import numpy as np

CONTROLLER = dict(gamma=1.0, a=2.0, b=6.0, c1=0.5, c2=1.0, k1=1.949, k2=2.848, eps1=0.1, eps2=0.5,
                  mass=9.0, inertia=5.0, r=1.0, half_axle=0.5)
"""Gains and the controller's model (the paper's uncertain case)."""


class Scalar:
    """The functions :func:`closed_loop` needs, for plain floats."""

    cos, sin, sqrt, arctan2, floor = math.cos, math.sin, math.sqrt, math.atan2, math.floor
    minimum, maximum = min, max


def closed_loop(t, X, plant_mass, plant_inertia, xp=np, c=CONTROLLER):
    """X' for states X = (x, y, theta, v, omega, z1, z2) (rows; any trailing shape).

    Reference y_d = sin(0.5 x_d) + 0.5 x_d + 1, x_d = t (Eq 4-5, exact
    derivatives); Eq 7 steering with v_c' (NOTES item 4) and omega_c' =
    omega_d' - a e2' - b e3'; ISMC Eq 17 with sat (Eq 18) designed with the
    controller's M, I; plant Eq 3 without friction with the robot's own M, I.
    """
    x, y, th, v, w, z1, z2 = X
    sh, ch = math.sin(0.5 * t), math.cos(0.5 * t)
    xd, yd = t, sh + 0.5 * t + 1.0
    y1, y2, y3 = 0.5 * ch + 0.5, -0.25 * sh, -0.125 * ch
    sq = 1.0 + y1 * y1
    vd = math.sqrt(sq)
    thd = math.atan2(y1, 1.0)
    wd = y2 / sq
    vd_dot = y1 * y2 / vd
    wd_dot = y3 / sq - 2.0 * y2 * (y1 * y2) / (sq * sq)
    cd, sd = 1.0 / vd, y1 / vd
    e1, e2 = x - xd, y - yd
    e3 = th - thd
    e3 = e3 - 2.0 * math.pi * xp.floor((e3 + math.pi) / (2.0 * math.pi))
    cs, sn = xp.cos(th), xp.sin(th)
    num = vd * cd - c["gamma"] * e1
    vc = num / cs
    wc = wd - c["a"] * e2 - c["b"] * e3
    e1_dot = v * cs - vd * cd
    e2_dot = v * sn - vd * sd
    vc_dot = ((vd_dot * cd - vd * sd * wd - c["gamma"] * e1_dot) * cs + num * sn * w) / (cs * cs)
    wc_dot = wd_dot - c["a"] * e2_dot - c["b"] * (w - wd)
    ve, we = v - vc, w - wc
    sat1 = xp.minimum(1.0, xp.maximum(-1.0, (ve + c["c1"] * z1) / c["eps1"]))
    sat2 = xp.minimum(1.0, xp.maximum(-1.0, (we + c["c2"] * z2) / c["eps2"]))
    alpha = 1.0 / (c["mass"] * c["r"])
    beta = c["half_axle"] / (c["inertia"] * c["r"])
    u1 = (vc_dot - c["c1"] * ve - c["k1"] * sat1) / alpha
    u2 = (wc_dot - c["c2"] * we - c["k2"] * sat2) / beta
    vdot = u1 / (plant_mass * c["r"])
    wdot = c["half_axle"] * u2 / (plant_inertia * c["r"])
    return [v * cs, v * sn, w, vdot, wdot, ve, we]
