"""Controller.step on the C engine (wmrtrack.runtime.cstep) against numba's two
calls: the same bits along closed loops, every Controller on a context of its
own, and the fallbacks (WMRTRACK_ENGINE=numba, no compiler, a component
outside the translator's subset, a reference evaluated from Python).

"The same bits" as in tests/test_native.py: every float equal bit for bit."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import threading

import numpy as np
import pytest
from numba.core.errors import TypingError

import wmrtrack as w
from wmrtrack.compile import native
from wmrtrack.engine.batch import Batch
from wmrtrack.engine.channels import CHANNELS
from wmrtrack.errors import ScenarioError
from wmrtrack.laws.velocity import VELOCITY_LAWS
from wmrtrack.reference.specs import REFERENCES
from wmrtrack.runtime import cstep
from wmrtrack.runtime.compiled import module_for
from wmrtrack.scenario.scenario import load_scenario, parse_scenario

needs_cc = pytest.mark.skipif(native.find_compiler() is None, reason="no C compiler on PATH")
pytestmark = needs_cc

SCENARIOS = {"ismc": "scenarios/paper_nominal.toml", "ctc": "scenarios/paper_ctc.toml"}
WAYPOINTS = {"type": "waypoints", "closed": True, "points": [[3, 2], [7, 3], [6, 7], [2, 6]], "speed": 0.8}


def _scenario(law: str, reference: str, m: int = 5, t_final: float = 12.0):
    sc = load_scenario(SCENARIOS[law])
    d = sc.to_dict()
    d["simulation"] = {**d["simulation"], "control_period": m * sc.simulation.dt, "t_final": t_final}
    if reference == "waypoints":
        d["reference"] = WAYPOINTS
    return parse_scenario(d)


def _robot(comps, base: w.Controller) -> w.CompiledRobot:
    """``base``'s compiled robot on other components."""
    r = base.robot
    return w.CompiledRobot(comps, r.tables, r.reference, r.dt, r.period, r.scenario, "controller")


def _controller(sc, engine: str, monkeypatch, reference=None) -> w.Controller:
    monkeypatch.setenv("WMRTRACK_ENGINE", engine)
    ctl = w.Controller.from_scenario(sc, reference=reference)
    monkeypatch.delenv("WMRTRACK_ENGINE")
    return ctl


def _state(ctl: w.Controller) -> bytes:
    """Everything a step writes: outputs, integrals, held outputs, the reference."""
    return ctl._out.tobytes() + ctl._Z.tobytes() + ctl._H.tobytes() + ctl._ref.tobytes()


def _closed_loop(ctl: w.Controller, x0, steps: int, m: int):
    """The controller driving the ideal plant (its module's ``plant_rates``,
    explicit Euler over dt, the torques held for m steps); per control instant
    the inputs, the torques and all the step wrote."""
    X = np.array([*x0, 0.0, 0.0])
    dX = np.zeros(7)
    plant = ctl._tables[2]
    rows = []
    for k in range(steps):
        t = k * m * ctl.dt
        inputs = (t, *X[:5].tolist())
        tau = ctl.step(*inputs)
        rows.append((inputs, tau, _state(ctl)))
        for j in range(m):
            ctl._module.plant_rates(t + j * ctl.dt, X, tau[0], tau[1], plant, dX)
            X[:5] = X[:5] + ctl.dt * dX[:5]
    return rows


@pytest.mark.parametrize("reference", ["expression", "waypoints"])
@pytest.mark.parametrize("law", sorted(SCENARIOS))
def test_c_and_numba_steps_give_the_same_bits_along_a_closed_loop(law, reference, monkeypatch):
    sc = _scenario(law, reference)
    c, nb = _controller(sc, "c", monkeypatch), _controller(sc, "numba", monkeypatch)
    assert (c.engine, nb.engine) == ("c", "numba")
    x0 = sc.initial.state()
    got, want = _closed_loop(c, x0, 1200, 5), _closed_loop(nb, x0, 1200, 5)
    for k, (a, b) in enumerate(zip(got, want)):
        assert a[0] == b[0], f"instant {k}: the loops parted"  # the states: exactly the same
        assert np.array(a[1]).tobytes() == np.array(b[1]).tobytes(), k
        assert a[2] == b[2], k
    # what was compared moves: torques, integrals (ISMC) and the reference
    taus = np.array([r[1] for r in got])
    assert np.ptp(taus[:, 0]) > 1.0 and np.ptp(taus[:, 1]) > 1.0
    refs = np.array([np.frombuffer(r[2], dtype=np.float64)[-9:] for r in got])
    assert np.ptp(refs[:, 0]) > 1.0 and np.ptp(refs[:, 2]) > 0.3
    if law == "ismc":
        assert np.ptp([np.frombuffer(r[2], dtype=np.float64)[14] for r in got]) > 0.0


@pytest.mark.parametrize("reference", ["expression", "waypoints"])
@pytest.mark.parametrize("law", sorted(SCENARIOS))
def test_the_c_step_gives_the_engines_torques_in_sampled_data_mode(law, reference, monkeypatch):
    sc = _scenario(law, reference, t_final=6.0)
    monkeypatch.setenv("WMRTRACK_ENGINE", "c")
    d = w.simulate(sc).data
    ctl = _controller(sc, "c", monkeypatch)
    assert ctl.engine == "c"
    for k in range(0, len(d["t"]), 5):
        tl, tr = ctl.step(d["t"][k], d["x"][k], d["y"][k], d["theta"][k], d["v"][k], d["omega"][k])
        assert (tl, tr) == (d["tau_l"][k], d["tau_r"][k]), k
        assert ctl.z == (d["z1"][k], d["z2"][k]), k


def test_two_controllers_interleaved_stay_independent(monkeypatch):
    """Each Controller steps on its own context: two of one combination (same
    library) and one of another, stepped in turn, give what each gives alone."""
    a_sc, b_sc = _scenario("ismc", "expression"), _scenario("ctc", "waypoints")
    inputs_a = [(0.005 * k, 3.0 + 0.01 * k, 2.0 - 0.002 * k, 0.05, 0.3, -0.5) for k in range(300)]
    inputs_b = [(0.005 * k, 2.5, 1.5 + 0.01 * k, 0.4, 0.2, 0.1) for k in range(300)]

    def alone(sc, inputs):
        ctl = _controller(sc, "numba", monkeypatch)
        return [(ctl.step(*i), _state(ctl)) for i in inputs]

    want_a, want_b = alone(a_sc, inputs_a), alone(b_sc, inputs_b)
    a1, a2, b = (_controller(sc, "c", monkeypatch) for sc in (a_sc, a_sc, b_sc))
    assert a1._cstep is a2._cstep and a1._cstep is not b._cstep  # one library, three contexts
    for k in range(300):
        got_a1 = (a1.step(*inputs_a[k]), _state(a1))
        got_b = (b.step(*inputs_b[k]), _state(b))
        got_a2 = (a2.step(*inputs_a[k]), _state(a2))
        assert got_a1 == want_a[k] and got_a2 == want_a[k] and got_b == want_b[k], k


def test_controllers_in_threads_stay_independent(monkeypatch):
    sc = _scenario("ismc", "waypoints")
    inputs = [[(0.005 * k, 3.0 + 0.01 * k + 0.1 * j, 2.0, 0.05, 0.3, -0.5) for k in range(2000)]
              for j in range(3)]
    ref = _controller(sc, "numba", monkeypatch)
    want = []
    for rows in inputs:
        ref.reset()
        want.append([ref.step(*i) for i in rows])
    ctls = [_controller(sc, "c", monkeypatch) for _ in inputs]
    got: list = [None] * len(inputs)

    def run(j):
        got[j] = [ctls[j].step(*i) for i in inputs[j]]

    threads = [threading.Thread(target=run, args=(j,)) for j in range(len(inputs))]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert got == want and want[0] != want[1]


def test_reset_and_the_views_work_on_c(monkeypatch):
    sc = _scenario("ismc", "expression")
    c, nb = _controller(sc, "c", monkeypatch), _controller(sc, "numba", monkeypatch)
    rows = [(0.005 * k, 3.0 + 0.01 * k, 2.0, 0.05, 0.3, -0.5) for k in range(50)]
    first = [c.step(*r) for r in rows]
    c.reset()
    assert c.z == (0.0, 0.0)
    assert [c.step(*r) for r in rows] == first == [nb.step(*r) for r in rows]
    assert c.outputs == nb.outputs and c.z == nb.z and c.singular == nb.singular
    assert c.reference.tobytes() == nb.reference.tobytes()
    # record (numba's on both) reads what the C step wrote: at the last update and after it
    last = rows[-1][0]
    rec_c, rec_nb = np.zeros((2, len(CHANNELS))), np.zeros((2, len(CHANNELS)))
    for ctl, rec in ((c, rec_c), (nb, rec_nb)):
        ctl.record(rec, 0, last, 3.49, 2.0, 0.05, 0.3, -0.5)
        ctl.record(rec, 1, last + 0.0012, 3.5, 2.01, 0.05, 0.3, -0.5)
    assert rec_c.tobytes() == rec_nb.tobytes() and rec_c[0, 0] == last and np.ptp(rec_c[:, 6]) > 0.0
    # t off the dt grid, ints and numpy scalars as inputs: converted as numba converts them
    odd = (np.float64(0.2501234), 3, np.float32(2.0), 0.05, np.int64(0), -0.5)
    assert c.step(*odd) == nb.step(*odd) and _state(c) == _state(nb)
    # not a number: a TypeError (numba's TypingError), the control state untouched
    # (numba's first call has written the reference at t already)
    before = _state(c)
    with pytest.raises(TypeError, match="six numbers"):
        c.step(0.3, None, 2.0, 0.05, 0.3, -0.5)
    with pytest.raises(TypingError):
        nb.step(0.3, None, 2.0, 0.05, 0.3, -0.5)
    assert _state(c) == before and _state(c)[: -9 * 8] == _state(nb)[: -9 * 8]
    # a singular instant (cos theta = 0 for Eq 7): reported as numba reports it
    c.step(0.3, 3.0, 2.0, np.pi / 2, 0.0, 0.0)
    nb.step(0.3, 3.0, 2.0, np.pi / 2, 0.0, 0.0)
    assert c.singular and nb.singular and _state(c) == _state(nb)


def test_the_packed_and_the_six_argument_entries_agree(monkeypatch):
    sc = _scenario("ctc", "waypoints")
    a, b = _controller(sc, "c", monkeypatch), _controller(sc, "c", monkeypatch)
    for k in range(100):
        row = (0.005 * k, 3.0 + 0.01 * k, 2.0, 0.05, 0.3, -0.5)
        a.step(*row)
        b._cstep.step6(b._c_address, *row)
        assert _state(a) == _state(b)


def test_the_numba_engine_runs_todays_two_calls(monkeypatch):
    sc = _scenario("ismc", "waypoints")
    ctl = _controller(sc, "numba", monkeypatch)
    assert ctl.engine == "numba" and ctl._cstep is None and ctl._ctx is None
    d = w.simulate(sc).data
    for k in range(0, 2000, 5):
        tl, tr = ctl.step(d["t"][k], d["x"][k], d["y"][k], d["theta"][k], d["v"][k], d["omega"][k])
        assert (tl, tr) == (d["tau_l"][k], d["tau_r"][k]), k


def test_a_reference_evaluated_from_python_runs_on_numba_under_any_engine(monkeypatch):
    class Shifted:
        def __init__(self, inner):
            self.inner = inner

        def evaluate(self, t):
            return self.inner.evaluate(t) + np.array([0.5, 0, 0, 0, 0, 0, 0])

    sc = _scenario("ismc", "expression")
    inner = REFERENCES["graph"]().build()
    for engine in ("auto", "c"):
        ctl = _controller(sc, engine, monkeypatch, reference=Shifted(inner))
        assert ctl.engine == "numba"
        ctl.step(1.0, 3.0, 2.0, 0.0, 0.0, 0.0)
        assert ctl.reference[0] == pytest.approx(inner.evaluate([1.0])[0, 0] + 0.5)


@pytest.fixture
def fresh_steps(monkeypatch):
    """No step library remembered in this process, and the compiler looked up again."""
    monkeypatch.setattr(cstep, "_STEPS", {})
    monkeypatch.setattr(native, "_NOTICES", set())
    native._find.cache_clear()
    yield
    native._find.cache_clear()


def test_without_a_compiler_the_controller_runs_on_numba(fresh_steps, monkeypatch, tmp_path, capsys):
    sc = _scenario("ctc", "expression")
    monkeypatch.setenv("PATH", str(tmp_path))  # no cc, gcc or clang
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(native, "_FUNCTIONS", {})
    ctl = _controller(sc, "auto", monkeypatch)
    assert ctl.engine == "numba"
    assert "no C compiler found" in capsys.readouterr().err
    monkeypatch.setenv("WMRTRACK_ENGINE", "c")
    with pytest.raises(ScenarioError, match="WMRTRACK_ENGINE=c: no C compiler found"):
        cstep.controller_step(ctl._module, ctl._ref_fn, ctl._ref_args)
    monkeypatch.delenv("WMRTRACK_ENGINE")
    ctl.step(0.0, 3.0, 2.0, 0.0, 0.0, -1.0)
    assert np.isfinite(ctl.outputs["tau_l"])


def test_a_component_outside_the_subset_runs_on_numba_naming_the_construct(fresh_steps, monkeypatch, capsys):
    from components import libm_steering

    sc = _scenario("ismc", "expression")
    base = _controller(sc, "numba", monkeypatch)
    actuator = Batch.from_scenario(sc).components["actuator"][0]
    comps = (libm_steering, VELOCITY_LAWS["ismc"].kernel, None, actuator, None)
    module_for(*comps)  # generated (and its kernel's notice said) before the Controller
    capsys.readouterr()
    monkeypatch.setattr(native, "_NOTICES", set())  # the kernel's notice (the same line) not said yet
    monkeypatch.setenv("WMRTRACK_ENGINE", "auto")
    ctl = w.Controller(_robot(comps, base))
    assert ctl.engine == "numba"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "math.sin" in err[0] and "libm_steering" in err[0], err
    assert err[0].endswith("the numba engine is used")
    w.Controller(_robot(comps, base))
    assert capsys.readouterr().err == ""  # once per process
    ctl.step(0.1, 3.0, 2.0, 0.3, 0.0, 0.0)
    assert ctl.outputs["u1"] != 0.0 or ctl.outputs["u2"] != 0.0 or ctl.outputs["s1"] != 0.0
    monkeypatch.setenv("WMRTRACK_ENGINE", "c")
    with pytest.raises(ScenarioError, match=r"math\.sin"):
        w.Controller(_robot(comps, base))


def test_bind_checks_its_arrays(monkeypatch):
    ctl = _controller(_scenario("ismc", "expression"), "c", monkeypatch)
    arrays = [ctl._ref, *ctl._tables, ctl._H, ctl._Z, ctl._out]
    with pytest.raises(TypeError, match="binds 9 arrays"):
        ctl._cstep.bind(arrays[:-1])
    with pytest.raises(TypeError, match="step array 8"):
        ctl._cstep.bind([*arrays[:-1], ctl._out[::2]])
    ctx, address = ctl._cstep.bind(arrays)
    assert ctx.nbytes >= ctl._cstep.ctx_bytes and address.value == np.asarray(ctx).ctypes.data


@pytest.mark.skipif(shutil.which("nm") is None, reason="no nm (binutils) on PATH")
def test_the_step_library_imports_no_libm_transcendental_and_records_its_flags(monkeypatch):
    from test_determinism import _TRANSCENDENTAL

    ctl = _controller(_scenario("ismc", "waypoints"), "c", monkeypatch)
    lib = ctl._cstep.library
    opts: dict = {"capture_output": True, "text": True}
    undefined = subprocess.run(["nm", "-D", "--undefined-only", lib], check=True, **opts)
    defined = subprocess.run(["nm", "-D", "--defined-only", lib], check=True, **opts).stdout.split()
    imports = {line.split()[-1].split("@")[0] for line in undefined.stdout.splitlines() if line.strip()}
    assert not {name for name in imports if _TRANSCENDENTAL.match(name)}, sorted(imports)
    assert {"wmrtrack_bind", "wmrtrack_step", "wmrtrack_step_packed", "wmrtrack_ctx_size"} <= set(defined)
    assert ctl._cstep.info["engine"] == "c" and "-ffp-contract=off" in ctl._cstep.info["flags"]
    assert ctypes.CDLL(str(lib)).wmrtrack_ctx_size() == ctl._cstep.ctx_bytes


def test_a_damaged_step_library_is_built_again(fresh_steps, monkeypatch, tmp_path, capsys):
    sc = _scenario("ctc", "expression")
    first = _controller(sc, "c", monkeypatch)
    built = first._cstep.library
    # the same entry, damaged, in another cache folder (a library loaded once
    # stays mapped under its own path: the damaged copy is a new file)
    monkeypatch.setenv("WMRTRACK_CACHE_DIR", str(tmp_path))
    lib = tmp_path / "kernels" / built.name
    lib.parent.mkdir()
    lib.write_bytes(b"not a library")
    shutil.copy(built.with_suffix(".json"), lib.with_suffix(".json"))
    monkeypatch.setattr(cstep, "_STEPS", {})
    again = _controller(sc, "c", monkeypatch)
    assert "is damaged; building it again" in capsys.readouterr().err
    assert again._cstep.library == lib and lib.read_bytes()[:4] == b"\x7fELF"
    row = (0.01, 3.0, 2.0, 0.1, 0.2, -0.3)
    assert first.step(*row) == again.step(*row)


def test_record_on_c_writes_numbas_rows(monkeypatch):
    """``Controller.record`` on C (``record_at``, bound to the rows passed) writes
    numba's rows bit for bit: at an update's time and between updates, into a
    second array (bound again), at a negative index; a row past the end is an
    IndexError, a non-contiguous array takes numba's calls."""
    sc = _scenario("ismc", "waypoints")
    c, nb = (_controller(sc, engine, monkeypatch) for engine in ("c", "numba"))
    assert c.engine == "c" and nb.engine == "numba"
    out = {}
    for name, ctl in (("c", c), ("numba", nb)):
        first, second = (np.full((31, len(CHANNELS)), np.nan) for _ in range(2))
        strided = np.full((31, 2 * len(CHANNELS)), np.nan)[:, ::2]
        for k in range(10):
            t = k * ctl.period
            pose = (0.3 + 0.02 * k, -0.1, 0.05 * k, 0.2, 0.01)
            ctl.step(t, *pose)
            ctl.record(first, 3 * k, t, *pose)  # the update's own reference
            ctl.record(first, 3 * k + 1, t + 0.4 * ctl.period, 0.31, -0.1, 0.05, 0.2, 0.01)
            ctl.record(second, 3 * k + 2, t + 0.7 * ctl.period, 0.32, -0.11, 0.05, 0.2, 0.01)
            ctl.record(strided, 3 * k, t + 0.2 * ctl.period, *pose)
        ctl.record(second, -1, 1.0, 0.5, 0.5, 0.1, 0.2, 0.0)
        with pytest.raises(IndexError):
            ctl.record(first, 31, 1.0, 0.5, 0.5, 0.1, 0.2, 0.0)
        out[name] = (first, second, np.ascontiguousarray(strided))
    assert c._rec is not None and c._rec[0] is out["c"][1]  # C, bound to the last array given
    written = (
        sorted([*range(0, 30, 3), *range(1, 30, 3)]),
        [*range(2, 30, 3), 30],
        list(range(0, 30, 3)),
    )
    for a, b, rows in zip(out["c"], out["numba"], written):
        assert not np.isnan(a[rows]).any() and np.ptp(a[rows, 26]) > 0  # rows written, torques vary
        assert np.array_equal(np.isnan(a), np.isnan(b))
        assert np.array_equal(a[~np.isnan(a)].view(np.int64), b[~np.isnan(b)].view(np.int64))
