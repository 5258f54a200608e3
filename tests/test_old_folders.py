"""Folders written by wmrtrack 0.2.0 (tests/fixtures/v0.2.0: CSV files with a
``# wmrtrack ...`` line before the header) are still read: load_result,
`wmrtrack plot`, a sweep's load and --resume, tune's history.  And every CSV
written now opens, unchanged, in pandas and csv.DictReader."""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from cli_utils import invoke

from wmrtrack import load_result
from wmrtrack.engine.channels import CHANNELS
from wmrtrack.report.tables import csv_rows

OLD = Path(__file__).with_name("fixtures") / "v0.2.0"


def _old(tmp_path, name, as_name=None) -> Path:
    folder = tmp_path / (as_name or name)
    shutil.copytree(OLD / name, folder)
    return folder


def test_the_fixtures_are_0_2_0_files():
    for path in (OLD / "run" / "timeseries.csv", OLD / "sweep" / "points.csv",
                 OLD / "tune" / "history.csv", OLD / "compare" / "compare.csv"):
        assert path.read_text().startswith("# wmrtrack 0.2.0, numba "), path


def test_load_result_and_plot_read_a_0_2_0_run(tmp_path):
    folder = _old(tmp_path, "run")
    result = load_result(folder)
    assert result.status == "ok" and tuple(result.columns) == CHANNELS
    lines = (folder / "timeseries.csv").read_text().splitlines()
    assert len(result.t) == len(lines) - 2 and result.t[-1] == pytest.approx(0.05)
    assert result["x"][0] == 3.0 and repr(float(result["tau_r"][-1])) == lines[-1].split(",")[-1]
    r = invoke("plot", folder)
    assert r.code == 0, r.err
    assert all((folder / name).read_bytes()[:4] == b"\x89PNG" for name in
               ("path.png", "states.png", "errors.png", "controls.png"))
    # saved again now, the same result: the header first, read back equal
    again = result.save(tmp_path / "again", figures=False, format="csv")
    assert (again / "timeseries.csv").read_text().startswith("t,x,y,")
    assert load_result(again) == result


def test_a_0_2_0_sweep_loads_and_resumes(tmp_path):
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.sweep import run as sweep_run

    folder = _old(tmp_path, "sweep")
    done = sweep_run.load(folder)
    assert [p["samples"] for p in done.points] == [4, 4]
    # an interrupted 0.2.0 sweep: half its shards, INCOMPLETE, no tables yet
    part = _old(tmp_path, "sweep", "part")
    shards = sorted((part / "shards").iterdir())
    for p in shards[::2]:
        p.unlink()
    for name in ("points.csv", "summary.json"):
        (part / name).unlink()
    (part / "INCOMPLETE").write_text("a sweep is writing into this folder\n")
    sc = OLD / "inputs" / "sweep.toml"
    assert load_scenario(sc)  # the input it was run with
    r = invoke("sweep", sc, "--out", part, "--resume", "--threads", 1, "-q")
    assert r.code == 0, r.err
    assert not (part / "INCOMPLETE").exists()
    assert sorted(p.name for p in (part / "shards").iterdir()) == [p.name for p in shards]
    for p in shards[1::2]:  # the shards 0.2.0 finished are kept as they are
        assert p.read_bytes() == (OLD / "sweep" / "shards" / p.name).read_bytes()
    resumed = sweep_run.load(part)
    assert [(p["samples"], p["ok"]) for p in resumed.points] == [(4, 4), (4, 4)]
    old, new = done.to_pandas(), resumed.to_pandas()
    assert list(new.columns) == list(old.columns)
    kept = new["sample"] >= 2  # the second shard of each point: 0.2.0's rows, unchanged
    assert new[kept].reset_index(drop=True).equals(old[kept].reset_index(drop=True))
    # the redone shards hold this version's numbers (the portable math moved them
    # in the last digits since 0.2.0): the same runs, close
    assert np.allclose(new["iae"], old["iae"], rtol=1e-6)
    assert (part / "points.csv").read_text().startswith("point,steering.a,")


def test_tune_history_of_0_2_0_and_of_now_read_alike(tmp_path):
    from wmrtrack.studies.tune.outputs import read_history

    old = read_history(OLD / "tune" / "history.csv")
    assert [r["stage"] for r in old] == ["search"] * 4 + ["confirm"] * 2
    assert all(isinstance(r["feasible"], bool) and isinstance(r["generation"], int) for r in old)
    assert all(math.isfinite(r["objective"]) for r in old)
    # the same file without its first line (as written now): the same rows
    now = tmp_path / "history.csv"
    now.write_text("".join((OLD / "tune" / "history.csv").read_text().splitlines(True)[1:]))
    assert read_history(now) == old


def test_csv_rows_skips_only_the_0_2_0_line(tmp_path):
    rows, env = csv_rows(OLD / "compare" / "compare.csv")
    assert env.startswith("wmrtrack 0.2.0, numba ") and rows[0]["velocity"] == "ismc"
    path = tmp_path / "plain.csv"
    path.write_text("a,b\n1,2\n")
    assert csv_rows(path) == ([{"a": "1", "b": "2"}], None)


def _opens_everywhere(path: Path, first: list[str]):
    import pandas as pd

    frame = pd.read_csv(path)
    assert list(frame.columns[:len(first)]) == first, path
    assert not any(str(c).startswith("#") for c in frame.columns)
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        assert reader.fieldnames[:len(first)] == first
        rows = list(reader)
    assert len(rows) == len(frame) > 0
    return frame


SCENARIO = """\
[simulation]
t_final = 0.05
dt = 0.01
t_settle = 0.02

[montecarlo]
samples = 4
seed = 7

[montecarlo.vary]
"plant.mass_scale" = { uniform = [0.9, 1.3] }
"""


def test_every_csv_written_now_opens_in_pandas_and_dictreader(tmp_path):
    sc = tmp_path / "sc.toml"
    sc.write_text(SCENARIO)
    assert invoke("run", sc, "--out", tmp_path / "run", "--format", "csv", "--no-figures", "-q").code == 0
    frame = _opens_everywhere(tmp_path / "run" / "timeseries.csv", list(CHANNELS))
    assert np.array_equal(frame["x"].to_numpy(), load_result(tmp_path / "run")["x"])
    mc = tmp_path / "mc.toml"
    # (long enough for the metrics to spread: hist.png of equal values fails)
    mc.write_text(SCENARIO.replace("samples = 4", "samples = 12").replace("t_final = 0.05", "t_final = 1.0"))
    r = invoke("montecarlo", mc, "--out", tmp_path / "mc", "-q")
    assert r.code == 0, r.err
    _opens_everywhere(tmp_path / "mc" / "samples.csv", ["sample", "child_seed", "plant.mass_scale"])
    spec = tmp_path / "cmp.toml"
    spec.write_text('steering = ["ailon"]\nvelocity = ["ismc"]\nreference = ["graph"]\n'
                    '[simulation]\nt_final = 0.05\ndt = 0.01\nt_settle = 0.02\n[condition.nominal]\n')
    assert invoke("compare", spec, "--out", tmp_path / "cmp", "-q").code == 0
    _opens_everywhere(tmp_path / "cmp" / "compare.csv", ["steering", "velocity", "reference", "condition"])
    summary = json.loads((tmp_path / "cmp" / "summary.json").read_text())
    assert summary["environment"]["wmrtrack"] and summary["runs"] == 1
    assert invoke("sweep", OLD / "inputs" / "sweep.toml", "--out", tmp_path / "sw", "--threads", 1,
                  "-q").code == 0
    _opens_everywhere(tmp_path / "sw" / "points.csv", ["point", "steering.a", "samples", "ok"])
    assert invoke("tune", OLD / "inputs" / "tune.toml", "--out", tmp_path / "tune", "--no-figures",
                  "-q").code == 0
    _opens_everywhere(tmp_path / "tune" / "history.csv", ["stage", "generation", "candidate"])
