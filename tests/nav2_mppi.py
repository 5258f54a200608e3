"""An independent restatement of Nav2's MPPIController (DiffDrive motion model,
the costmap-free critics of nav2_bringup's nav2_params.yaml), for the tests:
NumPy in float64 from navigation2 a3a97043ee93 (nav2_mppi_controller's
optimizer.cpp, motion_models.hpp, noise_generator.cpp, tools/utils.hpp and
critics/*.cpp), apart from wmrtrack's code (it imports none of it).  The
controller server around it (path handler, SimpleGoalChecker, odometry
thresholds) is the RPP restatement's, imported from tests/nav2_rpp.py.

Where Nav2 computes in float32 this computes in float64; where Nav2 draws its
noise from std::mt19937 this draws from numpy's ``default_rng(seed)`` (or
from ``noise``, a function returning the two (batch, time_steps) arrays of
standard normal draws, so that a test can feed it another generator's draws).
"""

from __future__ import annotations

import contextlib
import ctypes
import math

import numpy as np
from nav2_rpp import Nav2Restatement, drive, path_poses

DEFAULTS = {
    # optimizer (getParams), the yaml's batch_size
    "time_steps": 56,
    "model_dt": 0.05,  # [s]
    "batch_size": 2000,
    "vx_std": 0.2,  # [m/s]
    "wz_std": 0.4,  # [rad/s]
    "temperature": 0.3,
    "gamma": 0.015,
    "vx_max": 0.5,  # [m/s]
    "vx_min": -0.35,  # [m/s]
    "wz_max": 1.9,  # [rad/s]
    "ax_max": 3.0,  # [m/s^2]
    "ax_min": -3.0,  # [m/s^2]
    "az_max": 3.5,  # [rad/s^2]
    "period": 0.05,  # [s], 1 / controller_frequency
    "sgf_order": 2,
    # critics, the yaml's values
    "constraint_cost_weight": 4.0,
    "goal_cost_weight": 5.0,
    "goal_threshold_to_consider": 1.4,  # [m]
    "goal_angle_cost_weight": 3.0,
    "goal_angle_threshold_to_consider": 0.5,  # [m]
    "prefer_forward_cost_weight": 5.0,
    "prefer_forward_threshold_to_consider": 0.5,  # [m]
    "path_align_cost_weight": 14.0,
    "path_align_offset_from_furthest": 20,
    "path_align_trajectory_point_step": 4,
    "path_align_threshold_to_consider": 0.5,  # [m]
    "path_follow_cost_weight": 5.0,
    "path_follow_offset_from_furthest": 5,
    "path_follow_threshold_to_consider": 1.4,  # [m]
    "path_angle_cost_weight": 2.0,
    "path_angle_offset_from_furthest": 4,
    "path_angle_threshold_to_consider": 0.5,  # [m]
    "path_angle_max_angle_to_furthest": 1.0,  # [rad]
}

SG = {
    2: np.array([-21.0, 14.0, 39.0, 54.0, 59.0, 54.0, 39.0, 14.0, -21.0]) / 231.0,
    1: np.ones(9) / 9.0,
}
"""The 9-point Savitzky-Golay coefficients by sgf_order (quadratic, linear)."""


def normalize(a):
    """utils::normalize_angles, elementwise: a in [-pi, pi)."""
    r = np.fmod(np.asarray(a) + math.pi, 2.0 * math.pi)
    return np.where(r < 0.0, r + math.pi, r - math.pi)


def clamp_by_accel(last, cur, lo, hi):
    """utils::clampVelocityByAccel."""
    if last >= 0.0:
        return min(last + hi, max(cur, last + lo))
    return min(last - lo, max(cur, last - hi))


def savitzky_golay(seq, hist, order=2):
    """utils::savitskyGolayFilter on one axis: ``seq`` (time_steps,) filtered over
    all but its last point, with the 4 past values ``hist`` (oldest first)."""
    n = seq.shape[0] - 1
    if n < 20:
        return seq.copy()
    ext = np.concatenate([hist, seq, np.full(4, seq[n])])
    out = seq.copy()
    for idx in range(n):
        out[idx] = float(np.dot(ext[idx : idx + 9], SG[order]))
    return out


class MppiRestatement:
    """Nav2's controller server with MPPIController (DiffDrive, shift on since the
    period equals model_dt), one ``cycle`` per control period."""

    def __init__(self, path, seed=0, noise=None, **params):
        unknown = set(params) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"unknown MPPI parameters {sorted(unknown)}")
        self.p = {**DEFAULTS, **params}
        self.server = Nav2Restatement(path, dt=self.p["period"])
        self.rng = np.random.default_rng(seed)
        self.noise = noise
        t = self.p["time_steps"]
        self.u = np.zeros((2, t))  # control_sequence_ (vx, wz)
        self.hist = np.zeros((4, 2))  # control_history_, oldest first
        self.last = (0.0, 0.0)  # last_command_vel_
        self.info = {}

    # --- critics ---------------------------------------------------------------

    @staticmethod
    def furthest(path, xs, ys):
        """utils::findPathFurthestReachedPoint."""
        m = path.shape[0]
        pd = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(path[:, 0]), np.diff(path[:, 1])))])
        tl = np.hypot(np.diff(xs, axis=1), np.diff(ys, axis=1)).sum(axis=1)
        reach = np.minimum(np.searchsorted(pd, tl, side="left"), m - 1)
        d2 = (path[None, :, 0] - xs[:, -1:]) ** 2 + (path[None, :, 1] - ys[:, -1:]) ** 2
        d2[np.arange(m)[None, :] > reach[:, None]] = np.inf
        return int(np.argmin(d2, axis=1).max())

    def path_align(self, path, furthest, xs, ys):
        """PathAlignCritic (every path point valid, use_path_orientations false)."""
        p = self.p
        count = furthest
        if count < p["path_align_offset_from_furthest"]:
            return None
        pts = path[:count]
        pid = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(pts[:, 0]), np.diff(pts[:, 1])))])
        step = p["path_align_trajectory_point_step"]
        tx, ty = xs[:, ::step], ys[:, ::step]
        dist = np.cumsum(np.hypot(np.diff(tx, axis=1), np.diff(ty, axis=1)), axis=1)
        # findClosestPathPt from the previous point on: the nearest by arc length,
        # never behind the previous one (the running maximum of the unconstrained one)
        j = np.searchsorted(pid, dist, side="right")
        inside = j < count
        jc = np.minimum(j, count - 1)
        lower = (dist - pid[np.maximum(jc - 1, 0)]) < (pid[jc] - dist)
        pt = np.where(inside, np.where(lower, jc - 1, jc), count - 1)
        pt = np.maximum.accumulate(pt, axis=1)
        d = np.hypot(pts[pt, 0] - tx[:, 1:], pts[pt, 1] - ty[:, 1:])
        return p["path_align_cost_weight"] * d.mean(axis=1)

    def critics(self, x, y, th, path, length, vx, xs, ys, yaws):
        p = self.p
        dt = p["model_dt"]
        costs = np.zeros(vx.shape[0])
        on = {}
        # ConstraintCritic (DiffDrive)
        over = np.maximum(vx - p["vx_max"], 0.0) + np.maximum(p["vx_min"] - vx, 0.0)
        costs += (over * dt).sum(axis=1) * p["constraint_cost_weight"]
        gx, gy, gyaw = path[-1]
        if length <= p["goal_threshold_to_consider"]:  # GoalCritic
            costs += np.hypot(xs - gx, ys - gy).mean(axis=1) * p["goal_cost_weight"]
            on["goal"] = True
        if length <= p["goal_angle_threshold_to_consider"]:  # GoalAngleCritic
            costs += np.abs(normalize(gyaw - yaws)).mean(axis=1) * p["goal_angle_cost_weight"]
            on["goal_angle"] = True
        furthest = None
        if length >= p["path_align_threshold_to_consider"]:  # PathAlignCritic
            furthest = self.furthest(path, xs, ys)
            c = self.path_align(path, furthest, xs, ys)
            if c is not None:
                costs += c
                on["path_align"] = True
        if path.shape[0] >= 2 and length >= p["path_follow_threshold_to_consider"]:  # PathFollowCritic
            if furthest is None:
                furthest = self.furthest(path, xs, ys)
            k = min(furthest + p["path_follow_offset_from_furthest"], path.shape[0] - 1)
            costs += np.hypot(xs[:, -1] - path[k, 0], ys[:, -1] - path[k, 1]) * p["path_follow_cost_weight"]
            on["path_follow"] = True
        if length >= p["path_angle_threshold_to_consider"]:  # PathAngleCritic, forward preference
            if furthest is None:
                furthest = self.furthest(path, xs, ys)
            k = min(furthest + p["path_angle_offset_from_furthest"], path.shape[0] - 1)
            px, py = path[k, 0], path[k, 1]
            if abs(normalize(th - math.atan2(py - y, px - x))) >= p["path_angle_max_angle_to_furthest"]:
                to = np.arctan2(py - ys[:, -1], px - xs[:, -1])
                costs += np.abs(normalize(to - yaws[:, -1])) * p["path_angle_cost_weight"]
                on["path_angle"] = True
        if length >= p["prefer_forward_threshold_to_consider"]:  # PreferForwardCritic
            costs += (np.maximum(-vx, 0.0) * dt).sum(axis=1) * p["prefer_forward_cost_weight"]
            on["prefer_forward"] = True
        self.info = {"critics": on, "furthest": furthest}
        return costs

    # --- the optimizer ---------------------------------------------------------

    def optimize(self, pose, speed, local):
        """Optimizer::evalControl: the command (vx, wz) [m/s, rad/s]."""
        p = self.p
        x, y, th = pose
        batch, steps, dt, mdt = p["batch_size"], p["time_steps"], p["period"], p["model_dt"]
        # prepare: the speed predicted toward the last command, within one period's accelerations
        sv = min(max(self.last[0], speed[0] + dt * p["ax_min"]), speed[0] + dt * p["ax_max"])
        sw = min(max(self.last[1], speed[1] - dt * p["az_max"]), speed[1] + dt * p["az_max"])
        path = np.array(local, dtype=float)
        length = float(np.hypot(np.diff(path[:, 0]), np.diff(path[:, 1])).sum())
        # applyControlSequenceInterIterationConstraints (shifting): u[0] is now
        u = self.u
        u[0, 0], u[1, 0] = sv, sw
        # setNoisedControls
        zv, zw = (
            self.noise()
            if self.noise is not None
            else (
                self.rng.standard_normal((batch, steps)),
                self.rng.standard_normal((batch, steps)),
            )
        )
        nv, nw = zv * p["vx_std"], zw * p["wz_std"]
        cvx, cwz = u[0][None, :] + nv, u[1][None, :] + nw
        # DiffDrive predict: the rollout speeds, the first held at the current speed
        # (time-major copies, so that each step is a contiguous row)
        cv_t, cw_t = np.ascontiguousarray(cvx.T), np.ascontiguousarray(cwz.T)
        vx_t, wz_t = np.empty((steps, batch)), np.empty((steps, batch))
        vx_t[0], wz_t[0] = sv, sw
        up, dn, dw = mdt * p["ax_max"], mdt * p["ax_min"], mdt * p["az_max"]
        for i in range(1, steps):
            prev = vx_t[i - 1]
            pos = prev > 0.0
            lo = np.where(pos, prev + dn, prev - up)
            hi = np.where(pos, prev + up, prev - dn)
            vx_t[i] = np.minimum(np.maximum(cv_t[i - 1], lo), hi)
            wz_t[i] = np.minimum(np.maximum(cw_t[i - 1], wz_t[i - 1] - dw), wz_t[i - 1] + dw)
        vx, wz = vx_t.T, wz_t.T
        # integrateStateVelocities: Euler, each step heading at the previous yaw
        yaws = th + np.cumsum(wz * mdt, axis=1)
        c = np.concatenate([np.full((batch, 1), math.cos(th)), np.cos(yaws[:, :-1])], axis=1)
        s = np.concatenate([np.full((batch, 1), math.sin(th)), np.sin(yaws[:, :-1])], axis=1)
        xs = x + np.cumsum(vx * c * mdt, axis=1)
        ys = y + np.cumsum(vx * s * mdt, axis=1)
        costs = self.critics(x, y, th, path, length, vx, xs, ys, yaws)
        # updateControlSequence: the control cost, softmax, Savitzky-Golay, constraints
        costs = costs + p["gamma"] / p["vx_std"] ** 2 * (nv * u[0]).sum(axis=1)
        if p["wz_std"] > 0.0:
            costs = costs + p["gamma"] / p["wz_std"] ** 2 * (nw * u[1]).sum(axis=1)
        w = np.exp(-(costs - costs.min()) / p["temperature"])
        w /= w.sum()
        new = np.stack([cvx.T @ w, cwz.T @ w])
        self.info["costs"], self.info["raw"] = costs, new.copy()
        order = p["sgf_order"]
        new = np.stack(
            [savitzky_golay(new[0], self.hist[:, 0], order), savitzky_golay(new[1], self.hist[:, 1], order)]
        )
        self.hist = np.vstack([self.hist[1:], new[:, 1]])  # the filtered u[1], before the clamps
        lv, lw = sv, sw
        new[0, 0], new[1, 0] = sv, sw
        for i in range(steps):
            d = dt if i == 0 else mdt
            v = min(p["vx_max"], max(new[0, i], p["vx_min"]))
            new[0, i] = lv = clamp_by_accel(lv, v, d * p["ax_min"], d * p["ax_max"])
            om = min(p["wz_max"], max(new[1, i], -p["wz_max"]))
            new[1, i] = lw = clamp_by_accel(lw, om, -d * p["az_max"], d * p["az_max"])
        cmd = (float(new[0, 1]), float(new[1, 1]))
        self.last = cmd
        # shiftControlSequence
        self.u = np.concatenate([new[:, 1:], new[:, -1:]], axis=1)
        return cmd

    def cycle(self, pose, speed):
        """The controller server's cycle: the command (v, w), or None at the goal."""
        speed = tuple(a if abs(a) > 1e-4 else 0.0 for a in speed)
        local = self.server.local_plan(pose[0], pose[1])
        xy = self.server.xy_reached(pose[0], pose[1], local)
        if xy and abs(self.server.normalize(self.server.plan[-1][2] - pose[2])) <= 0.25:
            return None
        return self.optimize(pose, speed, local)


@contextlib.contextmanager
def heap_kept():
    """glibc's malloc keeping freed memory on the heap (mallopt M_MMAP_THRESHOLD
    and M_TRIM_THRESHOLD raised to 1 GiB), the defaults (128 KiB) back after:
    the restatement's 0.9 MB temporaries then cost no mmap and page faults
    each (a run 40 % faster).  Elsewhere than glibc, nothing changes."""
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        yield
        return
    big, default = 1 << 30, 128 * 1024
    m_mmap_threshold, m_trim_threshold = -3, -1
    libc.mallopt(m_mmap_threshold, big)
    libc.mallopt(m_trim_threshold, big)
    try:
        yield
    finally:
        libc.mallopt(m_mmap_threshold, default)
        libc.mallopt(m_trim_threshold, default)


def drive_mppi(points, seed=0, t_max=120.0, **params):
    """The restatement's closed loop on ``points``: an ideal unicycle (Euler) at
    20 Hz from the first vertex, heading along the first segment, at rest
    (``nav2_rpp.drive``).  Returns (t_goal, poses, commands)."""
    path = path_poses(points)
    nav2 = MppiRestatement(path, seed=seed, **params)
    cmds = []

    def step(x, y, th, v, w):
        cmd = nav2.cycle((x, y, th), (v, w))
        if cmd is None:
            return None
        cmds.append(cmd)
        return (0, *cmd)

    with heap_kept():
        t_goal, poses, _ = drive(step, path, t_max=t_max)
    return t_goal, poses, np.array(cmds)


def after(poses, t0=5.0, dt=0.05):
    """The poses at the control instants from ``t0`` [s] on."""
    return poses[round(t0 / dt) :]
