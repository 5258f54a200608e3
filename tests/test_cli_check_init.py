"""wmrtrack init / check / run as a user types them; usage errors; exit
codes; the progress line."""

from __future__ import annotations

import io
import json
import tomllib

import pytest

from cli_utils import invoke, run_subprocess
from wmrtrack import Scenario, load_scenario
from wmrtrack.progress import ProgressBar, progress_bar
from wmrtrack.scenario.schema import example_toml


def test_init_check_run_animate_as_in_the_readme(tmp_path):
    assert run_subprocess("init", "demo.toml", cwd=tmp_path).code == 0
    res = run_subprocess("check", "demo.toml", cwd=tmp_path)
    assert res.code == 0 and res.out.strip() == "demo.toml: ok" and res.err == ""
    res = run_subprocess("run", "demo.toml", "--out", "out", "--animate", cwd=tmp_path)
    assert res.code == 0, res.err
    assert res.err == ""  # stderr is not a terminal: no progress line
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["animation.gif", "controls.png", "errors.png", "metrics.json", "path.png",
                     "scenario.toml", "states.png", "timeseries.parquet"]
    summary = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert summary["status"] == "ok"
    assert summary["gains"]["k1"] == pytest.approx(1.789, abs=1e-3)  # Table 1


def test_init_is_the_paper_nominal_case_with_every_key_annotated(tmp_path):
    path = tmp_path / "s.toml"
    res = invoke("init", path)
    assert res.code == 0 and "wrote" in res.out
    text = path.read_text()
    assert load_scenario(path).to_dict() == Scenario().to_dict()  # paper.cases()["nominal"]
    data = tomllib.loads(text)
    for table, values in Scenario().to_dict().items():
        for key in values:
            assert key in data[table], (table, key)
    lines = text.splitlines()
    for i, line in enumerate(lines):  # every key line carries its meaning, beside or above it
        if "=" in line and not line.startswith("#"):
            assert "#" in line or lines[i - 1].startswith("#"), line
    assert "[kg]" in text and "[m/s]" in text and "[rad/s]" in text
    assert text == example_toml()


def test_init_refuses_to_overwrite_without_force(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("# mine\n")
    res = invoke("init", path)
    assert res.code == 2 and "exists (use --force" in res.err
    assert path.read_text() == "# mine\n"
    assert invoke("init", path, "--force").code == 0
    assert path.read_text() == example_toml()
    assert invoke("init", tmp_path / "no" / "such" / "dir.toml").code == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_usage_errors_are_one_line_exit_2():
    for args, fragment in [(("run",), "Missing argument 'SCENARIO'"),
                           (("run", "s.toml", "--bogus"), "No such option '--bogus'"),
                           (("bogus",), "No such command 'bogus'"),
                           (("check",), "Missing argument"),
                           (("run", "s.toml"), "Missing option '--out'")]:
        res = invoke(*args)
        assert res.code == 2, args
        assert len(res.error_lines) == 1 and fragment in res.err, res.err
        assert "Try 'wmrtrack" in res.err and "Traceback" not in res.err


def test_usage_error_through_the_real_script(tmp_path):
    res = run_subprocess("run", "--out", tmp_path / "o", cwd=tmp_path)
    assert res.code == 2 and len(res.error_lines) == 1 and "Traceback" not in res.err
    assert list(tmp_path.iterdir()) == []


def test_no_arguments_prints_help_and_exits_0():
    res = invoke()
    assert res.code == 0 and "check" in res.out and "init" in res.out and "run" in res.out


def test_failed_simulation_exits_1_and_quiet_silences_the_summary(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[velocity]\ntype = "ctc"\nk_l = 1e5\nk_a = 1e5\n'
                   "[simulation]\nt_final = 2.0\ndt = 0.01\n")
    res = invoke("run", bad, "--out", tmp_path / "o")
    assert res.code == 1 and "Traceback" not in res.err and not (tmp_path / "o").exists()
    good = tmp_path / "good.toml"
    good.write_text("[simulation]\nt_final = 1.0\ndt = 0.01\n")
    res = invoke("run", good, "--out", tmp_path / "q", "--quiet", "--no-figures")
    assert res.code == 0 and res.out == "" and res.err == ""
    res = invoke("run", good, "--out", tmp_path / "v", "--no-figures")
    assert res.code == 0 and "ok; at t = 1 s" in res.out


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_bar_on_a_terminal_after_the_delay():
    stream = _Tty()
    bar = ProgressBar("frames", stream=stream, delay=0.0, width=10)
    bar(5, 10)
    assert "frames [#####-----] 5/10" in stream.getvalue() and "s left" in stream.getvalue()
    bar.stage("writing")
    bar.tick()
    assert "writing ..." in stream.getvalue()
    bar.close()
    assert stream.getvalue().endswith("\n")


def test_a_stage_with_a_count_keeps_its_bar_while_the_runner_ticks():
    """run_in_background ticks every 0.1 s; a stage whose work reports done/total
    keeps showing that bar, and the next stage shows its elapsed time again."""
    stream = _Tty()
    bar = ProgressBar("samples", stream=stream, delay=0.0, width=10)
    bar.tick()
    assert stream.getvalue().endswith(" s") and "samples ..." in stream.getvalue()
    bar(3, 10)
    shown = stream.getvalue()
    bar.tick()
    assert stream.getvalue() == shown and shown.rstrip().endswith("s left")
    bar.stage("writing")
    bar.tick()
    assert stream.getvalue().rstrip().endswith(" s") and "writing ..." in stream.getvalue()[len(shown):]
    bar.close()


def test_progress_bar_silent_when_not_a_terminal_quiet_or_quick():
    for bar, stream in [(ProgressBar(stream=(s := io.StringIO()), delay=0.0), s),
                        (progress_bar(quiet=True, stream=(s2 := _Tty()), delay=0.0), s2),
                        (ProgressBar(stream=(s3 := _Tty()), delay=60.0), s3)]:
        bar(1, 2)
        bar.tick()
        bar.close()
        assert stream.getvalue() == ""


def test_debug_shows_the_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot]\nmass = 0\n")
    assert "Traceback" not in invoke("check", bad).err
    res = invoke("--debug", "check", bad)
    assert res.code == 2 and "Traceback" in res.err and "must be > 0" in res.err


def _with_terminal_stderr(*args, cwd):
    """Run wmrtrack with stderr on a pseudo-terminal: (exit code, stdout, terminal text)."""
    import os
    import pty
    import subprocess

    from cli_utils import command

    master, slave = pty.openpty()
    proc = subprocess.Popen(command(*args), stdout=subprocess.PIPE, stderr=slave, cwd=cwd)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    out, _ = proc.communicate(timeout=300)
    return proc.returncode, out.decode(), b"".join(chunks).decode(errors="replace")


def test_run_shows_a_progress_line_on_a_terminal_unless_quiet(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text("[simulation]\nt_final = 30.0\ndt = 0.01\n")  # figures + GIF take > 2 s
    code, out, shown = _with_terminal_stderr("run", sc, "--out", "a", "--animate", cwd=tmp_path)
    assert code == 0 and "wrote a" in out
    assert "animation frames [" in shown and "s left" in shown
    code, out, shown = _with_terminal_stderr("run", sc, "--out", "b", "--animate", "--quiet",
                                             cwd=tmp_path)
    assert code == 0 and out == "" and shown == ""
