"""MPPI's compiled cycle (wmrtrack.laws.mppi) against an independent restatement
of Nav2's MPPIController in NumPy (tests/nav2_mppi.py, written from
navigation2 a3a97043ee93 apart from wmrtrack's code):

* on the same noise (the compiled cycle's draws fed to the restatement), the
  same commands, sequence and history, cycle by cycle, to rounding;
* statistically, each with its own noise, over seeds 0-2 in closed loop
  with an ideal unicycle at 20 Hz: the sine path and a held-out arc;
* the behaviours that drive Nav2's figures: under-speed (the control cost),
  PathAlign's vertex threshold, the Savitzky-Golay history;
* the noise: a normal ziggurat on counter-based words, seeded;
* parameters refused in one line; the C translation gives numba's bits.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from nav2_mppi import MppiRestatement, after, drive_mppi, heap_kept
from nav2_rpp import cross_track, drive, path_poses, rms, sine_points
from scipy import stats

from wmrtrack.compile import native
from wmrtrack.compile.translate import F, I, Translator, arr
from wmrtrack.laws import mppi
from wmrtrack.laws import path_follow as pf
from wmrtrack.model import random as wrandom
from wmrtrack.model.layout import names

M, MS = mppi.MPPI, mppi.MPPI_STATE
CYCLE_TYPES = [arr(2), I, F, F, F, F, F, arr(2), I, arr(2), I, arr(1), I, I, arr(1)]


def arc_points(spacing=0.05, radius=1.5, turn=1.5 * math.pi):
    """A left turn of ``turn`` [rad] on a circle of ``radius`` [m] from the
    origin heading +x, a vertex every ``spacing`` [m] of arc."""
    a = np.arange(0.0, turn * radius / spacing + 1.0) * spacing / radius
    return np.c_[radius * np.sin(a), radius - radius * np.cos(a)]


PATHS = {"sine": sine_points, "arc": arc_points}


class Robot:
    """One robot's rows and arrays for the compiled cycle."""

    def __init__(self, points, seed=0, stream=0, **params):
        self.path = pf.path_array(points)
        self.n = self.path.shape[0]
        self.P = mppi.params_row(**params)[None, :]
        self.steps = int(self.P[0, M.time_steps])
        self.batch = int(self.P[0, M.batch_size])
        self.S = mppi.state_row(self.steps)[None, :]
        self.buf = mppi.scratch(self.P, 0, self.n)
        self.out = np.zeros(3)
        self.seed, self.stream = seed, stream

    def cycle(self, x, y, th, v, w):
        mppi.mppi_cycle(
            self.path,
            self.n,
            x,
            y,
            th,
            v,
            w,
            self.P,
            0,
            self.S,
            0,
            self.buf,
            self.seed,
            self.stream,
            self.out,
        )
        return self.out

    def sequence(self):
        s = self.S[0, mppi.SEQ : mppi.SEQ + 2 * self.steps]
        return s.reshape(2, self.steps)

    def history(self):
        return np.array([[self.S[0, MS[f"hist_{a}{k}"]] for a in "vw"] for k in range(4)])

    def draws(self):
        """The last cycle's standard normal draws, (batch, steps) per axis."""
        lay = mppi.scratch_layout(
            self.batch, self.steps, int(self.P[0, M.path_align_trajectory_point_step]), 0
        )
        size = self.batch * self.steps
        nv = self.buf[lay[0] : lay[0] + size].reshape(self.batch, self.steps) / self.P[0, M.vx_std]
        nw = self.buf[lay[1] : lay[1] + size].reshape(self.batch, self.steps) / self.P[0, M.wz_std]
        return nv, nw


def drive_wmrtrack(points, seed=0, **params):
    """The compiled cycle's closed loop (``nav2_rpp.drive``): (t_goal, poses, commands)."""
    robot = Robot(points, seed=seed, **params)
    cmds = []

    def step(x, y, th, v, w):
        out = robot.cycle(x, y, th, v, w)
        if out[0] == mppi.GOAL:
            return None
        cmds.append((out[1], out[2]))
        return int(out[0]), out[1], out[2]

    t_goal, poses, _ = drive(step, robot.path)
    return t_goal, poses, np.array(cmds)


def same_bits(a, b):
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


# --- parameters and layouts ------------------------------------------------------


def test_the_rows_start_with_the_path_followers_columns_and_take_the_yamls_values():
    assert names(M)[: len(pf.PATH_FOLLOW)] == names(pf.PATH_FOLLOW)
    assert names(MS)[: len(pf.PATH_STATE)] == names(pf.PATH_STATE)
    assert set(mppi.DEFAULTS) == set(names(M))
    row = mppi.params_row()
    for key, value in {
        "batch_size": 2000,
        "time_steps": 56,
        "model_dt": 0.05,
        "regenerate_noises": 1.0,
        "path_align_cost_weight": 14.0,
        "path_align_offset_from_furthest": 20,
        "path_follow_offset_from_furthest": 5,
        "path_angle_cost_weight": 2.0,
        "path_angle_max_angle_to_furthest": 1.0,
        "temperature": 0.3,
        "gamma": 0.015,
        "vx_min": -0.35,
        "wz_max": 1.9,
        "az_max": 3.5,
    }.items():
        assert row[M[key]] == value, key
    assert mppi.params_row(model_dt=0.1)[M.period] == 0.1  # the period follows model_dt
    assert mppi.state_row(56).shape == (mppi.SEQ + 112,) == (mppi.state_size(56),)
    assert (
        mppi.scratch_size(row[None, :], 0, 301) == 2 * 2000 * 56 + 2000 * (1 + 4 + 2 * 14) + 112 + 768 + 301
    )


@pytest.mark.parametrize(
    "kw,words",
    [
        ({"time_steps": 0}, "time_steps must be at least 1"),
        ({"batch_size": 1}, "batch_size must be at least 2"),
        ({"temperature": -0.3}, "temperature must be positive"),
        ({"period": 0.1}, "period 0.1 s must equal model_dt 0.05 s"),
        ({"time_steps": 5.5}, "time_steps must be a whole number"),
        ({"sgf_order": 3}, "sgf_order must be 1 or 2"),
        ({"vx_std": 0.0}, "vx_std must be positive"),
        ({"gamma": float("nan")}, "gamma must be finite"),
        ({"gamma": "x"}, "gamma 'x' is not a number"),
        ({"batch": 10}, "unknown parameter 'batch'"),
    ],
)
def test_bad_parameters_get_one_line_each(kw, words):
    with pytest.raises(ValueError) as err:
        mppi.params_row(**kw)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_a_short_scratch_gives_a_zero_command_and_says_so():
    robot = Robot(sine_points())
    robot.buf = np.zeros(mppi.scratch_size(robot.P, 0, robot.n) - 1)
    out = robot.cycle(0.0, 1.0, robot.path[0, 2], 0.0, 0.0)
    assert out[0] == mppi.SCRATCH_SHORT and out[1] == 0.0 and out[2] == 0.0


# --- the noise -------------------------------------------------------------------


def test_the_noise_is_keyed_like_the_other_counter_based_streams():
    for seed, stream, n, channel in [(0, 0, 0, 16), (7, 3, 11, 17), (2**40, 5, 123456, 19)]:
        k = mppi.key(seed, stream, n, channel)
        assert ((int(k) >> 11) + 1) * 2.0**-53 == wrandom.uniform(seed, stream, n, channel)
    assert min(mppi.CHANNELS) == 16


def test_the_ziggurat_draws_are_standard_normal():
    k, w, f = (np.array(t) for t in (mppi.ZIG_K, mppi.ZIG_W, mppi.ZIG_F))
    x = w * 2.0**52
    # each layer above the base holds the area V: x_i (f_{i-1} - f_i)
    assert np.allclose(x[2:] * (f[1:-1] - f[2:]), mppi.ZIGGURAT_V, rtol=1e-9)
    assert x[1] * (1.0 - f[1]) == pytest.approx(mppi.ZIGGURAT_V, rel=1e-6)  # the top layer closes
    assert x[-1] == mppi.ZIGGURAT_R and np.all(np.diff(x[1:]) > 0) and np.all(k[1:] < 2.0**52)
    buf = np.zeros(400_000 + 768)
    mppi.ziggurat_tables(buf, 400_000)
    mppi.noise(buf, 0, 20_000, 20, 1.0, 4, 1, 9, 0, 400_000)
    z = buf[:400_000].copy()
    assert stats.kstest(z, "norm").pvalue > 1e-3
    assert abs(z.mean()) < 5 / math.sqrt(z.size) and abs(z.var() - 1.0) < 5 * math.sqrt(2 / z.size)
    tail = 2 * stats.norm.sf(mppi.ZIGGURAT_R)  # the draws from the tail's own rejection sampler
    hits = np.count_nonzero(np.abs(z) > mppi.ZIGGURAT_R)
    assert abs(hits - tail * z.size) < 5 * math.sqrt(tail * z.size)
    # another cycle, another axis: other draws
    mppi.noise(buf, 0, 20_000, 20, 1.0, 4, 1, 10, 0, 400_000)
    assert not np.array_equal(buf[:400_000], z)


def run_cycles(robot, cycles=3):
    x, y, th, v, w = 0.3, 1.1, robot.path[0, 2] + 0.1, 0.2, 0.05
    outs = []
    for _ in range(cycles):
        out = robot.cycle(x, y, th, v, w).copy()
        outs.append(out)
        v, w = out[1], out[2]
        x, y, th = x + 0.05 * v * math.cos(th), y + 0.05 * v * math.sin(th), th + 0.05 * w
    return np.array(outs), robot.S.copy()


def test_same_seed_same_bits_another_seed_or_stream_other_bits():
    runs = {
        key: run_cycles(Robot(sine_points(), seed=s, stream=t))
        for key, (s, t) in {"a": (1, 0), "b": (1, 0), "seed": (2, 0), "stream": (1, 1)}.items()
    }
    assert same_bits(runs["a"][0], runs["b"][0]) and same_bits(runs["a"][1], runs["b"][1])
    for other in ("seed", "stream"):
        assert not np.array_equal(runs["a"][0][:, 1:], runs[other][0][:, 1:])


def test_regenerate_noises_draws_new_noise_each_cycle_or_keeps_the_first():
    for regenerate in (True, False):
        robot = Robot(sine_points(), regenerate_noises=regenerate)
        robot.cycle(0.0, 1.0, robot.path[0, 2], 0.0, 0.0)
        first = robot.draws()[0].copy()
        robot.cycle(0.0, 1.0, robot.path[0, 2], 0.0, 0.0)
        assert np.array_equal(robot.draws()[0], first) is (not regenerate)


# --- cycle by cycle against the restatement, on the same noise ----------------------


def lockstep(points, cycles, heading=0.0, slip=1.0, **params):
    """The compiled cycle and the restatement driven side by side, the
    restatement fed the compiled cycle's draws; the unicycle moved by the
    compiled command times ``slip`` (measured so).  Returns (largest
    difference, critics seen, goal)."""
    robot = Robot(points, seed=5, stream=2, **params)
    ref = MppiRestatement(path_poses(points), noise=robot.draws, **params)
    with heap_kept():
        return _lockstep(robot, ref, cycles, heading, slip)


def _lockstep(robot, ref, cycles, heading, slip):
    x, y, th = robot.path[0, 0], robot.path[0, 1], robot.path[0, 2] + heading
    v = w = 0.0
    worst, seen = 0.0, set()
    for _ in range(cycles):
        out = robot.cycle(x, y, th, v, w)
        cmd = ref.cycle((x, y, th), (v, w))
        if out[0] == mppi.GOAL:
            assert cmd is None
            return worst, seen, True
        assert cmd is not None
        seen |= set(ref.info["critics"])
        worst = max(
            worst,
            abs(cmd[0] - out[1]),
            abs(cmd[1] - out[2]),
            np.abs(ref.u - robot.sequence()).max(),
            np.abs(ref.hist - robot.history()).max(),
        )
        v, w = slip * out[1], slip * out[2]
        x, y, th = x + 0.05 * v * math.cos(th), y + 0.05 * v * math.sin(th), th + 0.05 * w
    return worst, seen, False


def test_on_the_same_noise_the_cycle_is_the_restatements():
    # the sine path's start: PathAlign turns on once the rollouts reach 20 vertices
    worst, seen, _ = lockstep(sine_points(), 130)
    assert worst < 1e-11
    assert seen == {"path_align", "path_follow", "prefer_forward"}
    # its last 2.5 m to the goal, started turned away: PathAngle, then Goal and GoalAngle
    worst, seen, goal = lockstep(sine_points()[-50:], 400, heading=1.5)
    assert worst < 1e-11 and goal
    assert {"path_angle", "goal", "goal_angle"} <= seen
    # other parameters: a short horizon, the linear filter, no reversing, small batch
    worst, _, _ = lockstep(
        arc_points(0.1),
        60,
        time_steps=30,
        sgf_order=1,
        vx_min=0.0,
        batch_size=300,
        path_follow_offset_from_furthest=2,
    )
    assert worst < 1e-11
    # a robot slower than its commands: the initial speed within one period's accelerations of odometry
    worst, _, _ = lockstep(sine_points(), 40, slip=0.7, ax_max=1.0, az_max=1.0)
    assert worst < 1e-11


# --- closed loop, statistically, against the restatement ---------------------------


@pytest.fixture(scope="module")
def runs():
    """(t_goal, cross-track RMS from 5 s, commands) per (path, seed), of both."""
    out = {}
    for name, points in PATHS.items():
        pts = points()
        for seed in range(3):
            for who, fn in (("ref", drive_mppi), ("mine", drive_wmrtrack)):
                t, poses, cmds = fn(pts, seed=seed)
                out[who, name, seed] = (t, rms(cross_track(after(poses), pts)), cmds)
    return out


@pytest.mark.parametrize("name", list(PATHS))
def test_closed_loop_matches_the_restatement_statistically(runs, name):
    t_ref, ct_ref = (np.mean([runs["ref", name, s][k] for s in range(3)]) for k in (0, 1))
    t_mine, ct_mine = (np.mean([runs["mine", name, s][k] for s in range(3)]) for k in (0, 1))
    assert abs(ct_mine - ct_ref) <= 0.25 * ct_ref + 1e-3
    assert abs(t_mine - t_ref) <= 0.05 * t_ref
    assert ct_mine < 0.03  # it followed the path to its end


def test_the_figures_quoted_for_nav2s_algorithm(runs):
    """On the sine path the restatement reaches the goal at 39.8-40.0 s, 5-6.7 mm
    from the path from 5 s on, at a mean command of 0.44 m/s."""
    for seed in range(3):
        t, ct, cmds = runs["ref", "sine", seed]
        assert 39.75 <= t <= 40.0 and 0.004 <= ct <= 0.0067
        assert round(cmds[:, 0].mean(), 2) == 0.44


# --- Nav2's behaviours -----------------------------------------------------------------


def test_under_speed_the_control_cost_keeps_mppi_below_vx_max(runs):
    for who in ("ref", "mine"):
        for seed in range(3):
            v = runs[who, "sine", seed][2][:, 0]
            assert v.max() < 0.49
    _, _, cmds = drive_wmrtrack(sine_points()[:120], gamma=0.0)  # no control cost: at vx_max
    assert cmds[:, 0].max() > 0.499


def cruising(points, **params):
    """A robot 5 cm left of the path's start, headed along it, cruising at 0.45
    m/s (its sequence, history and last command), the cycle's passes run up to
    the rollouts: (robot, local plan, furthest)."""
    robot = Robot(points, **params)
    path, S = robot.path, robot.S
    S[0, mppi.SEQ : mppi.SEQ + robot.steps] = 0.45
    S[0, MS.last_v] = 0.45
    for k in range(4):
        S[0, MS[f"hist_v{k}"]] = 0.45
    x, y, th = path[0, 0] - 0.05 * math.sin(path[0, 2]), path[0, 1] + 0.05 * math.cos(path[0, 2]), path[0, 2]
    k, e, length, _, _ = pf.path_update(path, robot.n, x, y, th, robot.P, 0, S, 0)
    mppi.mppi_optimize(path, k, e, length, x, y, th, 0.45, 0.0, robot.P, 0, S.copy(), 0, robot.buf, 0, 0)
    furthest = mppi.mppi_rollouts(path, k, e, length, x, y, th, 0.45, 0.0, robot.P, 0, S, 0, robot.buf, True)
    return robot, (k, e, length, x, y, th), furthest


def path_align_costs(points, offset, weight):
    robot, (k, e, length, x, y, th), furthest = cruising(
        points, path_align_offset_from_furthest=offset, path_align_cost_weight=weight
    )
    lay = mppi.scratch_layout(robot.batch, robot.steps, 4, 0)
    before = robot.buf[lay[2] : lay[2] + robot.batch].copy()
    mppi.mppi_critics(robot.path, k, e, length, x, y, th, furthest, robot.P, 0, robot.buf)
    return robot.buf[lay[2] : lay[2] + robot.batch] - before, furthest


def test_path_align_acts_only_from_offset_from_furthest_vertices_ahead():
    pts = arc_points(0.05)
    _, furthest = path_align_costs(pts, 20, 14.0)
    assert 20 <= furthest < 40
    on = [path_align_costs(pts, furthest, weight)[0] for weight in (14.0, 28.0)]
    off = [path_align_costs(pts, furthest + 1, weight)[0] for weight in (14.0, 28.0)]
    assert not np.allclose(on[0], on[1])  # active: the weight tells
    assert np.array_equal(off[0], off[1])  # one vertex short: inactive
    # Nav2's spacing decides: 0.1 m vertices put the furthest reached below 20
    assert path_align_costs(arc_points(0.1), 20, 14.0)[1] < 20


def test_how_densely_the_path_is_sampled_decides_whether_path_align_acts():
    """The same arc at 0.1 m and at 0.05 m: without PathAlign MPPI cuts the turn."""
    sparse, dense = (drive_wmrtrack(arc_points(s))[1] for s in (0.1, 0.05))
    ct_sparse = rms(cross_track(after(sparse), arc_points(0.1)))
    ct_dense = rms(cross_track(after(dense), arc_points(0.05)))
    assert ct_sparse > 0.2 and ct_dense < 0.03


def test_savitzky_golay_keeps_quadratics_with_a_matching_history():
    steps = 56
    t = np.arange(-4, steps, dtype=float)
    q = 0.3 + 0.02 * t - 0.001 * t * t
    S = np.zeros((1, mppi.SEQ + 2 * steps))
    S[0, MS.hist_v0 : MS.hist_v0 + 4] = q[:4]
    buf = q[4:].copy()
    mppi._savitzky_golay(buf, 0, steps, S, 0, MS.hist_v0, 2)
    assert np.allclose(buf[: steps - 5], q[4 : steps - 1], atol=1e-14)  # the windows inside the sequence
    assert not np.allclose(buf[steps - 5 : steps - 1], q[steps - 1 : steps + 3], atol=1e-6)  # the end padded
    assert buf[steps - 1] == q[-1]  # the last point kept
    assert np.array_equal(S[0, MS.hist_v0 : MS.hist_v0 + 4], np.r_[q[1:4], buf[1]])


def test_the_history_holds_the_filtered_command_before_the_clamps():
    """Cruising at 0.45 m/s with vx_max 0.3: the command is clamped to 0.3, the
    history keeps the filtered ~0.45, and the restatement agrees."""
    robot = Robot(sine_points(), vx_max=0.3)
    S = robot.S
    S[0, mppi.SEQ : mppi.SEQ + robot.steps] = 0.45
    S[0, MS.last_v] = 0.45
    hist = [0.41, 0.43, 0.44, 0.45]
    for k in range(4):
        S[0, MS[f"hist_v{k}"]] = hist[k]
    ref = MppiRestatement(path_poses(sine_points()), noise=robot.draws, vx_max=0.3)
    ref.u[0, :] = 0.45
    ref.last = (0.45, 0.0)
    ref.hist[:, 0] = hist
    out = robot.cycle(0.0, 1.0, robot.path[0, 2], 0.45, 0.0)
    cmd = ref.cycle((0.0, 1.0, robot.path[0, 2]), (0.45, 0.0))
    assert out[1] == pytest.approx(0.3) and cmd[0] == pytest.approx(out[1], abs=1e-12)
    h = robot.history()[:, 0]
    assert h[:3].tolist() == hist[1:] and h[3] > 0.4
    assert np.allclose(ref.hist, robot.history(), atol=1e-12, rtol=0.0)
    assert h[3] == pytest.approx(ref.info["raw"][0, 1], abs=0.05)  # u[1] before the filter, near it


def test_after_the_goal_the_command_is_zero_and_nothing_changes():
    robot = Robot(sine_points())
    robot.S[0, MS.goal] = 1.0
    before = robot.S.copy()
    out = robot.cycle(5.0, 5.0, 0.0, 0.3, 0.1)
    assert out.tolist() == [mppi.GOAL, 0.0, 0.0] and np.array_equal(robot.S, before)


# --- C translation -----------------------------------------------------------------------


def test_one_cycle_translates_to_c_without_libm():
    tr = Translator()
    fn = tr.function(mppi.mppi_cycle, CYCLE_TYPES)
    code = tr.source()
    assert fn.cname in code
    assert not __import__("re").search(r"(?<![\w])(atan2|sin|cos|exp|log|hypot)\(", code)


@pytest.mark.skipif(native.find_compiler() is None, reason="no C compiler on PATH")
def test_c_gives_numbas_bits(monkeypatch):
    monkeypatch.setenv("WMRTRACK_ENGINE", "c")
    c_cycle = native.native_function(mppi.mppi_cycle, CYCLE_TYPES)
    assert isinstance(c_cycle, native.CFunction)
    a, b = Robot(sine_points()[-60:], seed=9, stream=4), Robot(sine_points()[-60:], seed=9, stream=4)
    x, y, th = a.path[0, 0], a.path[0, 1], a.path[0, 2] + 1.2
    v = w = 0.0
    for _ in range(120):
        a.cycle(x, y, th, v, w)
        c_cycle(b.path, b.n, x, y, th, v, w, b.P, 0, b.S, 0, b.buf, b.seed, b.stream, b.out)
        assert same_bits(a.out, b.out) and same_bits(a.S, b.S)
        v, w = a.out[1], a.out[2]
        x, y, th = x + 0.05 * v * math.cos(th), y + 0.05 * v * math.sin(th), th + 0.05 * w
