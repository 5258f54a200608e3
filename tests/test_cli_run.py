"""`wmrtrack run` end to end."""

import json
import subprocess
import sys

import pytest

SCENARIO = """
[robot]
mass = 9.0
inertia = 5.0
wheel_radius = 1.0
half_axle = 0.5

[plant]
mass_scale = 1.1
inertia_scale = 1.1

[reference]
type = "graph"
g = "sin(0.5*x) + 0.5*x + 1"
speed = 1.0

[initial]
x = 3.0
y = 2.0
theta = 0.0
v = 0.0
omega = -1.0

[steering]
type = "ailon"
gamma = 1.0
a = 2.0
b = 6.0

[velocity]
type = "ismc"
c1 = 0.5
c2 = 1.0
k1 = 1.949
k2 = 2.848
d1_max = 0.0
d2_max = 0.0
eps1 = 0.1
eps2 = 0.5

[simulation]
t_final = 30.0
dt = 0.001
"""

REQUIRED = ("t x y theta v omega x_d y_d theta_d v_d omega_d e1 e2 e3 v_c omega_c v_e omega_e "
            "s1 s2 u1 u2 tau_l tau_r").split()


def _run(*args):
    return subprocess.run([sys.executable, "-m", "wmrtrack.cli", *args], capture_output=True,
                          text=True, timeout=600)


def test_run_writes_timeseries_metrics_and_resolved_scenario(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text(SCENARIO)
    out = tmp_path / "out"
    proc = _run("run", str(sc), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    import pyarrow.parquet as pq

    table = pq.read_table(out / "timeseries.parquet")  # the default format
    assert set(REQUIRED) <= set(table.column_names)
    assert table.num_rows == 30001
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "ok"
    assert m["gains"]["k1"] == 1.949
    assert m["final"]["omega_e"] == pytest.approx(-0.00118, rel=0.25)
    assert set(m["final"]) >= {"x", "y", "theta", "v", "omega", "e1", "e2", "e3", "v_e", "omega_e"}
    # the resolved scenario runs again to the same numbers
    again = tmp_path / "again"
    proc = _run("run", str(out / "scenario.toml"), "--out", str(again), "--no-figures")
    assert proc.returncode == 0, proc.stderr
    assert json.loads((again / "metrics.json").read_text())["final"] == m["final"]


def test_failed_simulation_exits_1_without_output(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text('[velocity]\ntype = "ctc"\nk_l = 1e5\nk_a = 1e5\n[simulation]\nt_final = 2.0\ndt = 0.01\n')
    out = tmp_path / "out"
    proc = _run("run", str(sc), "--out", str(out))
    assert proc.returncode == 1
    assert "diverged" in proc.stderr or "non-finite" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_invalid_parameter_exits_2_naming_it(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text("[robot]\nmass = -9.0\n[velocity]\neps1 = 0.0\n")
    proc = _run("run", str(sc), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert "[robot] mass" in proc.stderr and "[velocity] eps1" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()
