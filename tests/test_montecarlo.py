"""Monte Carlo: batch against single runs, determinism, distributions, isolation, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

import wmrtrack as w
from wmrtrack.studies.montecarlo import METRIC_COLUMNS, OUTPUT_FILES, Distribution, MonteCarloSpec, draw_values, monte_carlo, sample_scenario
from wmrtrack.scenario.scenario import parse_scenario

from cli_utils import invoke

UNCERTAIN = {
    "plant": {"mass_scale": 1.1, "inertia_scale": 1.1},
    "velocity": {"type": "ismc", "k1": 1.949, "k2": 2.848, "eps1": 0.1, "eps2": 0.5},
    "simulation": {"t_final": 1.0, "t_settle": 0.5},
}
VARY = {
    "plant.mass_scale": {"uniform": [0.9, 1.3]},
    "plant.inertia_scale": {"uniform": [0.9, 1.3]},
    "plant.friction_force": {"normal": [0.0, 0.2]},
    "initial.x": {"normal": [3.0, 0.2], "truncate": [2.5, 3.5]},
    "initial.theta": {"uniform": [-0.3, 0.3]},
    "steering.b": {"choice": [5.0, 6.0, 7.0]},
    "velocity.c1": {"uniform": [0.4, 0.6]},
}


def _scenario(vary=VARY, samples=8, seed=3, **tables):
    data = {**UNCERTAIN, **tables, "montecarlo": {"samples": samples, "seed": seed, "vary": vary}}
    return parse_scenario(data)


def _metrics_of(result):
    return {**{k: result.final[k] for k in ("e1", "e2", "e3", "v_e", "omega_e")},
            **{k: result.metrics[k] for k in METRIC_COLUMNS[5:]}}


def _same(a, b):
    return a == b or (a is None and b is None) or (isinstance(a, float) and math.isnan(a) and b is None)


# --- batch equals loop ----------------------------------------------------------

@pytest.mark.parametrize("rule", [False, True])
def test_batch_of_drawn_robots_equals_each_robot_run_alone(rule):
    """Sample by sample, the batch gives the numbers wmrtrack.simulate gives the
    sample's own scenario, bit for bit; with rule gains (Eq 21-22) each robot's
    k1, k2 come from its own initial state."""
    velocity = {"type": "ismc"} if rule else UNCERTAIN["velocity"]
    # with rule gains only the initial state and the plant vary, so that the gains
    # differ from robot to robot through the initial velocity errors alone
    vary = {k: v for k, v in VARY.items() if not rule or k.split(".")[0] in ("initial", "plant")}
    sc = _scenario(vary=vary, samples=5, velocity=velocity)
    mc = monte_carlo(sc, threads=2, chunk=2)
    assert mc.status == ["ok"] * 5
    gains = set()
    for s in range(5):
        single = w.simulate(sample_scenario(sc, mc.keys, mc.values[s]))
        assert single.ok
        for name, value in _metrics_of(single).items():
            assert _same(float(mc.results[name][s]), value), (s, name)
        gains.add(single.gains["k1"])
    # the robots do differ, and so do their rule gains
    assert len({float(mc.results["e1"][s]) for s in range(5)}) == 5
    assert (len(gains) == 5) if rule else (gains == {1.949})


def test_sample_scenario_sets_exactly_the_drawn_keys():
    sc = _scenario()
    keys = ("plant.mass_scale", "initial.x", "steering.b")
    one = sample_scenario(sc, keys, (1.25, 2.75, 7.0))
    assert (one.plant.mass_scale, one.initial.x, one.steering.b) == (1.25, 2.75, 7.0)
    assert one.plant.inertia_scale == 1.1 and one.initial.y == sc.initial.y
    with pytest.raises(w.ScenarioError, match="mass_scale"):
        sample_scenario(sc, keys, (-1.0, 2.75, 7.0))


# --- determinism ----------------------------------------------------------------

def test_same_seed_gives_bit_identical_samples_csv_whatever_chunk_pieces_and_threads(tmp_path):
    """70 samples, run with different chunk arguments, slicings and thread counts."""
    sc = _scenario(samples=70)
    texts = []
    for k, (chunk, threads, pieces, block) in enumerate(((1, 1, 1, 4096), (64, 2, 3, 4096),
                                                         (3, 2, 5, 9), (7, 1, 2, 33))):
        mc = monte_carlo(sc, chunk=chunk, threads=threads, pieces=pieces, block=block)
        texts.append(mc.to_csv(tmp_path / f"samples{k}.csv").read_bytes())
    assert all(t == texts[0] for t in texts[1:])
    rows = texts[0].decode().splitlines()
    assert rows[0].startswith("sample,child_seed,")  # the header first
    assert len(rows) == 71 and rows[1].startswith("0,3:0,")


def test_a_freshly_compiled_kernel_gives_the_numbers_of_the_cached_one(tmp_path, run_python):
    """numba's engine: the kernel loaded from its disk cache and one compiled now agree bit
    for bit (they did not while a loop could be vectorised differently).  A
    first process compiles the kernel into an empty cache, a second loads it
    from there; this process compiles it afresh, uncached."""
    from wmrtrack.engine import codegen
    from wmrtrack.engine.batch import Batch
    from wmrtrack.engine.rows import KINDS
    from wmrtrack.engine.run import run_batch

    script = """
import json, os, sys
os.environ["WMRTRACK_ENGINE"] = "numba"  # numba's disk cache
import numpy as np
from wmrtrack.engine.batch import Batch
from wmrtrack.engine.run import run_batch
from wmrtrack.scenario.scenario import parse_scenario

batch = Batch.from_scenarios([parse_scenario(json.loads(sys.stdin.read()))] * 70)
batch.X0[:, 0] += np.linspace(-0.5, 0.5, 70)
kernel = batch.kernel()
out = run_batch(batch, traced=(0, 69), trace_every=1, band_every=50, threads=1)
np.savez(OUT, **{n: getattr(out, n) for n in ("X", "final", "metrics", "trace", "band")})
print(json.dumps({"hits": sum(kernel.stats.cache_hits.values()),
                  "misses": sum(kernel.stats.cache_misses.values())}))
"""
    counts = []
    for k in range(2):  # one cache folder: compiled by the first process, loaded by the second
        code = script.replace("OUT", repr(str(tmp_path / f"run{k}.npz")))
        counts.append(run_python(code, tmp_path / "cache", stdin=json.dumps(UNCERTAIN)))
    assert counts == [{"hits": 0, "misses": 1}, {"hits": 1, "misses": 0}]

    batch = Batch.from_scenarios([parse_scenario(UNCERTAIN)] * 70)
    batch.X0[:, 0] += np.linspace(-0.5, 0.5, 70)
    fresh = codegen._uncached(codegen._TEMPLATE.read_text(),
                              dict(zip(codegen.ROLES, (batch.components[k] for k in KINDS))))
    out = run_batch(batch, traced=(0, 69), trace_every=1, band_every=50, threads=1, kernel=fresh)
    compiled, cached = (np.load(tmp_path / f"run{k}.npz") for k in range(2))
    for name in ("X", "final", "metrics", "trace", "band"):
        assert np.array_equal(getattr(out, name), cached[name]), name
        assert np.array_equal(compiled[name], cached[name]), name


def test_draws_depend_on_the_seed_and_sample_only():
    spec = MonteCarloSpec.of(_scenario())
    assert isinstance(spec, MonteCarloSpec) and (spec.samples, spec.seed) == (8, 3)
    a = draw_values(spec, samples=50, seed=11)
    assert np.array_equal(a, draw_values(spec, samples=50, seed=11))
    assert not np.any(a[:, :5] == draw_values(spec, samples=50, seed=12)[:, :5])
    # sample s draws from SeedSequence(seed).spawn(...)[s]: a longer run starts with the same draws
    assert np.array_equal(draw_values(spec, samples=80, seed=11)[:50], a)
    u = np.random.default_rng(np.random.SeedSequence(11, spawn_key=(7,))).random(len(spec.vary))
    assert a[7, 0] == 0.9 + (1.3 - 0.9) * u[0]


# --- distributions ----------------------------------------------------------------

N_LARGE = 40_000


def _draw(dist: dict, n=N_LARGE, seed=5):
    spec = MonteCarloSpec(samples=n, seed=seed, vary={"initial.x": dist})
    return draw_values(spec)[:, 0]


def test_uniform_has_its_bounds_mean_and_variance():
    x = _draw({"uniform": [2.0, 5.0]})
    assert x.min() >= 2.0 and x.max() < 5.0
    assert abs(x.mean() - 3.5) < 5 * 3 / math.sqrt(12 * N_LARGE)
    assert abs(x.var() - 9 / 12) < 0.02
    # uniform in distribution, not only in moments
    assert stats.kstest(x, "uniform", args=(2.0, 3.0)).pvalue > 1e-3


def test_normal_has_its_mean_and_std():
    x = _draw({"normal": [3.0, 0.2]})
    assert abs(x.mean() - 3.0) < 5 * 0.2 / math.sqrt(N_LARGE)
    assert abs(x.std() - 0.2) < 0.005
    assert stats.kstest(x, "norm", args=(3.0, 0.2)).pvalue > 1e-3


@pytest.mark.parametrize("lo, hi", [(2.9, 3.4), (3.7, 3.8)])  # the second deep in the upper tail
def test_truncated_normal_stays_in_bounds_with_the_truncated_moments(lo, hi):
    x = _draw({"normal": [3.0, 0.2], "truncate": [lo, hi]})
    assert x.min() >= lo and x.max() <= hi
    a, b = (lo - 3.0) / 0.2, (hi - 3.0) / 0.2
    ref = stats.truncnorm(a, b, loc=3.0, scale=0.2)
    assert abs(x.mean() - ref.mean()) < 5 * ref.std() / math.sqrt(N_LARGE)
    assert abs(x.std() / ref.std() - 1) < 0.03
    assert stats.kstest(x, ref.cdf).pvalue > 1e-3


def test_choice_draws_each_value_equally_often():
    x = _draw({"choice": [1.0, 2.0, 4.0, 8.0]})
    counts = np.array([(x == v).sum() for v in (1.0, 2.0, 4.0, 8.0)])
    assert counts.sum() == N_LARGE
    assert stats.chisquare(counts).pvalue > 1e-3


def test_a_distribution_round_trips_through_toml():
    sc = _scenario()
    import tomllib

    back = parse_scenario(tomllib.loads(sc.to_toml()))
    assert back.extras["montecarlo"] == sc.extras["montecarlo"]
    assert MonteCarloSpec.of(back) == MonteCarloSpec.of(sc)
    assert Distribution(normal=(1.0, 0.5), truncate=(0.0, 2.0)).text() == \
        "normal = [1, 0.5], truncate = [0, 2]"


# --- isolation ----------------------------------------------------------------------

def test_a_diverging_sample_is_marked_and_the_others_match_an_undisturbed_run():
    """Plant mass 9e-9 kg: v' is huge and the state leaves |x| <= 1e8 at once."""
    sc = _scenario(vary={"plant.mass_scale": {"choice": [1.1, 1e-9]}}, samples=8, seed=1)
    mc = monte_carlo(sc, threads=2, chunk=3)
    tiny = mc.values[:, 0] == 1e-9
    assert 0 < tiny.sum() < 8
    undisturbed = _metrics_of(w.simulate(sc))  # the base plant has mass_scale = 1.1
    for s in range(8):
        if tiny[s]:
            assert mc.status[s] == "diverged"
            assert "became non-finite or exceeded" in mc.messages[s] and "t = " in mc.messages[s]
            assert all(math.isnan(mc.results[m][s]) for m in METRIC_COLUMNS)
        else:
            assert mc.status[s] == "ok"
            for name, value in undisturbed.items():
                assert _same(float(mc.results[name][s]), value), (s, name)
    assert mc.failures() == {"diverged": int(tiny.sum())}


def test_values_a_key_refuses_mark_the_sample_invalid_and_it_is_not_run():
    sc = _scenario(vary={"plant.mass_scale": {"normal": [1.0, 0.8]}}, samples=12, seed=2)
    mc = monte_carlo(sc)
    bad = mc.values[:, 0] <= 0
    assert 0 < bad.sum() < 12
    assert [s == "invalid" for s in mc.status] == list(bad)
    assert all("mass_scale" in m and "must be > 0" in m for m, b in zip(mc.messages, bad) if b)
    assert np.all(np.isnan(mc.band[bad])) and all(np.isnan(mc.results["e1"][bad]))
    assert mc.status.count("ok") == 12 - int(bad.sum())  # every valid sample ran to the end
    assert mc.failures() == {"invalid": int(bad.sum())}


def test_each_sample_has_its_own_noise_stream():
    sc = _scenario(vary={}, samples=3, sensor={"noise_position": 0.01, "seed": 4},
                   simulation={"t_final": 0.5, "t_settle": 0.2})
    mc = monte_carlo(sc)
    assert len({float(mc.results["e1"][s]) for s in range(3)}) == 3


# --- command line ----------------------------------------------------------------------

MC_TOML = """
[plant]
mass_scale = 1.1
inertia_scale = 1.1

[velocity]
k1 = 1.949
k2 = 2.848
eps1 = 0.1
eps2 = 0.5

[simulation]
t_final = 2.0
t_settle = 1.0

[montecarlo]
samples = 50
seed = 7

[montecarlo.vary]
"plant.mass_scale" = { uniform = [0.9, 1.3] }
"initial.x" = { normal = [3.0, 0.2], truncate = [2.5, 3.5] }
"velocity.k1" = { choice = [1.8, 1.949, 2.1] }
"""


def test_cli_writes_every_file(tmp_path):
    path = tmp_path / "mc.toml"
    path.write_text(MC_TOML)
    out = tmp_path / "out"
    r = invoke("montecarlo", path, "--samples", 20, "--seed", 9, "--out", out, "--quiet")
    assert r.code == 0, r.err
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    rows = (out / "samples.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert len(rows) == 21 and header[:5] == ["sample", "child_seed", "plant.mass_scale",
                                              "initial.x", "velocity.k1"]
    assert header[5:7] == ["status", "message"] and tuple(header[7:]) == METRIC_COLUMNS
    assert rows[20].startswith("19,9:19,")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["count"] == 20 and summary["ok"] == 20 and summary["seed"] == 9
    p = summary["percentiles"]["rms_pos_after"]
    assert 0 < p["p5"] <= p["p50"] <= p["p95"] <= p["p99"]
    for name in ("bands.png", "hist.png", "sensitivity.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the same seed again: the same samples.csv
    again = tmp_path / "again"
    assert invoke("montecarlo", path, "--samples", 20, "--seed", 9, "--out", again, "-q",
                  "--threads", 1).code == 0
    assert (again / "samples.csv").read_bytes() == (out / "samples.csv").read_bytes()


BAD = {
    "unknown key": ('"plant.mas" = { uniform = [0.9, 1.1] }', ["plant.mas", "did you mean", "plant.mass"]),
    "unknown table": ('"plnt.mass" = { uniform = [0.9, 1.1] }', ["unknown table [plnt]", "[plant]"]),
    "not numeric": ('"velocity.switching" = { choice = [1.0] }', ["velocity.switching", "not a number"]),
    "shared table": ('"simulation.dt" = { uniform = [0.001, 0.002] }', ["simulation.dt", "shared"]),
    "lo > hi": ('"plant.mass_scale" = { uniform = [1.1, 0.9] }', ["plant.mass_scale", "lo <= hi"]),
    "std < 0": ('"initial.x" = { normal = [3.0, -0.2] }', ["initial.x", "std >= 0"]),
    "empty truncation": ('"initial.x" = { normal = [3.0, 0.1], truncate = [10.0, 11.0] }',
                         ["initial.x", "no probability"]),
    "two distributions": ('"initial.x" = { uniform = [1, 2], choice = [1.0] }', ["exactly one"]),
    "support breaks a bound": ('"plant.mass_scale" = { uniform = [-0.5, 1.1] }',
                               ["plant.mass_scale", "-0.5", "must be > 0"]),
    "key of another law": ('"velocity.k_l" = { uniform = [1, 2] }', ["velocity.k_l", "ismc"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_montecarlo_table_gives_one_line_and_exit_2(tmp_path, case):
    line, words = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text("[simulation]\nt_final = 1.0\n\n[montecarlo]\nsamples = 5\n\n"
                    f"[montecarlo.vary]\n{line}\n")
    out = tmp_path / "out"
    r = invoke("montecarlo", path, "--out", out)
    assert r.code == 2
    assert len(r.error_lines) == 1, r.err
    assert r.error_lines[0].startswith(f"error: {path}:")
    for word in words:
        assert word in r.error_lines[0], (word, r.error_lines[0])
    assert "Traceback" not in r.err and not out.exists()


@pytest.mark.parametrize("text, words", [
    ("[montecarlo]\nsamples = 0\n", ["samples", ">= 1"]),
    ("[simulation]\nt_final = 1.0\n", ["no [montecarlo] table"]),
])
def test_bad_samples_or_no_table_give_one_line_and_exit_2(tmp_path, text, words):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    r = invoke("montecarlo", path, "--out", tmp_path / "out")
    assert r.code == 2 and len(r.error_lines) == 1, r.err
    assert all(word in r.error_lines[0] for word in words), r.error_lines[0]


@pytest.mark.parametrize("command", ["check", "run"])
def test_check_and_run_refuse_a_bad_montecarlo_table_too(tmp_path, command):
    """The [montecarlo] table is parsed by its study, and the other commands
    that read the file still refuse a broken one, with its line."""
    path = tmp_path / "bad.toml"
    path.write_text("[simulation]\nt_final = 0.1\n\n[montecarlo]\nsamples = 5\n\n"
                    '[montecarlo.vary]\n"plant.mas" = { uniform = [0.9, 1.1] }\n')
    args = [command, path] + (["--out", tmp_path / "out"] if command == "run" else [])
    r = invoke(*args)
    assert r.code == 2 and len(r.error_lines) == 1, r.err
    # line 7, the [montecarlo.vary] table the key is in
    assert r.error_lines[0].startswith(f"error: {path}:7: ") and "plant.mass" in r.error_lines[0]
    assert not (tmp_path / "out").exists()


def test_hist_png_draws_values_a_few_ulps_apart(tmp_path):
    """Robots that all end in the same state (to the last bits) get one bar in
    hist.png, not matplotlib's "Too many bins for data range"."""
    result = monte_carlo(_scenario(samples=6))
    ok = result.ok
    assert ok.sum() >= 2
    spread = np.array([1.0, np.nextafter(1.0, 2.0), np.nextafter(np.nextafter(1.0, 2.0), 2.0)])
    for name in ("e3", "v_e", "omega_e"):  # 1, 1 + ulp, 1 + 2 ulp, ...
        result.results[name][ok] = np.resize(spread, ok.sum())
    written = result.plot(tmp_path)
    hist = tmp_path / "hist.png"
    assert hist in written and hist.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
