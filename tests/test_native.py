"""The C engine (wmrtrack.engine.native) against numba's: the same bits for every
law pair, effect and reference kind, continuous and sampled; its fallbacks, its
cache entries and the command that shows them.

"The same bits": every non-NaN value equal bit for bit (signed zeros distinct),
NaN where the other has NaN.  Both engines run on this machine, so the
comparison holds on any CPU."""

from __future__ import annotations

import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_utils import invoke

import wmrtrack as w
from wmrtrack.compile import native
from wmrtrack.engine import codegen
from wmrtrack.engine.batch import Batch, concat
from wmrtrack.engine.channels import METRICS
from wmrtrack.engine.native import CKernel
from wmrtrack.engine.run import run_batch
from wmrtrack.errors import ScenarioError
from wmrtrack.laws.steering import STEERING_LAWS
from wmrtrack.laws.velocity import VELOCITY_LAWS
from wmrtrack.reference.specs import REFERENCES
from wmrtrack.scenario.scenario import parse_scenario

needs_cc = pytest.mark.skipif(native.find_compiler() is None, reason="no C compiler on PATH")
pytestmark = needs_cc

TRACKING_LAWS = sorted(name for name, law in STEERING_LAWS.items() if law.state is None)
"""The time-parametrized steering laws; a sampled one (``rpp``) follows a path
reference only, and has its own engine tests (tests/test_rpp_engine.py)."""

OUTPUTS = ("X", "final", "trace", "band", "metrics", "status", "fail_t", "fail_q")
EFFECTS = {
    "friction": {"coulomb_force": 0.3, "viscous_force": 0.2, "coulomb_torque": 0.1, "viscous_torque": 0.05},
    "disturbance": {"type": "sine", "force": 0.5, "torque": 0.2, "frequency": 0.7},
    "actuator": {"torque_limit": 12.0, "anti_windup": True},
    "sensor": {"noise_position": 0.01, "noise_heading": 0.005, "noise_velocity": 0.01, "seed": 4},
}
REFERENCE_TABLES = {
    "graph": {"type": "graph"},
    "line": {"type": "line", "speed": 0.8},
    "circle": {"type": "circle", "radius": 3.0},
    "figure8": {"type": "figure8"},
    "parametric": {"type": "parametric", "x": "2*cos(0.3*t)", "y": "sin(0.6*t)"},
    "waypoints": {"type": "waypoints", "points": [[0, 0], [2, 1], [4, 0], [6, 2]], "speed": 1.5},
    "path": {"type": "path", "points": [[0, 0], [2, 1], [4, 0], [6, 2], [7, 4]], "speed": 1.2},
}


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bit for bit where not NaN, NaN where the other is NaN."""
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype.kind != "f":
        return bool(np.array_equal(a, b))
    nan = np.isnan(a)
    bits_a, bits_b = a[~nan].view(np.int64), b[~nan].view(np.int64)
    return bool(np.array_equal(nan, np.isnan(b)) and np.array_equal(bits_a, bits_b))


def test_same_bits_tells_signed_zeros_and_nan_apart():
    z = np.array([0.0, 1.0])
    assert same_bits(z, z.copy()) and not same_bits(z, np.array([-0.0, 1.0]))
    assert same_bits(np.array([np.nan, 1.0]), np.array([np.nan, 1.0]))
    assert not same_bits(np.array([np.nan, 1.0]), np.array([0.0, 1.0]))
    assert not same_bits(np.array([1.0]), np.array([np.nextafter(1.0, 2.0)]))


def _scenarios(effects: bool, sampled: bool, reference: dict | None = None) -> list:
    """Every steering law with every velocity law (their defaults), from a few
    initial states, one robot heading at cos(theta) = 0 (Eq 7 is singular there)
    and one with a plant far lighter than the controller's model."""
    sim = {"t_final": 3.0, "record_every": 7}
    if sampled:
        sim["control_period"] = 0.005
    base = {"simulation": sim, **(EFFECTS if effects else {})}
    if reference is not None:
        base["reference"] = reference
    out = []
    for k, s in enumerate(TRACKING_LAWS):
        for j, v in enumerate(sorted(VELOCITY_LAWS)):
            initial = {"x": 3.0 - 0.4 * j, "y": 2.0 - 0.3 * k, "theta": 0.2 * (k - j), "v": 0.1 * j}
            out.append(parse_scenario({**base, "steering": {"type": s}, "velocity": {"type": v},
                                       "initial": initial}))
    singular = {"initial": {"theta": float(np.pi / 2)}, "velocity": {"type": "ismc", "k1": 2.0, "k2": 3.0}}
    if effects:
        singular["sensor"] = {"seed": 0}  # measured as it is: singular at t = 0
    out.append(parse_scenario({**base, **singular}))
    out.append(parse_scenario({**base, "plant": {"mass_scale": 1e-4, "inertia_scale": 1e-4}}))
    return out


def _both(batch: Batch, monkeypatch) -> tuple:
    monkeypatch.setenv("WMRTRACK_ENGINE", "c")
    kernel = batch.kernel()
    assert isinstance(kernel, CKernel), type(kernel)
    opts = {"traced": tuple(range(len(batch))), "band_every": 50}
    return run_batch(batch, kernel=kernel, **opts), run_batch(batch, kernel=kernel.numba_kernel, **opts)


def _assert_same(c, nb):
    for name in OUTPUTS:
        assert same_bits(getattr(c, name), getattr(nb, name)), name


@pytest.mark.parametrize("effects", [False, True], ids=["ideal", "effects"])
@pytest.mark.parametrize("sampled", [False, True], ids=["continuous", "sampled"])
def test_every_law_pair_and_effect_gives_numbas_bits(effects, sampled, monkeypatch):
    batch = concat([Batch.from_scenario(sc) for sc in _scenarios(effects, sampled)])
    # one kernel dispatching every law's kernel function
    assert set(batch.components["steering"]) == {STEERING_LAWS[name].kernel for name in TRACKING_LAWS}
    assert set(batch.components["velocity"]) == {law.kernel for law in VELOCITY_LAWS.values()}
    c, nb = _both(batch, monkeypatch)
    _assert_same(c, nb)
    assert (c.status == 0).sum() >= len(TRACKING_LAWS) * len(VELOCITY_LAWS) - 2
    assert (c.status != 0).any()  # a robot that stopped: its NaN rows and failure time agree too
    assert (c.metrics[:, METRICS.index("t_goal")] == -1.0).all()  # no sampled law, no goal
    assert np.isfinite(c.metrics).all() and np.ptp(c.final[:, 24]) > 0  # real, differing torques


@pytest.mark.parametrize("kind", sorted(REFERENCE_TABLES))
def test_every_reference_kind_gives_numbas_bits(kind, monkeypatch):
    assert set(REFERENCE_TABLES) == set(REFERENCES)  # every registered kind is here
    batch = concat([Batch.from_scenario(sc) for sc in _scenarios(False, False, REFERENCE_TABLES[kind])])
    c, nb = _both(batch, monkeypatch)
    _assert_same(c, nb)


@pytest.mark.parametrize("kind", sorted(REFERENCE_TABLES))
def test_every_reference_grid_gives_numbas_bits(kind, monkeypatch):
    """The reference on the stage grid, and its cos and sin columns (Eq 5), by the C
    engine and by numba."""
    from wmrtrack.engine.run import stage_table
    from wmrtrack.reference.compiled import table_of

    reference = parse_scenario({"reference": REFERENCE_TABLES[kind]}).reference.build()
    times = np.linspace(0.0, 40.0, 4001)
    tables = {}
    for engine in ("c", "numba"):
        monkeypatch.setenv("WMRTRACK_ENGINE", engine)
        table = table_of(reference, times)
        tables[engine] = (table, stage_table(np.ascontiguousarray(table[:, :7])))
    assert np.isfinite(tables["c"][0]).all() and np.ptp(tables["c"][0][:, :2], axis=0).max() > 0.1  # a path
    for c, nb in zip(tables["c"], tables["numba"]):
        assert same_bits(c, nb)


@pytest.mark.parametrize("steering,velocity", [("kanayama", "ismc"), ("fierro_lewis", "super_twisting"),
                                                ("ailon", "pi"), ("kanayama", "ctc")])
def test_controller_steps_at_random_states_give_numbas_bits(steering, velocity, monkeypatch):
    """``Controller.step`` far from any closed loop: states drawn at random, so that
    every branch of the laws runs (gcc's ``-march=native`` gave other bits here,
    for 42 of 3,000 such states of Kanayama + ISMC, and nowhere along a loop)."""
    sc = parse_scenario({"steering": {"type": steering}, "velocity": {"type": velocity},
                         "simulation": {"t_final": 3.0}})
    monkeypatch.setenv("WMRTRACK_ENGINE", "c")
    c = w.Controller.from_scenario(sc)
    monkeypatch.setenv("WMRTRACK_ENGINE", "numba")
    nb = w.Controller.from_scenario(sc)
    assert (c.engine, nb.engine) == ("c", "numba")
    rng = np.random.default_rng(1)
    got, want = [], []
    for k in range(3000):
        state = (3.0 + rng.normal(), 2.0 + rng.normal(), rng.normal(), rng.normal(), rng.normal())
        got.append(c.step(k * 1e-3, *state) + (c.z,))
        want.append(nb.step(k * 1e-3, *state) + (nb.z,))
    assert len({g[0] for g in got}) > 1000  # torques that differ from state to state
    assert same_bits(np.array([g[:2] for g in got]), np.array([g[:2] for g in want]))
    assert same_bits(np.array([g[2] for g in got]), np.array([g[2] for g in want]))


def test_simulate_and_the_golden_paper_case_run_on_c_by_default(monkeypatch):
    monkeypatch.delenv("WMRTRACK_ENGINE", raising=False)
    sc = w.load_scenario(Path(__file__).parents[1] / "scenarios" / "paper_uncertain.toml")
    assert isinstance(Batch.from_scenario(sc).kernel(), CKernel)
    monkeypatch.setenv("WMRTRACK_ENGINE", "numba")
    assert not isinstance(Batch.from_scenario(sc).kernel(), CKernel)


def test_an_unknown_engine_is_one_clear_line(monkeypatch, tmp_path):
    monkeypatch.setenv("WMRTRACK_ENGINE", "fortran")
    with pytest.raises(ScenarioError, match="WMRTRACK_ENGINE='fortran': expected one of auto, c, numba"):
        native.engine_choice()
    path = tmp_path / "s.toml"
    path.write_text("[simulation]\nt_final = 0.01\n")
    out = invoke("run", path, "--out", tmp_path / "out", "--no-figures")
    assert out.code == 2 and "WMRTRACK_ENGINE='fortran'" in out.err and "Traceback" not in out.err


@pytest.fixture
def fresh_kernels(monkeypatch):
    """No kernel remembered in this process, and the compiler looked up again."""
    monkeypatch.setattr(codegen, "_KERNELS", {})
    monkeypatch.setattr(native, "_FUNCTIONS", {})
    native._find.cache_clear()
    yield
    native._find.cache_clear()


def test_without_a_compiler_numba_runs_after_one_notice(fresh_kernels, monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("PATH", str(tmp_path))  # no cc, gcc or clang
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(native, "_NOTICES", set())
    assert native.find_compiler() is None
    sc = parse_scenario({"simulation": {"t_final": 0.01}})
    kernel = Batch.from_scenario(sc).kernel()
    assert not isinstance(kernel, CKernel) and hasattr(kernel, "py_func")
    Batch.from_scenario(sc.replace(velocity=w.CTC())).kernel()
    err = capsys.readouterr().err
    assert err.count("wmrtrack: notice:") == 1  # once per process, not per kernel
    assert "no C compiler found" in err and "wmrtrack[cc]" in err and "the numba engine is used" in err
    monkeypatch.setenv("WMRTRACK_ENGINE", "c")
    with pytest.raises(ScenarioError, match="WMRTRACK_ENGINE=c: no C compiler found"):
        Batch.from_scenario(sc).kernel()


def test_cc_names_the_compiler(fresh_kernels, monkeypatch, tmp_path):
    monkeypatch.setenv("CC", f"{tmp_path / 'nowhere-cc'} -q")
    assert native.find_compiler() is None  # $CC is taken as given, not replaced by another
    gcc = shutil.which("gcc")
    if gcc:
        monkeypatch.setenv("CC", gcc)
        found = native.find_compiler()
        assert found is not None and found.command == (gcc,) and "gcc" in found.identity.lower()


def test_a_law_outside_the_subset_runs_on_numba_naming_the_construct(fresh_kernels, monkeypatch, capsys):
    from components import libm_steering

    monkeypatch.setattr(native, "_NOTICES", set())
    kernel = codegen.kernel_for(libm_steering, VELOCITY_LAWS["ismc"].kernel)
    assert not isinstance(kernel, CKernel)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    line = err[0]
    assert "math.sin" in line and "components.py:" in line and "libm_steering" in line, line
    assert line.endswith("the numba engine is used")


def test_the_kernel_checks_its_arguments_and_pickles(monkeypatch):
    monkeypatch.setenv("WMRTRACK_ENGINE", "c")
    kernel = Batch.from_scenario(parse_scenario({"simulation": {"t_final": 0.01}})).kernel()
    assert isinstance(kernel, CKernel)
    with pytest.raises(TypeError, match="kernel takes 27 arguments"):
        kernel(1.0)
    args = [np.zeros((3, 9)), 0.001, 2, 0] + [np.zeros((1, 7))] * 6  # the grid .. the five tables
    args += [np.zeros((1, 0)), np.zeros(0), np.zeros((1, 4), dtype=np.int64)]  # no path, no sampled law
    args += [np.zeros(1), np.zeros(1)]  # the scratch, then a float trace_slot
    with pytest.raises(TypeError, match="kernel argument 14: a C-contiguous 1-d int64 array"):
        kernel(*args, *([0] * 12))  # the rest
    again = pickle.loads(pickle.dumps(kernel))
    assert isinstance(again, CKernel) and again.library == kernel.library


DAMAGE = """
import json, sys
import numpy as np
import wmrtrack as w
from wmrtrack.engine.batch import Batch
from wmrtrack.engine.run import run_batch
sc = w.parse_scenario({"simulation": {"t_final": 0.5}})
k = Batch.from_scenario(sc).kernel()
out = run_batch(Batch.from_scenario(sc), kernel=k)
print(json.dumps({"kind": type(k).__name__, "library": str(getattr(k, "library", "")),
                  "x": out.X[0].tolist()}))
"""


def test_a_damaged_or_foreign_library_is_built_again_with_one_warning(tmp_path):
    """A truncated shared library, and one built for another architecture, in the
    cache: the next process warns once, builds it again and gets the same numbers."""
    env = {**os.environ, "WMRTRACK_CACHE_DIR": str(tmp_path / "wmrtrack"),
           "NUMBA_CACHE_DIR": str(tmp_path / "nb")}

    def run():
        r = subprocess.run([sys.executable, "-c", DAMAGE], env=env, capture_output=True, text=True,
                           timeout=600, check=False)
        assert r.returncode == 0, r.stderr[-3000:]
        import json

        return json.loads(r.stdout.strip().splitlines()[-1]), r.stderr

    first, err = run()
    assert first["kind"] == "CKernel" and "warning" not in err
    lib = Path(first["library"])
    lib.write_bytes(lib.read_bytes()[:100])  # a process killed while it wrote, or a disk gone bad
    again, err = run()
    assert again == first
    assert err.count("warning") == 1 and f"the C library {lib} is damaged; building it again" in err
    cross = shutil.which("aarch64-linux-gnu-gcc")
    if cross:  # a library of another architecture in its place
        c_file = tmp_path / "foreign.c"
        c_file.write_text("void wmrtrack_kernel(void) {}\n")
        subprocess.run([cross, "-shared", "-fPIC", "-o", lib, c_file], check=True)
        third, err = run()
        assert third == first and err.count("warning") == 1 and "is damaged" in err


def test_cache_info_names_each_kernels_engine_and_compiler(fresh_kernels, tmp_path, monkeypatch):
    monkeypatch.setenv("WMRTRACK_CACHE_DIR", str(tmp_path))
    kernel = Batch.from_scenario(parse_scenario({"simulation": {"t_final": 0.01}})).kernel()
    assert isinstance(kernel, CKernel)
    out = invoke("cache", "info")
    assert out.code == 0, out.err
    module = kernel.py_func.__module__.removeprefix("wmrtrack_") + ".py"
    line = next(x for x in out.out.splitlines() if x.strip().startswith(module))
    identity = native.find_compiler().identity  # type: ignore[union-attr]
    assert f"c: {identity}" in line and "-ffp-contract=off" in line
