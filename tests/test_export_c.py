"""wmrtrack export c: C99 generated from the components' own source, in the loop.

The generated controller is compiled with the host compiler as a shared
library, loaded with ctypes and driven in closed loop against the engine's
plant (the kernel's RK4, with the torques held over the control period as
the engine holds them).  Every torque must equal ``Controller.step``'s bit
for bit, and along ``simulate``'s own run the engine's torques.  The folder's
``check_vectors`` runs on armhf and aarch64 under qemu, and the folder builds
for a Cortex-M4F.
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import wmrtrack as w
from wmrtrack.compile.translate import ExportError, F, Translator
from wmrtrack.engine.channels import A_COEF
from wmrtrack.export.c import controller_sources
from wmrtrack.laws import register_velocity_law
from wmrtrack.scenario.scenario import load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_nominal.toml"
CC = shutil.which("cc") or shutil.which("gcc")
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off"]
STEERING = {"ailon": {"type": "ailon"}, "kanayama": {"type": "kanayama"},
            "fierro_lewis": {"type": "fierro_lewis"}, "lqr": {"type": "lqr"}}
VELOCITY = {"ismc": {"type": "ismc"}, "ctc": {"type": "ctc"},
            "super_twisting": {"type": "super_twisting"}, "pi": {"type": "pi"}}
WAYPOINTS = {"type": "waypoints", "points": [[0, 0], [4, 1], [8, -1], [12, 0], [14, 3]], "speed": 1.0}

needs_cc = pytest.mark.skipif(CC is None, reason="no host C compiler (cc) on PATH")


def scenario(steering="ailon", velocity="ismc", m=1, t_final=30.0, reference=None, **tables):
    base = load_scenario(PAPER).to_dict()
    base["steering"] = STEERING[steering]
    base["velocity"] = VELOCITY[velocity] if isinstance(velocity, str) else velocity
    base["simulation"] = {**base["simulation"], "t_final": t_final, "control_period": m * 0.001}
    if reference is not None:
        base["reference"] = reference
        base["initial"] = {"x": 0.3, "y": -0.2, "theta": 0.1, "v": 0.0, "omega": 0.0}
    base.update(tables)
    return parse_scenario(base)


class CController(ctypes.Structure):
    _fields_ = [("ref", ctypes.c_double * 9), ("H", ctypes.c_double * 6),
                ("Z", ctypes.c_double * 7), ("out", ctypes.c_double * 14)]


def compile_library(sc, folder: Path):
    """The controller of ``sc`` as a shared library in ``folder`` (its path)."""
    files, _ = controller_sources(sc)
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (folder / name).write_text(text)
    lib = folder / "libwmr.so"
    subprocess.run([CC, *CFLAGS, "-shared", "-fPIC", str(folder / "wmrtrack_controller.c"), "-o",
                    str(lib), "-lm"], check=True, capture_output=True, text=True)
    return lib


def load(lib):
    so = ctypes.CDLL(str(lib))
    so.wmr_step.restype = ctypes.c_int
    so.wmr_step.argtypes = [ctypes.POINTER(CController)] + [ctypes.c_double] * 6 + [
        ctypes.POINTER(ctypes.c_double)] * 2
    so.wmr_size.restype = ctypes.c_size_t
    assert so.wmr_size() == ctypes.sizeof(CController)
    return so


class CLoop:
    """One C controller: ``step(t, x, y, th, v, w) -> (tau_l, tau_r, code)``."""

    def __init__(self, so):
        self.so = so
        self.c = CController()
        self.tl, self.tr = ctypes.c_double(), ctypes.c_double()
        so.wmr_init(ctypes.byref(self.c))

    def step(self, t, x, y, th, v, om):
        code = self.so.wmr_step(ctypes.byref(self.c), t, x, y, th, v, om, ctypes.byref(self.tl),
                                ctypes.byref(self.tr))
        return self.tl.value, self.tr.value, code


def closed_loop(sc, so, seconds=None):
    """Drive the C controller against the engine's plant: the kernel's RK4 of
    Eq 2-3 at dt with (u1, u2) held over each control period, the controller
    called at every control instant.  Returns (C torques, Controller torques,
    number of instants, steps run)."""
    ctl = w.Controller.from_scenario(sc)
    module = ctl._module
    plant_table = ctl._tables[2]
    plant, rates = module.plant, module.unicycle_rates
    dt = sc.simulation.dt
    m = int(round(ctl.period / dt))
    n = int(round((seconds or sc.simulation.t_final) / dt))
    c = CLoop(so)
    h6 = dt / 6.0
    x, y, th, v, om = sc.initial.state()
    got, want = [], []
    u1 = u2 = 0.0
    for k in range(n):
        t0 = k * dt
        if k % m == 0:
            tl, tr, code = c.step(t0, x, y, th, v, om)
            etl, etr = ctl.step(t0, x, y, th, v, om)
            got.append((tl, tr, code))
            want.append((etl, etr, int(ctl.singular)))
            if code != 0:
                break
            u1, u2 = c.c.out[2], c.c.out[3]
        # the kernel's RK4 stages (engine/kernel.py), the plant's rates under held u1, u2
        kx = ky = kth = kv = kw = 0.0
        ax = ay = ath = av = aw = 0.0
        for st in range(4):
            a = A_COEF[st] * dt
            if st == 0:
                sx, sy, sth, sv, sw = x, y, th, v, om
            else:
                sx, sy, sth, sv, sw = x + a * kx, y + a * ky, th + a * kth, v + a * kv, om + a * kw
            kx, ky, kth = rates(sth, sv, sw)
            kv, kw = plant(t0 + a, sth, sv, sw, u1, u2, plant_table, 0)
            if st == 0:
                ax, ay, ath, av, aw = kx, ky, kth, kv, kw
            elif st < 3:
                ax += 2.0 * kx
                ay += 2.0 * ky
                ath += 2.0 * kth
                av += 2.0 * kv
                aw += 2.0 * kw
            else:
                x, y, th = x + h6 * (ax + kx), y + h6 * (ay + ky), th + h6 * (ath + kth)
                v, om = v + h6 * (av + kv), om + h6 * (aw + kw)
    return got, want


def _bits(rows):
    return [(float(a).hex(), float(b).hex(), int(c)) for a, b, c in rows]


# ---- the cases: every steering x velocity law on the paper's path, waypoints, limits ----

FULL = [("ailon", "ismc", 1), ("ailon", "ismc", 5), ("kanayama", "ctc", 5)]
CROSS = [(s, v, m) for s in STEERING for v in VELOCITY for m in (1, 5) if (s, v, m) not in FULL]
WAYPOINT_CASES = [("kanayama", "ismc", 1), ("kanayama", "ismc", 5), ("lqr", "ismc", 1)]


REFERENCE_CASES = {
    "line": {"type": "line", "heading": 0.3},
    "circle": {"type": "circle", "direction": "cw"},
    "figure8": {"type": "figure8"},
    "parametric": {"type": "parametric", "x": "2*t + sin(t)", "y": "cos(0.3*t)"},
    "functions": {"type": "parametric", "x": "t + 0.1*exp(-0.2*t)*tanh(t) + 0.01*t**3",
                  "y": "0.5*log(2 + t**2) + atan(0.1*t)*cos(0.05*t) + 0.1*tan(0.02*t)"},
    "closed": {"type": "waypoints", "points": [[0, 0], [4, 1], [3, 4], [0, 3]], "closed": True},
}
"""Every reference type (an expression path with each kind of function)."""

CASES = ({("paper", s, v, m): (s, v, m, None) for s, v, m in FULL + CROSS}
         | {("reference", name, "ismc", 1): ("kanayama", "ismc", 1, f"ref:{name}")
            for name in REFERENCE_CASES}
         | {("waypoints", s, v, m): (s, v, m, "waypoints") for s, v, m in WAYPOINT_CASES}
         | {("switching", "ailon", mode, 1): ("ailon", {"type": "ismc", "switching": mode}, 1, None)
            for mode in ("sign", "tanh")}
         | {("limits", "ailon", "ismc", 5): ("ailon", "ismc", 5, "limits"),
            ("user", "kanayama", "damped", 5): ("kanayama", "damped", 5, None)})


def case_scenario(spec):
    s, v, m, kind = spec
    if v == "damped":
        sys.path.insert(0, str(ROOT / "tests"))
        try:
            import user_law
        finally:
            sys.path.remove(str(ROOT / "tests"))
        register_velocity_law(user_law.Damped)  # again, if another module imported it first
        v = {"type": "damped"}
    if kind == "waypoints":
        return scenario(s, v, m, reference=WAYPOINTS)
    if kind and kind.startswith("ref:"):
        return scenario(s, v, m, reference=REFERENCE_CASES[kind[4:]])
    if kind == "limits":
        return scenario(s, v, m, actuator={"torque_limit": 6.0, "anti_windup": True})
    return scenario(s, v, m)


def prepare(spec, folder):
    """Export and compile one case, and compile its Controller into numba's disk
    cache (run in worker processes: the compilations of the cases are independent)."""
    sc = case_scenario(spec)
    lib = compile_library(sc, Path(folder))
    w.Controller.from_scenario(sc).step(0.0, *sc.initial.state())
    return str(lib)


@pytest.fixture(scope="module")
def libraries(tmp_path_factory):
    """Every case exported, compiled and its Controller cached, by two worker
    processes (numba compiles each law pair once, the C compiler each case);
    then {key: (scenario, library)}."""
    if CC is None:
        pytest.skip("no host C compiler (cc) on PATH")
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    root = tmp_path_factory.mktemp("sil")
    # kanayama and fierro_lewis share a kernel: one worker compiles what both need
    keys = sorted(CASES, key=lambda k: (CASES[k][0] == "fierro_lewis", k))
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
        futures = {k: pool.submit(prepare, CASES[k], str(root / "_".join(map(str, k)))) for k in keys}
        libs = {k: f.result() for k, f in futures.items()}
    return {k: (case_scenario(CASES[k]), Path(libs[k])) for k in CASES}


@pytest.mark.parametrize("case", FULL)
def test_30_s_in_closed_loop_every_torque_is_the_controllers_bit_for_bit(libraries, case):
    sc, lib = libraries[("paper", *case)]
    got, want = closed_loop(sc, load(lib))
    assert len(got) == 30000 // case[2]
    assert _bits(got) == _bits(want)
    tl = np.array([g[0] for g in got])
    assert np.ptp(tl) > 1.0  # the torques move


@pytest.mark.parametrize("case", CROSS)
def test_every_steering_and_velocity_law_pair_is_bit_identical(libraries, case):
    sc, lib = libraries[("paper", *case)]
    got, want = closed_loop(sc, load(lib), seconds=3.0)
    assert len(got) >= 3000 // case[2] or got[-1][2] != 0
    assert _bits(got) == _bits(want)


@pytest.mark.parametrize("case", WAYPOINT_CASES)
def test_a_waypoint_path_30_s_bit_identical(libraries, case):
    sc, lib = libraries[("waypoints", *case)]
    got, want = closed_loop(sc, load(lib))
    assert len(got) == 30000 // case[2]  # beyond the last waypoint the path goes straight on
    assert _bits(got) == _bits(want)


@pytest.mark.parametrize("name", sorted(REFERENCE_CASES))
def test_every_reference_type_at_any_time_is_the_controllers_bit_for_bit(libraries, name):
    """The reference at t (all nine columns) and the torques, at times off any grid,
    before, along and beyond the path."""
    sc, lib = libraries[("reference", name, "ismc", 1)]
    ctl = w.Controller.from_scenario(sc)
    c = CLoop(load(lib))
    for t in np.linspace(-3.0, 40.0, 301) + 1e-3 * math.sqrt(2.0):
        ctl.reset()
        c.so.wmr_reset(ctypes.byref(c.c))
        x, y = 0.1 * t, -0.05 * t
        tl, tr, code = c.step(t, x, y, 0.3, 0.5, 0.1)
        assert (float(tl).hex(), float(tr).hex(), code) == _bits([(*ctl.step(t, x, y, 0.3, 0.5, 0.1),
                                                                     int(ctl.singular))])[0]
        assert [float(v).hex() for v in c.c.ref] == [float(v).hex() for v in ctl.reference]


@pytest.mark.parametrize("mode", ["sign", "tanh"])
def test_every_switching_function_of_ismc_is_bit_identical(libraries, mode):
    sc, lib = libraries[("switching", "ailon", mode, 1)]
    got, want = closed_loop(sc, load(lib), seconds=3.0)
    assert len(got) == 3000
    assert _bits(got) == _bits(want)


def test_torque_limits_with_anti_windup(libraries):
    sc, lib = libraries[("limits", "ailon", "ismc", 5)]
    got, want = closed_loop(sc, load(lib), seconds=10.0)
    assert max(abs(g[0]) for g in got) == 6.0  # the limit binds
    assert _bits(got) == _bits(want)


def test_along_the_engines_run_the_torques_are_simulates(libraries):
    """Fed simulate's recorded states at the control instants, the C gives the
    engine's own torques (the closed loop equals simulate)."""
    sc, lib = libraries[("paper", "ailon", "ismc", 5)]
    sc = sc.replace(simulation=sc.simulation.model_copy(update={"t_final": 10.0}))
    result = w.simulate(sc)
    d = result.data
    c = CLoop(load(lib))
    got, want = [], []
    for k in range(0, len(d["t"]), 5):
        tl, tr, _ = c.step(d["t"][k], d["x"][k], d["y"][k], d["theta"][k], d["v"][k], d["omega"][k])
        got.append((tl, tr, 0))
        want.append((d["tau_l"][k], d["tau_r"][k], 0))
    assert _bits(got) == _bits(want)


def test_two_controllers_in_one_program_do_not_interact(libraries):
    sc, lib = libraries[("paper", "ailon", "ismc", 1)]
    so = load(lib)
    alone, a, b = CLoop(so), CLoop(so), CLoop(so)
    ref = [alone.step(0.01 * k, 3.0 + 0.01 * k, 2.0, 0.05, 0.3, -0.5) for k in range(50)]
    mixed = []
    for k in range(50):
        mixed.append(a.step(0.01 * k, 3.0 + 0.01 * k, 2.0, 0.05, 0.3, -0.5))
        b.step(0.02 * k, -1.0, 5.0, 2.0, 1.0, 1.0)  # another robot in between
    assert _bits(mixed) == _bits(ref)
    so.wmr_reset(ctypes.byref(a.c))
    assert _bits([a.step(0.01 * k, 3.0 + 0.01 * k, 2.0, 0.05, 0.3, -0.5) for k in range(50)]) == _bits(ref)


def test_a_singular_pose_returns_the_steering_laws_code(libraries):
    sc, lib = libraries[("paper", "ailon", "ismc", 1)]
    c = CLoop(load(lib))
    assert c.step(0.0, 3.0, 2.0, math.pi / 2, 0.0, 0.0)[2] == 1
    assert c.step(0.001, 3.0, 2.0, 0.0, 0.0, 0.0)[2] == 0


# ---- the folder: make, check_vectors, the CLI ----

@pytest.fixture(scope="module")
def paper_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "ctrl"
    sc = scenario("ailon", "ismc", 5)
    w.export_c(sc, out)
    return out


def test_the_folder_has_every_file_and_vectors_csv_a_header(paper_folder):
    names = {p.name for p in paper_folder.iterdir()}
    assert {"wmrtrack_controller.h", "wmrtrack_controller.c", "example_loop.c", "check_vectors.c",
            "Makefile", "README.md", "vectors.h", "vectors.csv"} <= names
    lines = (paper_folder / "vectors.csv").read_text().splitlines()
    assert lines[0] == "t,x,y,theta,v,omega,tau_l,tau_r,code"
    assert len(lines) > 300
    src = (paper_folder / "wmrtrack_controller.c").read_text()
    for banned in ("malloc", "printf", "stdio", "static double wmr_state"):
        assert banned not in src
    # no static data but the const tables: no state outside the struct
    for line in src.splitlines():
        if line.startswith("static ") and "=" in line and "(" not in line.split("=")[0]:
            assert line.startswith("static const ")


@needs_cc
def test_make_builds_it_and_check_vectors_passes(paper_folder, tmp_path):
    folder = tmp_path / "ctrl"
    shutil.copytree(paper_folder, folder)
    subprocess.run(["make", "-s", "-C", str(folder), f"CC={CC}"], check=True, capture_output=True)
    assert subprocess.run([str(folder / "check_vectors")]).returncode == 0
    assert subprocess.run([str(folder / "example_loop")]).returncode == 0


CLANG = shutil.which("clang")
needs_clang = pytest.mark.skipif(CLANG is None, reason="no clang on PATH (.ci/run installs Debian's clang)")


@needs_clang
@pytest.mark.parametrize("case", sorted(CASES))
def test_every_case_compiles_with_clang_without_a_warning(libraries, case):
    """clang's -Wall -Wextra -pedantic see more than gcc's (-Wparentheses-equality)."""
    source = libraries[case][1].parent / "wmrtrack_controller.c"
    r = subprocess.run([CLANG, *CFLAGS, "-fsyntax-only", str(source)], capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == "", r.stderr[-3000:]


@needs_clang
@pytest.mark.parametrize("cflags", ["-O2", "-O3 -march=native"])
def test_make_check_with_clang_is_bit_identical(paper_folder, tmp_path, cflags):
    folder = tmp_path / "ctrl"
    shutil.copytree(paper_folder, folder)
    r = subprocess.run(["make", "-s", "-C", str(folder), "check", f"CC={CLANG}", f"CFLAGS={cflags}"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert re.fullmatch(r"check_vectors: all [1-9]\d* vectors bit-identical\n", r.stdout), r.stdout


@needs_cc
def test_the_header_refuses_fast_math(paper_folder, tmp_path):
    r = subprocess.run([CC, "-std=c99", "-ffast-math", "-c", str(paper_folder / "wmrtrack_controller.c"),
                        "-o", str(tmp_path / "x.o")], capture_output=True, text=True)
    assert r.returncode != 0 and "fast-math" in r.stderr


def test_cli_export_c_and_its_errors(tmp_path):
    from wmrtrack.cli import main

    out = tmp_path / "ctrl"
    r = subprocess.run([sys.executable, "-m", "wmrtrack.cli", "export", "c", str(PAPER), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (out / "vectors.h").exists()
    r = subprocess.run([sys.executable, "-m", "wmrtrack.cli", "export", "c", str(PAPER), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER.read_text().replace('type = "ismc"', 'type = "nonsense"'))
    r = subprocess.run([sys.executable, "-m", "wmrtrack.cli", "export", "c", str(bad), "--out",
                        str(tmp_path / "x")], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and not (tmp_path / "x").exists()
    assert main is not None


# ---- the translator: what it refuses, and a user's law ----

def _law_with(body: str, tmp_path, name):
    mod = tmp_path / f"{name}.py"
    mod.write_text("import math\nfrom wmrtrack.jit import njit\n\n\n@njit(cache=True)\n"
                   f"def law(a, b):\n{body}\n")
    sys.path.insert(0, str(tmp_path))
    try:
        import importlib

        return importlib.import_module(name).law, mod
    finally:
        sys.path.remove(str(tmp_path))


@pytest.mark.parametrize("body, what", [
    ("    return a ** b", "**"),
    ("    return a // b", "//"),
    ("    return [a, b][0]", "List"),
    ("    x = 0.0\n    for k in [1, 2]:\n        x += a\n    return x", "range"),
    ("    return math.gamma(a)", "math.gamma"),
    ("    return a if b else None", "None"),
    ("    import os\n    return a", "Import"),
])
def test_a_construct_outside_the_subset_is_one_line_naming_it_file_and_line(tmp_path, body, what):
    law, mod = _law_with(body, tmp_path, f"law_{abs(hash(body)) % 10**8}")
    with pytest.raises(ExportError) as err:
        Translator().function(law, [F, F])
    msg = str(err.value)
    assert "\n" not in msg and what in msg and f"{mod}:" in msg


def test_libm_is_refused_unless_allowed(tmp_path):
    law, mod = _law_with("    return math.sin(a) + b", tmp_path, "law_libm")
    with pytest.raises(ExportError, match="libm"):
        Translator(libm=False).function(law, [F, F])
    assert "sin(a)" in Translator(libm=True).function(law, [F, F]).code


def test_python_semantics_of_int_floor_division_modulo_powers_min_max(tmp_path):
    """The helpers reproduce Python's // and % on negative integers, numba's x ** n
    chain and min/max; compiled and compared with Python over a grid."""
    if CC is None:
        pytest.skip("no host C compiler (cc) on PATH")
    body = ("    n = int(a)\n    m = int(b)\n    q = 0\n    r = 0\n    if m != 0:\n"
            "        q = n // m\n        r = n % m\n"
            "    return q + r * 1000 + a ** 3 + a ** -2 + min(a, b) - max(a, b, 0.5) + round(b)")
    law, _ = _law_with(body, tmp_path, "law_semantics")
    tr = Translator()
    f = tr.function(law, [F, F])
    src = ("#include <math.h>\n#include <stdint.h>\n" + tr.helper_source() + "\n" + tr.source()
           + f"\ndouble entry(double a, double b) {{ return {f.cname}(a, b); }}\n")
    (tmp_path / "s.c").write_text(src)
    lib = tmp_path / "s.so"
    subprocess.run([CC, *CFLAGS, "-shared", "-fPIC", str(tmp_path / "s.c"), "-o", str(lib), "-lm"],
                   check=True, capture_output=True, text=True)
    so = ctypes.CDLL(str(lib))
    so.entry.restype = ctypes.c_double
    so.entry.argtypes = [ctypes.c_double, ctypes.c_double]
    for a in (-7.5, -3.0, -0.3, 0.7, 2.5, 9.0):
        for b in (-4.0, -2.5, -1.0, 0.5, 1.5, 3.0):
            assert float(so.entry(a, b)).hex() == float(law(a, b)).hex(), (a, b)


def test_a_user_law_from_its_own_module_exports(libraries):
    sc, lib = libraries[("user", "kanayama", "damped", 5)]
    got, want = closed_loop(sc, load(lib), seconds=3.0)
    assert "damped_kernel" in (lib.parent / "wmrtrack_controller.c").read_text()
    assert _bits(got) == _bits(want)


def test_a_python_reference_object_cannot_be_exported(tmp_path):
    with pytest.raises(ExportError, match="Python object"):
        w.export_c(load_scenario(PAPER), tmp_path / "x", reference=object())
    assert not (tmp_path / "x").exists()


# ---- ARM: Linux under qemu-user, Cortex-M4F ----

def _tool(*names):
    missing = [n for n in names if shutil.which(n) is None]
    return pytest.mark.skipif(bool(missing), reason=f"{', '.join(missing)} not installed (.ci/run "
                              "installs gcc-arm-linux-gnueabihf, gcc-aarch64-linux-gnu, "
                              "gcc-arm-none-eabi, libnewlib-arm-none-eabi, qemu-user, qemu-system-arm)")


@pytest.fixture()
def folder(paper_folder, tmp_path):
    out = tmp_path / "ctrl"
    shutil.copytree(paper_folder, out)
    return out


@pytest.mark.parametrize("gcc, qemu", [
    pytest.param("arm-linux-gnueabihf-gcc", "qemu-arm", marks=_tool("arm-linux-gnueabihf-gcc", "qemu-arm")),
    pytest.param("aarch64-linux-gnu-gcc", "qemu-aarch64", marks=_tool("aarch64-linux-gnu-gcc", "qemu-aarch64")),
])
def test_check_vectors_on_linux_arm_under_qemu_is_bit_identical(folder, gcc, qemu):
    exe = folder / f"check_vectors.{qemu}"
    subprocess.run([gcc, *CFLAGS, "-static", str(folder / "check_vectors.c"),
                    str(folder / "wmrtrack_controller.c"), "-o", str(exe), "-lm"], check=True,
                   capture_output=True)
    assert subprocess.run([qemu, str(exe)], timeout=120).returncode == 0


M4 = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"]


@_tool("arm-none-eabi-gcc", "arm-none-eabi-size")
def test_it_builds_for_a_cortex_m4f_within_16_kib(folder):
    obj = folder / "m4.o"
    subprocess.run(["arm-none-eabi-gcc", *M4, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror",
                    "-ffp-contract=off", "-c", str(folder / "wmrtrack_controller.c"), "-o", str(obj)],
                   check=True, capture_output=True)
    out = subprocess.run(["arm-none-eabi-size", str(obj)], check=True, capture_output=True,
                         text=True).stdout.splitlines()[1].split()
    text, data = int(out[0]), int(out[1])
    assert text + data <= 16 * 1024


@_tool("arm-none-eabi-gcc", "qemu-system-arm")
def test_check_vectors_on_an_emulated_cortex_m4(folder):
    r = subprocess.run(["make", "-s", "-C", str(folder), "check-m4"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "all bit-identical" in r.stdout


BAD_LAW = '''
from typing import ClassVar, Literal

from wmrtrack.model.layout import layout
from wmrtrack.jit import njit
from wmrtrack.laws import VelocityLaw, register_velocity_law

POWERED = layout("PoweredParams", "gain alpha beta")


@njit(cache=True, inline="always")
def powered_kernel(ref, vc, wc, vc_dot, wc_dot, v, w, z1, z2, P, i):
    g = P[i, POWERED.gain]
    ve = v - vc
    we = w - wc
    return ((vc_dot - g * abs(ve) ** 1.5) * (1.0 / P[i, POWERED.alpha]),
            (wc_dot - g * we) * (1.0 / P[i, POWERED.beta]), ve, we, 0.0, 0.0)


@register_velocity_law
class Powered(VelocityLaw):
    type: Literal["powered"] = "powered"
    kernel: ClassVar = powered_kernel
    params: ClassVar = POWERED

    def values(self, robot):
        return {"gain": 2.0, "alpha": robot.alpha, "beta": robot.beta}

    def gains(self):
        return {}
'''


def test_a_law_outside_the_subset_is_one_line_and_exit_2_from_the_command(tmp_path, capsys):
    from wmrtrack.cli import main

    (tmp_path / "powered_law.py").write_text(BAD_LAW)
    sys.path.insert(0, str(tmp_path))
    try:
        import powered_law  # noqa: F401  (registers "powered")
    finally:
        sys.path.remove(str(tmp_path))
    path = tmp_path / "powered.toml"
    path.write_text(PAPER.read_text().split("[velocity]")[0] + '[velocity]\ntype = "powered"\n')
    with pytest.raises(SystemExit) as err:
        main(["export", "c", str(path), "--out", str(tmp_path / "out")])
    assert err.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "powered_law.py:16" in lines[0] and "**" in lines[0]
    assert not (tmp_path / "out").exists()


def test_with_libms_math_swapped_in_the_export_is_refused(tmp_path):
    # benchmarks/libm_math.py puts libm's functions under pmath's names in its process
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import libm_math; libm_math.install(); "
            "from wmrtrack.cli import main; main(sys.argv[2:])")
    out = tmp_path / "never-written"
    r = subprocess.run([sys.executable, "-c", code, str(ROOT / "benchmarks"), "export", "c", str(PAPER),
                        "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 2 and "libm" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr and not out.exists()

