"""A user's own law as a plugin, on the real command line (each command a new
process): a distribution installed with a ``wmrtrack.plugins`` entry point
(a dist-info on the subprocess's path, no flag) and a file given with
``--plugin path/mylaw.py``, through run, compare, montecarlo --workers 2,
sweep --dask-local 2, tune and serve; the kernel cache sees an edit of the
plugin; a plugin that fails to import and an unknown type are one line, exit 2."""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import urllib.request
from pathlib import Path

import pytest
from cli_utils import command, invoke

LAW = '''\
"""{type}: a proportional velocity loop with feed-forward, registered when imported."""
import os
from typing import ClassVar, Literal

from numba import njit
from pydantic import Field

from wmrtrack.engine.layout import layout
from wmrtrack.laws import VelocityLaw, register_velocity_law

if os.environ.get("MYLAW_NOT_ON_WORKERS"):
    import multiprocessing

    if multiprocessing.parent_process() is not None:
        raise ImportError("this plugin is not installed on workers")
if os.environ.get("MYLAW_MARK"):
    open(os.environ["MYLAW_MARK"], "a").write("imported\\n")

P_{type} = layout("P_{type}", "gain alpha beta")
SCALE = {scale!r}


@njit(cache=True, inline="always")
def {type}_kernel(ref, vc, wc, vc_dot, wc_dot, v, w, z1, z2, P, i):
    g = SCALE * P[i, P_{type}.gain]
    ve = v - vc
    we = w - wc
    return ((vc_dot - g * ve) / P[i, P_{type}.alpha], (wc_dot - g * we) / P[i, P_{type}.beta],
            ve, we, 0.0, 0.0)


@register_velocity_law
class Law(VelocityLaw):
    type: Literal["{type}"] = "{type}"
    gain: float = Field(4.0, gt=0, description="gain on the velocity errors [1/s]")

    kernel: ClassVar = {type}_kernel
    params: ClassVar = P_{type}

    def values(self, robot):
        return {{"gain": self.gain, "alpha": robot.alpha, "beta": robot.beta}}

    def gains(self):
        return {{"gain": self.gain}}
'''

def law_source(type_name: str, scale: float = 1.0) -> str:
    return LAW.format(type=type_name, scale=scale)


def scenario(type_name: str, extra: str = "") -> str:
    return (f'[velocity]\ntype = "{type_name}"\ngain = 4.0\n\n'
            '[simulation]\nt_final = 0.3\ndt = 0.01\nt_settle = 0.1\n' + extra)


MONTECARLO = ('\n[montecarlo]\nsamples = 6\nseed = 3\n\n[montecarlo.vary]\n'
              '"velocity.gain" = { uniform = [2.0, 8.0] }\n')
SWEEP = '\n[sweep]\ndesign = "grid"\nshard_samples = 3\n\n[sweep.grid]\n"velocity.gain" = [2.0, 6.0]\n'
TUNE = ('\n[tune]\nsamples = 2\nbudget = 4\npopsize = 4\nconfirm = 1\nleaders = 1\nholdout = 2\n\n'
        '[tune.params]\n"velocity.gain" = [1.0, 8.0]\n')


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """An installed distribution: mylaw_dist.py and its dist-info with the entry point."""
    site = tmp_path_factory.mktemp("site")
    (site / "mylaw_dist.py").write_text(law_source("mylaw_ep"))
    info = site / "mylaw_dist-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mylaw-dist\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[wmrtrack.plugins]\nmylaw_ep = mylaw_dist\n")
    (info / "RECORD").write_text("")
    return site


@pytest.fixture(scope="module")
def plugin_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("mine") / "mylaw.py"
    path.write_text(law_source("mylaw"))
    return path


FORMS = ("installed", "file")


@pytest.fixture(params=FORMS)
def form(request, site, plugin_file, tmp_path):
    """(type name, extra argv, env) of the plugin installed or given as a file;
    commands run in tmp_path."""
    if request.param == "installed":
        return "mylaw_ep", [], _env(site)
    return "mylaw", ["--plugin", str(plugin_file)], _env()


def _env(*paths, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "WMRTRACK_PLUGINS"}
    env.update(PYTHONUNBUFFERED="1", **extra)
    env["PYTHONPATH"] = os.pathsep.join([*map(str, paths), env.get("PYTHONPATH", "")])
    return env


def wm(env, *args, cwd=None, timeout=300):
    proc = subprocess.run(command(*args), capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=timeout)
    return proc


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_run_compare_and_tune(form, tmp_path):
    kind, flag, env = form
    sc = tmp_path / "sc.toml"
    sc.write_text(scenario(kind, TUNE))
    p = wm(env, "run", sc, "--out", tmp_path / "run", "--no-figures", "-q", *flag)
    assert p.returncode == 0, p.stderr
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["gains"] == {"gain": 4.0}

    spec = tmp_path / "spec.toml"
    spec.write_text(f'velocity = ["{kind}"]\nsteering = ["ailon"]\nreference = ["graph"]\n'
                    '[simulation]\nt_final = 0.3\ndt = 0.01\nt_settle = 0.1\n[condition.nominal]\n')
    p = wm(env, "compare", spec, "--out", tmp_path / "cmp", "-q", *flag)
    assert p.returncode == 0, p.stderr
    (row,) = _rows(tmp_path / "cmp" / "compare.csv")
    assert row["velocity"] == kind and row["status"] == "ok"
    assert float(row["iae"]) == metrics["metrics"]["iae"]  # the same run as `wmrtrack run`

    p = wm(env, "tune", sc, "--out", tmp_path / "tune", "--no-figures", "-q", *flag)
    assert p.returncode == 0, p.stderr
    history = _rows(tmp_path / "tune" / "history.csv")
    search = [r for r in history if r["stage"] == "search"]
    assert len(search) == 4 and len({r["velocity.gain"] for r in search}) == 4


def test_montecarlo_on_worker_processes_and_sweep_on_dask(form, tmp_path):
    pytest.importorskip("distributed")
    kind, flag, env = form
    sc = tmp_path / "mc.toml"
    sc.write_text(scenario(kind, MONTECARLO))
    p = wm(env, "montecarlo", sc, "--out", tmp_path / "mc", "--workers", 2, "-q", *flag)
    assert p.returncode == 0, p.stderr
    rows = _rows(tmp_path / "mc" / "samples.csv")
    assert [r["status"] for r in rows] == ["ok"] * 6
    assert len({r["iae"] for r in rows}) == 6  # each sample's drawn gain reached the kernel
    sw = tmp_path / "sw.toml"
    sw.write_text(scenario(kind, MONTECARLO.replace("velocity.gain", "plant.mass_scale").replace(
        "[2.0, 8.0]", "[0.9, 1.1]") + SWEEP))
    p = wm(env, "sweep", sw, "--out", tmp_path / "sw", "--dask-local", 2, "-q", *flag)
    assert p.returncode == 0, p.stderr
    points = _rows(tmp_path / "sw" / "points.csv")
    assert [(r["velocity.gain"], r["ok"]) for r in points] == [("2.0", "6"), ("6.0", "6")]
    assert points[0]["iae_p50"] != points[1]["iae_p50"]  # the swept gain reached the kernel


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_serve_runs_the_plugin_law(form, tmp_path):
    pytest.importorskip("starlette")
    from wmrtrack.serve.simulate import decode

    kind, flag, env = form
    sc = tmp_path / "sc.toml"
    sc.write_text(scenario(kind))
    port = _free_port()
    proc = subprocess.Popen(command("serve", sc, "--port", port, "--no-browser",
                                    "--laws", f"ailon+{kind}", *flag),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()
        assert line.startswith("wmrtrack serve: http://127.0.0.1:"), (line, proc.stderr.read()
                                                                      if proc.poll() is not None else "")
        url = line.split()[2]
        ready = proc.stderr.readline()  # the page waits for its kernels too (/api/progress)
        assert ready.startswith(f"kernels: 1/1 ready (ailon+{kind})"), ready
        origin = f"http://127.0.0.1:{port}"
        with urllib.request.urlopen(urllib.request.Request(url + "api/state"), timeout=60) as r:
            state = json.loads(r.read())
        assert state["tables"]["velocity"]["type"] == kind
        body = json.dumps({"id": 1, "tab": "t", "reference": "scenario", "tables": state["tables"]})
        req = urllib.request.Request(url + "api/run", data=body.encode(), method="POST",
                                     headers={"Origin": origin, "Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=120) as r:
            header, data = decode(r.read())
        assert header["status"] == "ok" and data.size > 0
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == 0


def test_the_kernel_cache_sees_an_edit_of_the_plugin(tmp_path):
    law = tmp_path / "mylaw.py"  # first mylaw.py's source, elsewhere: its kernel is cached
    sc = tmp_path / "sc.toml"
    sc.write_text(scenario("mylaw"))
    cache = Path(os.environ["WMRTRACK_CACHE_DIR"])
    env = _env(WMRTRACK_PLUGINS=str(law))
    finals, kernels = [], []
    for k, scale in enumerate((1.0, 2.0)):
        law.write_text(law_source("mylaw", scale=scale))
        p = wm(env, "run", sc, "--out", tmp_path / f"r{k}", "--no-figures", "-q")
        assert p.returncode == 0, p.stderr
        finals.append(json.loads((tmp_path / f"r{k}" / "metrics.json").read_text())["final"])
        # the plugin's kernel modules (other tests, on other workers, add theirs to the same cache)
        kernels.append({q.name for q in cache.rglob("kernel_*.py") if "mylaw" in q.read_text()})
    assert finals[1] != finals[0]  # the edited source ran, not the kernel compiled before
    assert len(kernels[1] - kernels[0]) == 1  # in a kernel module of its own


def test_entry_points_are_looked_for_only_for_an_unknown_type_whose_message_lists_them(site, tmp_path):
    mark = tmp_path / "mark"
    env = _env(site, MYLAW_MARK=str(mark))
    plain = tmp_path / "plain.toml"
    plain.write_text('[simulation]\nt_final = 0.3\ndt = 0.01\n')
    p = wm(env, "check", plain)
    assert p.returncode == 0, p.stderr
    assert not mark.exists()  # `wmrtrack check` of a scenario without plugin types imports none
    sc = tmp_path / "sc.toml"
    sc.write_text(scenario("nosuch"))
    p = wm(env, "check", sc)
    assert mark.read_text() == "imported\n"  # looked for, for the unknown type
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert 'unknown type; one of' in lines[0] and '"ismc"' in lines[0] and '"mylaw_ep"' in lines[0]
    assert "--plugin" in lines[0] and "wmrtrack.plugins" in lines[0] and "Traceback" not in p.stderr


def test_an_unknown_type_loads_the_entry_points_in_one_place(monkeypatch):
    """In this process, with the loader replaced: a registered name, or no name,
    loads nothing; a missing one loads the entry points, whose types then count;
    a scenario's table, a compare spec's section and serve's --laws all ask there."""
    from wmrtrack import plugins
    from wmrtrack.errors import ScenarioError
    from wmrtrack.laws.steering import STEERING_LAWS
    from wmrtrack.laws.velocity import VELOCITY_LAWS
    from wmrtrack.model.config import knows
    from wmrtrack.reference.specs import REFERENCES
    from wmrtrack.scenario.scenario import parse_scenario
    from wmrtrack.scenario.tables import PLANTS
    from wmrtrack.serve.controls import parse_laws
    from wmrtrack.studies.compare.spec import parse_spec

    calls = []
    monkeypatch.setattr(plugins, "load_entry_points", lambda: calls.append(1) or False)
    for registry, name in ((STEERING_LAWS, "ailon"), (VELOCITY_LAWS, "ismc"), (REFERENCES, "graph"),
                           (PLANTS, "model")):
        assert knows(registry, name) and knows(registry, None) is False and not calls
        assert knows(registry, "no_such_type") is False and calls == [1]
        calls.clear()
    late: dict = {}
    monkeypatch.setattr(plugins, "load_entry_points", lambda: late.setdefault("late", int) and True)
    assert knows(late, "late") and late["late"] is int
    monkeypatch.setattr(plugins, "load_entry_points", lambda: calls.append(1) or False)
    for parse in (lambda: parse_scenario({"velocity": {"type": "no_such_law"}}),
                  lambda: parse_spec({"velocity": ["no_such_law"]}),
                  lambda: parse_laws("ailon+no_such_law"),
                  lambda: parse_laws("no_such_law+ismc")):
        with pytest.raises(ScenarioError, match="no_such_law"):
            parse()
        assert calls == [1]
        calls.clear()
    parse_scenario({"velocity": {"type": "ismc"}})
    assert parse_laws("ailon+ismc") == [("ailon", "ismc")] and not calls


@pytest.mark.parametrize("source, shown", [
    ("raise RuntimeError('boom')\n", "cannot import it (RuntimeError: boom)"),
    ("def broken(:\n", "cannot import it (SyntaxError: "),
])
def test_a_plugin_that_fails_to_import_is_one_line_exit_2(tmp_path, source, shown):
    bad = tmp_path / "badlaw.py"
    bad.write_text(source)
    sc = tmp_path / "sc.toml"
    sc.write_text(scenario("ismc"))
    p = wm(_env(WMRTRACK_PLUGINS=str(bad)), "run", sc, "--out", tmp_path / "out", "-q")
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert lines[0].startswith(f"error: plugin {bad}: {shown}"), lines[0]
    assert not (tmp_path / "out").exists()
    r = invoke("run", sc, "--out", tmp_path / "out", "-q", "--plugin", bad)  # the same in this process
    assert r.code == 2 and len(r.error_lines) == 1 and r.error_lines[0] == lines[0]
    assert not (tmp_path / "out").exists()
    r = invoke("check", sc, "--plugin", "no_such_module_here")
    assert r.code == 2 and r.err.strip() == (
        "error: plugin no_such_module_here: cannot import it (ModuleNotFoundError: "
        "No module named 'no_such_module_here')")


def test_workers_that_cannot_import_the_plugin_are_refused_by_name(plugin_file, tmp_path):
    pytest.importorskip("distributed")
    law = plugin_file  # mylaw.py, which raises ImportError in any child process with this variable
    sc = tmp_path / "mc.toml"
    sc.write_text(scenario("mylaw", MONTECARLO))
    for option in (("--workers", 1), ("--dask-local", 1)):
        p = wm(_env(MYLAW_NOT_ON_WORKERS="1"), "montecarlo", sc, "--out", tmp_path / "mc", "-q", "--plugin", law, *option)
        # (under load, a Dask worker may log a heartbeat error of its own while the
        # refused cluster shuts down: only wmrtrack's "error:" lines are counted)
        lines = [line for line in p.stderr.splitlines() if line.startswith("error:")]
        assert p.returncode == 2 and len(lines) == 1, p.stderr
        assert f"plugin {law}: cannot import it (ImportError: this plugin is not installed on " \
               "workers)" in lines[0], lines[0]
        assert ("worker process" if option[0] == "--workers" else "dask workers") in lines[0]
        assert not (tmp_path / "mc").exists()


# -- what a worker does, in this process (no compiling) ------------------------------

def test_a_worker_imports_a_file_from_the_source_shipped_with_the_task(tmp_path, monkeypatch):
    import sys

    from wmrtrack import plugins
    from wmrtrack.compile.cache import kernel_cache_dir

    monkeypatch.setattr(plugins, "_LOADED", {})
    gone = str(tmp_path / "elsewhere" / "shiplaw.py")  # the client's path: not on this worker
    try:
        plugins.ensure((("shiplaw.py", "shiplaw", gone, "VALUE = 3\n"),))
        module = sys.modules["shiplaw"]
        assert module.VALUE == 3 and Path(module.__file__).parent.parent == kernel_cache_dir() / "plugins"
        plugins.ensure((("shiplaw.py", "shiplaw", gone, "VALUE = 3\n"),))  # once per worker
        assert sys.modules["shiplaw"] is module
        plugins.ensure((("shiplaw.py", "shiplaw", gone, "VALUE = 4\n"),))  # edited between runs
        assert sys.modules["shiplaw"].VALUE == 4
        assert plugins.check((("bad.py", "shipbad", gone, "1/0\n"),)) == (
            "plugin bad.py: cannot import it (ZeroDivisionError: division by zero)")
    finally:
        sys.modules.pop("shiplaw", None)


def test_an_entry_point_function_is_called_on_workers_too(tmp_path, monkeypatch):
    import sys

    from wmrtrack import plugins

    (tmp_path / "epfunc.py").write_text("CALLS = []\ndef register():\n    CALLS.append(1)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(plugins, "_LOADED", {})
    try:
        recorded = (("ep = 'epfunc:register'", "epfunc:register", None, None),)
        plugins.ensure(recorded)
        plugins.ensure(recorded)
        assert sys.modules["epfunc"].CALLS == [1]
    finally:
        sys.modules.pop("epfunc", None)


def test_plugins_given_on_the_command_line_reach_the_commands_it_starts(plugin_file, monkeypatch):
    """(the two node processes of `wmrtrack ros2 run` are such commands)"""
    import subprocess as sp

    from wmrtrack import plugins
    from wmrtrack.commandline import load_plugins
    from wmrtrack.laws import VELOCITY_LAWS
    from wmrtrack.plugins import ENV

    monkeypatch.delenv(ENV, raising=False)
    monkeypatch.setattr(os, "environ", dict(os.environ))  # this test's copy
    monkeypatch.setattr(plugins, "_LOADED", {})
    try:
        load_plugins([str(plugin_file)])
        load_plugins([str(plugin_file)])
    finally:  # other tests see the package's laws alone
        VELOCITY_LAWS.pop("mylaw", None)
        sys.modules.pop("mylaw", None)
    assert os.environ[ENV] == str(plugin_file.resolve())
    code = ("import os; from wmrtrack.commandline import load_plugins; load_plugins(); "
            "from wmrtrack.laws import VELOCITY_LAWS; print('mylaw' in VELOCITY_LAWS)")
    out = sp.run([sys.executable, "-c", code], env=os.environ, capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "True", out.stderr
