"""``Controller`` on a path: sampled laws (``rpp``, ``mppi``) and the goal checker.

Fed the engine's recorded states at its instants, a Controller gives the
engine's commands (on the kinematic plant) and torques (on Eq 3) bit for
bit, on C and numba: the sampled law samples where the engine samples, on
the same path, state and random stream, holds its commands in between, and
the goal falls at the engine's ``t_goal``, after which the command is (0, 0).
``reset`` starts over; ``with_reference`` follows another path; export c
and ``to_nlsys`` refuse a sampled law in one line.
"""

from __future__ import annotations

import numpy as np
import pytest
from nav2_rpp import sine_points

from wmrtrack import Controller, simulate
from wmrtrack.scenario import parse_scenario

STEER = 5  # steps of dt = 0.01 s per sample of a period of 0.05 s


def scenario(steering, plant="kinematic", t_final=40.0, points=None, **tables):
    pts = sine_points() if points is None else points
    data = {
        "plant": {"type": plant},
        "reference": {"type": "path", "points": [list(map(float, p)) for p in pts], "speed": 0.5},
        "initial": {"on_path": True},
        "steering": steering,
        "simulation": {"dt": 0.01, "t_final": t_final},
        **tables,
    }
    return parse_scenario(data)


def replay_commands(ctl, r, every=STEER):
    """Step ``ctl`` at every ``every``-th recorded step of a kinematic run, with the
    speeds the engine's sampler read there: the command of the step before (the
    robot's odometry), at rest at t = 0.  Returns the commands, the engine's."""
    got, want = [], []
    for k in range(0, len(r.t) - 1, every):
        v, w = (r["v"][k - 1], r["omega"][k - 1]) if k else (0.0, 0.0)
        got.append(ctl.step(r.t[k], r["x"][k], r["y"][k], r["theta"][k], v, w))
        want.append((r["v_c"][k], r["omega_c"][k]))
    return np.array(got), np.array(want)


@pytest.fixture(params=["c", "numba"])
def engine(request, monkeypatch):
    from wmrtrack.engine import codegen

    monkeypatch.setenv("WMRTRACK_ENGINE", request.param)
    codegen._KERNELS.clear()
    return request.param


def test_rpp_commands_are_the_engines_to_the_goal_and_after(engine):
    sc = scenario({"type": "rpp"})
    r = simulate(sc)
    ctl = Controller.from_scenario(sc)
    assert ctl.engine == engine and ctl.returns == "command" and ctl.on_path
    assert ctl.steer_period == ctl.period == 0.05
    got, want = replay_commands(ctl, r)
    assert np.array_equal(got, want)
    t_goal = r.metrics["t_goal"]
    assert 30.0 < t_goal < 40.0 and ctl.t_goal == t_goal
    after = r.t[: len(r.t) - 1 : STEER] >= t_goal
    assert after.sum() > 10 and not got[after].any()  # (0, 0) from the goal on
    assert np.ptp(got[~after, 1]) > 0.1  # and the commands moved before it


def test_rpp_torques_are_the_engines_on_eq_3_with_ismc(engine):
    """Eq 3 under ISMC, control_period = dt: the velocity law every step, RPP every
    fifth, its commands held; every step's torques are the engine's."""
    sc = scenario({"type": "rpp"}, plant="model", t_final=8.0)
    sc = sc.replace(simulation=sc.simulation.model_copy(update={"control_period": 0.01}))
    r = simulate(sc)
    assert r.ok
    ctl = Controller.from_scenario(sc)
    assert ctl.returns == "torques" and ctl.period == 0.01 and ctl.steer_period == 0.05
    for k in range(len(r.t) - 1):
        tl, tr = ctl.step(r.t[k], r["x"][k], r["y"][k], r["theta"][k], r["v"][k], r["omega"][k])
        assert (tl, tr) == (r["tau_l"][k], r["tau_r"][k]), k
        assert ctl.outputs["v_c"] == r["v_c"][k], k
    assert np.ptp(r["tau_l"]) > 0.1


def test_mppi_commands_are_the_engines(engine):
    sc = scenario({"type": "mppi", "batch_size": 200, "seed": 3}, t_final=3.0)
    r = simulate(sc)
    got, want = replay_commands(Controller.from_scenario(sc), r)
    assert np.array_equal(got, want)
    assert np.ptp(got[:, 0]) > 0.1  # it accelerates: not a run of zeros


def test_a_continuous_law_on_a_path_stops_at_the_engines_goal(engine):
    sc = scenario({"type": "kanayama"})
    r = simulate(sc)
    ctl = Controller.from_scenario(sc)
    assert ctl.on_path and ctl.steer_period == 0.0
    got, want = replay_commands(ctl, r, every=1)
    assert np.array_equal(got, want)
    assert ctl.t_goal == r.metrics["t_goal"] and ctl.t_goal is not None
    assert not got[r.t[:-1] >= ctl.t_goal].any()


def test_reset_starts_over():
    sc = scenario({"type": "rpp"}, t_final=3.0)
    r = simulate(sc)
    ctl = Controller.from_scenario(sc)
    first, _ = replay_commands(ctl, r)
    ctl.reset()
    again, _ = replay_commands(ctl, r)
    assert np.array_equal(first, again)


def test_another_path_is_followed_from_a_fresh_state():
    """``with_reference`` (a path received at run time, as the ROS 2 node's): the
    commands are those of the engine on that path, nothing compiled again."""
    from wmrtrack.reference.path import PathReference

    pts = sine_points()[::2] * [1.0, -1.0]
    r = simulate(scenario({"type": "rpp"}, t_final=5.0, points=pts))
    base = scenario({"type": "rpp"}, t_final=5.0)
    ctl = Controller.from_scenario(base)
    other = Controller(ctl.robot.with_reference(PathReference(pts, 0.5)))
    assert other.robot.module is ctl.robot.module
    got, want = replay_commands(other, r)
    assert np.array_equal(got, want)
    # the mirrored path turns the other way
    assert (got[1:20, 1] > 0.0).all() and (simulate(base)["omega_c"][5:100:5] < 0.0).all()


def test_export_c_and_to_nlsys_refuse_a_sampled_law(tmp_path):
    from cli_utils import invoke

    from wmrtrack.interop.control import to_nlsys

    path = tmp_path / "rpp.toml"
    path.write_text(scenario({"type": "rpp"}, plant="model").to_toml())
    r = invoke("export", "c", path, "--out", tmp_path / "c")
    assert r.code != 0 and "rpp is a sampled law" in r.err and len(r.err.strip().splitlines()) == 1, r.err
    assert not (tmp_path / "c").exists()
    with pytest.raises(ValueError, match="rpp is a sampled law"):
        to_nlsys(scenario({"type": "rpp"}, plant="model"))


@pytest.mark.parametrize("steering", [{"type": "rpp"}, {"type": "kanayama"}])
def test_rows_recorded_elsewhere_give_the_kernels_path_metrics(steering):
    """``accumulate_rows`` (plants stepped outside the kernel: MuJoCo, the ROS 2
    robot) on the engine's own rows: the kernel's path metrics and windows."""
    from wmrtrack.engine.channels import CHANNELS
    from wmrtrack.engine.metrics import accumulate_rows, as_floats, summarize

    sc = scenario(steering, plant="model", t_final=40.0)
    r = simulate(sc)
    rows = np.column_stack([r.data[c] for c in CHANNELS])
    ctl = Controller.from_scenario(sc)
    sim = sc.simulation
    acc = accumulate_rows(
        rows,
        sim.t_settle,
        sim.settle_tolerance,
        sim.dt,
        ctl.path,
        r.metrics["t_goal"],
        steering["type"] == "rpp",
    )
    got = as_floats(summarize(acc, sim.t_final, sim.dt))
    assert r.metrics["t_goal"] is not None and r.metrics["cross_track_rms"] > 1e-4
    for name in ("cross_track_rms", "cross_track_max", "heading_error_rms", "rms_pos_after", "settling_time"):
        want = r.metrics[name]
        assert (got[name] is None) if want is None else got[name] == pytest.approx(want, rel=1e-9), name
    lag = got["along_track_lag_rms"]
    assert (
        (lag is None)
        if steering["type"] == "rpp"
        else lag == pytest.approx(r.metrics["along_track_lag_rms"], rel=1e-9)
    )


def test_rpp_on_mujoco_follows_the_path_to_its_goal():
    """MuJoCo's robot under the Controller's RPP and ISMC: its path metrics and
    t_goal come from its rows (the kinematic robot: 35.6 s, 2.0 mm)."""
    m = simulate(scenario({"type": "rpp"}, plant="mujoco", t_final=45.0))
    assert m.ok and 35.0 < m.metrics["t_goal"] < 40.0
    assert 1e-4 < m.metrics["cross_track_rms"] < 0.01 and m.metrics["along_track_lag_rms"] is None
