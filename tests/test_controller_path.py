"""``Controller`` on a path: sampled laws (``rpp``, ``mppi``) and the goal checker.

Fed the engine's recorded states at its instants, a Controller gives the
engine's commands (on the kinematic plant) and torques (on Eq 3) bit for
bit, on C and numba: the sampled law samples where the engine samples, on
the same path, state and random stream, holds its commands in between, and
the goal falls at the engine's ``t_goal``, after which the command is (0, 0).
``reset`` starts over; ``with_reference`` follows another path; export c
writes the path follower (the path and state row as constants, MPPI's
working memory from the caller), bit for bit at every instant, and declines
MPPI on the Cortex-M4F in one line; ``to_nlsys`` refuses a sampled law.
"""

from __future__ import annotations

import shutil
import subprocess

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
    """The Controller's engine.  The engine's run it is compared with is the
    batch engine's on C (:func:`engine_run`), whose bits are numba's kernel's
    (tests/test_kinematic.py, test_rpp_engine.py and test_mppi_engine.py
    compare the two on these laws and plants), so that numba compiles only
    the Controller here."""
    monkeypatch.setenv("WMRTRACK_ENGINE", request.param)
    return request.param


def engine_run(sc):
    """``simulate(sc)`` on the default engine (C where a compiler works), whatever
    ``$WMRTRACK_ENGINE`` the Controller under test is made with."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("WMRTRACK_ENGINE", "auto")
        return simulate(sc)


def test_rpp_commands_are_the_engines_to_the_goal_and_after(engine):
    sc = scenario({"type": "rpp"})
    r = engine_run(sc)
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
    r = engine_run(sc)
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
    r = engine_run(sc)
    got, want = replay_commands(Controller.from_scenario(sc), r)
    assert np.array_equal(got, want)
    assert np.ptp(got[:, 0]) > 0.1  # it accelerates: not a run of zeros


def test_a_continuous_law_on_a_path_stops_at_the_engines_goal(engine):
    sc = scenario({"type": "kanayama"})
    r = engine_run(sc)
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


def test_to_nlsys_refuses_a_sampled_law():
    from wmrtrack.interop.control import to_nlsys

    with pytest.raises(ValueError, match="rpp is a sampled law"):
        to_nlsys(scenario({"type": "rpp"}, plant="model"))


def _export(tmp_path, steering, t_final):
    import wmrtrack as w

    sc = scenario(steering, plant="model", t_final=t_final)
    sc = sc.replace(simulation=sc.simulation.model_copy(update={"control_period": 0.01}))
    out = tmp_path / steering["type"]
    w.export_c(sc, out, n_vectors=2000)
    return out


def _make(folder, *target):
    return subprocess.run(
        ["make", "-s", "-C", str(folder), *target], check=False, capture_output=True, text=True, timeout=600
    )


needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler on PATH")


@needs_cc
def test_export_c_of_rpp_is_bit_identical_at_every_instant(tmp_path):
    """RPP every fifth call, ISMC at every one: the exported C gives the Controller's
    torques at each of 1,501 consecutive instants (samples and holds), bit for bit."""
    folder = _export(tmp_path, {"type": "rpp"}, 15.0)
    src = (folder / "wmrtrack_controller.c").read_text()
    assert "WMR_PATH[]" in src and "WMR_STATE0[]" in src and "malloc" not in src
    vectors = (folder / "vectors.csv").read_text().splitlines()
    assert len(vectors) == 1 + 1501  # every control instant, 0 to 15 s: no stride
    r = _make(folder, "check")
    assert r.returncode == 0 and "all 1501 vectors bit-identical" in r.stdout, r.stdout + r.stderr


@needs_cc
def test_export_c_of_mppi_takes_its_working_memory_from_the_caller(tmp_path):
    folder = _export(tmp_path, {"type": "mppi", "batch_size": 300, "time_steps": 20}, 2.0)
    header = (folder / "wmrtrack_controller.h").read_text()
    assert "#define WMR_SCRATCH_FROM_CALLER 1" in header and "wmr_set_scratch" in header
    r = _make(folder, "check")
    assert r.returncode == 0 and "all 201 vectors bit-identical" in r.stdout, r.stdout + r.stderr
    # without its memory a step refuses (-1) and writes nothing
    (folder / "bare.c").write_text(
        '#include "wmrtrack_controller.h"\n'
        "int main(void) { wmr_controller c; double tl = 7.0, tr = 7.0; wmr_init(&c);\n"
        "  return !(wmr_step(&c, 0.0, 0.0, 1.0, 0.78, 0.0, 0.0, &tl, &tr) == -1 && tl == 7.0); }\n"
    )
    subprocess.run(
        [
            "cc",
            "-std=c99",
            "-ffp-contract=off",
            "-I",
            str(folder),
            str(folder / "bare.c"),
            str(folder / "wmrtrack_controller.c"),
            "-o",
            str(folder / "bare"),
            "-lm",
        ],
        check=True,
    )
    assert subprocess.run([str(folder / "bare")], check=False).returncode == 0


def test_the_cortex_m4f_build_declines_mppi_at_the_yamls_size_in_one_line(tmp_path):
    folder = _export(tmp_path, {"type": "mppi"}, 0.2)
    r = _make(folder, "m4")
    assert r.returncode != 0
    line = [x for x in r.stderr.splitlines() if "working memory" in x]
    assert len(line) == 1 and "2.3 MB" in line[0] and "not built" in line[0], r.stderr


@pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None,
    reason="arm-none-eabi-gcc or qemu-system-arm not installed (.ci/run installs them)",
)
def test_export_c_of_rpp_is_bit_identical_on_an_emulated_cortex_m4(tmp_path):
    folder = _export(tmp_path, {"type": "rpp"}, 4.0)
    r = _make(folder, "check-m4")
    assert r.returncode == 0 and "all bit-identical" in r.stdout, r.stdout + r.stderr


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
