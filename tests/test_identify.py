"""`wmrtrack identify`: the plant of Eq 3 fitted from a run (studies/identify).

One kernel serves every simulated log here (the excitation design's reference,
ISMC, Eq 3 with friction, a sampled controller), so the module compiles once.
"""

import json
import math
import tomllib

import numpy as np
import pytest
from tests.cli_utils import invoke

import wmrtrack
from wmrtrack.errors import ScenarioError
from wmrtrack.scenario.scenario import load_scenario, parse_scenario
from wmrtrack.studies.identify import Identification, Log, identify
from wmrtrack.studies.identify.design import design_scenario
from wmrtrack.studies.identify.run import fit_log

TRUE_M, TRUE_I = 9.0 * 1.1, 5.0 * 1.2
FRICTION = {"coulomb_force": 0.5, "viscous_force": 0.8, "coulomb_torque": 0.3, "viscous_torque": 0.4}
CONSTANT = {"friction_force": 0.2, "friction_torque": -0.1}


def _base(friction=None, constant=None):
    return parse_scenario(
        {
            "robot": {"mass": 9.0, "inertia": 5.0, **(constant or {})},
            "plant": {"mass_scale": 1.1, "inertia_scale": 1.2},
            "friction": friction or {"coulomb_force": 0.0},
            "simulation": {"control_period": 0.001},
        }
    )


@pytest.fixture(scope="module")
def clean_run():
    """The design's run on Eq 3 without friction: M = 9.9 kg, I = 6 kg m^2."""
    return wmrtrack.simulate(design_scenario(_base()))


@pytest.fixture(scope="module")
def friction_run():
    """The design's run on Eq 3 with constant, Coulomb and viscous friction."""
    sc = design_scenario(_base(FRICTION, CONSTANT), friction=("constant", "coulomb", "viscous"))
    return wmrtrack.simulate(sc)


@pytest.fixture(scope="module")
def clean_folder(clean_run, tmp_path_factory):
    folder = tmp_path_factory.mktemp("identify") / "run"
    clean_run.save(folder, figures=False, format="csv")
    return folder


def _log_of(run, **changes):
    d = run.data
    fields = {"t": d["t"], "t_torque": d["t"], "tau_l": d["tau_l"], "tau_r": d["tau_r"]}
    fields |= {"v": d["v"], "omega": d["omega"]}
    fields.update(changes)
    return Log.checked(hold="zoh", source="test log", **fields)


# -- noise-free recovery ----------------------------------------------------------------


def test_noise_free_log_recovers_mass_and_inertia_to_1e_6(clean_run):
    assert clean_run.ok
    ident = wmrtrack.identify(clean_run)
    assert isinstance(ident, Identification)
    assert ident.names == ("mass", "inertia")
    assert ident.estimates["mass"] == pytest.approx(TRUE_M, rel=1e-6)
    assert ident.estimates["inertia"] == pytest.approx(TRUE_I, rel=1e-6)
    # the controller's nominal model (9, 5) is not what was found
    assert abs(ident.estimates["mass"] - 9.0) > 0.5


def test_noise_free_friction_terms_within_their_tolerances(friction_run):
    """Per-term tolerances: M and I 1e-4; the constant and Coulomb terms 2e-3 (RK4 integrates
    sign(v) across a step where v crosses 0 with an O(h) error, and the fit's sign integral
    assumes v linear over the step); viscous 2e-3 (the trapezoid sum of v, O(h^2))."""
    ident = identify(friction_run)
    truth = {"mass": TRUE_M, "inertia": TRUE_I, **FRICTION, **CONSTANT}
    assert set(ident.names) == set(truth)
    assert ident.value("mass") == pytest.approx(TRUE_M, rel=1e-4)
    assert ident.value("inertia") == pytest.approx(TRUE_I, rel=1e-4)
    for name in (*FRICTION, *CONSTANT):
        assert ident.value(name) == pytest.approx(truth[name], rel=2e-3), name
    # and a fit of M and I alone on the same log is biased by the friction it leaves out
    alone = identify(friction_run, friction=())
    assert abs(alone.value("mass") / TRUE_M - 1.0) > 1e-2


def test_run_folder_and_result_give_the_same_fit(clean_run, clean_folder):
    a = identify(clean_run)
    b = identify(clean_folder)
    for name in a.names:
        assert b.value(name) == pytest.approx(a.value(name), rel=1e-12)


def test_poses_only_log_recovers_mass_and_inertia_to_2e_3(clean_run):
    """Velocities from x, y, theta by smoothing splines (20 Hz): the price is accuracy, the
    splines smooth the fast part of the motion (docs/identify.md)."""
    d = clean_run.data
    log = Log.checked(
        t=d["t"], t_torque=d["t"], tau_l=d["tau_l"], tau_r=d["tau_r"], x=d["x"], y=d["y"], theta=d["theta"]
    )
    ident = identify(log, scenario=clean_run.scenario)
    assert ident.motion.velocities == "positions"
    assert ident.value("mass") == pytest.approx(TRUE_M, rel=2e-3)
    assert ident.value("inertia") == pytest.approx(TRUE_I, rel=2e-3)
    assert any("smoothing spline" in n for n in ident.notes)


# -- intervals ------------------------------------------------------------------------------


def test_95_percent_intervals_cover_the_truth_in_95_percent_of_400_noisy_logs(clean_run):
    """Seeded white noise on the logged v and omega (the run records the true state);
    the windows do not overlap, so the equation errors are independent."""
    base = _log_of(clean_run)
    spec = identify(base).spec
    sc = clean_run.scenario
    r, L = sc.robot.wheel_radius, sc.robot.half_axle
    hits = {"mass": 0, "inertia": 0}
    widths = []
    runs = 400
    for seed in range(runs):
        rng = np.random.default_rng(seed)
        log = Log(
            t=base.t,
            t_torque=base.t_torque,
            tau_l=base.tau_l,
            tau_r=base.tau_r,
            v=base.v + rng.normal(0.0, 0.01, base.t.size),  # type: ignore[operator]
            omega=base.omega + rng.normal(0.0, 0.02, base.t.size),  # type: ignore[operator]
            hold="zoh",
        )
        ident = fit_log(log, spec, r, L, sc)
        for name, truth in (("mass", TRUE_M), ("inertia", TRUE_I)):
            lo, hi = ident.intervals[name]
            hits[name] += lo <= truth <= hi
        widths.append(ident.intervals["mass"][1] - ident.intervals["mass"][0])
    for name, n in hits.items():
        assert 0.92 <= n / runs <= 0.98, (name, n)
    assert np.median(widths) > 0.0


def test_covariance_matches_the_intervals(friction_run):
    ident = identify(friction_run)
    cov = ident.covariance
    assert cov.shape == (len(ident.names), len(ident.names))
    assert np.allclose(cov, cov.T)
    assert np.all(np.linalg.eigvalsh(cov) >= -1e-18)
    from scipy import stats

    q = stats.t.ppf(0.975, ident.v_fit.dof)
    for j, name in enumerate(ident.names):
        lo, hi = ident.intervals[name]
        assert lo < ident.value(name) < hi
        if name not in ("mass", "inertia"):  # delta-method intervals: estimate -/+ q sigma
            assert hi - lo == pytest.approx(2 * q * math.sqrt(cov[j, j]), rel=1e-9)


# -- excitation --------------------------------------------------------------------------


def _synthetic(n=4000, h=0.001, u1=None, u2=None, M=TRUE_M, I=TRUE_I, r=1.0, L=0.5, v0=1.0, w0=0.0, f=0.0):  # noqa: E741
    """Eq 3 with held torques, integrated exactly: v_{k+1} = v_k + h (u1_k/r + f)/M."""
    t = np.arange(n) * h
    u1 = np.zeros(n) if u1 is None else u1
    u2 = np.zeros(n) if u2 is None else u2
    v = v0 + np.concatenate(([0.0], np.cumsum(h * (u1[:-1] / r + f) / M)))
    w = w0 + np.concatenate(([0.0], np.cumsum(h * L * u2[:-1] / (r * I))))
    tau_l, tau_r = 0.5 * (u1 - u2), 0.5 * (u1 + u2)
    return {"t": t, "tau_l": tau_l, "tau_r": tau_r, "v": v, "omega": w}


def _write_csv(folder, cols):
    from wmrtrack.report.timeseries import write_csv

    folder.mkdir(parents=True, exist_ok=True)
    write_csv(folder / "timeseries.csv", cols)
    return folder


def _refused(tmp_path, cols, *options):
    folder = _write_csv(tmp_path / "log", cols)
    out = tmp_path / "out"
    res = invoke("identify", folder, "--out", out, *options)
    assert res.code == 2, res.err
    assert len(res.error_lines) == 1, res.err
    assert "Traceback" not in res.err
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]
    return res.error_lines[0]


def test_constant_speed_leaves_mass_unidentifiable(tmp_path):
    t = np.arange(4000) * 0.001
    u2 = 2.0 * np.sin(2 * np.pi * 0.7 * t)
    cols = _synthetic(u1=np.full(4000, 0.6), u2=u2, f=-0.6)  # u1/r balances a constant force
    line = _refused(tmp_path, cols, "--friction", "constant")
    assert "mass (M)" in line and "constant speed" in line


def test_no_turning_leaves_inertia_unidentifiable(tmp_path):
    t = np.arange(4000) * 0.001
    line = _refused(tmp_path, _synthetic(u1=3.0 * np.sin(2 * np.pi * 0.5 * t)))
    assert "inertia (I)" in line and "no turning" in line


def test_one_sign_of_v_confounds_a_constant_force_and_coulomb_friction(tmp_path):
    t = np.arange(4000) * 0.001
    cols = _synthetic(u1=3.0 * np.sin(2 * np.pi * 0.5 * t), u2=2.0 * np.sin(2 * np.pi * 0.7 * t), v0=2.0)
    assert cols["v"].min() > 0
    line = _refused(tmp_path, cols, "--friction", "constant,coulomb")
    assert "friction_force and coulomb_force cannot be told apart" in line
    assert "v keeps one sign" in line


def test_an_excited_synthetic_log_is_accepted(tmp_path):
    """The same kind of log with both signs of v and omega identifies every term: the refusals
    above come from the motion, not from the synthetic construction."""
    t = np.arange(4000) * 0.001
    cols = _synthetic(u1=8.0 * np.sin(2 * np.pi * 0.5 * t), u2=4.0 * np.sin(2 * np.pi * 0.7 * t), v0=-0.3)
    folder = _write_csv(tmp_path / "log", cols)
    ident = identify(folder, friction=("constant",))
    assert ident.value("mass") == pytest.approx(TRUE_M, rel=1e-9)
    assert ident.value("friction_force") == pytest.approx(0.0, abs=1e-9)


# -- bad input -----------------------------------------------------------------------------


def test_missing_columns(tmp_path):
    cols = _synthetic()
    del cols["tau_r"]
    assert "no column tau_r" in _refused(tmp_path, cols)


def test_missing_motion_columns(tmp_path):
    cols = _synthetic()
    del cols["v"]
    line = _refused(tmp_path, cols)
    assert "no column" in line and "v" in line


def test_too_few_samples(tmp_path):
    cols = {k: v[:10] for k, v in _synthetic(u1=np.ones(4000), u2=np.ones(4000)).items()}
    assert "too few samples" in _refused(tmp_path, cols)


def test_nan(tmp_path):
    cols = _synthetic(u1=np.ones(4000), u2=np.ones(4000))
    cols["omega"][1234] = np.nan
    line = _refused(tmp_path, cols)
    assert "omega is not finite" in line and "sample 1234" in line


def test_time_not_increasing(tmp_path):
    cols = _synthetic(u1=np.ones(4000), u2=np.ones(4000))
    cols["t"][2000] = cols["t"][1990]
    assert "time does not increase at sample 2000" in _refused(tmp_path, cols)


def test_velocity_mode_log_without_torques(tmp_path):
    cols = _synthetic()  # zero torques throughout
    assert "velocity-mode" in _refused(tmp_path, cols)


def test_clocks_without_overlap():
    cols = _synthetic(u1=np.ones(4000), u2=np.ones(4000))
    with pytest.raises(ScenarioError, match="do not overlap in time"):
        Log.checked(
            t=cols["t"],
            v=cols["v"],
            omega=cols["omega"],
            t_torque=cols["t"] + 100.0,
            tau_l=cols["tau_l"],
            tau_r=cols["tau_r"],
        )


def test_bad_option_and_missing_log(tmp_path):
    res = invoke("identify", tmp_path / "nothing", "--out", tmp_path / "out")
    assert res.code == 2 and "no such file or folder" in res.err and len(res.error_lines) == 1
    res = invoke("identify", "--out", tmp_path / "out")
    assert res.code == 2 and "missing LOG" in res.err
    cols = _synthetic(u1=np.ones(4000), u2=np.ones(4000))
    res = invoke(
        "identify", _write_csv(tmp_path / "log", cols), "--out", tmp_path / "out", "--friction", "dry"
    )
    assert res.code == 2 and "unknown term 'dry'" in res.err
    assert not (tmp_path / "out").exists()


# -- outputs, scenario, gains ------------------------------------------------------------------


def test_cli_writes_the_four_files_and_a_runnable_scenario(clean_folder, tmp_path):
    out = tmp_path / "ident"
    res = invoke("identify", clean_folder, "--out", out)
    assert res.code == 0, res.err
    assert sorted(p.name for p in out.iterdir()) == [
        "fit.png",
        "identified.toml",
        "report.md",
        "summary.json",
    ]
    assert (out / "fit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((out / "summary.json").read_text())
    ident = identify(clean_folder)
    assert summary["estimates"] == pytest.approx(ident.estimates, rel=1e-12)
    sc = load_scenario(out / "identified.toml")
    assert sc.robot.mass == pytest.approx(TRUE_M, rel=1e-6)
    assert sc.plant.resolve(sc.robot).inertia == pytest.approx(TRUE_I, rel=1e-6)
    vary = tomllib.loads((out / "identified.toml").read_text())["montecarlo"]["vary"]
    lo, hi = vary["plant.mass"]["uniform"]
    assert (lo, hi) == pytest.approx(ident.intervals["mass"], rel=1e-12)
    report = (out / "report.md").read_text()
    for name in ("mass", "inertia"):
        assert f"{ident.value(name):.6g}" in report
    assert "condition number" in report and "residual RMS" in report
    assert f"k1 = {ident.gains()['k1']:.4g}" in report


def test_identified_scenario_runs_a_monte_carlo(clean_run):
    """A noisy log: the box has width, and montecarlo draws plants inside it."""
    rng = np.random.default_rng(3)
    log = _log_of(clean_run, v=clean_run["v"] + rng.normal(0, 0.01, len(clean_run)))
    ident = identify(log, scenario=clean_run.scenario)
    sc = ident.to_scenario(samples=6, seed=1)
    short = sc.replace(simulation=sc.simulation.model_copy(update={"t_final": 1.0, "t_settle": 0.5}))
    mc = wmrtrack.monte_carlo(short, 6, 1)
    assert mc.samples == 6 and mc.ok.all()
    for name in ("mass", "inertia"):
        drawn = mc.values[:, mc.keys.index(f"plant.{name}")]
        lo, hi = ident.intervals[name]
        assert np.all((drawn >= lo) & (drawn <= hi)) and np.ptp(drawn) > 0, name
        assert lo < ident.value(name) < hi


def test_gains_add_the_identified_disturbance_bound_to_the_rule(clean_run):
    """Eq 21-22 are k = |d_max| + |e(0)| cos(atan c): with a noisy log the bound d_max > 0
    and k exceeds the noise-free gain by exactly d_max."""
    clean = identify(clean_run).gains()
    assert clean["d1_max"] == pytest.approx(0.0, abs=1e-9)
    rng = np.random.default_rng(5)
    noisy = identify(
        _log_of(clean_run, v=clean_run["v"] + rng.normal(0, 0.01, len(clean_run))),
        scenario=clean_run.scenario,
    ).gains()
    assert noisy["d1_max"] > 1e-4
    assert noisy["k1"] - noisy["d1_max"] == pytest.approx(clean["k1"] - clean["d1_max"], rel=1e-9)
    from wmrtrack.laws.velocity import switching_gain_rule

    v_e0 = clean_run.scenario.initial.v - clean_run["v_c"][0]
    assert clean["k1"] == pytest.approx(switching_gain_rule(v_e0, clean["c1"], clean["d1_max"]), rel=1e-9)


def test_negative_coulomb_estimate_is_written_as_zero_with_a_note(tmp_path):
    """A log of a plant with a constant force that changes sign with v reads as a negative
    Coulomb term; the schema wants >= 0, so identified.toml holds 0 and the note says why."""
    h, n = 0.001, 6000
    t = np.arange(n) * h
    u1 = 8.0 * np.sin(2 * np.pi * 0.4 * t)
    u2 = 4.0 * np.sin(2 * np.pi * 0.7 * t)
    v = np.empty(n)
    v[0] = -0.3
    for k in range(n - 1):  # "negative Coulomb": +0.4 sign(v), pushing with the motion
        v[k + 1] = v[k] + h * (u1[k] + 0.4 * np.sign(v[k])) / TRUE_M
    cols = _synthetic(n=n, u1=u1, u2=u2)
    cols["v"] = v
    folder = _write_csv(tmp_path / "log", cols)
    ident = identify(folder, friction=("coulomb",))
    assert ident.value("coulomb_force") == pytest.approx(-0.4, rel=2e-2)
    assert ident.to_scenario().friction.coulomb_force == 0.0
    assert any("coulomb_force" in n and "< 0" in n for n in ident.notes)
    assert ident.vary()["friction.coulomb_force"]["uniform"][0] == 0.0


# -- design -------------------------------------------------------------------------------------


def test_design_writes_a_scenario_whose_run_identifies_every_requested_term(friction_run, tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(
        "[robot]\nfriction_force = 0.2\n[plant]\nmass_scale = 1.1\n[friction]\ncoulomb_torque = 0.3\n"
        "[simulation]\ncontrol_period = 0.001\n"
    )
    out = tmp_path / "design"
    res = invoke("identify", "--design", base, "--out", out, "--friction", "constant,coulomb,viscous")
    assert res.code == 0, res.err
    sc = load_scenario(out / "design.toml")
    assert sc.reference.type == "parametric"
    assert sc.extras["identify"]["friction"] == ["constant", "coulomb", "viscous"]
    assert sc.simulation.t_final >= 60.0
    # the design's run (the friction_run fixture is this design on another plant) moves both ways
    assert friction_run["v"].min() < -0.05 < 0.05 < friction_run["v"].max()
    assert friction_run["omega"].min() < -0.2 < 0.2 < friction_run["omega"].max()
    ident = identify(friction_run)  # every term requested by the design's [identify] table
    assert len(ident.names) == 8
    assert ident.v_fit.condition < 1e3 and ident.omega_fit.condition < 1e3


# -- the [identify] table and the command line ----------------------------------------------------


def test_identify_table_is_read_and_a_bad_key_named(tmp_path, clean_run):
    path = tmp_path / "sc.toml"
    path.write_text('[identify]\nfriction = ["viscous"]\nwindow = 0.1\n')
    sc = load_scenario(path)
    ident = identify(clean_run, scenario=sc)
    assert ident.names == ("mass", "viscous_force", "inertia", "viscous_torque")
    assert ident.spec.window == 0.1
    assert ident.v_fit.windows > identify(clean_run).v_fit.windows  # shorter windows, more of them
    path.write_text("[identify]\nwindw = 0.1\n")
    with pytest.raises(ScenarioError, match="windw"):
        identify(clean_run, scenario=load_scenario(path))


def test_bad_option_values_are_one_line(clean_folder, tmp_path):
    for option in (("--window", "-1"), ("--holdout", "1.5")):
        res = invoke("identify", clean_folder, "--out", tmp_path / "out", *option)
        assert res.code == 2 and len(res.error_lines) == 1, res.err
        assert option[0].lstrip("-") in res.err
    assert not (tmp_path / "out").exists()


def test_the_command_is_listed():
    res = invoke("--help")
    assert res.code == 0 and "identify" in res.out
    res = invoke("identify", "--help")
    assert res.code == 0 and "--design" in res.out and "--friction" in res.out


def test_a_written_out_plant_with_a_mass_and_a_scale_of_one_loads():
    """What Scenario.to_toml writes for a [plant] with a mass (tuned.toml of identified.toml)."""
    sc = parse_scenario({"plant": {"mass": 9.9, "mass_scale": 1.0, "inertia": 6.0, "inertia_scale": 1.0}})
    assert sc.plant.resolve(sc.robot).mass == 9.9
    assert parse_scenario(sc.to_dict()).plant.resolve(sc.robot).inertia == 6.0
    with pytest.raises(ScenarioError, match="not both"):
        parse_scenario({"plant": {"mass": 9.9, "mass_scale": 1.1}})


def test_noise_that_swamps_the_acceleration_leaves_mass_unidentifiable(tmp_path):
    """Torques too small to move v above the noise: the interval of 1/M is wider than
    the estimate allows, and M is refused rather than reported."""
    t = np.arange(4000) * 0.001
    cols = _synthetic(u1=0.01 * np.sin(2 * np.pi * 0.5 * t), u2=4.0 * np.sin(2 * np.pi * 0.7 * t))
    cols["v"] = cols["v"] + np.random.default_rng(0).normal(0.0, 0.01, t.size)
    line = _refused(tmp_path, cols)
    assert "mass (M) is not identifiable" in line and "1/M =" in line
    strong = _synthetic(u1=8.0 * np.sin(2 * np.pi * 0.5 * t), u2=4.0 * np.sin(2 * np.pi * 0.7 * t))
    strong["v"] = strong["v"] + np.random.default_rng(0).normal(0.0, 0.01, t.size)
    folder = _write_csv(tmp_path / "strong", strong)
    assert identify(folder).value("mass") == pytest.approx(TRUE_M, rel=0.05)  # the same noise, enough torque


def test_odometry_on_a_coarser_clock_than_the_torques(clean_run):
    """Odometry at 50 Hz, torques at 1 kHz, offset clocks: the held torques' integral between two
    odometry stamps is exact, so M and I come out as from the full log."""
    d = clean_run.data
    keep = slice(7, None, 20)
    log = Log.checked(
        t=d["t"][keep],
        v=d["v"][keep],
        omega=d["omega"][keep],
        t_torque=d["t"],
        tau_l=d["tau_l"],
        tau_r=d["tau_r"],
        hold="zoh",
    )
    ident = identify(log, scenario=clean_run.scenario)
    assert ident.value("mass") == pytest.approx(TRUE_M, rel=1e-9)
    assert ident.value("inertia") == pytest.approx(TRUE_I, rel=1e-9)
    # torques read at the odometry stamps only would not do: the fit sees other numbers
    coarse = Log.checked(
        t=d["t"][keep],
        v=d["v"][keep],
        omega=d["omega"][keep],
        t_torque=d["t"][keep],
        tau_l=d["tau_l"][keep],
        tau_r=d["tau_r"][keep],
        hold="zoh",
    )
    assert abs(identify(coarse, scenario=clean_run.scenario).value("mass") / TRUE_M - 1) > 1e-6
