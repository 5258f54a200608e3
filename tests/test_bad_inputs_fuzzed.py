"""Inputs found by fuzzing that once ended in "internal error" (or a
traceback): each now gets one clear line on stderr and its exit code."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from cli_utils import invoke

ROOT = Path(__file__).resolve().parents[1]
MONTECARLO = ROOT / "scenarios" / "montecarlo.toml"


def _one_error_line(res, code=2):
    assert res.code == code, res.err
    assert "Traceback" not in res.err and "internal error" not in res.err, res.err
    assert len(res.error_lines) == 1 and res.error_lines[0].startswith("error: "), res.err
    return res.error_lines[0]


@pytest.mark.parametrize("command", ["check", "run"])
def test_dt_so_small_that_the_step_count_overflows(command, tmp_path):
    sc = tmp_path / "tiny_dt.toml"
    sc.write_text("[simulation]\nt_final = 30.0\ndt = 1e-320\n")
    args = (command, sc) + (("--out", tmp_path / "out") if command == "run" else ())
    line = _one_error_line(invoke(*args))
    assert f"{sc}:3: [simulation] dt = 1e-320: t_final / dt = inf steps" in line
    assert "at most" in line or "more than 10,000,000" in line
    assert not (tmp_path / "out").exists()


def test_a_huge_but_finite_step_count_is_refused_too(tmp_path):
    sc = tmp_path / "long.toml"
    sc.write_text("[simulation]\nt_final = 1e300\ndt = 1.0\n")
    line = _one_error_line(invoke("check", sc))
    assert "t_final / dt = 1e+300 steps is more than 10,000,000" in line


@pytest.mark.parametrize("table, key, text, culprit", [
    ('[reference]\ng = "sign(x)"\n', "g", "sign(x)", "sign(x) is not smooth where x = 0"),
    ('[reference]\ng = "Abs(sin(x))"\n', "g", "Abs(sin(x))",
     "Abs(sin(x)) is not smooth where sin(x) = 0"),
    ('[reference]\ntype = "parametric"\nx = "t"\ny = "abs(t - 1)"\n', "y", "abs(t - 1)",
     "Abs(t - 1) is not smooth where t - 1 = 0"),
    ('[reference]\ntype = "parametric"\nx = "sign(t) + t"\ny = "t"\n', "x", "sign(t) + t",
     "sign(t) is not smooth where t = 0"),
])
def test_a_path_without_three_derivatives_is_refused_by_name(table, key, text, culprit, tmp_path):
    sc = tmp_path / "kink.toml"
    sc.write_text(table)
    for args in (("check", sc), ("run", sc, "--out", tmp_path / "out")):
        line = _one_error_line(invoke(*args))
        assert f'[reference] {key} = "{text}": the path needs three continuous derivatives' in line
        assert culprit in line
    assert not (tmp_path / "out").exists()


def test_smooth_uses_of_abs_are_accepted():
    from wmrtrack.reference.expressions import parse_path

    parse_path("Abs(x)**4 + sin(x)", "x")  # sympy: x**4 + sin(x)
    parse_path("abs(x**2 + 1)", "x")
    from wmrtrack import GraphReference, ParametricReference, ScenarioError  # noqa: F401
    with pytest.raises(ValueError, match="three continuous derivatives"):
        GraphReference("sign(x)")  # the library refuses it too, before evaluating


def test_montecarlo_that_cannot_fit_in_memory_is_refused_before_allocating(tmp_path, monkeypatch):
    from wmrtrack.studies import memory

    monkeypatch.setattr(memory, "available_bytes", lambda: 4 * 2**30)
    out = tmp_path / "X"
    t0 = time.perf_counter()
    line = _one_error_line(invoke("montecarlo", MONTECARLO, "--samples", 10**9, "--out", out))
    assert time.perf_counter() - t0 < 60
    assert line.startswith(f"error: {MONTECARLO}: --samples 1000000000: the run needs about ")
    assert "TiB of memory, but 4.0 GiB is available; run at most" in line
    most = int(line.split("run at most ")[1].split()[0])
    assert 1000 < most < 10**6
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_montecarlo_memory_estimate():
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies import memory, montecarlo
    from wmrtrack.errors import ScenarioError

    assert memory.METRICS >= len(montecarlo.METRIC_COLUMNS)
    sc = load_scenario(MONTECARLO)
    small, big = memory.montecarlo_bytes(sc, 1000), memory.montecarlo_bytes(sc, 10**9)
    assert 10e6 < small < 200e6
    assert big > 7 * 8 * 10**9  # at least the drawn values, 52 GiB
    memory.check_fits(small, "a small run", available=2**40)
    with pytest.raises(ScenarioError, match=r"^a big run needs about .* of memory, but 1\.0 GiB "
                                            r"is available; split it$"):
        memory.check_fits(big, "a big run", "split it", available=2**30)
    most = memory.max_montecarlo_samples(sc, 2**30)
    assert memory.montecarlo_bytes(sc, most) <= 2**30 < memory.montecarlo_bytes(sc, most + 1)


_SLOW_IMPORT = textwrap.dedent("""
    # Makes one module's import announce itself and then sleep, so that a
    # SIGINT sent by the test lands inside that import.
    import os, sys, time

    _TARGET = os.environ.get("WMRTRACK_TEST_SLOW_IMPORT")
    _MARK = os.environ.get("WMRTRACK_TEST_SLOW_MARK")

    class _Slow:
        def find_spec(self, name, path=None, target=None):
            if name == _TARGET:
                sys.meta_path.remove(self)
                open(_MARK, "w").close()
                time.sleep(60)
            return None

    if _TARGET:
        sys.meta_path.insert(0, _Slow())
""")


def _script() -> list[str]:
    exe = Path(sys.executable).with_name("wmrtrack")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("wmrtrack")
    if found:
        return [found]
    return [sys.executable, "-c", "import sys; from wmrtrack.cli import main; sys.exit(main())"]


@pytest.mark.parametrize("module", ["click", "pydantic"])
def test_ctrl_c_while_the_command_line_starts(module, tmp_path):
    """SIGINT during the start-up imports (click for every command, pydantic for
    check): exit code 130 and one line, no traceback."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(_SLOW_IMPORT)
    mark = tmp_path / "importing"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]),
           "WMRTRACK_TEST_SLOW_IMPORT": module, "WMRTRACK_TEST_SLOW_MARK": str(mark),
           "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([*_script(), "check", str(ROOT / "scenarios" / "paper_nominal.toml")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            cwd=tmp_path)
    try:
        deadline = time.monotonic() + 60
        while not mark.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert mark.exists(), proc.communicate(timeout=60)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: interrupted (Ctrl-C)"), err
    assert "ok" not in out


def test_montecarlo_samples_of_the_file_that_cannot_fit_name_their_line(tmp_path, monkeypatch):
    from wmrtrack.studies import memory

    monkeypatch.setattr(memory, "available_bytes", lambda: 2**30)
    text = MONTECARLO.read_text()
    assert "\nsamples = 10000\n" in text
    sc = tmp_path / "big.toml"
    sc.write_text(text.replace("\nsamples = 10000\n", "\nsamples = 100000000\n"))
    line_no = sc.read_text().splitlines().index("samples = 100000000") + 1
    line = _one_error_line(invoke("montecarlo", sc, "--out", tmp_path / "X"))
    assert line.startswith(f"error: {sc}:{line_no}: [montecarlo] samples = 100000000: the run needs "
                           "about ")
    assert not (tmp_path / "X").exists()
