"""The engine's data layout: state, recorded channels, metric accumulators, statuses."""

from __future__ import annotations

STATE = ("x", "y", "theta", "v", "omega", "z1", "z2")
NX = len(STATE)
CHANNELS = (
    "t",
    "x",
    "y",
    "theta",
    "v",
    "omega",
    "x_d",
    "y_d",
    "theta_d",
    "v_d",
    "omega_d",
    "e1",
    "e2",
    "e3",
    "v_c",
    "omega_c",
    "v_c_dot",
    "omega_c_dot",
    "v_e",
    "omega_e",
    "s1",
    "s2",
    "z1",
    "z2",
    "u1",
    "u2",
    "tau_l",
    "tau_r",
)


NCH = len(CHANNELS)
METRICS = (
    "ise",  # integral of |p|^2 dt, p = (e1, e2) [m^2 s]
    "iae",  # integral of |p| dt [m s]
    "itae",  # integral of t |p| dt [m s^2]
    "sq_after",  # integral of |p|^2 dt for t >= t_settle [m^2 s]
    "max_after",  # max |p| for t >= t_settle [m]
    "peak_tau_l",  # max |tau_L| [N m]
    "peak_tau_r",  # max |tau_R| [N m]
    "effort",  # integral of tau_L^2 + tau_R^2 dt [N^2 m^2 s]
    "tv_tau",  # total variation of tau_L plus that of tau_R [N m]
    "settling_time",  # last sample time with |p| > settle_tol [s]
    "n_after",  # number of samples with t >= t_settle
    "heading_gap",  # smallest | |wrap(theta)| - pi/2 | over the samples (pi/2 if none) [rad]
    "t_goal",  # first look of the goal checker at which the goal holds (-1: never) [s]
    "ct_sq",  # sum over the path window's samples of the cross-track error^2 [m^2]
    "ct_max",  # max cross-track error over them [m]
    "he_sq",  # sum over them of the heading error to the path's direction^2 [rad^2]
    "n_path",  # samples in the path window: t_settle <= t_k <= t_goal (or t_final)
    "lag_sq",  # sum over them of the along-track lag^2 (NaN for a sampled law) [m^2]
    "goal_pos",  # at t_goal: |(e1, e2)| [m], |e3| [rad], |v - v_c| [m/s], |omega - omega_c| [rad/s]
    "goal_e3",
    "goal_v_e",
    "goal_omega_e",
)


NM = len(METRICS)
BAND = ("pos_err", "v_e", "omega_e")

OK, DIVERGED, SINGULAR = 0, 1, 2

GOAL_REACHED = 2
"""The code a sampled steering law's sample returns at its goal (its command
then (0, 0)); 0 is a command, 1 (``laws.steering.UNDEFINED``) undefined."""

LIMIT = 1e8
"""A state whose magnitude exceeds this is reported as diverged."""

A_COEF = (0.0, 0.5, 0.5, 1.0)
"""RK4 stage offsets, as fractions of dt."""

from wmrtrack.model.layout import PARAM_SLOTS as PARAM_SLOTS  # noqa: E402  (the kernel's bound)

REF_OFFSET = (0, 1, 1, 2)
"""Row of the stage grid, relative to 2k, that each RK4 stage reads."""
