"""The kernel cache: never stale, one code generator, its folder, the CLI."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_utils import invoke
from components import null_steering, zero_torque

import wmrtrack
import wmrtrack as w
from wmrtrack.compile import cache, modules
from wmrtrack.engine import codegen
from wmrtrack.engine.batch import Batch, concat
from wmrtrack.engine.run import run_batch
from wmrtrack.laws.steering import Kanayama
from wmrtrack.scenario.tables import Simulation

PACKAGE = Path(wmrtrack.__file__).parent


# --- the cache key covers what the kernel inlines -----------------------------------

_RUN = """
import json, os
os.environ["WMRTRACK_ENGINE"] = THE_ENGINE
from pathlib import Path
import wmrtrack as w
from wmrtrack.engine.batch import Batch
from wmrtrack.scenario.tables import Simulation

assert Path(w.__file__).is_relative_to(COPY), w.__file__
sc = w.Scenario(simulation=Simulation(t_final=0.05))
r = w.simulate(sc)
kernel = Batch.from_scenario(sc).kernel()
print(json.dumps({"x": list(map(float, r["x"])), "th": list(map(float, r["theta"])),
                  "kind": type(kernel).__name__,
                  "hits": int(kernel.loaded) if hasattr(kernel, "loaded") else
                          sum(kernel.stats.cache_hits.values())}))
"""


@pytest.mark.parametrize("engine", ["c", "numba"])
def test_an_edit_of_a_function_the_kernel_inlines_from_another_module_is_not_served_stale(
        tmp_path, run_python, engine):
    copy = tmp_path / "src"
    shutil.copytree(PACKAGE, copy / "wmrtrack", ignore=shutil.ignore_patterns("__pycache__"))
    code = _RUN.replace("COPY", repr(str(copy))).replace("THE_ENGINE", repr(engine))
    cache_dir = tmp_path / "cache"

    first = run_python(code, cache_dir, pythonpath=copy)
    again = run_python(code, cache_dir, pythonpath=copy)
    assert first["kind"] == ("CKernel" if engine == "c" else "CPUDispatcher")
    assert first["hits"] == 0 and again["hits"] == 1  # compiled, then loaded from the disk cache
    assert again["x"] == first["x"] and again["th"] == first["th"]

    # an edit of kinematics.py, which neither the template nor a component is
    kinematics = copy / "wmrtrack" / "model" / "kinematics.py"
    text = kinematics.read_text()
    old = "return v * c, v * s, omega\n"
    assert text.count(old) == 1
    kinematics.write_text(text.replace(old, "return v * c, v * s, 2.0 * omega\n"))
    edited = run_python(code, cache_dir, pythonpath=copy)
    assert edited["hits"] == 0  # compiled again, not loaded
    assert edited["th"] != first["th"]


# --- the template -----------------------------------------------------------------

@pytest.mark.parametrize("drift", ["missing", "twice"])
def test_a_template_without_exactly_one_components_block_is_an_error(tmp_path, monkeypatch, drift):
    text = codegen._TEMPLATE.read_text()
    if drift == "missing":
        text = text.replace("# --- end components ---", "# --- end of components ---")
    else:
        block = codegen._BLOCK.search(text).group(0)
        text = text + "\n" + block
    template = tmp_path / "kernel.py"
    template.write_text(text)
    monkeypatch.setattr(codegen, "_TEMPLATE", template)
    monkeypatch.setattr(codegen, "_KERNELS", {})
    with pytest.raises(codegen.TemplateError, match=re.escape(str(template))):
        codegen.kernel_for(null_steering, zero_torque)
    local = null_steering.py_func  # not importable by name: the uncached path
    with pytest.raises(codegen.TemplateError, match=re.escape(str(template))):
        codegen.kernel_for(lambda *a: local(*a), zero_torque)


def test_one_law_in_a_tuple_is_that_law():
    assert codegen.kernel_for((null_steering,), [zero_torque]) is codegen.kernel_for(null_steering,
                                                                                     zero_torque)


# --- dispatch ---------------------------------------------------------------------

def test_dispatch_over_two_laws_equals_each_law_run_alone():
    short = Simulation(t_final=1.0)
    cases = [w.Scenario(simulation=short), w.Scenario(steering=Kanayama(), simulation=short),
             w.Scenario(velocity=w.CTC(), simulation=short)]
    alone = [Batch.from_scenario(sc) for sc in cases]
    both = concat(alone)
    steer, vel = both.components["steering"], both.components["velocity"]
    assert len(steer) == 2 and len(vel) == 2  # one kernel dispatching over both
    assert both.kernel() is codegen.kernel_for(steer, list(vel), *(both.components[k][0] for k in
                                                                    ("plant", "actuator", "sensor")))
    out = run_batch(both, traced=range(3), trace_every=1)
    for j, b in enumerate(alone):
        one = run_batch(b, traced=(0,), trace_every=1)
        for name in ("X", "final", "metrics", "trace", "status"):
            assert np.array_equal(getattr(out, name)[j], getattr(one, name)[0]), (j, name)
    assert not np.array_equal(out.final[0], out.final[1])
    assert not np.array_equal(out.final[0], out.final[2])


def test_dispatch_rows_pads_and_appends_the_code():
    rows = [np.array([[1.0, 2.0]]), np.array([3.0]), np.array([[4.0, 5.0, 6.0]])]
    out = codegen.dispatch_rows(rows, [1, 0, 2])
    assert out.tolist() == [[1, 2, 0, 1], [3, 0, 0, 0], [4, 5, 6, 2]]


# --- the cache folder and the CLI ----------------------------------------------------

def test_the_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("WMRTRACK_CACHE_DIR", str(tmp_path / "a"))
    assert cache.kernel_cache_dir() == tmp_path / "a" / "kernels"
    monkeypatch.delenv("WMRTRACK_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.kernel_cache_dir() == tmp_path / "xdg" / "wmrtrack" / "kernels"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.kernel_cache_dir() == tmp_path / "home" / ".cache" / "wmrtrack" / "kernels"


def test_cache_info_and_clear(monkeypatch, tmp_path):
    from numba.core import config

    monkeypatch.setenv("WMRTRACK_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "numba"))
    # no kernel_*.pyc beside the module (as under PYTHONDONTWRITEBYTECODE), so that the
    # files and bytes counted below are exactly those this test writes
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    folder = cache.kernel_cache_dir()
    module = modules.load_generated("kernel", f"kernel = None  # {tmp_path}\n")
    assert Path(module.__file__).parent == folder
    (folder / "__pycache__").mkdir()
    (folder / "__pycache__" / "kernel_x.kernel-1.py311.nbi").write_bytes(b"123")
    ours = [cache.numba_entry(folder), cache.numba_entry(PACKAGE / "engine"),
            cache.numba_entry(PACKAGE)]
    other = tmp_path / "numba" / "elsewhere_0123" / "f.nbi"
    for path in [e / "f.nbi" for e in ours] + [other]:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"4567")

    info = invoke("cache", "info")
    assert info.code == 0, info.err
    assert f"folder: {folder}" in info.out and "kernels: 1 " in info.out
    assert f"numba cache: {cache.numba_entry(folder)}" in info.out
    assert cache.info()["bytes"] == (folder / module.__file__).stat().st_size + 3 + 4

    cleared = invoke("cache", "clear")
    assert cleared.code == 0, cleared.err
    assert "removed 5 files" in cleared.out
    assert list(folder.iterdir()) == []
    assert not any(e.exists() for e in ours) and other.exists()
    assert "kernels: 0 " in invoke("cache", "info").out


def test_an_unwritable_cache_folder_is_said_once_and_one_fallback_is_reused(
        monkeypatch, tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    bad = blocker / "cache"  # cannot be created, whoever runs the tests
    monkeypatch.setenv("WMRTRACK_CACHE_DIR", str(bad))
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(cache, "_RESOLVED", {})
    fallback = cache.fallback_kernel_dir()
    assert fallback.parent.parent == tmp_path / "tmp"

    a = modules.load_generated("kernel", f"kernel = 1  # {tmp_path}\n")
    b = modules.load_generated("kernel", f"kernel = 2  # {tmp_path}\n")
    assert Path(a.__file__).parent == Path(b.__file__).parent == fallback
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and str(bad / "kernels") in lines[0] and str(fallback) in lines[0]

    # another process: the same fallback folder, said once there too
    env = dict(os.environ, WMRTRACK_CACHE_DIR=str(bad), TMPDIR=str(tmp_path / "tmp"))
    proc = subprocess.run(
        [sys.executable, "-c", "from wmrtrack.compile.modules import load_generated as g; "
         f"print(g('kernel', 'kernel = 3  # {tmp_path}').__file__)"],
        env=env, capture_output=True, text=True, check=True)
    assert Path(proc.stdout.strip()).parent == fallback
    assert len(proc.stderr.splitlines()) == 1
    assert sorted(p.name for p in fallback.glob("*.py")) == sorted(
        Path(m).name for m in (a.__file__, b.__file__, proc.stdout.strip()))


def test_two_threads_loading_one_generated_module_both_get_it_whole(monkeypatch, tmp_path):
    """A thread that asks for a generated module while another executes it
    waits for it (the live page's requests arriving while its kernel loads),
    instead of finding it half made in sys.modules."""
    import threading
    import uuid

    monkeypatch.setenv("WMRTRACK_CACHE_DIR", str(tmp_path))
    # unique per run, so that it is executed here; slow to execute, so that the threads overlap
    source = f"import time\nTOKEN = {uuid.uuid4().hex!r}\ntime.sleep(0.5)\nVALUE = 42\n"
    start = threading.Barrier(2)
    got, errors = [], []

    def load():
        start.wait()
        try:
            module = modules.load_generated("racecheck", source)
            got.append((module, module.VALUE))
        except Exception as err:  # the half-made module: no VALUE yet
            errors.append(err)

    threads = [threading.Thread(target=load) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(got) == 2
    assert got[0][0] is got[1][0] and got[0][1] == got[1][1] == 42


@pytest.mark.parametrize(("code", "raised"), [("ENOTEMPTY", False), ("ENOENT", False), ("EACCES", True)])
def test_cache_clear_leaves_what_another_process_writes_meanwhile(tmp_path, monkeypatch, code, raised):
    """A folder that gains a file (another process compiling) or loses one while
    it is removed is no error; any other failure is."""
    import errno

    folder = tmp_path / "entry"
    folder.mkdir()
    (folder / "a.nbi").write_bytes(b"12345")
    real = shutil.rmtree

    def racing_rmtree(path, onerror=None):
        real(path)
        onerror(os.rmdir, str(path), (OSError, OSError(getattr(errno, code), code), None))

    monkeypatch.setattr(cache.shutil, "rmtree", racing_rmtree)
    if raised:
        with pytest.raises(PermissionError):
            cache._remove(folder)
    else:
        assert cache._remove(folder) == (1, 5)
