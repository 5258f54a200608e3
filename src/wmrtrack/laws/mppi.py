"""MPPI: Nav2's MPPIController with the DiffDrive motion model and the
costmap-free critics of nav2_bringup's nav2_params.yaml (navigation2 commit
a3a97043ee93), compiled, allocating nothing.

One control cycle, :func:`mppi_sample`, is what Nav2's controller server and
the controller do at each period (20 Hz; the period equals ``model_dt``, so
the sequence shifts):

1. odometry thresholded and the path handler and goal checker
   (:func:`~wmrtrack.laws.path_follow.path_update`, as for RPP); once the
   goal is reached the command is (0, 0);
2. the initial speed: the last command, within one period's accelerations
   (``ax_min``, ``ax_max``, ``az_max``) of the measured speed; it becomes u[0]
   of the control sequence u (2 x ``time_steps``), which holds "now";
3. the noise: ``batch_size`` x ``time_steps`` normal draws per axis, times
   ``vx_std`` / ``wz_std``, new each cycle (``regenerate_noises``; else the
   draws of cycle 0 every cycle), counter-based (:func:`noise`);
4. the rollouts: the noised controls u + eps clamped by the accelerations
   over ``model_dt`` from the previous rollout speed, the first step held at
   the initial speed; yaw by Euler, each position step along the previous
   step's yaw;
5. the critics, each on the local plan's length ``L``: Constraint (speed
   outside [``vx_min``, ``vx_max``]), Goal and GoalAngle (L <= their
   ``threshold_to_consider``; toward the local plan's last vertex), PathAlign
   (L >= its threshold, and the furthest vertex reached by any rollout at
   least ``path_align_offset_from_furthest`` vertices ahead: each strided
   rollout point against the vertex at the same arc length), PathFollow (the
   rollout's end against the vertex ``path_follow_offset_from_furthest``
   past the furthest), PathAngle (forward preference: when the robot's
   bearing to the vertex ``path_angle_offset_from_furthest`` past the
   furthest exceeds ``path_angle_max_angle_to_furthest``), PreferForward
   (reverse speed);
6. the control cost gamma / std^2 sum_t eps_t u_t per axis, the softmax
   exp(-(c - min c) / ``temperature``) normalised, the weighted mean of the
   noised controls;
7. the 9-point Savitzky-Golay filter (``sgf_order`` 2 quadratic, 1 a moving
   average) over all but the last step with the 4 past filtered u[1] as its
   history (updated before the clamps);
8. the clamps: speed limits, then accelerations step by step from the
   initial speed; the command is u[1]; the sequence shifts by one step.

Parameters are one row of :data:`MPPI` (:func:`params_row`, Nav2's names;
critic parameters flat, ``path_align_cost_weight``), state one row of
:data:`MPPI_STATE` followed by the sequence (:func:`state_row`), scratch
memory one float64 array (:func:`scratch`, layout :func:`scratch_layout`).

The passes over the batch: (a) the noise; (b) per sample, the rollout, the
critics that need no furthest vertex, and that sample's furthest vertex,
its end pose and its strided points stored; (c) with the furthest vertex
(the maximum of (b)'s), PathAlign, PathFollow and PathAngle per sample from
what (b) stored; (d) the softmax and the update.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from wmrtrack.compile import pmath
from wmrtrack.jit import njit
from wmrtrack.laws.path_follow import (
    PATH_FOLLOW,
    PATH_FOLLOW_DEFAULTS,
    PATH_STATE,
    initial_state,
    path_update,
    thresholded,
)
from wmrtrack.model.angles import wrap
from wmrtrack.model.layout import layout, names, row
from wmrtrack.model.random import hash64, splitmix64

__all__ = [
    "CHANNELS",
    "DEFAULTS",
    "GOAL",
    "MODES",
    "MPPI",
    "MPPI_STATE",
    "SCRATCH_SHORT",
    "SEQ",
    "TRACK",
    "ZIGGURAT_R",
    "ZIGGURAT_V",
    "ZIG_F",
    "ZIG_K",
    "ZIG_W",
    "key",
    "mppi_critics",
    "mppi_cycle",
    "mppi_noise",
    "mppi_optimize",
    "mppi_rollouts",
    "mppi_sample",
    "mppi_update",
    "noise",
    "normal",
    "params_row",
    "scratch",
    "scratch_layout",
    "scratch_size",
    "state_row",
    "state_size",
    "ziggurat_tables",
]

_OWN = (
    "period time_steps model_dt batch_size vx_std wz_std temperature gamma "
    "vx_max vx_min wz_max ax_max ax_min az_max regenerate_noises sgf_order "
    "constraint_cost_weight goal_cost_weight goal_threshold_to_consider "
    "goal_angle_cost_weight goal_angle_threshold_to_consider "
    "prefer_forward_cost_weight prefer_forward_threshold_to_consider "
    "path_align_cost_weight path_align_offset_from_furthest "
    "path_align_trajectory_point_step path_align_threshold_to_consider "
    "path_follow_cost_weight path_follow_offset_from_furthest path_follow_threshold_to_consider "
    "path_angle_cost_weight path_angle_offset_from_furthest path_angle_threshold_to_consider "
    "path_angle_max_angle_to_furthest seed"
)

MPPI = layout("MppiParams", [*names(PATH_FOLLOW), *_OWN.split()])
"""MPPI's parameter row: the path follower's columns, then MPPI's own."""

MPPI_STATE = layout(
    "MppiState",
    [
        *names(PATH_STATE),
        "last_v",
        "last_w",
        "cycle",
        *(f"hist_v{k}" for k in range(4)),
        *(f"hist_w{k}" for k in range(4)),
    ],
)
"""MPPI's named state columns: the path follower's, the last command (v [m/s],
omega [rad/s]), ``cycle`` (optimisations so far, the noise counter), the
Savitzky-Golay history (the 4 past filtered u[1], oldest first, per axis).
The control sequence follows them (:data:`SEQ`)."""

SEQ = len(MPPI_STATE)
"""The column of the state row where the control sequence starts: v_0 ..
v_{T-1} [m/s] at ``SEQ`` .. ``SEQ + T - 1``, then omega_0 .. omega_{T-1}
[rad/s], T = ``time_steps``."""

DEFAULTS: dict[str, float] = {
    **PATH_FOLLOW_DEFAULTS,
    "period": 0.05,  # [s], controller_frequency 20 Hz; must equal model_dt
    "time_steps": 56,
    "model_dt": 0.05,  # [s]
    "batch_size": 2000,  # nav2_params.yaml (the code's default is 1000)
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
    "regenerate_noises": 1.0,  # nav2_params.yaml (the code's default is false)
    "sgf_order": 2.0,
    "constraint_cost_weight": 4.0,
    "goal_cost_weight": 5.0,
    "goal_threshold_to_consider": 1.4,  # [m]
    "goal_angle_cost_weight": 3.0,
    "goal_angle_threshold_to_consider": 0.5,  # [m]
    "prefer_forward_cost_weight": 5.0,
    "prefer_forward_threshold_to_consider": 0.5,  # [m]
    "path_align_cost_weight": 14.0,  # nav2_params.yaml (code: 10.0)
    "path_align_offset_from_furthest": 20.0,
    "path_align_trajectory_point_step": 4.0,
    "path_align_threshold_to_consider": 0.5,  # [m]
    "path_follow_cost_weight": 5.0,
    "path_follow_offset_from_furthest": 5.0,  # nav2_params.yaml (code: 6)
    "path_follow_threshold_to_consider": 1.4,  # [m]
    "path_angle_cost_weight": 2.0,  # nav2_params.yaml (code: 2.2)
    "path_angle_offset_from_furthest": 4.0,
    "path_angle_threshold_to_consider": 0.5,  # [m]
    "path_angle_max_angle_to_furthest": 1.0,  # [rad], nav2_params.yaml (code: 0.785398)
    "seed": 0.0,  # the noise's root seed (the engine's sampler reads it; a whole number >= 0)
}
"""The defaults of every :data:`MPPI` column: nav2_params.yaml where it sets
one, else Nav2's code (booleans 1.0 / 0.0)."""

_INTEGERS = (
    "seed",
    "time_steps",
    "batch_size",
    "path_align_offset_from_furthest",
    "path_align_trajectory_point_step",
    "path_follow_offset_from_furthest",
    "path_angle_offset_from_furthest",
)

TRACK, GOAL, SCRATCH_SHORT = 0, 3, 4
MODES = {TRACK: "track", GOAL: "goal", SCRATCH_SHORT: "scratch_short"}
"""What a cycle did (the first value :func:`mppi_sample` returns; GOAL is
RPP's number; SCRATCH_SHORT: the scratch array is too short, command (0, 0))."""

CHANNELS = (16, 17, 18, 19)
"""The hash channels of the noise: the v and omega draws, and the extra
words of their ziggurat's rare rejections (the sensor uses 0-9, the
disturbance 0-1)."""


def params_row(**values: Any) -> np.ndarray:
    """The :data:`MPPI` row of :data:`DEFAULTS` with ``values`` in their place
    (Nav2's names, critic parameters as ``<critic>_<name>``; ``period``
    defaults to ``model_dt`` and must equal it); an unknown name or a bad
    value raises ValueError in one line."""
    merged: dict[str, float] = dict(DEFAULTS)
    for key, given in values.items():
        if key not in merged:
            raise ValueError(f"mppi: unknown parameter {key!r}")
        try:
            merged[key] = float(given)
        except (TypeError, ValueError):
            raise ValueError(f"mppi: {key} {given!r} is not a number") from None
        if not math.isfinite(merged[key]):
            raise ValueError(f"mppi: {key} must be finite, not {given!r}")
    if "period" not in values:
        merged["period"] = merged["model_dt"]  # the period defaults to model_dt
    for key in _INTEGERS:
        if merged[key] != math.floor(merged[key]):
            raise ValueError(f"mppi: {key} must be a whole number, not {merged[key]:g}")
    if merged["seed"] < 0:
        raise ValueError(f"mppi: seed must not be negative, not {merged['seed']:g}")
    if merged["time_steps"] < 1:
        raise ValueError(f"mppi: time_steps must be at least 1, not {merged['time_steps']:g}")
    if merged["batch_size"] < 2:
        raise ValueError(f"mppi: batch_size must be at least 2, not {merged['batch_size']:g}")
    if merged["temperature"] <= 0.0:
        raise ValueError(f"mppi: temperature must be positive, not {merged['temperature']:g}")
    if merged["model_dt"] <= 0.0:
        raise ValueError(f"mppi: model_dt must be positive, not {merged['model_dt']:g}")
    if abs(merged["period"] - merged["model_dt"]) >= 1e-6:
        raise ValueError(f"mppi: period {merged['period']:g} s must equal model_dt {merged['model_dt']:g} s")
    for key in ("vx_std", "wz_std"):
        if merged[key] <= 0.0:
            raise ValueError(f"mppi: {key} must be positive, not {merged[key]:g}")
    if merged["sgf_order"] not in (1.0, 2.0):
        raise ValueError(f"mppi: sgf_order must be 1 or 2, not {merged['sgf_order']:g}")
    if merged["path_align_trajectory_point_step"] < 1:
        raise ValueError("mppi: path_align_trajectory_point_step must be at least 1")
    if merged["vx_min"] > merged["vx_max"]:
        raise ValueError(f"mppi: vx_min {merged['vx_min']:g} exceeds vx_max {merged['vx_max']:g}")
    for key in ("ax_max", "az_max", "wz_max"):
        if merged[key] < 0.0:
            raise ValueError(f"mppi: {key} must not be negative, not {merged[key]:g}")
    if merged["ax_min"] > 0.0:
        merged["ax_min"] = -merged["ax_min"]  # Nav2 flips a positive ax_min (with a warning)
    for key in (
        "path_align_offset_from_furthest",
        "path_follow_offset_from_furthest",
        "path_angle_offset_from_furthest",
    ):
        if merged[key] < 0:
            raise ValueError(f"mppi: {key} must not be negative, not {merged[key]:g}")
    return row(MPPI, merged)


def state_size(time_steps: int = 56) -> int:
    """The length of a state row: the named columns and the sequence."""
    return SEQ + 2 * int(time_steps)


def state_row(time_steps: int = 56) -> np.ndarray:
    """The state row of a fresh run: nothing pruned, the goal test looking, at
    rest, the sequence and the history zero, cycle 0."""
    named = row(
        MPPI_STATE,
        {
            **initial_state(),
            "last_v": 0.0,
            "last_w": 0.0,
            "cycle": 0.0,
            **{f"hist_{a}{k}": 0.0 for a in "vw" for k in range(4)},
        },
    )
    return np.concatenate([named, np.zeros(2 * int(time_steps))])


@njit(cache=True, error_model="numpy")
def scratch_layout(batch, steps, stride, rows):
    """(noise_v, noise_w, costs, ends, strided, acc, tables, dists, size): the
    offsets of the scratch array's parts and its length, for ``batch``
    samples of ``steps`` steps, PathAlign's point step ``stride`` and a path
    of ``rows`` vertices.  noise_v, noise_w: batch x steps, sample-major (the
    scaled noise); costs: batch (then the softmax weights); ends: batch x 4
    (x, y, yaw of the rollout's end, unused); strided: batch x 2 m, the
    rollout's points 0, stride, 2 stride, ... (m of them, x and y
    interleaved); acc: 2 x steps (the new sequence); tables: 3 x 256 (the
    ziggurat's k, w, f, copied in each cycle); dists: rows (the local plan's
    arc lengths)."""
    m = (steps - 1) // stride + 1
    nv = 0
    nw = nv + batch * steps
    costs = nw + batch * steps
    ends = costs + batch
    strided = ends + 4 * batch
    acc = strided + 2 * m * batch
    tables = acc + 2 * steps
    dists = tables + 3 * 256
    return nv, nw, costs, ends, strided, acc, tables, dists, dists + rows


def _sizes(P, i):
    return (
        int(P[i, MPPI.batch_size]),
        int(P[i, MPPI.time_steps]),
        int(P[i, MPPI.path_align_trajectory_point_step]),
    )


def scratch_size(P: np.ndarray, i: int, path_rows: int) -> int:
    """The scratch length robot ``i``'s parameters need on a path of
    ``path_rows`` vertices (float64 elements)."""
    batch, steps, stride = _sizes(P, i)
    return int(scratch_layout(batch, steps, stride, int(path_rows))[8])


def scratch(P: np.ndarray, i: int, path_rows: int) -> np.ndarray:
    """A scratch array for robot ``i``'s parameters on a path of ``path_rows``
    vertices (one per thread; 2.3 MB at the yaml's parameters)."""
    return np.zeros(scratch_size(P, i, path_rows))


# --- the normal draws: a ziggurat on counter-based words ----------------------

ZIGGURAT_R = 3.6541528853610088
"""The right edge of the base layer of the 256-layer normal ziggurat."""
ZIGGURAT_V = 4.92867323399e-3
"""The area of each of its layers."""
_M52 = 4503599627370496.0  # 2^52


def _ziggurat_tables() -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """(k, w, f) of Marsaglia and Tsang's ziggurat (J. Stat. Softw. 5(8), 2000),
    256 layers, 52-bit mantissas, as numpy lays them out: layer 0 the base
    strip with its tail, layer i >= 1 the rectangle [0, x_i] between heights
    f(x_i) and f(x_{i-1}); w_i = x_i / 2^52, k_i = floor(2^52 x_{i-1} / x_i)
    (k_0 = floor(2^52 R / (V / f(R)))), f_i = exp(-x_i^2 / 2).  Built with the
    portable math, so the tables have the same bits everywhere."""
    n = 256
    k = [0.0] * n
    w = [0.0] * n
    f = [0.0] * n
    dn = tn = ZIGGURAT_R
    q = ZIGGURAT_V / pmath.exp(-0.5 * dn * dn)
    k[0] = float(math.floor(dn / q * _M52))
    w[0] = q / _M52
    w[n - 1] = dn / _M52
    f[0] = 1.0
    f[n - 1] = pmath.exp(-0.5 * dn * dn)
    for m in range(n - 2, 0, -1):
        dn = math.sqrt(-2.0 * pmath.log(ZIGGURAT_V / dn + pmath.exp(-0.5 * dn * dn)))
        k[m + 1] = float(math.floor(dn / tn * _M52))
        tn = dn
        f[m] = pmath.exp(-0.5 * dn * dn)
        w[m] = dn / _M52
    return tuple(k), tuple(w), tuple(f)


ZIG_K, ZIG_W, ZIG_F = _ziggurat_tables()

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_LAYER = np.uint64(255)
_MANTISSA = np.uint64(0xFFFFFFFFFFFFF)  # 52 bits
_TO_UNIT = 1.0 / 9007199254740992.0  # 2^-53


@njit(cache=True)
def key(seed, stream, n, channel):
    """The 64-bit hash of (seed, stream, n, channel): :func:`wmrtrack.model.random.hash64`."""
    return hash64(seed, stream, n, channel)


@njit(cache=True, inline="always")
def _word(k, n):
    """Word n >= 0 of the SplitMix64 sequence from state ``k``."""
    return splitmix64(k + np.uint64(n) * _GOLDEN)


@njit(cache=True, inline="always")
def _unit(z):
    """A uniform in (0, 1] from the word z."""
    return float((z >> np.uint64(11)) + np.uint64(1)) * _TO_UNIT


@njit(cache=True, error_model="numpy")
def _normal_slow(x, layer, neg, extra, n, buf, o_z):
    """The ziggurat's rejections (about 1.2 % of the draws): the tail beyond R
    (layer 0), the wedge test, and new words from the extra sequence
    (``extra``, from word 64 n on)."""
    m = n * 64
    while True:
        if layer == 0:
            while True:
                xx = -pmath.log(_unit(_word(extra, m))) / ZIGGURAT_R
                yy = -pmath.log(_unit(_word(extra, m + 1)))
                m += 2
                if yy + yy > xx * xx:
                    return -(ZIGGURAT_R + xx) if neg else ZIGGURAT_R + xx
        u = _unit(_word(extra, m))
        m += 1
        f_hi = buf[o_z + 512 + layer - 1]
        f_lo = buf[o_z + 512 + layer]
        if (f_hi - f_lo) * u + f_lo < pmath.exp(-0.5 * x * x):
            return -x if neg else x
        z = _word(extra, m)
        m += 1
        layer = np.int64(z & _LAYER)
        neg = ((z >> np.uint64(8)) & np.uint64(1)) != np.uint64(0)
        rabs = float((z >> np.uint64(9)) & _MANTISSA)
        x = rabs * buf[o_z + 256 + layer]
        if rabs < buf[o_z + layer]:
            return -x if neg else x


@njit(cache=True, error_model="numpy", inline="always")
def normal(main, extra, n, buf, o_z):
    """A standard normal draw: word n of the sequence from ``main`` through the
    ziggurat (8 bits of layer, 1 of sign, 52 of abscissa) whose tables are
    ``buf[o_z ..]`` (:func:`ziggurat_tables`); no transcendental function but
    in the rare rejections."""
    z = _word(main, n)
    layer = np.int64(z & _LAYER)
    sign = 1.0 - 2.0 * float(np.int64((z >> np.uint64(8)) & np.uint64(1)))  # +-1 without a branch
    rabs = float((z >> np.uint64(9)) & _MANTISSA)
    x = rabs * buf[o_z + 256 + layer]
    if rabs < buf[o_z + layer]:
        return sign * x
    return _normal_slow(x, layer, sign < 0.0, extra, n, buf, o_z)


@njit(cache=True, error_model="numpy")
def ziggurat_tables(buf, o_z):
    """``buf[o_z ..]``: the ziggurat's k (256), w (256) and f (256) tables."""
    for q in range(256):
        buf[o_z + q] = ZIG_K[q]
        buf[o_z + 256 + q] = ZIG_W[q]
        buf[o_z + 512 + q] = ZIG_F[q]


@njit(cache=True, error_model="numpy")
def noise(buf, off, batch, steps, std, seed, stream, cycle, axis, o_z):
    """``buf[off + b steps + t]`` = std times a standard normal keyed on (seed,
    stream, cycle, sample b, axis), t the step (channel CHANNELS[axis], its
    rejections CHANNELS[axis + 2]), with the ziggurat's tables at ``buf[o_z ..]``."""
    main = key(seed, stream, cycle, 16 + axis)
    extra = key(seed, stream, cycle, 18 + axis)
    total = batch * steps
    for n in range(total):
        buf[off + n] = std * normal(main, extra, n, buf, o_z)


# --- the cycle ------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def mppi_noise(P, i, S, j, buf, seed, stream):
    """Pass (a): the scaled noise of both axes into ``buf``."""
    batch = int(P[i, MPPI.batch_size])
    steps = int(P[i, MPPI.time_steps])
    stride = int(P[i, MPPI.path_align_trajectory_point_step])
    o_nv, o_nw, _, _, _, _, o_z, _, _ = scratch_layout(batch, steps, stride, 0)
    cycle = int(S[j, MPPI_STATE.cycle]) if P[i, MPPI.regenerate_noises] != 0.0 else 0
    ziggurat_tables(buf, o_z)
    noise(buf, o_nv, batch, steps, P[i, MPPI.vx_std], seed, stream, cycle, 0, o_z)
    noise(buf, o_nw, batch, steps, P[i, MPPI.wz_std], seed, stream, cycle, 1, o_z)


@njit(cache=True, inline="always", error_model="numpy")
def _furthest_of(path, k, e, buf, o_d, tl, ex, ey):
    """The vertex (counted from k) nearest the rollout's end (ex, ey) among the
    local plan's vertices up to the first whose arc length reaches the
    rollout's length ``tl`` (findPathFurthestReachedPoint, one rollout)."""
    m = e - k
    best = 0
    lowest = math.inf
    for q in range(m):
        dx = path[k + q, 0] - ex
        dy = path[k + q, 1] - ey
        d2 = dx * dx + dy * dy
        if d2 < lowest:
            lowest = d2
            best = q
        if buf[o_d + q] >= tl:
            break
    return best


@njit(cache=True, error_model="numpy")
def mppi_rollouts(path, k, e, length, x, y, th, sv, sw, P, i, S, j, buf, need_furthest):
    """Pass (b): each sample's rollout from (x, y, th) at the initial speed
    (sv, sw), the critics that need no furthest vertex (Constraint, Goal,
    GoalAngle, PreferForward) and the control cost into the costs, the end
    pose, the furthest vertex and the strided points into ``buf``; returns
    the furthest vertex over the batch (0 unless ``need_furthest``)."""
    batch = int(P[i, MPPI.batch_size])
    steps = int(P[i, MPPI.time_steps])
    stride = int(P[i, MPPI.path_align_trajectory_point_step])
    o_nv, o_nw, o_c, o_e, o_s, _, _, o_d, _ = scratch_layout(batch, steps, stride, 0)
    m = (steps - 1) // stride + 1
    dt = P[i, MPPI.model_dt]
    up = dt * P[i, MPPI.ax_max]
    dn = dt * P[i, MPPI.ax_min]
    dw = dt * P[i, MPPI.az_max]
    vmax = P[i, MPPI.vx_max]
    vmin = P[i, MPPI.vx_min]
    goal_on = length <= P[i, MPPI.goal_threshold_to_consider]
    angle_on = length <= P[i, MPPI.goal_angle_threshold_to_consider]
    forward_on = length >= P[i, MPPI.prefer_forward_threshold_to_consider]
    gx = path[e - 1, 0]
    gy = path[e - 1, 1]
    gyaw = path[e - 1, 2]
    gv = P[i, MPPI.gamma] / (P[i, MPPI.vx_std] * P[i, MPPI.vx_std])
    gw = P[i, MPPI.gamma] / (P[i, MPPI.wz_std] * P[i, MPPI.wz_std])
    s0, c0 = pmath.sincos(th)
    furthest = 0
    for b in range(batch):
        nb = b * steps
        vx = sv
        wz = sw
        yaw = th
        c = c0
        s = s0
        px = x
        py = y
        over = 0.0
        back = 0.0
        gsum = 0.0
        asum = 0.0
        arc = 0.0
        ctrl_v = 0.0
        ctrl_w = 0.0
        mark = 0
        q = o_s + 2 * b * m
        cv = 0.0
        cw = 0.0
        for t in range(steps):
            if t > 0:  # the noised control of the step before
                if vx > 0.0:
                    lo = vx + dn
                    hi = vx + up
                else:
                    lo = vx - up
                    hi = vx - dn
                vx = min(max(cv, lo), hi)
                wz = min(max(cw, wz - dw), wz + dw)
            yaw = yaw + wz * dt
            ddx = vx * c * dt
            ddy = vx * s * dt
            px = px + ddx
            py = py + ddy
            if t > 0:
                arc += math.sqrt(ddx * ddx + ddy * ddy)
            s, c = pmath.sincos(yaw)
            over += (max(vx - vmax, 0.0) + max(vmin - vx, 0.0)) * dt
            back += max(-vx, 0.0) * dt
            if goal_on:
                gsum += math.sqrt((px - gx) * (px - gx) + (py - gy) * (py - gy))
            if angle_on:
                asum += abs(wrap(gyaw - yaw))
            if t == mark:  # every stride-th point
                buf[q] = px
                buf[q + 1] = py
                q += 2
                mark += stride
            ev = buf[o_nv + nb + t]
            ew = buf[o_nw + nb + t]
            uv = S[j, SEQ + t]
            uw = S[j, SEQ + steps + t]
            ctrl_v += ev * uv
            ctrl_w += ew * uw
            cv = uv + ev
            cw = uw + ew
        cost = over * P[i, MPPI.constraint_cost_weight]
        if goal_on:
            cost += gsum / steps * P[i, MPPI.goal_cost_weight]
        if angle_on:
            cost += asum / steps * P[i, MPPI.goal_angle_cost_weight]
        if forward_on:
            cost += back * P[i, MPPI.prefer_forward_cost_weight]
        buf[o_c + b] = cost + gv * ctrl_v + gw * ctrl_w
        buf[o_e + 4 * b] = px
        buf[o_e + 4 * b + 1] = py
        buf[o_e + 4 * b + 2] = yaw
        if need_furthest and furthest < e - k - 1:
            f = _furthest_of(path, k, e, buf, o_d, arc, px, py)
            if f > furthest:
                furthest = f
    return furthest


@njit(cache=True, error_model="numpy")
def mppi_critics(path, k, e, length, x, y, th, furthest, P, i, buf):
    """Pass (c): PathAlign, PathFollow and PathAngle (forward preference) on the
    local plan (vertices k .. e - 1, ``length`` [m]) with the furthest vertex
    ``furthest`` (counted from k), added to the costs."""
    batch = int(P[i, MPPI.batch_size])
    steps = int(P[i, MPPI.time_steps])
    stride = int(P[i, MPPI.path_align_trajectory_point_step])
    _, _, o_c, o_e, o_s, _, _, o_d, _ = scratch_layout(batch, steps, stride, 0)
    m = (steps - 1) // stride + 1
    size = e - k
    align = length >= P[i, MPPI.path_align_threshold_to_consider] and furthest >= int(
        P[i, MPPI.path_align_offset_from_furthest]
    )
    follow = size >= 2 and length >= P[i, MPPI.path_follow_threshold_to_consider]
    fk = k + min(furthest + int(P[i, MPPI.path_follow_offset_from_furthest]), size - 1)
    angle = False
    ak = k + min(furthest + int(P[i, MPPI.path_angle_offset_from_furthest]), size - 1)
    if length >= P[i, MPPI.path_angle_threshold_to_consider]:
        bearing = pmath.atan2(path[ak, 1] - y, path[ak, 0] - x)
        angle = abs(wrap(th - bearing)) >= P[i, MPPI.path_angle_max_angle_to_furthest]
    w_align = P[i, MPPI.path_align_cost_weight]
    w_follow = P[i, MPPI.path_follow_cost_weight]
    w_angle = P[i, MPPI.path_angle_cost_weight]
    count = furthest
    for b in range(batch):
        cost = 0.0
        if align:
            q = o_s + 2 * b * m
            tx = buf[q]
            ty = buf[q + 1]
            travelled = 0.0
            pt = 0
            summed = 0.0
            for p in range(1, m):
                nx = buf[q + 2 * p]
                ny = buf[q + 2 * p + 1]
                travelled += math.sqrt((nx - tx) * (nx - tx) + (ny - ty) * (ny - ty))
                tx = nx
                ty = ny
                # findClosestPathPt from pt on, over the first ``count`` vertices
                below = buf[o_d + pt]
                found = count - 1
                for r in range(pt + 1, count):
                    above = buf[o_d + r]
                    if above > travelled:
                        found = r - 1 if travelled - below < above - travelled else r
                        break
                    below = above
                pt = found
                dx = path[k + pt, 0] - tx
                dy = path[k + pt, 1] - ty
                summed += math.sqrt(dx * dx + dy * dy)
            cost += summed / (m - 1) * w_align if m > 1 else 0.0
        ex = buf[o_e + 4 * b]
        ey = buf[o_e + 4 * b + 1]
        if follow:
            dx = ex - path[fk, 0]
            dy = ey - path[fk, 1]
            cost += math.sqrt(dx * dx + dy * dy) * w_follow
        if angle:
            to = pmath.atan2(path[ak, 1] - ey, path[ak, 0] - ex)
            cost += abs(wrap(to - buf[o_e + 4 * b + 2])) * w_angle
        buf[o_c + b] += cost


_SG_4 = -21.0 / 231.0  # the quadratic 9-point coefficients, symmetric about the centre
_SG_3 = 14.0 / 231.0
_SG_2 = 39.0 / 231.0
_SG_1 = 54.0 / 231.0
_SG_0 = 59.0 / 231.0
_NINTH = 1.0 / 9.0


@njit(cache=True, error_model="numpy")
def _savitzky_golay(buf, off, steps, S, j, hist, order):
    """The 9-point filter over ``buf[off .. off + steps - 2]`` in place (the last
    point kept) with the history ``S[j, hist .. hist + 3]``, then the history
    shifted and the filtered point 1 appended (savitskyGolayFilter)."""
    num = steps - 1
    if num < 20:
        return
    p0 = S[j, hist]
    p1 = S[j, hist + 1]
    p2 = S[j, hist + 2]
    p3 = S[j, hist + 3]
    p4 = buf[off]
    p5 = buf[off + 1]
    p6 = buf[off + 2]
    p7 = buf[off + 3]
    p8 = buf[off + 4]
    for idx in range(num):
        if order == 1:
            f = (p0 + p1 + p2 + p3 + p4 + p5 + p6 + p7 + p8) * _NINTH
        else:
            f = (
                p0 * _SG_4
                + p1 * _SG_3
                + p2 * _SG_2
                + p3 * _SG_1
                + p4 * _SG_0
                + p5 * _SG_1
                + p6 * _SG_2
                + p7 * _SG_3
                + p8 * _SG_4
            )
        p0 = p1
        p1 = p2
        p2 = p3
        p3 = p4
        p4 = p5
        p5 = p6
        p6 = p7
        p7 = p8
        p8 = buf[off + idx + 5] if idx + 5 < num else buf[off + num]
        buf[off + idx] = f
    S[j, hist] = S[j, hist + 1]
    S[j, hist + 1] = S[j, hist + 2]
    S[j, hist + 2] = S[j, hist + 3]
    S[j, hist + 3] = buf[off + 1]


@njit(cache=True, inline="always", error_model="numpy")
def _clamp_by_accel(last, cur, lo, hi):
    """clampVelocityByAccel: within [last + lo, last + hi] of ``last`` >= 0, else
    within [last - hi, last - lo] (lo the deceleration, negative)."""
    if last >= 0.0:
        return min(last + hi, max(cur, last + lo))
    return min(last - lo, max(cur, last - hi))


@njit(cache=True, error_model="numpy")
def mppi_update(sv, sw, P, i, S, j, buf):
    """Pass (d): the softmax of the costs, the weighted mean of the noised
    controls, the Savitzky-Golay filter, the clamps; returns the command
    (u_v[1], u_w[1]) and shifts the sequence in ``S[j]``."""
    batch = int(P[i, MPPI.batch_size])
    steps = int(P[i, MPPI.time_steps])
    stride = int(P[i, MPPI.path_align_trajectory_point_step])
    o_nv, o_nw, o_c, _, _, o_a, _, _, _ = scratch_layout(batch, steps, stride, 0)
    lowest = math.inf
    for b in range(batch):
        lowest = min(lowest, buf[o_c + b])
    inv = 1.0 / P[i, MPPI.temperature]
    total = 0.0
    for b in range(batch):
        wb = pmath.exp(-inv * (buf[o_c + b] - lowest))
        buf[o_c + b] = wb
        total += wb
    for t in range(2 * steps):
        buf[o_a + t] = 0.0
    for b in range(batch):
        wb = buf[o_c + b] / total
        nb = b * steps
        for t in range(steps):
            buf[o_a + t] += (S[j, SEQ + t] + buf[o_nv + nb + t]) * wb
            buf[o_a + steps + t] += (S[j, SEQ + steps + t] + buf[o_nw + nb + t]) * wb
    order = int(P[i, MPPI.sgf_order])
    _savitzky_golay(buf, o_a, steps, S, j, MPPI_STATE.hist_v0, order)
    _savitzky_golay(buf, o_a + steps, steps, S, j, MPPI_STATE.hist_w0, order)
    # applyControlSequenceConstraints: u[0] pinned at the initial speed
    buf[o_a] = sv
    buf[o_a + steps] = sw
    lv = sv
    lw = sw
    vmax = P[i, MPPI.vx_max]
    vmin = P[i, MPPI.vx_min]
    wmax = P[i, MPPI.wz_max]
    for t in range(steps):
        d = P[i, MPPI.period] if t == 0 else P[i, MPPI.model_dt]
        v = min(vmax, max(buf[o_a + t], vmin))
        lv = _clamp_by_accel(lv, v, d * P[i, MPPI.ax_min], d * P[i, MPPI.ax_max])
        buf[o_a + t] = lv
        om = min(wmax, max(buf[o_a + steps + t], -wmax))
        lw = _clamp_by_accel(lw, om, -d * P[i, MPPI.az_max], d * P[i, MPPI.az_max])
        buf[o_a + steps + t] = lw
    shift = 1 if steps > 1 else 0
    vc = buf[o_a + shift]
    wc = buf[o_a + steps + shift]
    for t in range(steps - 1):
        S[j, SEQ + t] = buf[o_a + t + 1]
        S[j, SEQ + steps + t] = buf[o_a + steps + t + 1]
    S[j, SEQ + steps - 1] = buf[o_a + steps - 1]
    S[j, SEQ + 2 * steps - 1] = buf[o_a + 2 * steps - 1]
    return vc, wc


@njit(cache=True, error_model="numpy")
def mppi_optimize(path, k, e, length, x, y, th, vt, wt, P, i, S, j, buf, seed, stream):
    """(v_c, omega_c): Optimizer::evalControl on the local plan (vertices
    k .. e - 1, ``length`` [m]) for the robot at (x, y, th) measuring
    (vt, wt) (thresholded)."""
    dt = P[i, MPPI.period]
    sv = min(max(S[j, MPPI_STATE.last_v], vt + dt * P[i, MPPI.ax_min]), vt + dt * P[i, MPPI.ax_max])
    sw = min(max(S[j, MPPI_STATE.last_w], wt - dt * P[i, MPPI.az_max]), wt + dt * P[i, MPPI.az_max])
    steps = int(P[i, MPPI.time_steps])
    S[j, SEQ] = sv
    S[j, SEQ + steps] = sw
    batch = int(P[i, MPPI.batch_size])
    stride = int(P[i, MPPI.path_align_trajectory_point_step])
    o_d = scratch_layout(batch, steps, stride, 0)[7]
    acc = 0.0
    buf[o_d] = 0.0
    for q in range(1, e - k):
        dx = path[k + q, 0] - path[k + q - 1, 0]
        dy = path[k + q, 1] - path[k + q - 1, 1]
        acc += math.sqrt(dx * dx + dy * dy)
        buf[o_d + q] = acc
    mppi_noise(P, i, S, j, buf, seed, stream)
    need = (
        length >= P[i, MPPI.path_align_threshold_to_consider]
        or length >= P[i, MPPI.path_follow_threshold_to_consider]
        or length >= P[i, MPPI.path_angle_threshold_to_consider]
    )
    furthest = mppi_rollouts(path, k, e, length, x, y, th, sv, sw, P, i, S, j, buf, need)
    if need:
        mppi_critics(path, k, e, length, x, y, th, furthest, P, i, buf)
    S[j, MPPI_STATE.cycle] += 1.0
    return mppi_update(sv, sw, P, i, S, j, buf)


@njit(cache=True, error_model="numpy")
def mppi_sample(path, n, x, y, th, v, w, P, i, S, j, buf, seed, stream):
    """(mode, v_c, omega_c): one control cycle for the robot at (x, y, th)
    [m, rad] measuring (v, w) [m/s, rad/s], on the path's first ``n``
    vertices, with parameter row ``P[i]``, state row ``S[j]`` (updated: prune
    index, goal latch, last command, cycle, history, sequence), scratch
    ``buf`` and the noise keyed on (``seed``, ``stream``).  After the goal
    the command is (0, 0)."""
    if S[j, MPPI_STATE.goal] != 0.0:
        return GOAL, 0.0, 0.0
    batch = int(P[i, MPPI.batch_size])
    steps = int(P[i, MPPI.time_steps])
    stride = int(P[i, MPPI.path_align_trajectory_point_step])
    if buf.shape[0] < scratch_layout(batch, steps, stride, n)[8]:
        return SCRATCH_SHORT, 0.0, 0.0
    vt = thresholded(v, P[i, MPPI.min_x_velocity_threshold])
    wt = thresholded(w, P[i, MPPI.min_theta_velocity_threshold])
    k, e, length, _, reached = path_update(path, n, x, y, th, P, i, S, j)
    if reached:
        S[j, MPPI_STATE.last_v] = 0.0
        S[j, MPPI_STATE.last_w] = 0.0
        return GOAL, 0.0, 0.0
    vc, wc = mppi_optimize(path, k, e, length, x, y, th, vt, wt, P, i, S, j, buf, seed, stream)
    S[j, MPPI_STATE.last_v] = vc
    S[j, MPPI_STATE.last_w] = wc
    return TRACK, vc, wc


@njit(cache=True, error_model="numpy")
def mppi_cycle(path, n, x, y, th, v, w, P, i, S, j, buf, seed, stream, out):
    """:func:`mppi_sample` writing (mode, v_c, omega_c) to ``out[0:3]``."""
    mode, vc, wc = mppi_sample(path, n, x, y, th, v, w, P, i, S, j, buf, seed, stream)
    out[0] = float(mode)
    out[1] = vc
    out[2] = wc
