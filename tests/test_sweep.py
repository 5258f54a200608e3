"""Sweeps: the [sweep] table, shards on every executor with the same numbers, resume, faults."""

from __future__ import annotations

import copy
import math
import os
import signal
import subprocess
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from cli_utils import command, invoke, run_subprocess
from wmrtrack.execute import ExecutorError, InProcess, Processes
from wmrtrack.scenario.scenario import parse_scenario
from wmrtrack.studies.montecarlo import monte_carlo
from wmrtrack.studies.sweep import SweepSpec, design_values, plan, sweep

ROOT = Path(__file__).resolve().parents[1]
MC = tomllib.loads((ROOT / "scenarios" / "montecarlo.toml").read_text())


def scenario_dict(t_final=6.0, samples=24, shard=10, grid=None):
    """scenarios/montecarlo.toml, shorter, swept over eps1 x the steering gain a."""
    d = copy.deepcopy(MC)
    d["simulation"].update(t_final=t_final, t_settle=t_final / 2)
    d["montecarlo"]["samples"] = samples
    d["sweep"] = {"design": "grid", "shard_samples": shard,
                  "grid": grid or {"velocity.eps1": [0.05, 0.1], "steering.a": [1.5, 2.0]}}
    return d


def write(tmp_path, d, name="sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(tomli_w.dumps(d))
    return path


def files(folder: Path) -> dict[str, bytes]:
    """Every file of a sweep folder but its lock, by relative path."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != ".lock"}


def same_table(a, b) -> bool:
    """Equal schemas and equal values bit for bit (repr round-trips floats; NaN equals NaN)."""
    return a.schema == b.schema and all(
        [repr(x) for x in a.column(c).to_pylist()] == [repr(x) for x in b.column(c).to_pylist()]
        for c in a.column_names)


# --- the table -------------------------------------------------------------------------------


def test_grid_is_the_product_with_linspace_and_logspace_end_values():
    d = scenario_dict(grid={"velocity.eps1": {"logspace": [0.01, 1.0, 3]},
                            "steering.a": {"linspace": [1.0, 2.0, 5]}, "velocity.c1": [0.5, 0.7]})
    spec = SweepSpec.of(parse_scenario(d))
    X = design_values(spec)
    assert X.shape == (3 * 5 * 2, 3)
    np.testing.assert_allclose(sorted(set(X[:, 0])), [0.01, 0.1, 1.0], rtol=1e-12)
    np.testing.assert_allclose(sorted(set(X[:, 1])), [1.0, 1.25, 1.5, 1.75, 2.0])
    assert [tuple(r) for r in X[:3]] == [(X[0, 0], 1.0, 0.5), (X[0, 0], 1.0, 0.7), (X[0, 0], 1.25, 0.5)]
    assert len({tuple(r) for r in X}) == 30  # every combination once


@pytest.mark.parametrize("design", ["random", "lhs"])
def test_random_and_lhs_points_stay_in_their_ranges(design):
    d = scenario_dict()
    d["sweep"] = {"design": design, "points": 50, "seed": 3,
                  "space": {"velocity.eps1": {"bounds": [0.01, 1.0], "log": True}, "steering.a": [1.0, 3.0]}}
    spec = SweepSpec.of(parse_scenario(d))
    X = design_values(spec)
    assert X.shape == (50, 2)
    assert X[:, 0].min() >= 0.01 and X[:, 0].max() <= 1.0 and X[:, 1].min() >= 1.0 and X[:, 1].max() <= 3.0
    np.testing.assert_array_equal(X, design_values(spec))  # the seed fixes them
    u = np.log10(X[:, 0]) + 2.0  # log-uniform on [0.01, 1] -> uniform on [0, 2]
    if design == "lhs":  # one point in each of the 50 strata of each key
        assert sorted((u / 2 * 50).astype(int)) == list(range(50))
        assert sorted(((X[:, 1] - 1.0) / 2 * 50).astype(int)) == list(range(50))
    else:
        assert len(set((u / 2 * 50).astype(int))) < 50  # random points share strata


@pytest.mark.parametrize("sweep_table, expected", [
    ({"design": "grid", "grid": {"velocity.eps1": []}}, '"velocity.eps1" = []: give at least one value'),
    ({"design": "grid", "grid": {"velocity.eps1": [0.1]}, "colour": 1}, "colour"),
    ({"design": "grid", "grid": {"velocity.esp1": [0.1]}}, 'did you mean "velocity.eps1"'),
    ({"design": "grid", "grid": {"velocity.gain": [0.1]}}, "[velocity] has no key 'gain'; its numeric keys: c1"),
    ({"design": "grid", "grid": {"velocity.eps1": [-0.1, 0.1]}},
     '[sweep.grid] "velocity.eps1" reaches -0.1: [velocity] eps1 = -0.1: must be > 0'),
    ({"design": "random", "points": 3, "space": {"plant.mass_scale": [0.0, 1.0]}}, "also varied"),
    ({"design": "random", "points": 3, "space": {"steering.b": [-1.0, 6.0]}},
     '[sweep.space] "steering.b" reaches -1'),
    ({"design": "grid", "grid": {"plant.mass_scale": [1.0]}}, "also varied by [montecarlo.vary]"),
    ({"design": "random", "points": 4, "space": {"steering.a": [3.0, 1.0]}}, "low must be < high"),
    ({"design": "lhs", "space": {"steering.a": [1.0, 3.0]}}, "needs points = N"),
    ({"design": "grid", "grid": {"steering.a": {"linspace": [1, 2, 0]}}}, "n a whole number >= 1"),
    ({"design": "grid", "grid": {"steering.a": [1.0]}, "metric": "rms"}, "not a metric of samples.csv"),
    ({"design": "grid", "grid": {"velocity.eps1": {"linspace": [0.01, 0.1, 40]},
                                 "steering.a": {"linspace": [1.0, 3.0, 30]}}}, "1200 points: more than 1000"),
])
def test_a_bad_table_is_one_line_exit_2_and_nothing_written(tmp_path, sweep_table, expected):
    d = scenario_dict()
    d["sweep"] = sweep_table
    out = tmp_path / "out"
    r = invoke("sweep", write(tmp_path, d), "--out", out)
    assert r.code == 2, r.err
    assert len(r.error_lines) == 1 and expected in r.err, r.err
    assert "Traceback" not in r.err and not out.exists()


# --- the numbers ------------------------------------------------------------------------------


def test_a_points_samples_are_the_montecarlo_of_its_scenario():
    sc = parse_scenario(scenario_dict())
    result = sweep(sc, InProcess(2))
    pl = result.plan
    assert [s.hi - s.lo for s in pl.shards[:3]] == [10, 10, 4]
    rows = result.samples.to_pylist()
    for p in (0, 3):
        mc = monte_carlo(pl.points[p], threads=1)
        mine = [r for r in rows if r["point"] == p]
        assert len(mine) == mc.samples == 24
        for r, m in zip(mine, mc.rows()):
            assert r["child_seed"] == m["child_seed"] and r["status"] == m["status"]
            for k, v in m.items():
                if isinstance(v, float):
                    assert r[k] == v or (math.isnan(r[k]) and math.isnan(v)), k
        assert pl.points[p].velocity.eps1 == pl.values[p, 0] and pl.points[p].steering.a == pl.values[p, 1]
    # points differ where the swept keys do
    by_point = [p["rms_pos_after_p95"] for p in result.points]
    assert len(set(by_point)) == 4


@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed")
    import logging

    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.ERROR)
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_points_and_samples_are_bit_identical_on_every_executor_and_shard_size(tmp_path, dask_client):
    runs = {}
    for name, executor, shard in [("threads", InProcess(2), 10), ("processes", Processes(2), 7),
                                  ("dask", dask_client, 24)]:
        sc = parse_scenario(scenario_dict(shard=shard))
        out = tmp_path / name
        with (executor if isinstance(executor, Processes) else InProcess()):
            result = sweep(sc, executor, out=out)
        runs[name] = (result, (out / "points.csv").read_bytes())
    base, csv = runs["threads"]
    assert base.summary()["samples"] == 96
    for name in ("processes", "dask"):
        assert runs[name][1] == csv, name
        assert same_table(runs[name][0].samples, base.samples), name
    assert len(list((tmp_path / "dask" / "shards").iterdir())) == 4
    assert len(list((tmp_path / "processes" / "shards").iterdir())) == 16


def test_workers_of_another_version_are_refused(dask_client, monkeypatch):
    import wmrtrack.execute as execute

    real = execute.versions()
    monkeypatch.setattr(execute, "versions", lambda: {**real, "numpy": "1.0.0"})
    with pytest.raises(ExecutorError, match=r"differ from this process.*numpy " + real["numpy"]):
        execute.Dask(dask_client)
    assert dask_client.status == "running"  # the caller's client is left open


def test_montecarlo_on_worker_processes_writes_the_same_samples(tmp_path):
    path = ROOT / "scenarios" / "montecarlo.toml"
    d = scenario_dict()
    del d["sweep"]
    path = write(tmp_path, d, "mc.toml")
    a = invoke("montecarlo", path, "--out", tmp_path / "a", "--samples", "40")
    b = invoke("montecarlo", path, "--out", tmp_path / "b", "--samples", "40", "--workers", "2")
    assert a.code == b.code == 0, a.err + b.err
    assert (tmp_path / "a" / "samples.csv").read_bytes() == (tmp_path / "b" / "samples.csv").read_bytes()
    r = invoke("montecarlo", path, "--out", tmp_path / "c", "--threads", "2", "--dask-local", "2")
    assert r.code == 2 and r.error_lines == ["error: --threads and --dask-local: give one executor "
                                             "option, not several"]
    assert not (tmp_path / "c").exists()


# --- faults -----------------------------------------------------------------------------------


def test_a_worker_process_that_dies_has_its_task_redone(tmp_path):
    from faults import square_or_die_once

    marker = tmp_path / "died"
    with Processes(2) as ex:
        got = dict(ex.run(square_or_die_once, [(x, str(marker)) for x in range(6)]))
    assert marker.exists()  # the worker of task 3 did die
    assert got == {x: (x * x, 1) for x in range(6)}


def test_a_dask_worker_that_dies_has_its_task_run_elsewhere(tmp_path, dask_client):
    from faults import square_or_die_once

    from wmrtrack.execute import Dask

    marker = tmp_path / "died"
    got = dict(Dask(dask_client).run(square_or_die_once, [(x, str(marker)) for x in range(6)]))
    assert marker.exists()
    assert got == {x: (x * x, 1) for x in range(6)}
    dask_client.wait_for_workers(2, timeout=60)  # the nanny has started it again


def test_a_scheduler_out_of_reach_is_one_line_and_nothing_written(tmp_path):
    out = tmp_path / "out"
    env_cmd = command("sweep", write(tmp_path, scenario_dict()), "--out", out,
                      "--scheduler", "tcp://127.0.0.1:9")
    proc = subprocess.run(env_cmd, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "WMRTRACK_CONNECT_TIMEOUT": "1"})
    assert proc.returncode == 2, proc.stderr
    lines = [x for x in proc.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "cannot reach the scheduler" in lines[0] and "127.0.0.1:9" in lines[0]
    assert not out.exists()


# --- resume -----------------------------------------------------------------------------------


def _start(path, out, *extra):
    argv = command("sweep", path, "--out", out, "-q", *extra)
    argv[2] = _SLOW_SHARDS + argv[2]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


_SLOW_SHARDS = ("import time, wmrtrack.studies.sweep.run as r; w = r._write_shard; "
                "r._write_shard = lambda *a: (w(*a), time.sleep(0.25)); ")
"""Prepended to the child's ``-c`` code: each shard write then takes 0.25 s more, so
that a signal sent after the second shard lands long before the 24th, at any load."""


def shard_files(out: Path) -> int:
    """Finished shard files (not the temporary ones being written)."""
    return sum(not p.name.startswith(".partial-") for p in (out / "shards").glob("*.parquet"))


def _wait_for_shards(out: Path, n: int, proc, timeout=120.0) -> int:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        have = shard_files(out)
        if have >= n or proc.poll() is not None:
            return have
        time.sleep(0.02)
    raise AssertionError("no shard was written")


def test_an_interrupted_sweep_resumes_to_the_files_of_an_uninterrupted_one(tmp_path):
    d = scenario_dict(t_final=20.0, samples=120, shard=20)  # 24 shards
    path = write(tmp_path, d)
    ref = tmp_path / "ref"
    sweep(parse_scenario(d), InProcess(2), out=ref)
    out = tmp_path / "out"

    # Ctrl-C: the shards written so far stay, the message says how to go on
    proc = _start(path, out, "--threads", "1")
    _wait_for_shards(out, 2, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    first = shard_files(out)
    assert proc.returncode == 130, err
    assert f"interrupted (Ctrl-C); {first} of 24 shards are in" in err and "--resume" in err
    assert (out / "INCOMPLETE").exists() and 2 <= first < 24

    again = invoke("sweep", path, "--out", out)  # the same command without --resume: refused
    assert again.code == 2 and "unfinished run of this sweep; give --resume" in again.err

    # resumed, then SIGKILLed: no lock, no clean-up, perhaps a half-written file
    proc = _start(path, out, "--threads", "1", "--resume")
    _wait_for_shards(out, first + 2, proc)
    proc.kill()
    proc.communicate(timeout=60)
    have = shard_files(out)
    assert first + 2 <= have < 24 and (out / "INCOMPLETE").exists()
    (out / "shards" / ".partial-999-p00000_s000-020_x.parquet").write_bytes(b"PAR1 half")

    done = invoke("sweep", path, "--out", out, "--resume")
    assert done.code == 0, done.err
    assert f"({have} found done)" in done.out
    assert files(out) == files(ref)
    assert not (out / "INCOMPLETE").exists()

    def stamps():  # every output (the lock is taken again, so it is not one)
        return {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != ".lock"}

    before = stamps()
    finished = invoke("sweep", path, "--out", out, "--resume")
    assert finished.code == 0 and "nothing was rewritten" in finished.out
    assert stamps() == before and len(before) == 24 + 5


def test_a_folder_is_locked_while_a_sweep_runs_and_keeps_to_its_scenario(tmp_path):
    # 120 shards of about 60 ms: still running while a second process starts (killed after)
    d = scenario_dict(t_final=20.0, samples=600, shard=20)
    path = write(tmp_path, d)
    out = tmp_path / "out"
    proc = _start(path, out, "--threads", "1")
    try:
        _wait_for_shards(out, 1, proc)
        second = run_subprocess("sweep", path, "--out", out, "--resume")
        assert proc.poll() is None  # the first was still running
        assert second.code == 2 and "another sweep (pid" in second.err and "running in this folder" in second.err
    finally:
        proc.kill()
        proc.communicate()
    other = copy.deepcopy(d)
    other["velocity"]["c1"] = 0.7
    r = invoke("sweep", write(tmp_path, other, "other.toml"), "--out", out, "--resume")
    assert r.code == 2 and r.error_lines == [f"error: {out}: holds a sweep of another scenario; choose "
                                             "another --out, or give --force to replace it"]
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / "notes.txt").write_text("mine")
    r = invoke("sweep", path, "--out", tmp_path / "plain")
    assert r.code == 2 and "not empty and not a sweep folder (notes.txt" in r.err
    assert (tmp_path / "plain" / "notes.txt").read_text() == "mine"


def test_the_outputs_record_the_versions_and_the_figure_is_drawn(tmp_path):
    import json

    import pyarrow.parquet as pq

    from wmrtrack.provenance import environment

    d = scenario_dict(samples=12, shard=12, grid={"velocity.eps1": [0.05, 0.1, 0.2]})
    out = tmp_path / "out"
    r = invoke("sweep", write(tmp_path, d), "--out", out)
    assert r.code == 0, r.err
    env = environment()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["environment"] == env and summary["points"] == 3 and summary["samples"] == 36
    shard = next((out / "shards").glob("*.parquet"))
    assert json.loads(pq.read_schema(shard).metadata[b"wmrtrack.environment"]) == env
    assert env["numba"] in (out / "scenario.toml").read_text().splitlines()[0]
    first = (out / "points.csv").read_text().splitlines()[0]
    assert first.startswith("point,")  # the header first; the environment is in summary.json
    from PIL import Image

    img = Image.open(out / "sweep.png")
    assert env["numpy"] in img.info["Description"] and img.size[0] > 300
    pl = plan(parse_scenario(d))
    assert sorted(p.name for p in (out / "shards").iterdir()) == sorted(s.name for s in pl.shards)


def test_the_resolved_scenario_reruns_the_same_sweep(tmp_path):
    from wmrtrack.studies.sweep import load

    # a logspace entry before a list: TOML writes tables after plain keys, the order must hold
    d = scenario_dict(samples=8, shard=8, grid={"velocity.eps1": {"logspace": [0.02, 0.2, 2]},
                                               "steering.a": [1.5, 2.0]})
    out = tmp_path / "out"
    first = sweep(parse_scenario(d), InProcess(2), out=out)
    again = plan(parse_scenario(tomllib.loads((out / "scenario.toml").read_text())))
    assert again.keys == ("velocity.eps1", "steering.a")
    assert [s.name for s in again.shards] == [s.name for s in first.plan.shards]
    np.testing.assert_array_equal(again.values, first.plan.values)
    assert load(out).points == first.points


def test_cache_warm_readies_the_kernels_of_a_sweeps_points(tmp_path):
    d = scenario_dict(grid={"velocity.eps1": [0.05, 0.1], "velocity.switching": ["sat", "sign"]})
    r = invoke("cache", "warm", write(tmp_path, d))  # a string key cannot be swept
    assert r.code == 2 and "\"velocity.switching\": 'sat' is not a finite number" in r.err
    r = invoke("cache", "warm", ROOT / "scenarios" / "sweep.toml", ROOT / "scenarios" / "paper_ctc.toml")
    assert r.code == 0, r.err
    lines = r.out.splitlines()
    assert "sweep.toml: 1 kernel ready" in lines[0] and "paper_ctc.toml: 1 kernel ready" in lines[1]
    from wmrtrack.engine.batch import kernel_of
    from wmrtrack.engine.codegen import kernel_is_cached
    from wmrtrack.scenario.scenario import load_scenario

    for name in ("sweep.toml", "paper_ctc.toml"):  # on disk, for workers to load
        assert kernel_is_cached(kernel_of(load_scenario(ROOT / "scenarios" / name)))


def test_a_missing_optional_package_is_one_line_naming_its_extra(tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_distributed(name, *args, **kwargs):
        if name.split(".")[0] == "distributed":
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_distributed)
    out = tmp_path / "out"
    r = invoke("sweep", write(tmp_path, scenario_dict()), "--out", out, "--dask-local", "2")
    assert r.code == 2 and r.error_lines == [
        "error: this needs the distributed package: pip install 'wmrtrack[dask]'"]
    assert not out.exists()
