"""Output folders are written whole or not at all: errors and signals leave
no folder and no temporary leftovers, --force swaps a result in only once it
is complete, and folders that must never be replaced are refused."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from cli_utils import command, invoke
from wmrtrack import ScenarioError
from wmrtrack.report.outputs import check_target, deferred_signals, output_dir


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".partial-" in p.name or ".old-" in p.name)


def test_complete_block_becomes_the_target(tmp_path):
    target = tmp_path / "out"
    with output_dir(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".out.partial-")
        assert not target.exists()  # nothing that looks like a result before the end
        (tmp / "a.txt").write_text("new")
    assert (target / "a.txt").read_text() == "new"
    assert _leftovers(tmp_path) == []
    mode = target.stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o777 & ~umask  # not the private mode of a temporary folder


def test_failed_block_leaves_nothing_not_even_created_parents(tmp_path):
    target = tmp_path / "a" / "b" / "out"
    with pytest.raises(RuntimeError):
        with output_dir(target) as tmp:
            (tmp / "half.csv").write_text("1,2\n")
            raise RuntimeError("simulated failure")
    assert list(tmp_path.iterdir()) == []


def test_force_swaps_only_after_completion_and_failure_keeps_the_old(tmp_path):
    target = tmp_path / "out"
    target.mkdir()
    (target / "old.txt").write_text("previous result")
    with pytest.raises(KeyboardInterrupt):
        with output_dir(target, force=True) as tmp:
            (tmp / "new.txt").write_text("x")
            raise KeyboardInterrupt
    assert sorted(p.name for p in target.iterdir()) == ["old.txt"]
    with output_dir(target, force=True) as tmp:
        (tmp / "new.txt").write_text("x")
        assert (target / "old.txt").read_text() == "previous result"  # still whole meanwhile
    assert sorted(p.name for p in target.iterdir()) == ["new.txt"]
    assert _leftovers(tmp_path) == []


def test_non_empty_target_refused_without_force(tmp_path):
    target = tmp_path / "out"
    target.mkdir()
    (target / "keep.txt").write_text("x")
    with pytest.raises(ScenarioError, match="not empty.*--force"):
        with output_dir(target):
            pass
    assert (target / "keep.txt").exists() and _leftovers(tmp_path) == []
    (tmp_path / "file").write_text("x")
    with pytest.raises(ScenarioError, match="not a folder"):
        check_target(tmp_path / "file", force=True)
    check_target(tmp_path / "empty-or-new", force=False)


def test_force_never_replaces_cwd_a_git_checkout_or_the_inputs(tmp_path, monkeypatch):
    here = tmp_path / "work"
    here.mkdir()
    (here / "x").write_text("x")
    monkeypatch.chdir(here)
    with pytest.raises(ScenarioError, match="current folder"):
        check_target(Path("."), force=True)
    with pytest.raises(ScenarioError, match="current folder"):
        check_target(tmp_path, force=True)
    repo = tmp_path / "repo"
    (repo / ".git").mkdir(parents=True)
    with pytest.raises(ScenarioError, match="git repository"):
        check_target(repo, force=True)
    data = tmp_path / "data"
    data.mkdir()
    (data / "s.toml").write_text("")
    with pytest.raises(ScenarioError, match="contains s.toml"):
        check_target(data, force=True, protect=[data / "s.toml"])


def test_deferred_signals_hold_sigterm_until_the_block_ends(monkeypatch):
    class Stop(Exception):
        pass

    def raise_stop(signum, frame):
        raise Stop

    previous = signal.signal(signal.SIGTERM, raise_stop)
    try:
        finished = False
        with pytest.raises(Stop):
            with deferred_signals():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)
                finished = True
        assert finished
        assert signal.getsignal(signal.SIGTERM) is raise_stop
    finally:
        signal.signal(signal.SIGTERM, previous)


class _Bar:
    def __init__(self):
        self.ticks = 0

    def tick(self):
        self.ticks += 1


@pytest.mark.parametrize("handled", [False, True])
def test_the_background_runner_hands_ctrl_c_to_the_command(handled):
    """commandline.run_in_background: Ctrl-C while the work runs raises at once,
    or, with on_interrupt, is handed to it and the work's result still comes back."""
    import threading

    from wmrtrack.commandline import run_in_background

    asked, go_on = [], threading.Event()

    def work():
        while not bar.ticks:  # the main thread waits in the runner's loop
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C while the work runs
        assert go_on.wait(30) or not handled
        return 7

    def on_interrupt():
        asked.append(1)
        go_on.set()

    bar = _Bar()
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        if handled:
            assert run_in_background(work, bar, on_interrupt) == 7
            assert asked == [1]
        else:
            with pytest.raises(KeyboardInterrupt):
                run_in_background(work, bar)
    finally:
        go_on.set()
        signal.signal(signal.SIGINT, previous)


def test_the_background_runner_returns_the_result_and_raises_the_error():
    from wmrtrack.commandline import run_in_background

    bar = _Bar()
    assert run_in_background(lambda: time.sleep(0.25) or "done", bar) == "done" and bar.ticks >= 1
    with pytest.raises(ZeroDivisionError):
        run_in_background(lambda: 1 / 0, bar)


class _Executor:
    """An executor that records what happened to it (commandline.run_to_folder)."""

    name = "fake"

    def __init__(self, made):
        made.append(self)
        self.closed = False

    def describe(self):
        return "fake executor"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.closed = True


def test_run_to_folder_writes_the_folder_whole_and_prints_the_summary(tmp_path, capsys):
    from wmrtrack.commandline import run_to_folder
    from wmrtrack.execute import InProcess

    out, made, earlier = tmp_path / "out", [], []

    def write(result, tmp, bar):
        assert tmp.parent == out.parent and tmp.name.startswith(".out.partial-")
        earlier.append((out / "result.txt").read_text() if out.exists() else None)
        (tmp / "result.txt").write_text(result)

    got = run_to_folder(out, False, lambda bar, ex: f"ran on {ex.describe()}", write,
                        stage=lambda ex: ex.describe(), executor=lambda: _Executor(made),
                        summary=lambda result: f"summary: {result}")
    assert got == "ran on fake executor" and made[0].closed
    assert (out / "result.txt").read_text() == got and _leftovers(tmp_path) == []
    assert capsys.readouterr().out == "summary: ran on fake executor\n"
    again = run_to_folder(out, True, lambda bar, ex: "in-process" if ex is None else "away",
                          write, stage="second", quiet=True, summary=lambda result: "not printed",
                          executor=lambda: InProcess(1))
    assert again == "in-process" and (out / "result.txt").read_text() == "in-process"
    assert earlier == [None, "ran on fake executor"]  # the earlier result stayed until the new one was whole
    assert capsys.readouterr().out == ""


def test_run_to_folder_refuses_the_folder_before_the_work_and_keeps_it_on_errors(tmp_path, capsys):
    from wmrtrack.commandline import run_to_folder

    out, made, ran = tmp_path / "out", [], []
    out.mkdir()
    (out / "mine.txt").write_text("x")

    def work(bar, ex):
        ran.append(1)
        return "new"

    def broken_write(result, tmp, bar):
        (tmp / "half.txt").write_text(result)
        raise OSError("disk full")

    with pytest.raises(ScenarioError, match="not empty"):
        run_to_folder(out, False, work, broken_write, stage="s", executor=lambda: _Executor(made))
    assert ran == [] and made == []  # refused before the executor was made
    with pytest.raises(OSError, match="disk full"):
        run_to_folder(out, True, work, broken_write, stage="s", summary=lambda r: "no")
    assert ran == [1] and sorted(p.name for p in out.iterdir()) == ["mine.txt"]
    assert _leftovers(tmp_path) == [] and capsys.readouterr().out == ""


def test_run_to_folder_names_the_file_and_line_of_a_problem_of_the_work(tmp_path):
    from wmrtrack.commandline import run_to_folder
    from wmrtrack.errors import Problem

    sc = tmp_path / "s.toml"
    sc.write_text("[simulation]\nt_final = 1.0\n\n[robot]\nM = 1.0\n")

    def work(bar, ex):
        raise ScenarioError([Problem(("robot", "M"), "[robot] M = 1.0: too light")])

    with pytest.raises(ScenarioError) as err:
        run_to_folder(tmp_path / "out", False, work, lambda r, t, b: None, stage="s", source=sc)
    assert err.value.problems == [f"{sc}:5: [robot] M = 1.0: too light"]
    with pytest.raises(ScenarioError) as err:  # no source: the lines as they are
        run_to_folder(tmp_path / "out", False, work, lambda r, t, b: None, stage="s")
    assert err.value.problems == ["[robot] M = 1.0: too light"]
    assert not (tmp_path / "out").exists()


def test_run_to_folder_ctrl_c_closes_the_executor_and_writes_nothing(tmp_path):
    import threading

    from wmrtrack.commandline import run_to_folder

    out, made, release = tmp_path / "out", [], threading.Event()

    def work(bar, ex):
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C while the work runs
        release.wait(30)
        return "late"

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            run_to_folder(out, False, work, lambda r, t, b: (t / "x").write_text(r), stage="s",
                          executor=lambda: _Executor(made))
    finally:
        release.set()
        signal.signal(signal.SIGINT, previous)
    assert made[0].closed and not out.exists() and _leftovers(tmp_path) == []


def test_cli_refuses_non_empty_out_and_leaves_it(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text("[simulation]\nt_final = 1.0\ndt = 0.01\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("x")
    res = invoke("run", sc, "--out", out)
    assert res.code == 2 and "use --force" in res.err
    assert [p.name for p in out.iterdir()] == ["mine.txt"]


# --- a real run interrupted part-way ---------------------------------------------

LONG = """
[simulation]
t_final = 300.0
dt = 0.001
record_every = 10
"""


def _start(tmp_path, *extra):
    sc = tmp_path / "long.toml"
    sc.write_text(LONG)
    out = tmp_path / "out"
    proc = subprocess.Popen(command("run", sc, "--out", out, "--animate", *extra), cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc, out


def _wait_for_partial(tmp_path, proc, timeout=300.0) -> Path:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        found = [p for p in tmp_path.iterdir() if p.name.startswith(".out.partial-")]
        if found:
            return found[0]
        if proc.poll() is not None:
            raise AssertionError(f"the run ended before writing: {proc.communicate()}")
        time.sleep(0.01)
    proc.kill()
    raise AssertionError("no partial folder appeared")


@pytest.mark.parametrize("signum,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_run_killed_while_writing_leaves_no_folder(tmp_path, signum, code):
    proc, out = _start(tmp_path)
    partial = _wait_for_partial(tmp_path, proc)
    while not any(partial.glob("timeseries.*")) and proc.poll() is None:
        time.sleep(0.01)  # well inside the writing
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    assert "no new output was written" in err
    assert not out.exists()
    assert _leftovers(tmp_path) == []


def test_force_run_killed_keeps_the_previous_result_and_a_complete_one_replaces_it(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text('{"status": "previous"}\n')
    (out / "extra.txt").write_text("from before")
    before = {p.name: p.read_text() for p in out.iterdir()}

    proc, _ = _start(tmp_path, "--force")
    partial = _wait_for_partial(tmp_path, proc)
    # the first file written, so that the figures still to come keep the run busy
    # until the signal lands, also on a loaded machine
    while not any(partial.glob("timeseries.*")) and proc.poll() is None:
        time.sleep(0.01)
    assert {p.name: p.read_text() for p in out.iterdir()} == before  # untouched while writing
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=120)
    assert proc.returncode == 143
    assert {p.name: p.read_text() for p in out.iterdir()} == before
    assert _leftovers(tmp_path) == []

    done = subprocess.run(command("run", tmp_path / "long.toml", "--out", out, "--force",
                                  "--no-figures"), cwd=tmp_path, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == ["metrics.json", "scenario.toml", "timeseries.parquet"]
    assert '"status": "ok"' in (out / "metrics.json").read_text()
    assert _leftovers(tmp_path) == []
