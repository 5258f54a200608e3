"""``[plant] type = "kinematic"``: Eq 2 alone, the robot moving at the commands.

* RPP on it, started ``on_path``, against the independent restatement of
  Nav2 (tests/nav2_rpp.py) on the development paths (sine, staircase) and
  on held-out ones, in both carrot rules: cross-track RMS at the control
  instants from 0 to ``t_goal`` within 2 % + 0.2 mm, ``t_goal`` within 0.1 s;
* the robot moves at the commands: its (v, omega) are the commands, its
  pose is Eq 2 integrated under them, it stops at the goal;
* no torque: the u and tau channels and the torque metrics are NaN;
* the tables it refuses, the notice for an unused ``[velocity]``, the
  runtime's refusal, C and numba give the same bits.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from nav2_rpp import cross_track, drive_restatement, rk4_step, rms, sine_points, staircase_points

from wmrtrack import simulate
from wmrtrack.errors import ScenarioError
from wmrtrack.scenario import parse_scenario

PERIOD = 0.05  # RPP's period, Nav2's controller_frequency of 20 Hz


def scenario(points, steering=None, t_final=60.0, dt=0.01, **tables):
    data = {
        "plant": {"type": "kinematic"},
        "reference": {"type": "path", "points": [list(map(float, p)) for p in points], "speed": 0.5},
        "initial": {"on_path": True},
        "steering": steering or {"type": "rpp"},
        "simulation": {"dt": dt, "t_final": t_final},
        **tables,
    }
    return parse_scenario(data)


def lemniscate_points(n=400, a=3.0):
    """A figure-8 (Gerono's lemniscate, x = a sin t, y = a sin t cos t), one
    lap from the crossing, sampled every 2 pi / n of t (held out: never tuned on)."""
    t = np.arange(n + 1) * (2.0 * math.pi / n)
    return np.c_[a * np.sin(t), a * np.sin(t) * np.cos(t)]


def corner_points():
    """4 m east, then a right angle and 3 m north, every 0.1 m (held out):
    the carrot leaves the robot's front cone, so RPP rotates in place."""
    east = np.c_[np.arange(41) * 0.1, np.zeros(41)]
    north = np.c_[np.full(30, 4.0), (np.arange(30) + 1) * 0.1]
    return np.r_[east, north]


def wavy_points(seed=7):
    """A smooth random path (held out): heading a sum of three sines of arc
    length with random amplitudes and phases, a vertex every 0.07 m for 12 m."""
    rng = np.random.default_rng(seed)
    s = np.arange(172) * 0.07
    amp, freq, phase = rng.uniform(0.1, 0.4, 3), rng.uniform(0.2, 0.8, 3), rng.uniform(0, 2 * math.pi, 3)
    heading = (amp[:, None] * np.sin(freq[:, None] * s + phase[:, None])).sum(0)
    step = np.c_[np.cos(heading[:-1]), np.sin(heading[:-1])] * 0.07
    return np.r_[[[0.0, 0.0]], np.cumsum(step, axis=0)]


PATHS = {
    "sine": sine_points,
    "staircase": staircase_points,
    "lemniscate": lemniscate_points,
    "corner": corner_points,
    "wavy": wavy_points,
}


def at_control_instants(result, t_goal):
    """The (x, y) rows at the multiples of the period from 0 to ``t_goal``."""
    t = result["t"]
    k = np.round(t / PERIOD)
    keep = (np.abs(t - k * PERIOD) < 1e-9) & (t <= t_goal + 1e-9)
    return np.c_[result["x"][keep], result["y"][keep]]


@pytest.mark.parametrize("rule", ["arc", "euclidean"])
@pytest.mark.parametrize("name", list(PATHS))
def test_rpp_on_the_kinematic_plant_matches_the_restatement(name, rule):
    points = PATHS[name]()
    t_ref, poses_ref, _ = drive_restatement(points, rk4=True, rule=rule)
    result = simulate(scenario(points, {"type": "rpp", "lookahead_rule": rule}, t_final=1.2 * t_ref + 5.0))
    assert result.ok, result.message
    t_goal = result.metrics["t_goal"]
    assert t_goal is not None and abs(t_goal - t_ref) <= 0.1, (t_goal, t_ref)
    mine, ref = (
        rms(cross_track(at_control_instants(result, t_goal), points)),
        rms(cross_track(poses_ref, points)),
    )
    assert abs(mine - ref) <= 0.02 * ref + 2e-4, (mine, ref)


def test_the_robot_moves_at_the_held_commands_by_eq_2():
    """Between samples the command is held and the pose is Eq 2 under it:
    replaying the recorded commands through RK4 at dt gives the recorded poses."""
    points = sine_points()
    result = simulate(scenario(points, t_final=3.0, dt=0.01))
    t, x, y, th = result["t"], result["x"], result["y"], result["theta"]
    v, w = result["v"], result["omega"]
    assert np.array_equal(v, result["v_c"]) and np.array_equal(w, result["omega_c"])
    held = np.round(t / PERIOD) * PERIOD
    for k in range(len(t) - 1):  # the command only changes at the samples
        if abs(t[k + 1] - held[k + 1]) > 1e-9:
            assert v[k + 1] == v[k] and w[k + 1] == w[k]
    q = np.array([x[0], y[0], th[0]])
    for k in range(len(t) - 1):
        q = rk4_step(*q, v[k], w[k], t[k + 1] - t[k])
        assert np.allclose(q, [x[k + 1], y[k + 1], th[k + 1]], atol=1e-12)
        q = np.array([x[k + 1], y[k + 1], th[k + 1]])
    assert result["v"].max() <= 0.5 + 1e-12  # max_linear_vel


def test_it_stops_at_the_goal():
    points = corner_points()
    result = simulate(scenario(points, t_final=30.0))
    t_goal = result.metrics["t_goal"]
    after = result["t"] >= t_goal
    assert after.sum() > 100
    assert np.all(result["v"][after] == 0.0) and np.all(result["omega"][after] == 0.0)
    assert np.all(result["x"][after] == result["x"][after][0]) and np.all(
        result["y"][after] == result["y"][after][0]
    )
    assert math.hypot(result["x"][-1] - 4.0, result["y"][-1] - 3.0) <= 0.25


def test_a_time_parametrized_law_tracks_the_spline_on_it():
    """Kanayama on the kinematic plant: its commands drive the robot directly, so
    from the path's start it stays on the timed spline to well under a millimetre."""
    points = sine_points()
    result = simulate(scenario(points, {"type": "kanayama"}, t_final=20.0, dt=0.001))
    assert result.ok
    assert np.array_equal(result["v"], result["v_c"])
    assert result.metrics["max_pos_after"] < 1e-3
    assert result.metrics["cross_track_max"] < 1e-3


def test_no_torque_its_channels_and_metrics_are_nan():
    result = simulate(scenario(sine_points(), t_final=2.0))
    for name in ("u1", "u2", "tau_l", "tau_r"):
        assert np.all(np.isnan(result[name])), name
    for name in ("peak_tau_l", "peak_tau_r", "peak_torque", "rms_torque", "effort", "chattering"):
        assert result.metrics[name] is None or math.isnan(result.metrics[name]), name
    assert result.gains == {}
    assert math.isfinite(result.metrics["iae"])


@pytest.mark.parametrize(
    "table,value",
    [
        ("friction", {"coulomb_force": 1.0}),
        ("disturbance", {"type": "constant", "force": 1.0}),
        ("actuator", {"torque_limit": 5.0}),
    ],
)
def test_effects_on_torque_are_refused_in_one_line(table, value):
    with pytest.raises(ScenarioError) as err:
        scenario(sine_points(), **{table: value})
    (line,) = err.value.issues
    text = getattr(line, "text", str(line))
    assert f"[{table}]" in text and "kinematic" in text


def test_a_velocity_table_gets_one_notice(capsys):
    from wmrtrack.compile import native

    native._NOTICES.clear()
    scenario(sine_points(), velocity={"type": "pi"})
    scenario(sine_points(), velocity={"type": "pi"})
    err = capsys.readouterr().err
    assert err.count("[velocity] is not used") == 1
    scenario(sine_points())
    assert "[velocity]" not in capsys.readouterr().err


@pytest.mark.parametrize("engine", ["c", "numba"])
def test_the_controller_returns_the_engines_commands(engine, monkeypatch):
    """A continuous law's Controller on the kinematic plant returns (v_c, omega_c),
    the engine's at each step bit for bit, and says so (``returns``)."""
    from wmrtrack import Controller
    from wmrtrack.engine import codegen

    monkeypatch.setenv("WMRTRACK_ENGINE", engine)
    codegen._KERNELS.clear()
    sc = scenario(sine_points(), {"type": "kanayama"}, t_final=5.0, dt=0.01, initial={"x": 0.2, "y": 0.8})
    ctl = Controller.from_scenario(sc)
    assert ctl.returns == "command" and ctl.engine == engine
    r = simulate(sc)
    for k in range(len(r.t) - 1):
        vc, wc = ctl.step(r.t[k], r["x"][k], r["y"][k], r["theta"][k], r["v"][k], r["omega"][k])
        assert (vc, wc) == (r["v_c"][k], r["omega_c"][k]), k
    assert Controller.from_scenario(parse_scenario({"steering": {"type": "kanayama"}})).returns == "torques"


def test_export_c_and_a_stepped_robot_refuse_it_in_one_line(tmp_path):
    from cli_utils import invoke

    from wmrtrack.runtime.robot import CompiledRobot

    path = tmp_path / "kin.toml"
    path.write_text(scenario(sine_points(), {"type": "kanayama"}).to_toml())
    r = invoke("export", "c", path, "--out", tmp_path / "c")
    assert r.code != 0 and "kinematic" in r.err and len(r.err.strip().splitlines()) == 1, r.err
    assert not (tmp_path / "c").exists()
    with pytest.raises(ScenarioError, match="kinematic"):
        CompiledRobot.from_scenario(scenario(sine_points(), {"type": "kanayama"}), part="robot")


def test_a_sensor_reading_feeds_rpp():
    """The sensor stays: with odometry noise the run differs but still reaches the goal."""
    clean = simulate(scenario(corner_points(), t_final=30.0))
    noisy = simulate(
        scenario(
            corner_points(), t_final=30.0, sensor={"noise_position": 0.005, "noise_heading": 0.005, "seed": 3}
        )
    )
    assert noisy.ok and noisy.metrics["t_goal"] is not None
    assert not np.array_equal(clean["x"], noisy["x"])


@pytest.mark.parametrize("law", ["rpp", "kanayama"])
def test_c_and_numba_give_the_same_bits(law, monkeypatch):
    from wmrtrack.engine import codegen

    runs = {}
    for engine in ("c", "numba"):
        monkeypatch.setenv("WMRTRACK_ENGINE", engine)
        codegen._KERNELS.clear()
        runs[engine] = simulate(scenario(corner_points(), {"type": law}, t_final=20.0))
    for name in ("x", "y", "theta", "v", "omega"):
        assert runs["c"][name].tobytes() == runs["numba"][name].tobytes(), name
    assert repr(runs["c"].metrics) == repr(runs["numba"].metrics)  # the same values, None alike
