"""The cold paths stay cold: what `wmrtrack check` and the package's modules
import, the disk cache of a path's derivative code (a hit needs no sympy; a
changed path misses; a file that is not as written is ignored and
rewritten), and the lazily compiled functions of :mod:`wmrtrack.jit`.
Structural checks only, no timings (benchmarks/bench_cold_start.py times them)."""

import json
from pathlib import Path

import numpy as np
import pytest

from wmrtrack.compile.native import find_compiler
from wmrtrack.jit import LazyKernel, njit
from wmrtrack.reference import derivatives
from wmrtrack.reference.curves import GraphReference

ROOT = Path(__file__).resolve().parents[1]

_MODULES = """
import json, sys
import wmrtrack
from wmrtrack.jit import LazyKernel
def compiled():
    out = []
    for name, mod in list(sys.modules.items()):
        if name.startswith("wmrtrack"):
            out += [f"{name}.{k}" for k, v in vars(mod).items()
                    if isinstance(v, LazyKernel) and v.compiled]
    return sorted(set(out))
def report(**extra):
    print(json.dumps({"sympy": "sympy" in sys.modules, "numba": "numba" in sys.modules,
                      # numba's lowering registries: loaded when a first function compiles or loads
                      "numba_target": "numba.np.arraymath" in sys.modules,
                      "compiled": compiled(), **extra}))
"""


def _check_code(path):
    return _MODULES + f"""
from wmrtrack.cli import main
try:
    main(["check", {str(path)!r}])
except SystemExit as exit:
    code = exit.code
else:
    code = 0
report(code=code)
"""


def test_check_compiles_nothing_and_needs_no_sympy_for_a_known_path(tmp_path, run_python):
    text = (ROOT / "scenarios" / "paper_nominal.toml").read_text()
    paper = run_python(_check_code(ROOT / "scenarios" / "paper_nominal.toml"), tmp_path)
    assert derivatives.PAPER_PATH in text and paper["code"] == 0
    assert not paper["sympy"]  # the paper's path ships with the package
    assert not paper["numba"]  # nothing it runs needs numba
    other = tmp_path / "other.toml"
    other.write_text(text.replace(derivatives.PAPER_PATH, "sin(0.4*x) + 0.5*x + 1"))
    first = run_python(_check_code(other), tmp_path)
    again = run_python(_check_code(other), tmp_path)
    for out in (paper, first, again):
        assert out["code"] == 0
        assert not out["numba_target"] and out["compiled"] == []  # nothing compiled or loaded
    assert first["sympy"]  # a path not seen before is parsed once
    assert not again["sympy"]  # then known from the disk cache


def _commands_code(*args):
    return _MODULES + f"""
import io
from contextlib import redirect_stdout
from wmrtrack.cli import COMMANDS, main
before = sorted(set(COMMANDS.values()) & set(sys.modules))
shown = io.StringIO()
with redirect_stdout(shown):
    try:
        main({list(args)!r})
    except SystemExit:
        pass
report(before=before, loaded=sorted(set(COMMANDS.values()) & set(sys.modules)),
       modules=sorted(set(COMMANDS.values())), names=sorted(COMMANDS), shown=shown.getvalue(),
       matplotlib="matplotlib" in sys.modules)
"""


def test_help_lists_every_command_without_numba_sympy_or_matplotlib(tmp_path, run_python):
    out = run_python(_commands_code("--help"), tmp_path)
    assert out["before"] == []  # importing the command line imports no command
    assert out["loaded"] == out["modules"]  # listing them imports each one's module
    listed = {line.split()[0] for line in out["shown"].split("Commands:")[1].splitlines() if line.strip()}
    assert listed == set(out["names"])
    assert not out["numba"] and not out["sympy"] and not out["matplotlib"] and out["compiled"] == []


def test_check_imports_only_its_own_command_module(tmp_path, run_python):
    path = ROOT / "scenarios" / "paper_nominal.toml"
    out = run_python(_commands_code("check", str(path)), tmp_path)
    assert out["shown"] == f"{path}: ok\n"
    assert out["loaded"] == ["wmrtrack.commands"] and not out["numba"] and not out["matplotlib"]


def test_the_shipped_paper_path_is_what_sympy_writes(cache_folder):
    import sympy as sp

    from wmrtrack.reference.expressions import parse_path

    key = ("derivatives", "graph", derivatives.PAPER_PATH, 1.0, 0.0)
    assert set(derivatives.SHIPPED) == {key, ("path", "x", derivatives.PAPER_PATH)}
    t = sp.Symbol("t", real=True)
    xt = sp.Float(0.0) + sp.Float(1.0) * t
    y = parse_path(derivatives.PAPER_PATH, "x").subs(sp.Symbol("x", real=True), xt)
    assert derivatives._generate((xt, y))[1] == derivatives.SHIPPED[key]
    assert derivatives.screen(derivatives.SHIPPED[key])


def test_check_of_a_singular_initial_pose_still_says_so_without_compiling(tmp_path, run_python):
    text = (ROOT / "scenarios" / "paper_nominal.toml").read_text()
    assert "\ntheta = 0.0\n" in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("\ntheta = 0.0\n", "\ntheta = 1.5707963267948966\n"))
    out = run_python(_check_code(bad), tmp_path)
    assert out["code"] == 2  # Eq 7 is singular at cos(theta) = 0
    assert not out["numba_target"] and out["compiled"] == []


def test_laws_models_references_and_scenarios_import_without_numba_or_sympy(tmp_path, run_python):
    out = run_python(_MODULES + """
import wmrtrack.laws, wmrtrack.laws.switching
import wmrtrack.model.plants, wmrtrack.model.actuators, wmrtrack.model.sensors, wmrtrack.model.random
import wmrtrack.model.angles, wmrtrack.model.kinematics
import wmrtrack.reference, wmrtrack.scenario, wmrtrack.engine.rows, wmrtrack.studies.paper
report()
""", tmp_path)
    assert not out["numba"] and not out["sympy"]


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler on PATH")
def test_runs_on_the_c_engine_never_import_numba(tmp_path, run_python):
    # the paper's expression path, its case with every effect and a waypoint
    # path, on empty caches: compiled as C, numba not imported
    out = run_python(_MODULES + """
import os
os.environ["WMRTRACK_ENGINE"] = "c"
import numpy as np
from wmrtrack.scenario.scenario import parse_scenario
from wmrtrack.studies import paper
from wmrtrack.engine.batch import Batch
nominal = paper.cases()["nominal"]
d = nominal.to_dict()
d["simulation"]["t_final"] = 2.0
d["friction"] = {"coulomb_force": 0.5, "viscous_force": 0.2}
d["actuator"] = {"torque_limit": 10.0, "anti_windup": True}
d["sensor"] = {"noise_position": 0.01, "noise_heading": 0.005, "seed": 2}
effects = parse_scenario(d)
d = nominal.to_dict()
d["simulation"]["t_final"] = 2.0
d["reference"] = {"type": "waypoints", "points": [[0.0, 1.0], [2.0, 1.0], [3.0, 2.5]], "speed": 1.0}
waypoints = parse_scenario(d)
status = [str(wmrtrack.simulate(sc).status) for sc in (nominal, effects, waypoints)]
kernel = type(Batch.from_scenario(nominal).kernel()).__name__
report(status=status, kernel=kernel)
""", tmp_path)
    assert out["status"] == ["ok"] * 3 and out["kernel"] == "CKernel"
    assert not out["numba"] and out["compiled"] == []


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler on PATH")
def test_the_plugin_law_of_the_docs_runs_on_c_without_numba(tmp_path, run_python):
    import re

    text = (ROOT / "docs" / "plugins.md").read_text()
    (tmp_path / "mylaw.py").write_text(re.findall(r"```python\n(.*?)```", text, re.S)[0])
    (tmp_path / "mine.toml").write_text(re.findall(r"```toml\n(.*?)```", text, re.S)[0])
    out = run_python(_MODULES + f"""
import os
os.environ["WMRTRACK_ENGINE"] = "c"
os.chdir({str(tmp_path)!r})
from wmrtrack.cli import main
try:
    main(["run", "mine.toml", "--plugin", "mylaw.py", "--out", "out", "--no-figures", "--quiet"])
except SystemExit as exit:
    code = exit.code
else:
    code = 0
from wmrtrack.laws import VELOCITY_LAWS
report(code=code, law=type(VELOCITY_LAWS["mylaw"].kernel).__name__)
""", tmp_path / "cache")
    assert out["code"] == 0 and out["law"] == "LazyKernel"
    assert not out["numba"] and out["compiled"] == []
    assert (tmp_path / "out").is_dir()


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler on PATH")
def test_a_controller_on_the_c_engine_never_imports_numba(tmp_path, run_python):
    # Controller.step and Controller.record on C, on a path (RPP) and on the
    # paper's expression path, on empty caches; then numba's engine, the same bits
    code = _MODULES + """
import os, sys
os.environ["WMRTRACK_ENGINE"] = sys.argv[1] if len(sys.argv) > 1 else "c"
import numpy as np
from wmrtrack import Controller
from wmrtrack.scenario.scenario import parse_scenario
from wmrtrack.studies import paper
rpp = parse_scenario({"reference": {"type": "path", "points": [[0.0, 0.0], [2.0, 0.5], [4.0, 0.0]]},
                      "steering": {"type": "rpp"}, "velocity": {"type": "ismc"}})
steps, engines = [], []
for sc in (paper.cases()["uncertain"], rpp):
    ctl = Controller.from_scenario(sc)
    engines.append(ctl.engine)
    rows = np.zeros((2, 40))
    for k in range(40):
        steps.append([float(u) for u in ctl.step(0.01 * k, 0.1, 0.05 * k, 0.1, 0.2, 0.0)])
    ctl.record(rows, 1, 0.405, 0.1, 0.3, 0.1, 0.2, 0.0)
    steps.append(rows[1].tolist())
report(engines=engines, steps=repr(steps))
"""
    c = run_python(code, tmp_path)
    assert c["engines"] == ["c", "c"] and not c["numba"] and c["compiled"] == []
    nb = run_python(code.replace('else "c"', 'else "numba"'), tmp_path)
    assert nb["engines"] == ["numba", "numba"] and nb["numba"]
    assert nb["steps"] == c["steps"]  # every torque and row, as repr


_GRAPH = """
import json, sys
import numpy as np
from wmrtrack.reference.curves import GraphReference
ref = GraphReference(sys.argv[1] if len(sys.argv) > 1 else {g!r}, speed=1.5, x0=0.25)
table = ref.evaluate(np.linspace(0.0, 7.0, 57))
print(json.dumps({{"sympy": "sympy" in sys.modules, "table": table.tolist()}}))
"""


def test_a_known_path_needs_no_sympy_and_gives_the_same_numbers(tmp_path, run_python):
    code = _GRAPH.format(g="sin(0.3*x) + 0.2*x**2")
    first = run_python(code, tmp_path)
    again = run_python(code, tmp_path)
    assert first["sympy"] and not again["sympy"]
    assert again["table"] == first["table"]  # bit for bit (JSON floats are repr)


def test_a_changed_path_misses_the_cache_and_is_exact(tmp_path, run_python):
    run_python(_GRAPH.format(g="sin(0.3*x) + 0.2*x**2"), tmp_path)
    other = run_python(_GRAPH.format(g="sin(0.3*x) + 0.3*x**2"), tmp_path)
    assert other["sympy"]  # not taken from the first path's file
    t = np.linspace(0.0, 7.0, 57)
    x = 0.25 + 1.5 * t
    dy = (0.3 * np.cos(0.3 * x) + 0.6 * x) * 1.5  # y' = g'(x) x'
    table = np.array(other["table"])
    assert np.allclose(table[:, 1], np.sin(0.3 * x) + 0.3 * x ** 2, rtol=1e-14, atol=1e-14)
    assert np.allclose(table[:, 3], np.hypot(1.5, dy), rtol=1e-14)  # v_d, Eq 5


@pytest.fixture
def cache_folder(tmp_path, monkeypatch):
    """A fresh kernel cache folder for this process, the in-process memo emptied."""
    monkeypatch.setenv("WMRTRACK_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(derivatives, "_MEMO", {})
    return tmp_path / "cache" / "kernels"


def _path_files(folder):
    return sorted(folder.glob("path_*.json"))


def _derivative_file(folder):
    files = [f for f in _path_files(folder) if json.loads(f.read_text())["key"][0] == "derivatives"]
    assert len(files) == 1
    return files[0]


def _exact(table, t):
    x = 2.0 * t
    assert np.allclose(table[:, 1], np.cos(x) + x, rtol=1e-15, atol=1e-15)
    assert np.allclose(table[:, 3], np.hypot(2.0, 2.0 * (1.0 - np.sin(x))), rtol=1e-14)


@pytest.mark.parametrize("damage", ["truncated", "other_numbers", "foreign_code", "wrong_key", "not_json"])
def test_a_damaged_cache_file_is_ignored_and_rewritten(cache_folder, monkeypatch, damage):
    t = np.linspace(0.0, 3.0, 31)
    GraphReference("cos(x) + x", speed=2.0).evaluate(t)
    path = _derivative_file(cache_folder)
    good = path.read_text()
    data = json.loads(good)
    if damage == "truncated":
        path.write_text(good[: len(good) // 2])
    elif damage == "other_numbers":  # the digest no longer matches
        data["value"] = data["value"].replace("2.0", "2.5")
        path.write_text(json.dumps(data))
    elif damage == "foreign_code":  # consistent digest, but code that is not a path's
        data["value"] = "def _lambdifygenerated(t):\n    return __import__('os').getcwd()\n"
        data["digest"] = derivatives._content_digest(tuple(data["key"]), data["value"])
        path.write_text(json.dumps(data))
    elif damage == "wrong_key":
        data["key"][2] = "sin(x)"
        data["digest"] = derivatives._content_digest(tuple(data["key"]), data["value"])
        path.write_text(json.dumps(data))
    else:
        path.write_text("\x00not json")
    monkeypatch.setattr(derivatives, "_MEMO", {})
    _exact(GraphReference("cos(x) + x", speed=2.0).evaluate(t), t)
    assert path.read_text() == good  # written again, whole


def test_a_cache_hit_runs_the_stored_code(cache_folder, monkeypatch):
    """The file is what a second process evaluates: a hit must come from it
    (a valid file with other, consistent contents is used as it stands)."""
    t = np.linspace(0.0, 3.0, 31)
    GraphReference("cos(x) + x", speed=2.0).evaluate(t)
    path = _derivative_file(cache_folder)
    data = json.loads(path.read_text())
    source = ("def _lambdifygenerated(t):\n    return [0.0*t + 5.0, 2.0 + 0.0*t, 0, 0, "
              "0.0*t + 1.0, 0.0*t + 2.0, 0, 0]\n")
    data["value"] = source
    data["digest"] = derivatives._content_digest(tuple(data["key"]), source)
    path.write_text(json.dumps(data))
    monkeypatch.setattr(derivatives, "_MEMO", {})
    table = GraphReference("cos(x) + x", speed=2.0).evaluate(t)
    assert np.all(table[:, 0] == 5.0) and np.all(table[:, 1] == 1.0)


@pytest.mark.parametrize("source", [
    "def _lambdifygenerated(t):\n    return [t.__class__]\n",
    "def _lambdifygenerated(t):\n    import os\n    return [t]\n",
    "def _lambdifygenerated(t):\n    return [open('x')]\n",
    "def _lambdifygenerated(t):\n    return [numpy.sin(t)]\n",
    "def _lambdifygenerated(t, u=1):\n    return [t]\n",
    "def other(t):\n    return [t]\n",
    "def _lambdifygenerated(t):\n    return [sin(t)]\nprint(1)\n",
    "def _lambdifygenerated(t):\n    return [(lambda: 1)()]\n",
    "def _lambdifygenerated(t):\n    return ['a']\n",
    "def _lambdifygenerated(t):\n    return [y]\n",
])
def test_screen_refuses_anything_but_arithmetic_of_t(source):
    assert not derivatives.screen(source)


def test_screen_passes_what_sympy_writes_for_the_allowed_functions(cache_folder):
    import sympy as sp

    t = sp.Symbol("t", real=True)
    for e in (sp.sin(t) * sp.exp(-t) + sp.atan(t), sp.sqrt(1 + t ** 2) + sp.log(2 + t) + sp.pi * t,
              sp.tanh(t) + sp.cosh(t) / 3 + sp.E ** (t / 4), sp.asin(t / 9) + sp.acos(t / 9) + sp.tan(t / 7)):
        _, source = derivatives._generate((t, e))
        assert derivatives.screen(source), source


def test_lazy_kernel_compiles_on_first_use_and_numba_sees_a_dispatcher():
    import numba

    def _twice(a):
        return 2.0 * a

    twice = njit(cache=False, inline="always")(_twice)
    lazy_only = njit(cache=False)(lambda a: a - 1.0)
    assert isinstance(twice, LazyKernel) and not twice.compiled and not lazy_only.compiled
    assert twice.py_func is _twice and twice.py_func(3.0) == 6.0 and not twice.compiled

    @numba.njit(cache=False)
    def outer(a):  # calls both: one inlined, one called
        return twice(a) + lazy_only(a)

    assert outer(3.0) == 8.0
    assert twice.compiled and lazy_only.compiled
    assert twice.targetoptions["inline"] == "always"
    assert lazy_only(1.5) == 0.5  # from Python: the compiled function


def test_lazy_kernel_of_a_module_name_imports_it_only_when_needed(tmp_path, monkeypatch):
    import sys

    (tmp_path / "far_module.py").write_text("def half(a):\n    return 0.5 * a\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    lazy = njit(cache=False, inline="always")("far_module:half")
    assert lazy.__name__ == "half" and "far_module" not in sys.modules
    assert lazy.py_func(3.0) == 1.5 and "far_module" in sys.modules and not lazy.compiled
    assert lazy(5.0) == 2.5 and lazy.compiled
    with pytest.raises(TypeError):
        njit(cache=False)(42)


def test_the_paper_cases_together_equal_each_run_alone(paper_runs):
    """`wmrtrack reproduce` runs its five cases as one batch with one dispatching
    kernel; every number equals the case's own run."""
    from wmrtrack.engine.channels import CHANNELS
    from wmrtrack.studies import paper
    from wmrtrack.studies.single import simulate_together

    together = simulate_together(paper.cases())
    assert list(together) == list(paper_runs)
    for name, one in paper_runs.items():
        both = together[name]
        assert both.status == one.status and both.final == one.final and both.gains == one.gains
        assert both.metrics == one.metrics
        for channel in CHANNELS:
            assert np.array_equal(both[channel], one[channel]), (name, channel)
    assert not np.array_equal(together["uncertain"]["u1"], together["ctc"]["u1"])


def test_a_refused_path_is_never_remembered_and_cache_clear_removes_the_files(cache_folder):
    from pydantic import ValidationError

    from wmrtrack.compile import cache
    from wmrtrack.reference.specs import GraphSpec

    for _ in range(2):  # refused the second time too: nothing of it was kept
        with pytest.raises(ValidationError, match="not smooth"):
            GraphSpec(g="abs(x) + sin(x)")
    assert _path_files(cache_folder) == []
    GraphSpec(g="sin(x) + 0.1*x").build().evaluate(np.zeros(3))
    kinds = sorted(json.loads(f.read_text())["key"][0] for f in _path_files(cache_folder))
    assert kinds == ["derivatives", "path"]
    cache.clear()
    assert _path_files(cache_folder) == []
