"""A run's files: timeseries.parquet / timeseries.csv written in chunks and read
back bit for bit, load_result and `wmrtrack plot`, folders that are not a
run's, repr and to_pandas, the environment recorded in every output, and the
envelopes the figures are drawn from."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from cli_utils import invoke
from PIL import Image

import wmrtrack
from wmrtrack import Scenario, ScenarioError, load_result, simulate
from wmrtrack.engine.channels import CHANNELS
from wmrtrack.provenance import environment, one_line
from wmrtrack.report import envelope as envmod
from wmrtrack.report import timeseries
from wmrtrack.report.envelope import Envelopes, envelope, envelope_index
from wmrtrack.report.plots import RUN_FIGURES
from wmrtrack.scenario.tables import Simulation

ROOT = Path(__file__).parents[1]
SCENARIO = "[simulation]\nt_final = 3.0\ndt = 0.005\nt_settle = 1.0\n"
SPECIAL = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, 1e-310, 1 / 3, 0.1, 1e22,
                    -1.7976931348623157e308, 123456789012345678.0])


@pytest.fixture(scope="module")
def result():
    return simulate(Scenario(simulation=Simulation(t_final=3.0, dt=0.005, t_settle=1.0)))


def _bits(a) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def _odd(result):
    """``result`` with awkward floats in some channels: -0.0, NaN, inf, subnormals."""
    n = len(result.t)
    data = dict(result.data)
    data["s1"] = np.resize(SPECIAL, n)
    data["u2"] = -np.resize(SPECIAL, n)[::-1].copy()
    return dataclasses.replace(result, data=data)


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_save_and_load_result_round_trip_bit_for_bit(result, tmp_path, fmt, monkeypatch):
    monkeypatch.setattr(timeseries, "CHUNK_ROWS", 97)  # many chunks, row groups,
    monkeypatch.setattr(timeseries, "CSV_CHUNK_ROWS", 31)  # CSV chunks on two threads
    odd = _odd(result)
    odd.save(tmp_path / "run", figures=False, format=fmt)
    names = sorted(p.name for p in (tmp_path / "run").iterdir())
    assert names == sorted(["metrics.json", "scenario.toml", timeseries.FILE_NAMES[fmt]])
    back = load_result(tmp_path / "run")
    assert back == odd and back is not odd
    assert back.columns == CHANNELS
    for c in CHANNELS:  # == compares the bits; say so channel by channel too
        x, y = np.asarray(back[c]), np.asarray(odd[c])
        nan = np.isnan(y)
        assert np.array_equal(nan, np.isnan(x)), c
        assert _bits(x[~nan]) == _bits(y[~nan]), c  # -0.0, subnormals, every digit
        if fmt == "parquet":  # binary: even the sign of a NaN is kept (CSV text has one "nan")
            assert _bits(x) == _bits(y), c
    assert back != result  # the odd channels differ from the run's own


def test_equality_sees_one_flipped_bit_and_nan_metrics_are_equal(result):
    same = dataclasses.replace(result, data={c: v.copy() for c, v in result.data.items()})
    assert same == result
    flipped = same.data["e3"].view(np.uint64)
    flipped[len(flipped) // 2] ^= 1
    assert same != result
    nan = dataclasses.replace(result, metrics={**result.metrics, "settling_time": float("nan")})
    assert nan == dataclasses.replace(nan, metrics=dict(nan.metrics))
    assert dataclasses.replace(result, data={**result.data, "t": -0.0 * result.t}) != \
        dataclasses.replace(result, data={**result.data, "t": 0.0 * result.t})


def test_csv_is_shortest_round_trip_text_after_the_header(result, tmp_path):
    path = _odd(result).to_csv(tmp_path / "ts.csv")
    lines = path.read_text().splitlines()
    assert lines[0].split(",") == list(CHANNELS)  # the header first (RFC 4180)
    assert len(lines) == 1 + len(result.t)
    q = CHANNELS.index("s1")
    cells = [line.split(",")[q] for line in lines[1:1 + len(SPECIAL)]]
    assert all(len(c) <= len(repr(float(v))) for c, v in zip(cells, SPECIAL))  # no 17-digit padding
    assert [float(c) for c in cells][:2] == [0.0, -0.0] and cells[1].startswith("-")
    # readers that know nothing of wmrtrack open it as it is
    import pandas as pd

    frame = pd.read_csv(path)
    assert tuple(frame.columns) == CHANNELS
    assert np.array_equal(frame["e1"].to_numpy(), result["e1"])
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames) == CHANNELS
        assert float(next(reader)["x"]) == result["x"][0]
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    assert np.array_equal(table[:, CHANNELS.index("omega_e")], result["omega_e"])


def test_parquet_holds_float64_columns_and_the_environment(result, tmp_path):
    import pyarrow.parquet as pq

    path = result.to_parquet(tmp_path / "ts.parquet")
    pf = pq.ParquetFile(path)
    assert pf.schema_arrow.names == list(CHANNELS)
    assert all(str(t) == "double" for t in pf.schema_arrow.types)
    meta = json.loads(pf.schema_arrow.metadata[timeseries.PROVENANCE_KEY])
    assert meta == environment() and set(meta) == {"wmrtrack", "numba", "numpy", "python", "cpu"}
    assert pf.metadata.num_rows == len(result.t)


def test_the_writers_refuse_columns_of_different_lengths(tmp_path):
    with pytest.raises(ValueError, match="differ in length"):
        timeseries.write_parquet(tmp_path / "x.parquet", {"t": np.zeros(3), "x": np.zeros(2)})


def test_repr_is_short_and_says_status_span_samples_and_metrics(result):
    text = repr(result)
    assert len(text) < 250 and "array" not in text and "\n" not in text
    assert text.startswith("<Result ok: t = 0 .. 3 s")
    assert f"{len(result.t):,} samples x {len(CHANNELS)} channels" in text
    assert f"rms_pos_after={result.metrics['rms_pos_after']:.4g}" in text
    failed = dataclasses.replace(result, status="diverged")
    assert repr(failed).startswith("<Result diverged:")


def test_to_pandas_views_the_engine_trace_and_a_loaded_result_without_copies(result, tmp_path):
    frame = result.to_pandas()
    assert list(frame.columns) == list(CHANNELS) and len(frame) == len(result.t)
    for c in ("t", "x", "tau_r"):
        col = frame[c].to_numpy()
        assert np.shares_memory(col, result[c]) and np.array_equal(col, result[c])
    with pytest.raises(ValueError):
        frame.loc[0, "x"] = 1.0  # read-only: the result is never changed through it
    result.save(tmp_path / "run", figures=False)
    back = load_result(tmp_path / "run")
    frame = back.to_pandas()
    assert np.shares_memory(frame["e2"].to_numpy(), back["e2"])
    assert np.array_equal(frame["e2"].to_numpy(), result["e2"])


def test_load_result_is_a_lazy_public_name():
    assert "load_result" in wmrtrack.__all__
    assert wmrtrack.load_result is load_result


def test_the_version_is_provenances_and_the_distributions():
    import tomllib

    from wmrtrack import provenance

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert wmrtrack.__version__ is provenance.__version__ == project["version"]
    assert environment()["wmrtrack"] == project["version"]


# --- the command line --------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["parquet", "csv", None])
def test_run_format_option_writes_that_file_only(tmp_path, fmt):
    sc = tmp_path / "s.toml"
    sc.write_text(SCENARIO)
    extra = ["--format", fmt] if fmt else []
    r = invoke("run", sc, "--out", tmp_path / "out", "--no-figures", "-q", *extra)
    assert r.code == 0, r.err
    names = {p.name for p in (tmp_path / "out").iterdir()}
    assert names == {"metrics.json", "scenario.toml", timeseries.FILE_NAMES[fmt or "parquet"]}
    back = load_result(tmp_path / "out")
    assert back == simulate(wmrtrack.load_scenario(sc))


def test_run_refuses_an_unknown_format_in_one_line(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text(SCENARIO)
    r = invoke("run", sc, "--out", tmp_path / "out", "--format", "xlsx")
    assert r.code == 2 and len(r.error_lines) == 1 and "xlsx" in r.err
    assert not (tmp_path / "out").exists()


def test_plot_redraws_the_figures_of_a_saved_run(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text(SCENARIO)
    out = tmp_path / "out"
    assert invoke("run", sc, "--out", out, "-q").code == 0
    before = {name: (out / name).read_bytes() for name in RUN_FIGURES}
    for name in RUN_FIGURES:
        (out / name).unlink()
    r = invoke("plot", out)
    assert r.code == 0, r.err
    for name in RUN_FIGURES:
        img = Image.open(out / name)
        assert img.size == Image.open(__import__("io").BytesIO(before[name])).size
        assert img.info["Description"] == one_line()
        same = np.asarray(img.convert("RGB")).astype(int)
        was = np.asarray(Image.open(__import__("io").BytesIO(before[name])).convert("RGB")).astype(int)
        assert np.abs(same - was).max() == 0, name  # the same pixels as the run drew
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no partial file left


def _run_folder(tmp_path, fmt="parquet") -> Path:
    sc = tmp_path / "s.toml"
    sc.write_text(SCENARIO)
    out = tmp_path / f"run-{fmt}"
    assert invoke("run", sc, "--out", out, "-q", "--no-figures", "--format", fmt).code == 0
    return out


def _cut_csv(folder):
    path = folder / "timeseries.csv"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[: len(lines) // 2]))


def _text_parquet(path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({c: pa.array(["a", "b"]) for c in CHANNELS}), path)


BAD_FOLDERS = {
    "missing folder": (lambda f: f.rename(f.with_name("gone")), "no such folder"),
    "no metrics.json": (lambda f: (f / "metrics.json").unlink(), "no metrics.json"),
    "metrics.json not JSON": (lambda f: (f / "metrics.json").write_text("{oops"), "not readable JSON"),
    "metrics.json of something else": (lambda f: (f / "metrics.json").write_text('{"count": 3}'),
                                       "not a run's metrics.json"),
    "no scenario.toml": (lambda f: (f / "scenario.toml").unlink(), "no scenario.toml"),
    "no time series": (lambda f: (f / "timeseries.parquet").unlink(), "no timeseries.parquet or"),
    "corrupt parquet": (lambda f: (f / "timeseries.parquet").write_bytes(b"PAR1 not really"),
                        "not a readable time series"),
    "parquet of text": (lambda f: _text_parquet(f / "timeseries.parquet"), "is not numeric"),
    "parquet without a channel": (
        lambda f: timeseries.write_parquet(f / "timeseries.parquet", {"t": np.arange(3.0)}),
        "no column x"),
}


@pytest.mark.parametrize("case", sorted(BAD_FOLDERS))
def test_a_folder_that_is_not_a_run_is_one_line_exit_2(tmp_path, case):
    spoil, words = BAD_FOLDERS[case]
    folder = _run_folder(tmp_path)
    spoil(folder)
    r = invoke("plot", folder)
    assert r.code == 2, r.err
    assert len(r.error_lines) == 1 and words in r.err and "Traceback" not in r.err
    with pytest.raises(ScenarioError, match=words.split(" or")[0]):
        load_result(folder)


def test_a_cut_short_csv_is_refused(tmp_path):
    folder = _run_folder(tmp_path, "csv")
    _cut_csv(folder)
    r = invoke("plot", folder)
    assert r.code == 2 and len(r.error_lines) == 1 and "cut short" in r.err
    assert not any(p.suffix == ".png" for p in folder.iterdir())


def test_plot_of_a_file_or_an_empty_folder_is_one_line_exit_2(tmp_path):
    (tmp_path / "empty").mkdir()
    r = invoke("plot", tmp_path / "empty")
    assert r.code == 2 and len(r.error_lines) == 1 and "no metrics.json" in r.err
    (tmp_path / "f.txt").write_text("x")
    r = invoke("plot", tmp_path / "f.txt")
    assert r.code == 2 and len(r.error_lines) == 1


# --- the environment in every output -----------------------------------------------


def _png_description(path) -> str:
    return Image.open(path).info.get("Description", "")


def test_run_records_the_environment_in_every_file(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text(SCENARIO)
    for fmt in ("parquet", "csv"):
        out = tmp_path / fmt
        assert invoke("run", sc, "--out", out, "-q", "--format", fmt).code == 0
        assert json.loads((out / "metrics.json").read_text())["environment"] == environment()
        for name in RUN_FIGURES:
            assert _png_description(out / name) == one_line()
    _, env = timeseries.read_timeseries(tmp_path / "parquet" / "timeseries.parquet")
    assert env == environment()
    _, env = timeseries.read_timeseries(tmp_path / "csv" / "timeseries.csv")
    assert env is None  # the header first; the environment is in metrics.json
    line = one_line()
    for key in ("wmrtrack", "numba", "numpy", "python", "cpu"):
        assert f"{key} {environment()[key]}" in line


def test_montecarlo_compare_tune_and_reproduce_record_the_environment(tmp_path):
    mc = tmp_path / "mc.toml"
    mc.write_text(SCENARIO + '[montecarlo]\nsamples = 4\nseed = 1\n[montecarlo.vary]\n'
                  '"plant.mass_scale" = { uniform = [0.9, 1.1] }\n')
    assert invoke("montecarlo", mc, "--out", tmp_path / "mc", "-q").code == 0
    assert json.loads((tmp_path / "mc" / "summary.json").read_text())["environment"] == environment()
    assert (tmp_path / "mc" / "samples.csv").read_text().startswith("sample,child_seed,")
    pngs = sorted((tmp_path / "mc").glob("*.png"))
    assert pngs and all(_png_description(p) == one_line() for p in pngs)

    spec = tmp_path / "cmp.toml"
    spec.write_text('steering = ["ailon"]\nvelocity = ["ismc"]\nreference = ["graph"]\n'
                    '[simulation]\nt_final = 2.0\ndt = 0.01\nt_settle = 1.0\n[condition.nominal]\n')
    assert invoke("compare", spec, "--out", tmp_path / "cmp", "-q").code == 0
    assert (tmp_path / "cmp" / "compare.csv").read_text().startswith("steering,velocity,")
    summary = json.loads((tmp_path / "cmp" / "summary.json").read_text())
    assert summary["environment"] == environment() and summary["runs"] == 1 and summary["ok"] == 1
    assert _png_description(tmp_path / "cmp" / "compare.png") == one_line()

    tune = tmp_path / "tune.toml"
    tune.write_text(SCENARIO + '[tune]\nsamples = 2\nbudget = 4\npopsize = 4\nconfirm = 2\n'
                    'leaders = 1\nholdout = 2\n[tune.params]\n"steering.gamma" = [0.5, 3.0]\n')
    r = invoke("tune", tune, "--out", tmp_path / "tune", "-q")
    assert r.code == 0, r.err
    assert json.loads((tmp_path / "tune" / "summary.json").read_text())["environment"] == environment()
    assert (tmp_path / "tune" / "history.csv").read_text().startswith("stage,generation,candidate,")
    pngs = sorted((tmp_path / "tune").glob("*.png"))
    assert pngs and all(_png_description(p) == one_line() for p in pngs)

    assert invoke("reproduce", "--out", tmp_path / "paper").code == 0
    written = json.loads((tmp_path / "paper" / "paper_results.json").read_text())
    assert written["environment"] == environment()
    pngs = sorted((tmp_path / "paper").glob("*.png"))
    assert len(pngs) == 4 and all(_png_description(p) == one_line() for p in pngs)


# --- envelopes -----------------------------------------------------------------------


def _bins(n, bins):
    w = -(-n // bins)
    return [(a, min(a + w, n)) for a in range(0, n, w)]


@pytest.mark.parametrize("n", [4001, 10_007, 123_457])
def test_envelope_min_and_max_equal_the_datas_per_bin(n):
    rng = np.random.default_rng(n)
    t = np.arange(n) * 0.001
    y = np.cumsum(rng.standard_normal(n))
    idx = envelope_index(y, bins=1000)
    assert np.all(np.diff(idx) > 0) and idx[0] == 0 and idx[-1] == n - 1
    for a, b in _bins(n, 1000):
        kept = idx[(idx >= a) & (idx < b)]
        assert y[kept].min() == y[a:b].min() and y[kept].max() == y[a:b].max(), (a, b)
        assert len(kept) <= 4  # its min, its max (and the first or last sample)
    te, ye = envelope(t, y, bins=1000)
    assert np.array_equal(te, t[idx]) and np.array_equal(ye, y[idx])


def test_a_one_sample_spike_is_in_the_envelope_and_a_short_series_is_exact():
    n = 3_000_001
    y = np.zeros(n)
    y[1_234_567] = 5.0
    y[2_000_001] = -3.0
    t, e = envelope(np.arange(n, dtype=float), y)
    assert len(e) <= 2 * envmod.BINS + 2
    assert e.max() == 5.0 and t[e.argmax()] == 1_234_567
    assert e.min() == -3.0 and t[e.argmin()] == 2_000_001
    short = np.sin(np.arange(2 * envmod.BINS))
    ts, ys = envelope(np.arange(len(short)), short)
    assert ys is short or np.array_equal(ys, short)


@pytest.mark.parametrize("n", [50, 2000, 2001, 70_001, 3 * envmod.CHUNK_ROWS + 5])
@pytest.mark.parametrize("block", [True, False])
def test_envelopes_of_a_run_match_the_envelope_of_each_channel(n, block, monkeypatch):
    rng = np.random.default_rng(7)
    names = ["t", "x", "y", "e1", "s1", "v"]
    a = rng.standard_normal((n, len(names)))
    a[:, 0] = np.arange(n) * 0.01
    a[n // 3, 3] = 40.0  # a spike
    a[n // 2, 4] = 0.0  # an exact zero for the log floor
    data = {c: a[:, q] if block else a[:, q].copy() for q, c in enumerate(names)}
    env = Envelopes(data, bins=1000, magnitudes=("e1", "s1"))
    half = n // 2
    for c in names[1:]:
        ref = envelope_index(data[c], 1000)
        got = env.index(c)
        assert (got is None and ref is None) or np.array_equal(got, ref), c
        assert env.lo[c] == data[c].min() and env.hi[c] == data[c].max()
        assert np.array_equal(env[c][1], envelope(data["t"], data[c], 1000)[1])
    for c in ("e1", "s1"):
        mag = np.abs(data[c])
        t, m = env.magnitude(c)
        assert m.max() == mag.max() and m.min() == mag.min()
        assert env.late_min_abs[c] == mag[half:].min()
        assert env.late_min_pos[c] == mag[half:][mag[half:] > 0].min()
        if n > 2000:
            idx = env.index(c, magnitude=True)
            for lo, hi in _bins(n, 1000)[::37]:
                kept = idx[(idx >= lo) & (idx < hi)]
                assert mag[kept].min() == mag[lo:hi].min() and mag[kept].max() == mag[lo:hi].max()
    assert env[ "e1"][1].max() == 40.0
    x, y = env.path("x", "y")
    assert x.min() == data["x"].min() and y.max() == data["y"].max()
    times = np.array([0.0, data["t"][-1] / 3 + 0.004, data["t"][-1]])
    assert np.array_equal(env.nearest(times), [np.argmin(np.abs(data["t"] - s)) for s in times])


def test_envelopes_ignore_nan_for_extremes():
    n = 10_000
    data = {"t": np.arange(n, dtype=float), "x": np.linspace(-1, 1, n)}
    data["x"][5000] = np.nan
    env = Envelopes(data, bins=100)
    assert env.lo["x"] == -1.0 and env.hi["x"] == 1.0


def test_long_and_short_runs_draw_lines_of_the_same_size():
    short = simulate(Scenario(simulation=Simulation(t_final=6.0, dt=0.002)))
    long = simulate(Scenario(simulation=Simulation(t_final=60.0, dt=0.002)))
    for r in (short, long):
        figs = {name: make(r) for name, make in RUN_FIGURES.items()}
        sizes = [len(line.get_xdata()) for f in figs.values() for ax in f.axes for line in ax.get_lines()]
        assert max(sizes) <= 2 * envmod.BINS + 2 + 2 * envmod.BINS  # a path keeps x's and y's bins
        import matplotlib.pyplot as plt

        for f in figs.values():
            plt.close(f)
