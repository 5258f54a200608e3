"""wmrtrack tune: the [tune] table, the search, the held-out comparison, the command."""

from __future__ import annotations

import math
import os
import signal
import tomllib
from pathlib import Path

import numpy as np
import pytest
from cli_utils import invoke

from wmrtrack.scenario.scenario import load_scenario, parse_scenario
from wmrtrack.studies.montecarlo import MonteCarloSpec, draw_values, monte_carlo
from wmrtrack.studies.tune import OUTPUT_FILES, TuneSpec, tune
from wmrtrack.studies.tune import run as tune_run
from wmrtrack.studies.tune.objective import REFUSED, evaluate

ROOT = Path(__file__).resolve().parents[1]
PAPER_MC = ROOT / "scenarios" / "montecarlo.toml"


def _short(tune_table: dict, t_final: float = 4.0):
    """scenarios/montecarlo.toml (the paper kernel: Eq 7 + ISMC) cut to ``t_final``, with a [tune] table."""
    data = tomllib.loads(PAPER_MC.read_text())
    data["simulation"].update(t_final=t_final, t_settle=t_final / 2)
    data["tune"] = tune_table
    return parse_scenario(data)


def _p(x, q):
    x = np.where(np.isnan(x), np.inf, x)
    return float(np.percentile(x, q, method="higher"))


# --- the objective: failures count as the worst value ---------------------------

def _spec(**kw):
    return TuneSpec(params={"steering.gamma": [0.5, 2.0]}, **kw)


def test_a_failed_sample_makes_the_candidate_infeasible_under_failures_0():
    ok = np.ones(40, dtype=bool)
    metrics = {"rms_pos_after": np.linspace(1e-3, 2e-3, 40), "peak_torque": np.full(40, 50.0)}
    spec = _spec(statistic="max", constraints={"failures": 0})
    good = evaluate(spec, metrics, ok)
    assert good["feasible"] and good["objective"] == pytest.approx(2e-3)
    assert good["score"] == pytest.approx(math.log10(2e-3))
    ok[3] = False
    bad = evaluate(spec, metrics, ok)
    assert not bad["feasible"] and bad["failures"] == pytest.approx(1 / 40)
    assert bad["objective"] == math.inf  # the failed sample is the worst value, not left out
    assert bad["score"] > good["score"] + 100  # any feasible candidate ranks first
    # without the failures constraint a p50 still sees it, as the worst sample
    p50 = evaluate(_spec(statistic="p50"), metrics, ok)
    assert p50["feasible"] and p50["objective"] > np.percentile(metrics["rms_pos_after"], 50)


def test_metric_constraints_and_weighted_objectives():
    ok = np.ones(20, dtype=bool)
    metrics = {"rms_pos_after": np.full(20, 1e-3), "effort": np.full(20, 1e3),
               "peak_torque": np.arange(20.0) * 10}
    spec = _spec(objective={"rms_pos_after": 1.0, "effort": 1e-6}, statistic="mean",
                 constraints={"max.peak_torque": {"max": 100.0}})
    r = evaluate(spec, metrics, ok)
    assert r["objective"] == pytest.approx(2e-3)
    assert r["max.peak_torque"] == 190.0 and not r["feasible"]
    assert r["violation"] == pytest.approx(math.log1p(0.9))  # log(1 + relative excess)
    lower = evaluate(spec, {**metrics, "peak_torque": metrics["peak_torque"] / 1.5}, ok)
    assert 0 < lower["violation"] < r["violation"]  # infeasible ones rank by how far they are
    assert evaluate(_spec(constraints={"p50.peak_torque": {"min": 100.0}}), metrics, ok)["feasible"]
    assert not evaluate(_spec(constraints={"p50.peak_torque": {"min": 150.0}}), metrics, ok)["feasible"]


def test_corner_samples_count_for_failures_and_max_constraints_only():
    n = 24
    corner = np.arange(n) >= 20
    ok = np.ones(n, dtype=bool)
    metrics = {"rms_pos_after": np.where(corner, 1.0, 1e-3), "peak_torque": np.where(corner, 300.0, 50.0)}
    spec = _spec(statistic="max", constraints={"failures": 0, "p95.peak_torque": {"max": 100.0}})
    r = evaluate(spec, metrics, ok, corner)
    assert r["feasible"] and r["objective"] == 1e-3  # the corners' large errors are not statistics
    capped = _spec(constraints={"max.peak_torque": {"max": 100.0}})
    assert not evaluate(capped, metrics, ok, corner)["feasible"]  # but a max over them holds
    ok[22] = False
    r = evaluate(spec, metrics, ok, corner)
    assert r["failures"] == 0 and r["corner_failures"] == 0.25 and not r["feasible"]


def test_corners_are_the_ends_of_every_varied_key():
    from wmrtrack.studies.tune.evaluate import CORNER_STREAM, Evaluator

    sc = _short({"params": {"steering.gamma": [0.5, 2.0]}})
    ev = Evaluator(sc, TuneSpec.of(sc))
    values, streams = ev.corners(1000, seed=0)
    assert values.shape == (2 ** 7, 7) and len({tuple(v) for v in values}) == 2 ** 7
    ends = {k: d.support() for k, d in MonteCarloSpec.of(sc).vary.items()}
    ends["plant.friction_force"] = (-0.6, 0.6)  # normal [0, 0.2], untruncated: mean -/+ 3 std
    ends["plant.friction_torque"] = (-0.3, 0.3)
    for q, key in enumerate(ev.vary):
        assert set(np.round(values[:, q], 12)) == set(np.round(ends[key], 12)), key
    assert streams.min() >= CORNER_STREAM
    sub, _ = ev.corners(16, seed=3)
    assert len(sub) == 16 and all((values == row).all(1).any() for row in sub)
    assert not np.array_equal(sub, ev.corners(16, seed=4)[0])
    inner = Evaluator(sc, TuneSpec.of(sc).model_copy(update={"corner_scale": 0.5})).corners(1000, seed=0)[0]
    x = ev.vary.index("initial.x")
    assert set(np.round(inner[:, x], 12)) == {2.75, 3.25}  # half way from 3 to the ends 2.5, 3.5


# --- the search finds a known optimum -------------------------------------------

@pytest.mark.parametrize("method", ["cmaes", "de"])
def test_the_search_finds_the_minimiser_of_a_one_gain_objective(method):
    """Mean ITAE over 3 fixed samples against the Eq 7 gain b has an interior
    minimum (near b = 1.7 on this 4 s run); the tuner lands on it.  The
    landscape is computed independently, by monte_carlo over a grid of b."""
    table = {"params": {"steering.b": {"bounds": [0.5, 20.0], "log": True}}, "objective": "itae",
             "statistic": "mean", "samples": 3, "redraw": False, "budget": 60, "popsize": 6,
             "method": method, "seed": 4, "confirm": 0, "holdout": 3}
    sc = _short(table)
    result = tune(sc, threads=2)
    b = result.best["steering.b"]
    seed = result.seeds["search"][0]
    assert set(result.seeds["search"]) == {seed}  # redraw = false: one set of samples

    def itae(value):
        s = sc.replace(steering=sc.steering.model_copy(update={"b": value}))
        return float(np.mean(monte_carlo(s, samples=3, seed=seed, threads=1).results["itae"]))

    grid = np.geomspace(0.5, 20.0, 33)
    landscape = np.array([itae(g) for g in grid])
    k = int(np.argmin(landscape))
    assert 0 < k < len(grid) - 1  # an interior minimum
    best_row = min((r for r in result.history if r["stage"] == "search"), key=lambda r: r["score"])
    assert best_row["steering.b"] == b
    assert best_row["objective"] == pytest.approx(itae(b), rel=1e-12)  # the batch is monte_carlo's numbers
    assert best_row["objective"] <= landscape[k] * (1 + 1e-3)
    assert grid[k - 1] <= b <= grid[k + 1]


# --- the held-out comparison -------------------------------------------------------

@pytest.fixture(scope="module")
def small_result():
    table = {"params": {"steering.gamma": [0.5, 3.0], "velocity.eps1": {"bounds": [0.005, 0.5], "log": True}},
             "objective": "rms_pos_after", "statistic": "p95", "samples": 4, "budget": 12, "popsize": 4,
             "seed": 3, "confirm": 6, "leaders": 2, "holdout": 40, "constraints": {"failures": 0}}
    sc = _short(table, t_final=3.0)
    return sc, tune(sc, threads=2)


def test_the_held_out_comparison_runs_fresh_samples(small_result):
    sc, result = small_result
    mc = MonteCarloSpec.of(sc)
    hseed = result.seeds["holdout"]
    assert np.array_equal(result.holdout_values, draw_values(mc, 40, hseed))
    seen = [draw_values(mc, 4, s) for s in result.seeds["search"]] + [draw_values(mc, 6, result.seeds["confirm"])]
    assert len(result.seeds["search"]) == 3 and len(set(result.seeds["search"])) == 3  # redrawn per generation
    for rows in seen:
        assert not (rows[:, None, :] == result.holdout_values[None, :, :]).all(-1).any()
    # the comparison's numbers are those of a Monte Carlo of the held-out seed
    for name, scenario in (("start", sc), ("tuned", result.scenario)):
        mcr = monte_carlo(scenario, samples=40, seed=hseed, threads=1)
        assert result.comparison[name]["p95.rms_pos_after"] == _p(mcr.results["rms_pos_after"], 95)
        assert result.comparison[name]["failures"] == sum(s != "ok" for s in mcr.status)
    assert result.scenario.steering.gamma == result.best["steering.gamma"]
    assert result.scenario.velocity.eps1 == result.best["velocity.eps1"]


def test_the_leaders_are_checked_again_and_the_best_of_them_is_kept(small_result):
    _, result = small_result
    confirm = [r for r in result.history if r["stage"] == "confirm"]
    assert len(confirm) == 3  # the scenario's own values and two leaders
    assert [confirm[0]["steering.gamma"], confirm[0]["velocity.eps1"]] == [1.0, 0.1]
    best = min(confirm, key=lambda r: r["score"])
    assert (best["steering.gamma"], best["velocity.eps1"]) == (result.best["steering.gamma"],
                                                              result.best["velocity.eps1"])
    assert result.evaluated == 12 and result.generations == 3


def test_a_candidate_the_keys_refuse_is_penalised_not_fatal():
    table = {"params": {"velocity.eps1": [-0.2, 0.2]}, "samples": 2, "budget": 16, "popsize": 8,
             "seed": 1, "confirm": 0, "holdout": 2, "sigma": 0.5}
    result = tune(_short(table, t_final=1.0), threads=1)
    scores = [r["score"] for r in result.history]
    refused = [r for r in result.history if r["score"] == REFUSED]
    assert refused and all(r["velocity.eps1"] <= 0 for r in refused)  # eps1 must be > 0
    assert len(refused) < len(scores) and result.best["velocity.eps1"] > 0


def test_stop_ends_the_search_after_the_current_generation():
    import threading

    stop = threading.Event()
    table = {"params": {"steering.gamma": [0.5, 3.0]}, "samples": 2, "budget": 100, "popsize": 4,
             "confirm": 4, "holdout": 4}
    result = tune(_short(table, t_final=1.0), threads=1, stop=stop, on_generation=lambda g, row: stop.set())
    assert result.interrupted and result.generations == 1 and result.evaluated == 4
    assert not any(r["stage"] == "confirm" for r in result.history)
    assert result.comparison["tuned"]["samples"] == 4


def test_a_keyboard_interrupt_in_the_generation_loop_keeps_the_generations_done():
    def ctrl_c(g, row):
        if g == 1:
            raise KeyboardInterrupt

    table = {"params": {"steering.gamma": [0.5, 3.0]}, "samples": 2, "budget": 100, "popsize": 4,
             "confirm": 4, "holdout": 3}
    result = tune(_short(table, t_final=0.5), threads=1, on_generation=ctrl_c)
    assert result.interrupted and result.generations == 2 and len(result.history) == 8
    assert result.comparison["start"]["samples"] == 3


def test_a_scenario_without_uncertainty_is_tuned_on_its_own_run():
    data = tomllib.loads(PAPER_MC.read_text())
    del data["montecarlo"]
    data["simulation"].update(t_final=0.5, t_settle=0.25)
    data["tune"] = {"params": {"steering.gamma": [0.5, 3.0]}, "samples": 1, "budget": 8, "popsize": 4,
                    "confirm": 1, "holdout": 1, "objective": "itae", "statistic": "mean"}
    result = tune(parse_scenario(data), threads=1)
    assert result.holdout_values.shape == (1, 0)
    rows = [r for r in result.history if r["stage"] == "search"]
    assert len({r["objective"] for r in rows}) > 1  # the candidates' values reach the runs


def test_a_budget_in_seconds_ends_the_search():
    table = {"params": {"steering.gamma": [0.5, 3.0]}, "samples": 2, "popsize": 4, "confirm": 0,
             "holdout": 2, "budget": {"seconds": 0.2}}
    result = tune(_short(table, t_final=0.5), threads=1)
    assert result.generations >= 1 and result.evaluated == 4 * result.generations
    assert not result.interrupted and result.search_seconds < 60


# --- the command -------------------------------------------------------------------

def _write(tmp_path, tune_lines: str, t_final=2.0) -> Path:
    text = PAPER_MC.read_text().replace("t_final = 30.0", f"t_final = {t_final}").replace(
        "t_settle = 15.0", f"t_settle = {t_final / 2}")
    path = tmp_path / "tune.toml"
    path.write_text(text + "\n" + tune_lines)
    return path


GOOD = ('[tune]\nsamples = 3\nbudget = 8\npopsize = 4\nconfirm = 4\nleaders = 2\nholdout = 6\n\n'
        '[tune.params]\n"steering.gamma" = [0.5, 3.0]\n"velocity.eps2" = { bounds = [0.01, 1.0], log = true }\n')


def test_cli_writes_every_file_and_the_same_seed_gives_the_same_tuned_toml(tmp_path):
    path = _write(tmp_path, GOOD)
    a, b = tmp_path / "a", tmp_path / "b"
    r = invoke("tune", path, "--out", a, "--threads", 1, "-q")
    assert r.code == 0, r.err
    assert sorted(p.name for p in a.iterdir()) == sorted(OUTPUT_FILES)
    assert invoke("tune", path, "--out", b, "--threads", 2, "-q").code == 0
    assert (a / "tuned.toml").read_bytes() == (b / "tuned.toml").read_bytes()
    tuned = load_scenario(a / "tuned.toml")  # runnable and checkable as it is
    assert invoke("check", a / "tuned.toml").code == 0
    rows = (a / "history.csv").read_text().splitlines()  # the header first
    assert len(rows) == 1 + 8 + 3 and rows[0].startswith("stage,generation,candidate,steering.gamma,velocity.eps2")
    best = min((line.split(",") for line in rows[1:]), key=lambda c: float(c[-2]) if c[0] == "confirm" else math.inf)
    assert (tuned.steering.gamma, tuned.velocity.eps2) == (float(best[3]), float(best[4]))
    other = tmp_path / "c"
    assert invoke("tune", path, "--out", other, "--seed", 5, "-q").code == 0
    assert (other / "history.csv").read_text() != (a / "history.csv").read_text()
    assert "interrupted\": false" in (a / "summary.json").read_text()
    # an existing folder is kept without --force
    again = invoke("tune", path, "--out", a, "-q")
    assert again.code == 2 and "not empty" in again.err


def test_ctrl_c_writes_the_best_so_far_marked_interrupted_and_exits_130(tmp_path, monkeypatch):
    path = _write(tmp_path, GOOD.replace("budget = 8", "budget = 400"))
    real = tune_run.tune

    def interrupted_after_one(*args, on_generation=None, **kw):
        def once(g, row):
            on_generation(g, row)
            if g == 0:
                os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C while the search runs
                # the main thread takes the signal when it next runs: wait for it, so that
                # the search does not go on meanwhile however loaded the machine is
                assert kw["stop"].wait(30)
        return real(*args, on_generation=once, **kw)

    monkeypatch.setattr(tune_run, "tune", interrupted_after_one)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        r = invoke("tune", path, "--out", tmp_path / "out", "-q")
    finally:
        signal.signal(signal.SIGINT, previous)
    assert r.code == 130, r.err
    assert len(r.error_lines) == 1 and "interrupted" in r.err and "best so far" in r.err
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    assert '"interrupted": true' in (out / "summary.json").read_text()
    assert (out / "tuned.toml").read_text().startswith("# Tuned by `wmrtrack tune` (interrupted = true")
    rows = (out / "history.csv").read_text().splitlines()[1:]  # after the header
    assert 4 <= len(rows) <= 8 and all(row.startswith("search,") for row in rows)  # one or two generations
    load_scenario(out / "tuned.toml")


BAD = [
    ('[tune]\nbudgt = 5\n[tune.params]\n"steering.gamma" = [0.5, 3.0]\n', ["unknown key 'budgt'", "budget"]),
    ('[tune.params]\n"steering.gamma" = [3.0, 0.5]\n', ["steering.gamma", "needs low < high"]),
    ('[tune]\nobjective = "rms_pos"\n[tune.params]\n"steering.gamma" = [0.5, 3.0]\n',
     ["\"rms_pos\" is not a metric", "rms_pos_after"]),
    ('[tune]\nbudget = 0\n[tune.params]\n"steering.gamma" = [0.5, 3.0]\n', ["budget = 0", ">= 1"]),
    ('[tune.params]\n"velocity.switching" = [0, 1]\n', ["velocity.switching", "not a real number"]),
    ('[tune.params]\n"plant.mass_scale" = [0.5, 1.5]\n', ["plant.mass_scale", "not a controller table"]),
    ('[tune.params]\n"steering.k_x" = [0.5, 1.5]\n', ["steering.k_x", "type \"ailon\" has no key 'k_x'"]),
    ('[tune.params]\n"initial.theta" = [0.1, 0.2]\n', ["initial.theta", "not a controller table"]),
    ('[tune]\nstatistic = "p99"\n[tune.params]\n"steering.gamma" = [0.5, 3.0]\n', ["statistic", "p95"]),
    ('[tune.params]\n"steering.gamma" = [0.5, 3.0]\n[tune.constraints]\n"p95.peak_torq" = { max = 1 }\n',
     ["peak_torq", "did you mean \"peak_torque\""]),
    ('[tune]\ncos_margin = 1\n[tune.params]\n"steering.gamma" = [0.5, 3.0]\n',
     ["[tune] cos_margin = 1", "must be true or false"]),
    ('[tune]\ncos_margin = "no"\n[tune.params]\n"steering.gamma" = [0.5, 3.0]\n',
     ["[tune] cos_margin = \"no\"", "must be true or false"]),
]


@pytest.mark.parametrize("lines, fragments", BAD, ids=[f"bad{i}" for i in range(len(BAD))])
def test_a_bad_tune_table_gets_one_line_and_exit_2(tmp_path, lines, fragments):
    path = _write(tmp_path, lines)
    out = tmp_path / "out"
    r = invoke("tune", path, "--out", out)
    assert r.code == 2, r.err
    assert len(r.error_lines) == 1, r.err
    line = r.error_lines[0]
    assert line.startswith(f"error: {path}:") and line.split(":")[2].strip().isdigit(), line  # file:line:
    for fragment in fragments:
        assert fragment in line, (fragment, line)
    assert not out.exists()


def test_a_budget_below_one_generation_is_refused(tmp_path):
    r = invoke("tune", _write(tmp_path, GOOD), "--budget", 3, "--out", tmp_path / "out")
    assert r.code == 2 and len(r.error_lines) == 1 and "less than one generation (popsize = 4)" in r.err


def test_a_scenario_without_a_tune_table_is_refused(tmp_path):
    r = invoke("tune", PAPER_MC, "--out", tmp_path / "out")
    assert r.code == 2 and len(r.error_lines) == 1 and "no [tune] table" in r.err


# --- the failure bound (issue 22) ------------------------------------------------

def test_failure_bound_sets_the_confirmation_count_by_the_rule_of_three():
    from wmrtrack.studies.tune.spec import bound_samples

    assert bound_samples(0.001) == 3000
    assert bound_samples(0.003) == 1000  # 3 / 0.003 is 1000.0000000000001 in floating point
    assert bound_samples(0.0007) == 4286  # ceil(4285.71...)
    assert bound_samples(0.5) == 6
    spec = _spec(failure_bound=0.002)
    assert spec.confirm_samples == 1500 and _spec().confirm_samples == 512 == _spec().confirm
    assert _spec(confirm=40).confirm_samples == 40


@pytest.mark.parametrize("table, fragment", [
    ({"failure_bound": 0.001, "confirm": 512}, "give confirm or failure_bound, not both"),
    ({"failure_bound": 0.0}, "failure_bound"),
    ({"failure_bound": 1.0}, "failure_bound"),
    ({"search_margin": 1.0}, "search_margin"),
])
def test_a_bad_failure_bound_or_margin_is_refused(table, fragment):
    from wmrtrack.errors import ScenarioError

    with pytest.raises(ScenarioError, match=fragment):
        TuneSpec.of(_short({"params": {"steering.gamma": [0.5, 2.0]}, **table}))


def test_the_95_percent_upper_bound_is_exact_clopper_pearson():
    from scipy.stats import binom

    from wmrtrack.studies.tune.objective import bound_record, failure_upper_bound

    # k = 0: 1 - 0.05^(1/n), just below the rule of three's 3 / n
    assert failure_upper_bound(3000, 0) == pytest.approx(1 - 0.05 ** (1 / 3000), rel=1e-12)
    assert 9.98e-4 < failure_upper_bound(3000, 0) < 1e-3 == 3 / 3000
    assert failure_upper_bound(512, 0) == pytest.approx(5.834e-3, rel=1e-3)  # the "about 0.6 %"
    # k > 0: the p at which k or fewer failures have probability 5 %
    for n, k in ((1000, 2), (3000, 1), (40, 7)):
        p = failure_upper_bound(n, k)
        assert binom.cdf(k, n, p) == pytest.approx(0.05, rel=1e-9)
        assert p > failure_upper_bound(n, k - 1)
    assert failure_upper_bound(1000, 2) == pytest.approx(6.29e-3, rel=2e-3)
    assert failure_upper_bound(10, 10) == 1.0 and failure_upper_bound(0, 0) == 1.0
    r = bound_record(3000, 0, 0.001)
    assert r["reached"] and r["rule_of_three"] == 0.001 and "Clopper-Pearson" in r["method"]
    assert not bound_record(3000, 1, 0.001)["reached"] and bound_record(3000, 1)["rule_of_three"] is None


def test_search_margin_tightens_the_constraints_and_min_is_a_statistic():
    ok = np.ones(10, dtype=bool)
    metrics = {"rms_pos_after": np.full(10, 1e-3), "peak_torque": np.full(10, 95.0),
               "min_cos_theta": np.linspace(0.15, 0.6, 10)}
    spec = _spec(constraints={"p95.peak_torque": {"max": 100.0}, "min.min_cos_theta": {"min": 0.1}})
    assert evaluate(spec, metrics, ok)["feasible"]
    tight = evaluate(spec, metrics, ok, margin=0.1)  # 95 > 90
    assert not tight["feasible"] and tight["p95.peak_torque"] == 95.0
    assert evaluate(spec, metrics, ok, margin=0.04)["feasible"]  # 95 <= 96, 0.15 >= 0.104
    assert evaluate(spec, metrics, ok)["min.min_cos_theta"] == 0.15
    assert not evaluate(spec, metrics, ok, margin=0.6)["feasible"]  # 0.15 < 0.16
    failed = ok.copy()
    failed[4] = False
    assert evaluate(spec, metrics, failed)["min.min_cos_theta"] == -math.inf  # a failure is the worst value


def test_the_smallest_cos_theta_is_that_of_the_run():
    import wmrtrack
    from wmrtrack.studies.tune.evaluate import Evaluator

    sc = _short({"params": {"steering.gamma": [0.5, 2.0]}}, t_final=2.0)
    ev = Evaluator(sc, TuneSpec.of(sc), threads=1)
    drawn = ev.draw(3, 11)
    res = ev.run(np.array([[1.0]]), drawn)[0]
    for s in range(3):
        one = wmrtrack.simulate(ev.robot(np.concatenate([[1.0], drawn[0][s]])))  # no random effects
        theta = np.asarray(one["theta"])[:-1]  # the sample times t_k, k < n
        assert res["metrics"]["min_cos_theta"][s] == pytest.approx(np.abs(np.cos(theta)).min(), rel=1e-9)
    assert 0 < res["metrics"]["min_cos_theta"].min() < 1


def test_confirmation_in_small_batches_gives_the_one_batch_numbers_and_drops_hopeless_leaders():
    from wmrtrack.studies.tune.evaluate import Evaluator

    table = {"params": {"steering.gamma": [0.5, 3.0]}, "constraints": {"failures": 0,
             "max.peak_torque": {"max": 95.0}}}
    sc = _short(table, t_final=1.0)
    ev = Evaluator(sc, TuneSpec.of(sc), threads=1)
    X = np.array([[0.6], [1.0], [2.5]])
    drawn = ev.draw(12, 5)
    whole = ev.run(X, drawn)
    runs = ev.runs
    parts = tune_run.confirm(ev, X, drawn, None, chunk_runs=9)  # 3 candidates x 3 samples per batch
    peaks = [r["metrics"]["peak_torque"] for r in whole]
    for c in range(3):
        if parts[c]["samples_run"] == 12:
            assert np.array_equal(parts[c]["metrics"]["peak_torque"], peaks[c])
            assert parts[c]["score"] == whole[c]["score"]
        else:  # left the race: its max.peak_torque was already above 95 N m
            n = parts[c]["samples_run"]
            assert n < 12 and np.max(peaks[c][:n]) > 95.0 and not whole[c]["feasible"]
    assert any(p["samples_run"] < 12 for p in parts) and any(p["samples_run"] == 12 for p in parts)
    assert [p["samples_run"] for p in parts] == [12, 7, 3]  # batches of 3 x 3, 2 x 4, then 1 x 5
    assert ev.runs - runs == 22  # of 36 in one batch


@pytest.fixture(scope="module")
def bound_result():
    table = {"params": {"steering.gamma": [0.5, 3.0]}, "samples": 4, "budget": 8, "popsize": 4, "seed": 2,
             "failure_bound": 0.1, "leaders": 2, "holdout": 20, "constraints": {"failures": 0}}
    sc = _short(table, t_final=1.0)
    return tune(sc, threads=2)


def test_summary_and_comparison_state_the_bound_reached(bound_result, tmp_path):
    import json

    from wmrtrack.studies.tune.objective import failure_upper_bound

    result = bound_result
    confirm = [r for r in result.history if r["stage"] == "confirm"]
    assert all(r["samples"] == 30 for r in confirm if r["feasible"])  # ceil(3 / 0.1)
    assert all(r["samples"] == 4 for r in result.history if r["stage"] == "search")
    result.save(tmp_path, figures=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["failure_bound"] == 0.1 and summary["confirm_samples"] == 30
    c, h = summary["bound"]["confirm"], summary["bound"]["holdout"]
    assert (c["samples"], c["failures"], c["target"]) == (30, 0, 0.1) and c["reached"]
    assert c["upper_95"] == failure_upper_bound(30, 0) < 0.1
    assert summary["failure_bound_source"] == "given" == c["source"]
    assert (h["samples"], h["failures"]) == (20, result.comparison["tuned"]["failures"])
    assert h["upper_95"] == failure_upper_bound(20, h["failures"])
    assert 0 < summary["engine_seconds"] <= summary["seconds"]
    md = (tmp_path / "comparison.md").read_text()
    assert "Clopper-Pearson" in md and "| confirmation (the leaders' check) | 30 | 0 | 9.5 % (failure_bound 10 %: reached) |" in md
    assert "default" not in md.split("Failure rate")[1].split("Search:")[0]  # a bound given is no default
    assert f"| held-out (never used while tuning) | 20 | {h['failures']} |" in md


def test_margins_hold_in_the_search_only():
    ok = np.ones(10, dtype=bool)
    metrics = {"rms_pos_after": np.full(10, 1e-3), "min_cos_theta": np.linspace(0.15, 0.6, 10),
               "peak_torque": np.full(10, 95.0)}
    spec = _spec(constraints={"failures": 0}, margins={"min.min_cos_theta": {"min": 0.2}})
    assert evaluate(spec, metrics, ok)["feasible"]  # the check and the comparison: constraints alone
    searched = evaluate(spec, metrics, ok, search=True)
    assert not searched["feasible"] and searched["min.min_cos_theta"] == 0.15
    both = _spec(constraints={"p95.peak_torque": {"max": 100.0}}, margins={"p95.peak_torque": {"max": 90.0}})
    assert evaluate(both, metrics, ok)["feasible"] and not evaluate(both, metrics, ok, search=True)["feasible"]
    from wmrtrack.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"\[tune.margins\] failures"):
        TuneSpec.of(_short({"params": {"steering.gamma": [0.5, 2.0]}, "margins": {"failures": 0}}))


# --- the defaults: the failure bound of failures = 0, the |cos theta| margin of Eq 7 --

@pytest.mark.parametrize("table, source, samples", [
    ({"constraints": {"failures": 0}}, "default", 3000),           # ceil(3 / 0.001)
    ({"constraints": {"failures": 0.0, "p95.peak_torque": {"max": 100.0}}}, "default", 3000),
    ({"constraints": {"failures": 0}, "confirm": 512}, None, 512),  # confirm given: no default
    ({"constraints": {"failures": 0}, "confirm": 0}, None, 0),
    ({"constraints": {"failures": 0}, "failure_bound": 0.002}, "given", 1500),
    ({"constraints": {"failures": 0.01}}, None, 512),               # failures allowed: no bound
    ({"constraints": {"p95.peak_torque": {"max": 100.0}}}, None, 512),
    ({}, None, 512),
])
def test_failures_0_without_a_bound_or_confirm_aims_at_failure_bound_0_001(table, source, samples):
    spec = TuneSpec.of(_short({"params": {"steering.gamma": [0.5, 2.0]}, **table}))
    assert (spec.bound_source, spec.confirm_samples) == (source, samples)
    expected = {"default": 0.001, "given": 0.002, None: None}[source]
    assert spec.target_bound == expected
    # overrides of tune() (samples, budget, seed) keep it
    assert spec.model_copy(update={"samples": 3}).confirm_samples == samples


@pytest.fixture(scope="module")
def default_result():
    """failures = 0 as a user writes it: no failure_bound, no confirm, no margins; a generation of
    4 candidates x 250 samples (1000 runs), 1 leader and the scenario's values checked again."""
    table = {"params": {"steering.gamma": [0.5, 3.0]}, "samples": 250, "popsize": 4, "budget": 4,
             "seed": 6, "leaders": 1, "holdout": 4, "constraints": {"failures": 0}}
    return tune(_short(table, t_final=0.1), threads=2, record=True)


def test_the_default_bound_checks_3000_samples_in_batches_of_the_search(default_result):
    result = default_result
    confirm = [r for r in result.history if r["stage"] == "confirm"]
    assert len(confirm) == 2 and all(r["samples"] == 3000 for r in confirm)  # none failed in 0.1 s
    c = result.bound["confirm"]
    assert (c["samples"], c["failures"], c["target"], c["source"]) == (3000, 0, 0.001, "default")
    assert c["reached"] and c["upper_95"] < 0.001
    sizes = [len(b) for b in result.batches]
    # the search's generation, then 2 x 3000 confirmation runs in batches of its 4 x 250 runs, the held-out 2 x 4
    assert sizes == [1000] + [1000] * 6 + [8]


def test_the_default_bound_and_margin_are_reported_as_defaults(default_result, tmp_path):
    import json

    default_result.save(tmp_path, figures=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["failure_bound"] == 0.001 and summary["failure_bound_source"] == "default"
    assert summary["confirm_samples"] == 3000 and summary["bound"]["confirm"]["source"] == "default"
    m = summary["cos_margin"]
    assert m["key"] == "min.min_cos_theta" and m["source"] == "default" and m["scale"] == 0.15
    assert m["min"] == pytest.approx(0.15 / math.sqrt(2), rel=1e-12)
    md = (tmp_path / "comparison.md").read_text()
    assert ("| confirmation (the leaders' check) | 3000 | 0 | 0.0998 % (failure_bound 0.1 %, the default "
            "for failures = 0: reached) |") in md
    assert "Search margin by default (ailon steering" in md and "`min.min_cos_theta` >= 0.1061" in md
    assert "cos_margin = false" in md


def test_the_command_states_the_default_bound_and_margin(tmp_path):
    lines = ('[tune]\nsamples = 250\npopsize = 4\nbudget = 4\nleaders = 1\nholdout = 4\n\n'
             '[tune.params]\n"steering.gamma" = [0.5, 3.0]\n\n[tune.constraints]\nfailures = 0\n')
    r = invoke("tune", _write(tmp_path, lines, t_final=0.1), "--out", tmp_path / "out", "--no-figures")
    assert r.code == 0, r.err
    assert "confirmation 0 failures of 3000, 95 % upper bound 0.000998 (failure_bound 0.001, the default " \
           "for failures = 0)" in r.out
    assert "search margin min.min_cos_theta >= 0.106 (default" in r.out


def test_the_ailon_margin_is_the_scaled_smallest_cos_theta_d_of_the_reference():
    from wmrtrack.studies.tune.evaluate import Evaluator
    from wmrtrack.studies.tune.spec import COS_MARGIN_SCALE, default_cos_margin

    assert COS_MARGIN_SCALE == 0.15  # docs/tuning.md states it
    for g, smallest in (("sin(0.5*x) + 0.5*x + 1", 1 / math.sqrt(2)),  # slope 1 at x = 0, the start
                        ("0.5*x + 1", 2 / math.sqrt(5))):                # a line of slope 0.5
        data = tomllib.loads(PAPER_MC.read_text())
        data["simulation"].update(t_final=1.0, t_settle=0.5)
        data["reference"]["g"] = g
        data["tune"] = {"params": {"steering.gamma": [0.5, 2.0]}}
        sc = parse_scenario(data)
        spec = TuneSpec.of(sc)
        m = default_cos_margin(sc, spec, Evaluator(sc, spec).table)
        assert m is not None and m["key"] == "min.min_cos_theta" and m["law"] == "ailon"
        assert m["reference_min_abs_cos_theta_d"] == pytest.approx(smallest, rel=1e-9)
        assert m["min"] == pytest.approx(0.15 * smallest, rel=1e-9)


def test_no_default_margin_for_kanayama_steering():
    from wmrtrack.studies.tune.evaluate import Evaluator
    from wmrtrack.studies.tune.spec import default_cos_margin

    data = tomllib.loads(PAPER_MC.read_text())
    data["simulation"].update(t_final=1.0, t_settle=0.5)
    data["steering"] = {"type": "kanayama"}
    data["tune"] = {"params": {"steering.k_x": [0.5, 5.0]}}
    sc = parse_scenario(data)
    spec = TuneSpec.of(sc)
    assert default_cos_margin(sc, spec, Evaluator(sc, spec).table) is None
    ailon = _short({"params": {"steering.gamma": [0.5, 2.0]}}, t_final=1.0)
    assert default_cos_margin(ailon, TuneSpec.of(ailon), Evaluator(sc, spec).table) is not None


def _near_pi_2(**table):
    """A 0.1 s tune whose starts head at theta = 1.48 .. 1.5 rad (|cos theta| 0.07 .. 0.09 at t = 0,
    below the default margin 0.106), so that the margin decides feasibility in the search."""
    data = tomllib.loads(PAPER_MC.read_text())
    data["simulation"].update(t_final=0.1, t_settle=0.05)
    data["montecarlo"]["vary"]["initial.theta"] = {"uniform": [1.48, 1.5]}
    data["tune"] = {"params": {"steering.gamma": [0.5, 3.0]}, "samples": 2, "popsize": 4, "budget": 4,
                    "confirm": 0, "holdout": 2, **table}
    return tune(parse_scenario(data), threads=1)


def test_the_default_margin_holds_in_the_search_and_a_key_turns_it_off():
    on = _near_pi_2()
    assert on.cos_margin is not None and on.spec.margins["min.min_cos_theta"].min == on.cos_margin["min"]
    rows = [r for r in on.history if r["stage"] == "search"]
    assert all(0.07 < r["min.min_cos_theta"] < 0.09 and not r["feasible"] for r in rows)
    off = _near_pi_2(cos_margin=False)
    assert off.cos_margin is None and off.spec.margins == {}
    rows = [r for r in off.history if r["stage"] == "search"]
    assert all(r["feasible"] and "min.min_cos_theta" not in r for r in rows)


@pytest.mark.parametrize("where", ["margins", "constraints"])
def test_the_users_own_cos_theta_bound_replaces_the_default_margin(where):
    result = _near_pi_2(**{where: {"min.min_cos_theta": {"min": 0.05}}})
    assert result.cos_margin is None
    bounds = result.spec.bounds(search=True)
    assert list(bounds) == ["min.min_cos_theta"] and bounds["min.min_cos_theta"][1].min == 0.05
    rows = [r for r in result.history if r["stage"] == "search"]
    assert all(r["feasible"] for r in rows)  # 0.07 .. 0.09 >= 0.05: the default 0.106 is not applied
