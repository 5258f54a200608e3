"""[plant] type = "mujoco": the generated MJCF, the nominal model from the plant,
closed-loop runs through simulate and `wmrtrack run`, and bad MuJoCo input."""

import math
from pathlib import Path

import numpy as np
import pytest
from cli_utils import invoke

import wmrtrack as w
from wmrtrack.engine.channels import CHANNELS
from wmrtrack.errors import ScenarioError
from wmrtrack.scenario.scenario import load_scenario, parse_scenario

mujoco = pytest.importorskip("mujoco")

from wmrtrack.model.mujoco_model import effective_robot, load_model, mjcf_text
from wmrtrack.model.mujoco_spec import MujocoPlant

PAPER = "scenarios/mujoco_paper.toml"


def _short(t_final=3.0, **sim):
    sc = load_scenario(PAPER)
    return sc.replace(simulation=sc.simulation.model_copy(update={"t_final": t_final, **sim}))


def _data(plant=None, robot=None, simulation=None):
    d = load_scenario(PAPER).to_dict()
    d["simulation"]["t_final"] = 2.0
    if plant is not None:
        d["plant"] = plant
    if robot is not None:
        d["robot"] = robot
    d["simulation"].update(simulation or {})
    return d


@pytest.fixture(scope="module")
def paper_run():
    sc = _short()
    return sc, w.simulate(sc)


def test_nominal_model_is_the_robot_with_the_wheels_spin_inertia():
    spec = MujocoPlant()
    eff = effective_robot(spec)
    lx, ly, _ = spec.chassis_size
    r, L, mw, wd = spec.wheel_radius, spec.half_axle, spec.wheel_mass, spec.wheel_width
    xc = lx / 2 - spec.caster_radius
    M = spec.chassis_mass + 2 * mw + 2 * spec.caster_mass
    I = (spec.chassis_mass * (lx ** 2 + ly ** 2) / 12  # box
         + 2 * (mw * (3 * r * r + wd * wd) / 12 + mw * L * L)  # wheels about the vertical
         + 2 * spec.caster_mass * (0.4 * spec.caster_radius ** 2 + xc * xc))  # caster balls
    J = 0.5 * mw * r * r
    assert eff.mass == pytest.approx(M + 2 * J / r ** 2, rel=1e-9)
    assert eff.inertia == pytest.approx(I + 2 * J * L * L / r ** 2, rel=1e-9)
    assert (eff.wheel_radius, eff.half_axle) == (r, L)
    sc = load_scenario(PAPER)
    assert (sc.robot.mass, sc.robot.inertia) == (eff.mass, eff.inertia)  # [robot] from_plant = true


def test_open_loop_yaw_and_speed_follow_eq3_with_the_effective_model():
    """A torque pair from rest: sphere wheel contacts give Eq 3's response with M_eff, I_eff."""
    spec = MujocoPlant()
    eff = effective_robot(spec)
    model, h = load_model(spec, 0.001)
    data = mujoco.MjData(model)
    for (tl, tr) in ((-0.2, 0.2), (0.3, 0.3)):
        mujoco.mj_resetData(model, data)
        data.ctrl[h.left_ctrl], data.ctrl[h.right_ctrl] = tl, tr
        for _ in range(500):
            mujoco.mj_step(model, data)
        q = data.qpos[h.qpos + 3:h.qpos + 7]
        th = math.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
        v = data.qvel[h.qvel] * math.cos(th) + data.qvel[h.qvel + 1] * math.sin(th)
        w_ = data.qvel[h.qvel + 5]
        assert v == pytest.approx((tl + tr) / eff.wheel_radius / eff.mass * 0.5, rel=0.02, abs=1e-4)
        assert w_ == pytest.approx(eff.half_axle * (tr - tl) / eff.wheel_radius / eff.inertia * 0.5,
                                   rel=0.02, abs=1e-4)


def test_a_run_is_a_usual_result_and_tracks(paper_run):
    sc, r = paper_run
    assert r.ok and set(r.data) == set(CHANNELS) | {"slip_l", "slip_r", "lateral"}
    assert len(r.t) == sc.simulation.n_steps + 1 and r.t[-1] == pytest.approx(3.0)
    p = np.hypot(r["e1"], r["e2"])
    assert p[0] > 3.0 and p[-1] < 0.8  # from the paper's start towards the path
    assert 0 < r.metrics["max_slip_l"] < 0.2 and r.metrics["rms_lateral"] < 0.05
    for key in ("rms_pos_after", "peak_torque", "ise"):
        assert key in r.metrics


def test_the_same_scenario_gives_the_same_series_bit_for_bit(paper_run):
    sc, r = paper_run
    again = w.simulate(sc)
    for name in CHANNELS:
        assert np.array_equal(r[name], again[name]), name
    assert np.array_equal(r["slip_l"], again["slip_l"])


def test_the_torques_applied_are_the_controllers_on_the_states_read(paper_run):
    """The plant loop is the Controller object's: replaying the recorded states
    through a fresh Controller gives the recorded torques exactly."""
    sc, r = paper_run
    ctl = w.Controller.from_scenario(sc)
    for k in range(len(r.t)):
        tl, tr = ctl.step(r.t[k], r["x"][k], r["y"][k], r["theta"][k], r["v"][k], r["omega"][k])
        assert (tl, tr) == (r["tau_l"][k], r["tau_r"][k])


def test_mujoco_and_the_ideal_model_agree_early_on(paper_run):
    sc, r = paper_run
    d = sc.to_dict()
    del d["plant"]
    d["robot"].pop("from_plant")
    ideal = w.simulate(parse_scenario(d))
    gap = np.hypot(ideal["x"] - r["x"], ideal["y"] - r["y"])
    assert gap.max() < 0.05
    assert np.abs(ideal["tau_l"][0] - r["tau_l"][0]) < 1e-12  # the same state at t = 0


def test_held_control_period(paper_run):
    sc = _short(1.0, control_period=0.005)
    r = w.simulate(sc)
    assert r.ok
    changes = np.flatnonzero(np.diff(r["tau_l"]) != 0) + 1
    assert np.all(changes % 5 == 0)  # torques change only at the control instants


def test_an_mjcf_file_with_its_own_names(tmp_path, paper_run):
    _, r = paper_run
    text = mjcf_text(MujocoPlant(), 0.001)
    renamed = text.replace('"left_wheel"', '"wl"').replace('"base"', '"chassis_body"')
    (tmp_path / "robot.xml").write_text(renamed)
    d = _data(plant={"type": "mujoco", "mjcf": str(tmp_path / "robot.xml"), "left_joint": "wl",
                     "base_body": "chassis_body"}, simulation={"t_final": 3.0})
    own = w.simulate(parse_scenario(d))
    for name in ("x", "y", "theta", "tau_l", "tau_r"):
        assert np.array_equal(own[name], r[name])
    # without motors the torques go in as generalised forces, to the same effect
    bare = renamed[:renamed.index("<actuator>")] + "</mujoco>\n"
    (tmp_path / "bare.xml").write_text(bare)
    d["plant"]["mjcf"] = str(tmp_path / "bare.xml")
    forces = w.simulate(parse_scenario(d))
    assert np.abs(forces["x"] - r["x"]).max() < 1e-9
    # in a scenario file, mjcf is taken relative to the file's folder, wherever the command runs
    import tomli_w

    d["plant"]["mjcf"] = "bare.xml"
    (tmp_path / "robot.toml").write_text(tomli_w.dumps(d))
    assert load_scenario(tmp_path / "robot.toml").plant.mjcf == str(tmp_path / "bare.xml")


@pytest.mark.parametrize("plant, sim, message", [
    ({"mjcf": "no_such_robot.xml"}, {}, "[plant] mjcf = 'no_such_robot.xml': no such file"),
    ({"mjcf": "ROBOT", "left_joint": "lw"}, {}, "[plant] left_joint = 'lw': "),
    ({"mjcf": "ROBOT", "base_body": "left_wheel"}, {}, "the body has no free joint"),
    ({"mjcf": "ROBOT", "wheel_mass": 0.5}, {}, "[plant] wheel_mass: give mjcf or"),
    ({"left_joint": "lw"}, {}, "[plant] left_joint: names a part of an mjcf file"),
    ({"caster_radius": 0.2}, {}, "[plant] caster_radius: must be smaller than wheel_radius"),
])
def test_bad_mujoco_tables_are_refused_naming_the_key(tmp_path, plant, sim, message):
    (tmp_path / "robot.xml").write_text(mjcf_text(MujocoPlant(), 0.001))
    plant = {k: (str(tmp_path / "robot.xml") if v == "ROBOT" else v) for k, v in plant.items()}
    with pytest.raises(ScenarioError) as err:
        parse_scenario(_data(plant={"type": "mujoco", **plant}, simulation=sim))
    assert len(err.value.problems) == 1 and message in err.value.problems[0]


def test_a_timestep_that_does_not_divide_the_control_period(tmp_path):
    (tmp_path / "robot.xml").write_text(mjcf_text(MujocoPlant(), 0.002))
    sc = parse_scenario(_data(plant={"type": "mujoco", "mjcf": str(tmp_path / "robot.xml")},
                              simulation={"dt": 0.002, "control_period": 0.006, "t_final": 0.012}))
    r = w.simulate(sc)
    assert r.ok and r.extra["plant"]["physics_step"] == 0.002
    for sim, key in (({"dt": 0.001, "control_period": 0.005}, "control_period = 0.005"),
                     ({"dt": 0.001}, "dt = 0.001")):
        with pytest.raises(ScenarioError) as err:
            parse_scenario(_data(plant={"type": "mujoco", "mjcf": str(tmp_path / "robot.xml")},
                                 simulation=sim))
        assert err.value.problems == [(f"[simulation] {key} is not a whole multiple of the timestep "
                                      f"0.002 s of [plant] mjcf = {str(tmp_path / 'robot.xml')!r}")]
    # where the file says so: wmrtrack check names the line
    text = Path(PAPER).read_text().replace("t_final = 30.0", "t_final = 1.0\ncontrol_period = 0.005")
    for key in ("chassis_mass", "chassis_size", "wheel_radius", "wheel_mass", "wheel_width",
                "half_axle", "caster_mass", "caster_radius", "friction"):
        text = "\n".join(line for line in text.splitlines() if not line.startswith(key + " ="))
    text = text.replace('type = "mujoco"', f'type = "mujoco"\nmjcf = "{tmp_path / "robot.xml"}"')
    (tmp_path / "sc.toml").write_text(text)
    out = invoke("check", tmp_path / "sc.toml")
    line = next(n for n, t in enumerate(text.splitlines(), 1) if t.startswith("control_period"))
    assert out.code == 2 and out.error_lines == [
        (f"error: {tmp_path / 'sc.toml'}:{line}: [simulation] control_period = 0.005 is not a whole "
        f"multiple of the timestep 0.002 s of [plant] mjcf = {str(tmp_path / 'robot.xml')!r}")]


def test_from_plant_needs_a_plant_that_defines_a_robot():
    d = _data(robot={"from_plant": True})
    del d["plant"]
    with pytest.raises(ScenarioError, match=r"\[robot\] from_plant = true: needs a \[plant\]"):
        parse_scenario(d)


def test_wmrtrack_run_writes_the_usual_outputs(tmp_path):
    text = Path(PAPER).read_text().replace("t_final = 30.0", "t_final = 0.5")
    (tmp_path / "mj.toml").write_text(text)
    out = invoke("run", tmp_path / "mj.toml", "--out", tmp_path / "out", "--no-figures", "-q",
                 "--format", "csv")
    assert out.code == 0, out.err
    assert {p.name for p in (tmp_path / "out").iterdir()} >= {"timeseries.csv", "metrics.json",
                                                               "scenario.toml"}
    lines = (tmp_path / "out" / "timeseries.csv").read_text().splitlines()
    assert lines[0].split(",") == [*CHANNELS, "slip_l", "slip_r", "lateral"]  # the header, with the slip
    from wmrtrack import load_result

    back = load_result(tmp_path / "out")  # read back: a MujocoResult, equal to the run
    assert type(back).__name__ == "MujocoResult" and back == w.simulate(load_scenario(tmp_path / "mj.toml"))
    again = load_scenario(tmp_path / "out" / "scenario.toml")  # the written scenario loads again
    assert again.plant == load_scenario(PAPER).plant and again.robot == load_scenario(PAPER).robot


def test_wmrtrack_run_of_bad_mujoco_input_is_one_line_and_exit_2(tmp_path):
    text = Path(PAPER).read_text().replace('type = "mujoco"', 'type = "mujoco"\nmjcf = "missing.xml"')
    for key in ("chassis_mass", "chassis_size", "wheel_radius", "wheel_mass", "wheel_width",
                "half_axle", "caster_mass", "caster_radius", "friction"):
        text = "\n".join(line for line in text.splitlines() if not line.startswith(key + " ="))
    (tmp_path / "bad.toml").write_text(text)
    out = invoke("run", tmp_path / "bad.toml", "--out", tmp_path / "out")
    assert out.code == 2
    # the file is looked for beside the scenario file, and the message says where
    assert len(out.error_lines) == 1
    assert f"mjcf = '{tmp_path / 'missing.xml'}': no such file" in out.error_lines[0]
    assert not (tmp_path / "out").exists()


def test_the_metrics_are_accumulated_as_the_engines_kernel_accumulates_them():
    from wmrtrack.engine.metrics import as_floats, summarize
    from wmrtrack.engine.metrics import accumulate_rows

    sc = load_scenario("scenarios/paper_nominal.toml")
    sc = sc.replace(simulation=sc.simulation.model_copy(update={"t_final": 12.0, "t_settle": 6.0}))
    r = w.simulate(sc)
    rows = np.column_stack([r[c] for c in CHANNELS])
    sim = sc.simulation
    ours = as_floats(summarize(accumulate_rows(rows, sim.t_settle, sim.settle_tolerance, sim.dt),
                               sim.t_final, sim.dt))
    assert ours.keys() == r.metrics.keys()
    for key, value in r.metrics.items():
        if value is None:  # t_goal and the path metrics: no sampled law, no path
            assert ours[key] is None, key
        else:
            assert ours[key] == pytest.approx(value, rel=1e-9, abs=1e-15), key


def test_summaries_of_many_runs_on_worker_processes_equal_the_runs_here():
    from wmrtrack.execute import Processes
    from wmrtrack.plants.mujoco import mujoco_summaries

    base = _short(0.3)
    scenarios = [base.replace(plant=base.plant.model_copy(update={"chassis_mass": m}))
                 for m in (6.0, 8.0, 10.0)]
    here = mujoco_summaries(scenarios, per_task=2)
    assert [s["metrics"]["ise"] for s in here] == [w.simulate(sc).metrics["ise"] for sc in scenarios]
    assert len({s["final"]["x"] for s in here}) == 3  # the masses change the runs
    with Processes(1) as ex:
        assert mujoco_summaries(scenarios, ex, per_task=2) == here


def test_a_singular_steering_law_stops_the_run_with_its_status():
    sc = _short(1.0)
    sc = sc.replace(initial=sc.initial.model_copy(update={"theta": math.pi / 2}),
                    velocity=sc.velocity.model_copy(update={"k1": 1.8, "k2": 2.6}))
    r = w.simulate(sc)
    assert r.status == "singular" and "t = 0.0000 s" in r.message
    assert len(r.t) == 1


def test_a_montecarlo_of_a_mujoco_plant_runs_each_sample_through_its_loop(tmp_path):
    from wmrtrack.execute import Processes
    from wmrtrack.studies.montecarlo import monte_carlo, sample_scenario

    sc = _short(0.4)
    vary = {"plant.chassis_mass": {"uniform": [6.0, 10.0]}, "plant.friction": {"uniform": [0.6, 1.0]}}
    sc = sc.replace(extras={"montecarlo": {"samples": 3, "seed": 5, "vary": vary}})
    mc = monte_carlo(sc)
    assert mc.status == ["ok"] * 3
    for s in range(3):  # each sample is the MuJoCo run of its own scenario
        run = w.simulate(sample_scenario(sc, mc.keys, mc.values[s]))
        assert mc.results["ise"][s] == run.metrics["ise"] and mc.results["e1"][s] == run.final["e1"]
    assert len(set(mc.results["ise"])) == 3
    with Processes(2) as ex:  # the worker-process executor of every study
        on_workers = monte_carlo(sc, executor=ex, shard=2)
    assert [str(r) for r in on_workers.rows()] == [str(r) for r in mc.rows()]  # NaN-safe, bit for bit


def test_an_unstable_mujoco_run_is_diverged_and_leaves_no_log(tmp_path, monkeypatch):
    """CTC asks more torque than the wheels can pass to the floor: MuJoCo's
    acceleration blows up.  MuJoCo would reset the state and go on (a run "ok"
    in the end); here the run stops, diverged, and MuJoCo writes no log file."""
    sc = _short(2.0)
    sc = sc.replace(velocity=w.CTC())
    monkeypatch.chdir(tmp_path)
    r = w.simulate(sc)
    assert r.status == "diverged"
    assert r.message.startswith("MuJoCo found the simulation unstable") and r.t[-1] < 2.0
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


@pytest.mark.parametrize("table, body", [("sensor", "noise_position = 0.01"),
                                         ("friction", "viscous_force = 0.1"),
                                         ("disturbance", 'type = "random"\nforce = 1.0\nfrequency = 1.0')])
def test_an_effect_mujoco_does_not_simulate_is_refused_not_ignored(tmp_path, table, body):
    path = tmp_path / "fx.toml"
    path.write_text(Path(PAPER).read_text() + f"\n[{table}]\n{body}\n")
    for command in ("check", "run"):
        r = invoke(command, path, *(("--out", tmp_path / "out") if command == "run" else ()))
        assert r.code == 2 and len(r.error_lines) == 1, r.err
        assert f"[{table}]: not simulated on a MuJoCo plant" in r.err
    assert not (tmp_path / "out").exists()
