"""The same bits on every x86-64 CPU: the outputs do not depend on the CPU's
features, glibc's choice of libm code, NumPy's SIMD dispatch or the target
numba compiles for.

The CPUs this suite may run on are played by environments of one machine, in
child processes (tests/determinism_outputs.py writes the outputs):

* (a) the normal one;
* (b) ``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,-AVX``: libm as on a CPU
  without FMA or AVX;
* (c) ``NPY_DISABLE_CPU_FEATURES`` naming every SIMD target NumPy dispatches
  to (AVX2, AVX-512, ...): NumPy's baseline code only;
* (d) ``NUMBA_CPU_NAME=generic`` with ``WMRTRACK_ENGINE=numba``: numba's
  engine, its kernels compiled for a generic x86-64 (no FMA, no AVX), with a
  numba cache of their own;
* (e) ``CC=clang``: the C engine (:mod:`wmrtrack.engine.native`, :mod:`wmrtrack.compile.native`) built by
  clang rather than the default ``cc`` (gcc on Debian); skipped without clang.

The others run the default engine, C built by ``cc``.

Every file must equal the others and tests/golden/ byte for byte (they hold
no provenance).  Compiled code is also read: no fast-math flag, no call of
libm's transcendental functions (numba's LLVM IR; the C library's dynamic
symbols and recorded flags).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from cli_utils import command
from determinism_outputs import NAMES

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
GOLDEN = HERE / "golden"
SCRIPT = HERE / "determinism_outputs.py"


def _npy_dispatch() -> str:
    try:
        from numpy._core import _multiarray_umath as m
    except ImportError:  # NumPy 1.x
        from numpy.core import _multiarray_umath as m
    return " ".join(m.__cpu_dispatch__)


ENVIRONMENTS = {
    "normal": {},
    "glibc_no_fma": {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX"},
    "numpy_baseline": {"NPY_DISABLE_CPU_FEATURES": _npy_dispatch()},
    "numba_generic": {"NUMBA_CPU_NAME": "generic", "WMRTRACK_ENGINE": "numba"},
}
CLANG = shutil.which("clang")
if CLANG is not None:
    ENVIRONMENTS["clang"] = {"CC": CLANG}


def _child_env(extra: dict, numba_cache: Path | None = None) -> dict:
    env = dict(os.environ)
    env.pop("GLIBC_TUNABLES", None)
    env.pop("NPY_DISABLE_CPU_FEATURES", None)
    env.pop("NUMBA_CPU_NAME", None)
    env.pop("WMRTRACK_ENGINE", None)
    env.pop("CC", None)
    env.update(extra)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), *filter(None, [env.get("PYTHONPATH")])])
    if numba_cache is not None:
        env["NUMBA_CACHE_DIR"] = str(numba_cache)
    return env


def _run(folder: Path, extra: dict, numba_cache: Path | None = None):
    return subprocess.run([sys.executable, str(SCRIPT), str(folder)], env=_child_env(extra, numba_cache),
                          capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """Each environment's folder of outputs, two children at a time (numba's
    generic target with a cache of its own, started first: it compiles all)."""
    base = tmp_path_factory.mktemp("determinism")
    order = ["numba_generic", "normal", "glibc_no_fma", "numpy_baseline", *(["clang"] if CLANG else [])]
    generic_cache = base / "numba-generic-cache"

    def one(name):
        cache = generic_cache if name == "numba_generic" else None
        return name, _run(base / name, ENVIRONMENTS[name], cache)

    with ThreadPoolExecutor(2) as pool:
        done = dict(pool.map(one, order))
    for name, proc in done.items():
        assert proc.returncode == 0, f"{name}: {proc.stderr[-3000:]}"
    return {name: base / name for name in order}


def _first_difference(a: str, b: str) -> str:
    for k, (x, y) in enumerate(zip(a.splitlines(), b.splitlines())):
        if x != y:
            return f"line {k + 1}: {x[:160]!r} != {y[:160]!r}"
    return f"{len(a.splitlines())} lines != {len(b.splitlines())} lines"


@pytest.mark.parametrize("name", NAMES)
def test_every_environment_gives_the_golden_bits(outputs, name):
    golden = (GOLDEN / name).read_text()
    assert golden.count("\n") > 5  # the file holds numbers, not nothing
    for env, folder in outputs.items():
        mine = (folder / name).read_text()
        assert mine == golden, f"{name} under {env}: {_first_difference(mine, golden)}"


def test_the_environments_really_differ():
    """Each environment changes what it claims to change (else the test above
    would compare one configuration with itself)."""
    probe = textwrap.dedent("""
        import hashlib, math, os
        import numpy as np
        x = np.linspace(-40.0, 40.0, 200_001)
        libm = hashlib.sha256(np.array([math.sin(v) + math.atan2(v, 1.7) for v in x]).tobytes()).hexdigest()
        try:
            from numpy._core import _multiarray_umath as m
        except ImportError:
            from numpy.core import _multiarray_umath as m
        simd = any(m.__cpu_features__.get(d, False) for d in m.__cpu_dispatch__)
        from numba.core import config
        from wmrtrack.compile.native import engine_choice, find_compiler
        from wmrtrack.engine.batch import kernel_of
        from wmrtrack.scenario.scenario import Scenario
        cc = find_compiler()
        clang = "clang" in cc.identity.lower() if cc else None
        print(libm, int(simd), config.CPU_NAME, type(kernel_of(Scenario())).__name__, clang)
    """)

    def read(extra):
        r = subprocess.run([sys.executable, "-c", probe], env=_child_env(extra), capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        return r.stdout.split()

    normal = read({})
    no_fma = read(ENVIRONMENTS["glibc_no_fma"])
    baseline = read(ENVIRONMENTS["numpy_baseline"])
    generic = read(ENVIRONMENTS["numba_generic"])
    if normal[1] == "1":  # a CPU with AVX2/FMA: libm and NumPy then have other code to turn off
        assert no_fma[0] != normal[0], "GLIBC_TUNABLES did not change libm's sin/atan2"
        assert baseline[1] == "0", "NPY_DISABLE_CPU_FEATURES left a SIMD target on"
    assert generic[2] == "generic" and normal[2] != "generic"
    assert generic[3] == "CPUDispatcher" and normal[3] == "CKernel"  # numba's engine, and C's
    if CLANG is not None:
        assert read(ENVIRONMENTS["clang"])[3:] == ["CKernel", "True"]


_FLAGS = re.compile(r"\b(fast|arcp|contract|reassoc|afn|nnan|ninf|nsz)\b")
_FP_OP = re.compile(r"=\s*(fadd|fsub|fmul|fdiv|frem|fneg|fcmp|call)\b")
_LIBM = re.compile(r"@(llvm\.)?(sin|cos|tan|asin|acos|atan|atan2|sinh|cosh|tanh|exp|exp2|expm1|log|log2|"
                   r"log10|log1p|pow|powi|hypot|erf|erfc|fma|fmuladd|sincos|cbrt)(\.f64|\.f32)?\b")

_COMPILED = textwrap.dedent("""
    import sys, numpy as np
    import wmrtrack as w
    from wmrtrack.reference.compiled import table_of
    sc = w.load_scenario(sys.argv[1])
    sc = sc.replace(simulation=sc.simulation.model_copy(update={"t_final": 0.01}))
    w.simulate(sc)
    ctl = w.Controller.from_scenario(sc)
    ctl.step(0.0, 3.0, 2.0, 0.0, 0.0, -1.0)
    from wmrtrack.engine.codegen import kernel_for
    kernel = kernel_for(type(sc.steering).kernel, type(sc.velocity).kernel)
    table_of(sc.reference.build(), np.linspace(0.0, 1.0, 3))
    import importlib
    mods = [m for n, m in sys.modules.items() if n.startswith(("wmrtrack_reference_", "wmrtrack_controller_"))]
    fns = [kernel] + [getattr(m, f) for m in mods for f in ("reference_grid", "update") if hasattr(m, f)]
    for fn in fns:
        for ir in fn.inspect_llvm().values():
            sys.stdout.write(ir)
""")


def test_compiled_code_has_no_fast_math_and_no_libm(tmp_path):
    """numba's engine: the kernel, the controller update and a reference grid, compiled afresh
    (an empty cache, so numba holds their LLVM IR): no floating-point
    instruction carries a fast-math flag, and nothing calls libm's
    transcendental functions or a fused multiply-add."""
    env = _child_env({"WMRTRACK_ENGINE": "numba"}, tmp_path / "numba")
    env["WMRTRACK_CACHE_DIR"] = str(tmp_path / "wmrtrack")
    r = subprocess.run([sys.executable, "-c", _COMPILED, str(ROOT / "scenarios" / "paper_uncertain.toml")],
                       env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    ir = r.stdout
    assert "define" in ir and "fmul" in ir and "fdiv" in ir  # the IR of real arithmetic
    flagged = [line for line in ir.splitlines() if _FP_OP.search(line) and _FLAGS.search(line.split("(")[0])]
    assert not flagged, f"{len(flagged)} fast-math instructions, first: {flagged[0].strip()[:200]}"
    calls = sorted({m.group(0) for m in _LIBM.finditer(ir)})
    assert not calls, f"libm or FMA in compiled code: {calls}"
    assert re.search(r"@llvm\.sqrt\.f64", ir)  # sqrt is correctly rounded: the one allowed


_C_LIBRARY = textwrap.dedent("""
    import sys
    import wmrtrack as w
    from wmrtrack.engine.batch import Batch
    sc = w.load_scenario(sys.argv[1])
    sc = sc.replace(simulation=sc.simulation.model_copy(update={"t_final": 0.01}))
    w.simulate(sc)
    print(Batch.from_scenario(sc).kernel().library)
""")
_TRANSCENDENTAL = re.compile(r"^(sin|cos|tan|asin|acos|atan|atan2|sinh|cosh|tanh|exp|exp2|expm1|log|log2|"
                             r"log10|log1p|pow|hypot|erf|erfc|fma|sincos|cbrt|lgamma|tgamma)f?$")


@pytest.mark.skipif(shutil.which("nm") is None, reason="no nm (binutils) on PATH")
def test_the_c_engine_imports_no_libm_transcendental_and_records_its_flags(tmp_path):
    """The C engine's form of the check above: the shared library of the
    paper's kernel, built afresh, imports no transcendental function of libm
    (``nm -D``), exports its entry point, and its cache entry records the
    flags it was built with: no contraction, no fast-math."""
    env = _child_env({}, tmp_path / "numba")
    env["WMRTRACK_CACHE_DIR"] = str(tmp_path / "wmrtrack")
    r = subprocess.run([sys.executable, "-c", _C_LIBRARY, str(ROOT / "scenarios" / "paper_uncertain.toml")],
                       env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    library = Path(r.stdout.strip().splitlines()[-1])
    assert library.parent.parent == tmp_path / "wmrtrack" and library.suffix == ".so"
    undefined = subprocess.run(["nm", "-D", "--undefined-only", library], capture_output=True, text=True)
    defined = subprocess.run(["nm", "-D", "--defined-only", library], capture_output=True, text=True)
    assert undefined.returncode == 0 and defined.returncode == 0, undefined.stderr + defined.stderr
    imports = {line.split()[-1].split("@")[0] for line in undefined.stdout.splitlines() if line.strip()}
    assert not {name for name in imports if _TRANSCENDENTAL.match(name)}, sorted(imports)
    assert "wmrtrack_kernel" in defined.stdout.split()
    info = json.loads(library.with_suffix(".json").read_text())
    assert info["engine"] == "c" and "-ffp-contract=off" in info["flags"]
    assert not [f for f in info["flags"] if f in ("-ffast-math", "-Ofast", "-funsafe-math-optimizations")]


def test_a_sweep_on_workers_without_fma_equals_the_in_process_sweep(tmp_path):
    """``--workers 2`` under (b) (spawned workers inherit the environment), and
    the in-process sweep in the normal one: the same points.csv."""
    from determinism_outputs import sweep_scenario

    scenario = tmp_path / "sweep.toml"
    scenario.write_text(sweep_scenario().to_toml())
    outs = {}
    for name, extra, workers in (("normal", {}, []), ("no_fma", ENVIRONMENTS["glibc_no_fma"], ["--workers", "2"])):
        out = tmp_path / name
        r = subprocess.run(command("sweep", scenario, "--out", out, *workers),
                           env=_child_env(extra), capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stderr[-3000:]
        outs[name] = (out / "points.csv").read_text().splitlines()
    assert len(outs["normal"]) == 7 and outs["normal"][0].startswith("point,")  # the header first
    assert outs["no_fma"] == outs["normal"]
