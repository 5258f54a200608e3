"""uint64 in the C translator (wmrtrack.compile.translate): numba's typing rules,
and the counter-based random numbers (wmrtrack.model.random) with the sensor and
the disturbance that draw them.

Everything is translated, compiled with the system gcc (and clang when it is on
PATH) with -Wall -Wextra -Werror -pedantic, loaded with ctypes and compared with
numba's compiled functions bit for bit, the return types included.  Each
comparison is shown to catch a wrong rule: the draws vary, and C built with a
deliberately wrong rule (signed shifts, fptoui through int64, uint64 op int64
as float64) differs from numba.
"""

from __future__ import annotations

import ast
import ctypes
import importlib
import itertools
import math
import platform
import shutil
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from wmrtrack.compile.translate import B, ExportError, F, I, Translator, Tup, U, arr, c_int
from wmrtrack.model import plants, sensors
from wmrtrack.model import random as wrandom
from wmrtrack.model.plants import PLANT
from wmrtrack.model.sensors import SENSOR

WARN = ["-Wall", "-Wextra", "-Werror", "-pedantic"]
BASE = ["-std=c99", "-O2", "-ffp-contract=off", "-fPIC", "-shared"]
COMPILERS = [c for c in ("gcc", "clang") if shutil.which(c)]
if not COMPILERS:
    pytest.skip("no gcc or clang on PATH", allow_module_level=True)

CTYPE = {F: ctypes.c_double, I: ctypes.c_int64, U: ctypes.c_uint64, B: ctypes.c_int}
NUMBA_TYPE = {"float64": F, "int64": I, "uint64": U, "bool": B}
_BUILT = itertools.count()


def compile_c(tr: Translator, wrappers: str, folder: Path, cc: str, warn: bool = True) -> ctypes.CDLL:
    """The translator's functions and ``wrappers`` as a shared library (a fresh file each time)."""
    src = ("#include <math.h>\n#include <stdint.h>\n\n" + tr.helper_source() + "\n\n" + tr.source()
           + "\n" + wrappers)
    return compile_text(src, folder, cc, warn)


def compile_text(src: str, folder: Path, cc: str, warn: bool = True) -> ctypes.CDLL:
    k = next(_BUILT)
    c = folder / f"u64_{k}.c"
    c.write_text(src)
    lib = folder / f"u64_{k}.so"
    flags = BASE + (WARN if warn else ["-w"])
    run = subprocess.run([cc, *flags, str(c), "-o", str(lib), "-lm"], check=False, capture_output=True,
                         text=True)
    assert run.returncode == 0, run.stderr
    return ctypes.CDLL(str(lib))


def no_avx512() -> bool:
    """Whether numba's fptoui is the x86-64 lowering without AVX-512 (that of wmr__touint)."""
    if platform.machine() not in ("x86_64", "AMD64"):
        return False
    try:
        return "avx512f" not in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False


# ---- the typing rules, one small function each --------------------------------------

RULES_HEAD = '''\
import math

import numpy as np

from wmrtrack.jit import njit

K = np.uint64(0xFFFFFFFFFFFFFFFF)
BIG = 2**63 + 12345
ONE = np.uint64(1)


@njit
def sm(z):
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    return z ^ (z >> np.uint64(31))
'''

RULES = {
    "UU": [
        "a + b", "a - b", "a * b", "a ^ b", "a | b", "a & b",
        "a // (b | ONE)", "a % (b | ONE)", "a / (b | ONE)",
        "a < b", "a <= b", "a == b", "a != b", "a > b", "a >= b",
        "a >> (b & np.uint64(63))", "a << (b & np.uint64(63))", "a >> b", "a << b",
        "min(a, b)", "max(a, b)", "a if a < b else b", "-a + b", "~a ^ b", "+a", "abs(a)",
        "int(a) + b", "float(a) + float(b)", "np.int64(a)", "np.float64(a) - np.float64(b)",
        "np.uint64(a) * b", "a ^ K", "a + BIG", "a < BIG", "a * np.uint64(0x9E3779B97F4A7C15)",
        "a >> np.uint64(33)", "math.sqrt(a)", "round(a)", "not a", "1.0 if a else 2.0",
        "sm(a) ^ b", "(a + b, a ^ b)",
        "z = a\n    z ^= b\n    z += b\n    z *= a\n    z >>= np.uint64(7)\n    return z",
        "z = a\n    for k in range(5):\n        z = z * b + np.uint64(k)\n    return z",
        "if a:\n        return a\n    return b",
        "if a > b:\n        return a - b\n    return b - a",
    ],
    "UI": [
        "a + b", "a - b", "a * b", "b - a", "a ^ b", "a | b", "a & b",
        "a // ((b & 1023) + 1)", "a % ((b & 1023) + 1)", "a / ((b & 1023) + 1)",
        "b // ((a & np.uint64(1023)) + ONE)", "a < b", "a == b", "a >= b", "a != b",
        "a >> (b & 63)", "a << (b & 63)", "a >> b", "b >> (a & np.uint64(63))",
        "min(a, b)", "max(a, b)", "a if b > 0 else b", "a + 1", "a * 3", "a - 1", "a ^ 5",
        "a == 5", "a > 0", "np.uint64(b)", "np.uint64(b) + a", "np.uint64(b) ^ a",
        "np.float64(b) + np.float64(a)", "a + np.uint64(-1)", "sm(np.uint64(b)) ^ a",
        "z = a\n    z ^= np.uint64(b)\n    return z",
        "if b > 0:\n        return a\n    return b",
    ],
    "UF": [
        "a + b", "a - b", "a * b", "b / (a | ONE)", "a < b", "a == b", "a >= b",
        "min(a, b)", "max(a, b)", "a if b > 0.0 else b", "b + np.float64(a)", "a % 3.5",
        "b % (a | ONE)", "a * 1.1102230246251565e-16",
    ],
    "UB": [
        "a + b", "a & b", "a ^ b", "a >> b", "a << b", "a == b", "a < b", "min(a, b)",
        "a if b else np.uint64(7)", "a // (b + 1)", "np.uint64(b) + a",
    ],
    "F": ["np.uint64(a)", "np.uint64(a) >> np.uint64(1)", "np.int64(a)", "np.uint64(a) + np.uint64(a)"],
}

_RNG = np.random.default_rng(20261224)
U_VALS = [0, 1, 2, 3, 11, 63, 64, 65, 2**32 - 1, 2**32, 2**53 + 1, 2**63 - 1, 2**63, 2**63 + 1,
          2**64 - 2, 2**64 - 1] + [int(x) for x in _RNG.integers(0, 2**64, 10, dtype=np.uint64)]
I_VALS = [0, 1, -1, 2, -2, 5, 63, 64, 2**31, 2**53 + 1, 2**62, 2**63 - 1, -(2**63), -(2**63) + 1] + [
    int(x) for x in _RNG.integers(-(2**63), 2**63, 8, dtype=np.int64)]
F_VALS = [0.5, -0.5, 1.5, -1.5, 3.0, 2.0**53, 2.0**63, 2.0**64, 1e300, -1e300, math.inf, -math.inf,
          math.nan] + [float(x) for x in _RNG.normal(0.0, 1e10, 6)]
F_IN = [0.0, -0.0, 0.25, 0.999, -0.75, 1.0, 1.5, 2.0**32, 2.0**52 + 0.5, 2.0**53, 2.0**63 - 1024,
        2.0**63, 2.0**63 + 2048, 2.0**64 - 2048] + [float(x) for x in _RNG.uniform(0, 2.0**64, 8)]
F_OUT = [-1.0, -1.5, -(2.0**63), -1e19, 2.0**64, 3e19, math.inf, -math.inf, math.nan]
"""float -> uint64 out of [0, 2^64): numba's bits are the CPU's (checked on x86-64 without AVX-512)."""

PY = {U: np.uint64, I: np.int64, F: float, B: bool}


def _args(sig: str):
    vals = {"U": U_VALS, "I": I_VALS, "F": F_VALS, "B": [False, True]}
    if sig == "F":
        return [(x,) for x in F_IN]
    return list(itertools.product(*(vals[c] for c in sig)))


def _body(expr: str) -> str:
    return expr if "\n" in expr else f"return {expr}"


@pytest.fixture(scope="module")
def rules(tmp_path_factory):
    """The module of rule functions: (name, sig, expr) -> its function."""
    folder = tmp_path_factory.mktemp("u64rules")
    src = [RULES_HEAD]
    index = {}
    for sig, exprs in RULES.items():
        for k, expr in enumerate(exprs):
            name = f"r_{sig.lower()}_{k}"
            params = ", ".join("ab"[: len(sig)])
            src.append(f"\n\ndef {name}({params}):\n    {_body(expr)}\n")
            index[name] = (sig, expr)
    (folder / "u64_rules_mod.py").write_text("".join(src))
    sys.path.insert(0, str(folder))
    try:
        mod = importlib.import_module("u64_rules_mod")
    finally:
        sys.path.remove(str(folder))
    return mod, index


_DISPATCHERS: dict = {}


def _dispatcher(mod, name):
    if name not in _DISPATCHERS:
        _DISPATCHERS[name] = numba.njit(getattr(mod, name))
    return _DISPATCHERS[name]


def _rules_library(mod, index, folder, cc, warn=True):
    """Translate every rule function; the library and name -> (Function, argtypes)."""
    tr = Translator()
    fns, wrappers = {}, []
    for name, (sig, _) in index.items():
        types_ = [{"U": U, "I": I, "F": F, "B": B}[c] for c in sig]
        f = tr.function(getattr(mod, name), types_)
        fns[name] = (f, types_)
        params = ", ".join(f"{t} x{k}" for k, t in enumerate(types_))
        call = ", ".join(f"x{k}" for k in range(len(types_)))
        if isinstance(f.ret, Tup):
            outs = ", ".join(f"{t} *o{k}" for k, t in enumerate(f.ret))
            ptrs = ", ".join(f"o{k}" for k in range(len(f.ret)))
            wrappers.append(f"void e_{name}({params}, {outs}) {{ {f.cname}({call}, {ptrs}); }}")
        else:
            wrappers.append(f"{f.ret} e_{name}({params}) {{ return {f.cname}({call}); }}")
    so = compile_c(tr, "\n".join(wrappers) + "\n", folder, cc, warn)
    for name, (f, types_) in fns.items():
        e = getattr(so, f"e_{name}")
        e.argtypes = [CTYPE[t] for t in types_] + (
            [ctypes.POINTER(CTYPE[t]) for t in f.ret] if isinstance(f.ret, Tup) else [])
        e.restype = None if isinstance(f.ret, Tup) else CTYPE[f.ret]
    return so, fns


def _key(x, t):
    """A value as comparable bits: floats by their hex (NaN as such), the rest as ints."""
    if t == F:
        x = float(x)
        return "nan" if math.isnan(x) else x.hex()
    return int(bool(x)) if t == B else int(x)


def _c_call(e, f, args):
    if isinstance(f.ret, Tup):
        outs = [CTYPE[t]() for t in f.ret]
        e(*args, *[ctypes.byref(o) for o in outs])
        return tuple(_key(o.value, t) for o, t in zip(outs, f.ret))
    return _key(e(*args), f.ret)


def _numba_call(disp, f, types_, args):
    r = disp(*[PY[t](a) for t, a in zip(types_, args)])
    if isinstance(f.ret, Tup):
        return tuple(_key(x, t) for x, t in zip(r, f.ret))
    return _key(r, f.ret)


def _rule_mismatches(mod, index, so, fns, only=None):
    """name -> [(args, C, numba)] where they differ, and the names whose types differ."""
    bad, types_bad = {}, []
    for name, (f, types_) in fns.items():
        if only is not None and name not in only:
            continue
        disp = _dispatcher(mod, name)
        e = getattr(so, f"e_{name}")
        for args in _args(index[name][0]):
            got = _c_call(e, f, args)
            want = _numba_call(disp, f, types_, args)
            if got != want:
                bad.setdefault(name, []).append((args, got, want))
        ret = disp.nopython_signatures[0].return_type
        if isinstance(ret, numba.types.BaseTuple):
            nt = Tup(NUMBA_TYPE[str(t)] for t in ret)
        else:
            nt = NUMBA_TYPE[str(ret)]
        if nt != f.ret:
            types_bad.append((name, index[name][1], f.ret, nt))
    return bad, types_bad


@pytest.mark.parametrize("cc", COMPILERS)
def test_uint64_rules_give_numbas_types_and_bits(rules, tmp_path, cc):
    mod, index = rules
    so, fns = _rules_library(mod, index, tmp_path, cc)
    bad, types_bad = _rule_mismatches(mod, index, so, fns)
    assert not types_bad, types_bad
    assert not bad, {index[k][1]: v[:3] for k, v in bad.items()}
    # the rules are exercised: every kind of result type occurs, and the results vary
    rets = {f.ret for f, _ in fns.values()}
    assert {U, I, F, B} <= rets
    f, _ = fns["r_uu_0"]
    sums = {_c_call(so.e_r_uu_0, f, a) for a in _args("UU")}
    assert len(sums) > 300


def test_the_rules_catch_the_float64_rule_for_uint64_with_int64(rules, tmp_path, monkeypatch):
    """uint64 op int64 typed float64 (numpy's promotion, not numba's arithmetic): caught."""
    mod, index = rules
    real = Translator._binop_type

    def wrong(self, ctx, op, a, b, node):
        t = real(self, ctx, op, a, b, node)
        return F if {a, b} == {U, I} and t == I and not isinstance(op, (ast.LShift, ast.RShift)) else t

    monkeypatch.setattr(Translator, "_binop_type", wrong)
    only = {n for n, (sig, e) in index.items() if sig == "UI" and e in ("a + b", "a * b", "a + 1")}
    so, fns = _rules_library(mod, {n: index[n] for n in only}, tmp_path, COMPILERS[0])
    bad, types_bad = _rule_mismatches(mod, index, so, fns, only)
    assert len(types_bad) == len(only)  # numba says int64
    assert set(bad) == only  # and the bits differ (large values)


@pytest.mark.parametrize("cc", COMPILERS[:1])
def test_float_to_uint64_out_of_range_is_x86s(rules, tmp_path, cc):
    """np.uint64(x) for x outside [0, 2^64): the bits of numba's fptoui on x86-64
    without AVX-512 (the C helper's, documented); elsewhere only in range matches."""
    if not no_avx512():
        pytest.skip("numba's out-of-range fptoui is the CPU's: checked on x86-64 without AVX-512")
    mod, index = rules
    so, _ = _rules_library(mod, {"r_f_0": index["r_f_0"]}, tmp_path, cc)
    disp = _dispatcher(mod, "r_f_0")
    got = [so.e_r_f_0(x) for x in F_OUT]
    assert got == [int(disp(x)) for x in F_OUT]
    assert len(set(got)) >= 2  # 2^63 (NaN, overflow) and all ones (-1.5)


# ---- refusals: one line naming the construct, the file and the line ------------------

@pytest.mark.parametrize("body, at, what", [
    ("    z = np.uint64(a)\n    z = z + 1\n    return z", 1, "'z' holding a uint64"),
    ("    return np.uint64(a) ** 2", 0, "** on a uint64"),
    ("    return math.floor(np.uint64(a))", 0, "math.floor of a uint64"),
    ("    return np.uint64(a, a)", 0, "np.uint64() of 2 arguments"),
    ("    return np.uint32(a)", 0, "np.uint32"),
    ("    return a + U32", 0, "'U32' (uint32"),
    ("    s = 0\n    for k in range(np.uint64(a)):\n        s += k\n    return s", 1, "range() of a uint64"),
    ("    return np.uint64(a) >> 1.5", 0, "a bitwise operation on a float"),
    ("    return np.uint64(a) // 2.0", 0, "// on floats"),
    ("    return a + 18446744073709551616", 0, "beyond 64 bits"),
])
def test_a_uint64_construct_outside_the_subset_is_one_line(tmp_path, body, at, what):
    name = f"u64_refused_{abs(hash(body)) % 10**8}"
    path = tmp_path / f"{name}.py"
    path.write_text("import math\n\nimport numpy as np\n\nU32 = np.uint32(5)\n\n\n"
                    f"def law(a):\n{body}\n")  # the body's first line is line 9
    sys.path.insert(0, str(tmp_path))
    try:
        law = importlib.import_module(name).law
    finally:
        sys.path.remove(str(tmp_path))
    with pytest.raises(ExportError) as err:
        Translator().function(law, [I])
    msg = str(err.value)
    assert "\n" not in msg and what in msg and msg.startswith(f"{path}:{9 + at}: cannot export"), msg


# ---- the random numbers and their callers ------------------------------------------

def _random_inputs():
    rng = np.random.default_rng(7)
    seed_e = [0.0, 1.0, 2.0, 0.5, 3.7, 12345.0, 2.0**32 - 1, 2.0**53, float(2**63 - 1), 2.0**64 - 2048]
    stream_e = [0.0, 1.0, 2.0**31, 2.0**53, float(2**63 - 1)]
    n_e = [0, 1, 2, 2**31, 2**62, 2**63 - 1, -1, -(2**63)]
    ch_e = [0, 1, 2, 3, 4, 5, 9, 2**31, 2**40]
    grid = np.array(list(itertools.product(seed_e, stream_e, n_e, ch_e)), dtype=object)
    m = 30000
    seed = np.concatenate([grid[:, 0].astype(np.float64), rng.integers(0, 2**32, m).astype(np.float64)])
    stream = np.concatenate([grid[:, 1].astype(np.float64), rng.integers(0, 10**6, m).astype(np.float64)])
    n = np.concatenate([grid[:, 2].astype(np.int64), rng.integers(0, 10**9, m, dtype=np.int64)])
    ch = np.concatenate([grid[:, 3].astype(np.int64), rng.integers(0, 10, m, dtype=np.int64)])
    t = np.concatenate([np.arange(2000) * 0.01, np.arange(300) / 3.0, rng.uniform(0, 1e4, 3000),
                        [0.0, 1e-12]])
    period = np.concatenate([np.full(2000, 0.01), np.full(300, 1.0 / 3.0),
                             rng.choice([1e-3, 0.01, 0.2, 1.0], 3002)])
    return seed, stream, n, ch, t, period


@numba.njit
def _numba_draws(seed, stream, n, ch, t, period, u, g, h, s, k):
    for j in range(seed.size):
        u[j] = wrandom.uniform(seed[j], stream[j], n[j], ch[j])
        g[j] = wrandom.gauss(seed[j], stream[j], n[j], ch[j])
        h[j] = wrandom.hash64(seed[j], stream[j], n[j], ch[j])
        s[j] = wrandom.splitmix64(np.uint64(n[j]))
    for j in range(t.size):
        k[j] = wrandom.sample_index(t[j], period[j])


def _sensor_rows():
    rows = []
    for seed, stream, period in [(5.0, 0.0, 0.01), (0.0, 0.0, 0.001), (2.0**32 - 1, 7.0, 1.0 / 3.0),
                                 (12345.0, 2.0**31, 0.05), (1.0, 999.0, 0.2)]:
        r = np.zeros(len(SENSOR))
        r[SENSOR.noise_position], r[SENSOR.noise_heading] = 0.1, 0.02
        r[SENSOR.noise_velocity], r[SENSOR.noise_omega] = 0.05, 0.03
        r[SENSOR.period], r[SENSOR.seed], r[SENSOR.stream] = period, seed, stream
        rows.append(r)
    return np.array(rows)


def _plant_rows():
    rows = []
    for kind, seed, stream, freq in [(3.0, 0.0, 0.0, 2.0), (3.0, 7.0, 3.0, 0.5),
                                     (3.0, 2.0**32 - 1, 2.0**31, 10.0), (3.0, 42.0, 1.0, 1.0 / 3.0),
                                     (2.0, 0.0, 0.0, 1.5), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)]:
        r = np.zeros(len(plants.PLANT_FIELDS + plants.EFFECT_PLANT_FIELDS))
        r[PLANT.mass], r[PLANT.inertia], r[PLANT.wheel_radius], r[PLANT.half_axle] = 4.0, 2.5, 0.05, 0.2
        r[PLANT.coulomb_force], r[PLANT.viscous_force] = 0.3, 0.1
        r[PLANT.coulomb_torque], r[PLANT.viscous_torque] = 0.05, 0.02
        r[PLANT.disturbance_kind], r[PLANT.disturbance_force], r[PLANT.disturbance_torque] = kind, 1.5, 0.4
        r[PLANT.disturbance_frequency], r[PLANT.disturbance_phase] = freq, 0.3
        r[PLANT.disturbance_seed], r[PLANT.stream] = seed, stream
        rows.append(r)
    return np.array(rows)


def _times_states(m=1500):
    rng = np.random.default_rng(11)
    t = np.concatenate([np.arange(m) * 0.001, rng.uniform(0, 300.0, m), np.arange(40) * 0.01 + 1e-13])
    st = rng.normal(0.0, 1.0, (t.size, 6))
    return t, st


@numba.njit
def _numba_components(t, st, NP, PP, so, do, po):
    for r in range(NP.shape[0]):
        for j in range(t.size):
            a = sensors.noisy_sensor(t[j], st[j, 0], st[j, 1], st[j, 2], st[j, 3], st[j, 4], NP, r)
            for c in range(5):
                so[r, j, c] = a[c]
    for r in range(PP.shape[0]):
        for j in range(t.size):
            d = plants.disturbance(t[j], PP, r)
            p = plants.effects_plant(t[j], st[j, 0], st[j, 1], st[j, 2], st[j, 3], st[j, 4], PP, r)
            do[r, j, 0], do[r, j, 1] = d[0], d[1]
            po[r, j, 0], po[r, j, 1] = p[0], p[1]


@pytest.fixture(scope="module")
def draws():
    """The inputs and numba's outputs (the random functions, the sensor, the disturbance)."""
    seed, stream, n, ch, t, period = _random_inputs()
    u, g = np.empty(seed.size), np.empty(seed.size)
    h, s = np.empty(seed.size, np.uint64), np.empty(seed.size, np.uint64)
    k = np.empty(t.size, np.int64)
    _numba_draws(seed, stream, n, ch, t, period, u, g, h, s, k)
    ts, st = _times_states()
    NP, PP = _sensor_rows(), _plant_rows()
    so = np.empty((NP.shape[0], ts.size, 5))
    do = np.empty((PP.shape[0], ts.size, 2))
    po = np.empty((PP.shape[0], ts.size, 2))
    _numba_components(ts, st, NP, PP, so, do, po)
    return {"in": (seed, stream, n, ch, t, period, ts, st, NP, PP),
            "numba": {"u": u, "g": g, "h": h, "s": s, "k": k, "sensor": so, "disturbance": do, "plant": po}}


WRAPPERS = """
void many_draws(int64_t len, const double *seed, const double *stream, const int64_t *n,
                const int64_t *ch, double *u, double *g, uint64_t *h, uint64_t *s)
{{
    int64_t j;
    for (j = 0; j < len; j++) {{
        u[j] = {uniform}(seed[j], stream[j], n[j], ch[j]);
        g[j] = {gauss}(seed[j], stream[j], n[j], ch[j]);
        h[j] = {hash}(seed[j], stream[j], n[j], ch[j]);
        s[j] = {splitmix}((uint64_t)n[j]);
    }}
}}

void many_index(int64_t len, const double *t, const double *period, int64_t *k)
{{
    int64_t j;
    for (j = 0; j < len; j++) k[j] = {sample_index}(t[j], period[j]);
}}

void many_components(int64_t nt, const double *t, const double *st, const double *NP, int64_t nr,
                     int64_t nc, const double *PP, int64_t pr, int64_t pc, double *so, double *dout,
                     double *po)
{{
    int64_t r, j;
    for (r = 0; r < nr; r++)
        for (j = 0; j < nt; j++) {{
            const double *x = st + 6 * j;
            double *o = so + 5 * (r * nt + j);
            {sensor}(t[j], x[0], x[1], x[2], x[3], x[4], NP, nr, nc, r, o, o + 1, o + 2, o + 3, o + 4);
        }}
    for (r = 0; r < pr; r++)
        for (j = 0; j < nt; j++) {{
            const double *x = st + 6 * j;
            double *d = dout + 2 * (r * nt + j), *p = po + 2 * (r * nt + j);
            {disturbance}(t[j], PP, pr, pc, r, d, d + 1);
            {plant}(t[j], x[0], x[1], x[2], x[3], x[4], PP, pr, pc, r, p, p + 1);
        }}
}}
"""


def random_translation() -> tuple[Translator, str]:
    """The translator holding the random functions and their callers, and the C wrappers."""
    tr = Translator()
    names = {
        "uniform": tr.function(wrandom.uniform, [F, F, I, I]).cname,
        "gauss": tr.function(wrandom.gauss, [F, F, I, I]).cname,
        "hash": tr.function(wrandom.hash64, [F, F, I, I]).cname,
        "splitmix": tr.function(wrandom.splitmix64, [U]).cname,
        "sample_index": tr.function(wrandom.sample_index, [F, F]).cname,
        "sensor": tr.function(sensors.noisy_sensor, [F, F, F, F, F, F, arr(2), I]).cname,
        "disturbance": tr.function(plants.disturbance, [F, arr(2), I]).cname,
        "plant": tr.function(plants.effects_plant, [F, F, F, F, F, F, arr(2), I]).cname,
    }
    return tr, WRAPPERS.format(**names)


def _ptr(a, ct=ctypes.c_double):
    return a.ctypes.data_as(ctypes.POINTER(ct))


def run_c(so, d):
    seed, stream, n, ch, t, period, ts, st, NP, PP = d["in"]
    u, g = np.empty(seed.size), np.empty(seed.size)
    h, s = np.empty(seed.size, np.uint64), np.empty(seed.size, np.uint64)
    k = np.empty(t.size, np.int64)
    i64, u64 = ctypes.c_int64, ctypes.c_uint64
    so.many_draws(i64(seed.size), _ptr(seed), _ptr(stream), _ptr(n, i64), _ptr(ch, i64), _ptr(u), _ptr(g),
                  _ptr(h, u64), _ptr(s, u64))
    so.many_index(i64(t.size), _ptr(t), _ptr(period), _ptr(k, i64))
    st = np.ascontiguousarray(st)
    sens = np.empty((NP.shape[0], ts.size, 5))
    dist = np.empty((PP.shape[0], ts.size, 2))
    plant = np.empty((PP.shape[0], ts.size, 2))
    so.many_components(i64(ts.size), _ptr(ts), _ptr(st), _ptr(NP), i64(NP.shape[0]), i64(NP.shape[1]),
                       _ptr(PP), i64(PP.shape[0]), i64(PP.shape[1]), _ptr(sens), _ptr(dist), _ptr(plant))
    return {"u": u, "g": g, "h": h, "s": s, "k": k, "sensor": sens, "disturbance": dist, "plant": plant}


def differing(got, want) -> dict[str, float]:
    """name -> the fraction of values whose bits differ (floats compared as uint64 bits)."""
    out = {}
    for name in want:
        a, b = np.ascontiguousarray(got[name]), np.ascontiguousarray(want[name])
        if a.dtype == np.float64:
            a, b = a.view(np.uint64), b.view(np.uint64)
        frac = float(np.mean(a != b))
        if frac:
            out[name] = frac
    return out


@pytest.mark.parametrize("cc", COMPILERS)
def test_random_numbers_sensor_and_disturbance_are_numbas_bit_for_bit(draws, tmp_path, cc):
    tr, wrappers = random_translation()
    so = compile_c(tr, wrappers, tmp_path, cc)
    got = run_c(so, draws)
    assert differing(got, draws["numba"]) == {}
    # the draws are not constants: they vary between samples, streams, channels
    want = draws["numba"]
    u, g = want["u"], want["g"]
    assert u.min() > 0.0 and u.max() <= 1.0 and abs(u.mean() - 0.5) < 0.01
    rand = slice(-30000, None)  # the random inputs (the grid repeats some: seeds 0.5 and 0.0 are one)
    assert np.unique(u[rand]).size > 0.999 * 30000 and np.unique(want["h"][rand]).size > 0.999 * 30000
    assert abs(g.mean()) < 0.03 and abs(g.std() - 1.0) < 0.03
    assert np.unique(want["k"]).size > 2000
    st, NP, PP = draws["in"][-3:]
    noise = want["sensor"] - st[None, :, :5]
    for r in range(NP.shape[0]):
        for c in range(5):
            assert np.unique(noise[r, :, c]).size > 100, (r, c)
        assert not np.allclose(noise[r], noise[(r + 1) % NP.shape[0]])
    rnd = PP[:, PLANT.disturbance_kind] == 3.0
    for r in np.flatnonzero(rnd):
        for c in range(2):
            assert np.unique(want["disturbance"][r, :, c]).size > 500, (r, c)
    assert np.all(want["disturbance"][PP[:, PLANT.disturbance_kind] == 0.0] == 0.0)


def test_random_c_holds_the_constants_exactly_and_no_warning_with_its_headers(tmp_path):
    tr, _ = random_translation()
    src = tr.source()
    for c in ("UINT64_C(0x9E3779B97F4A7C15)", "UINT64_C(0xBF58476D1CE4E5B9)",
              "UINT64_C(0x94D049BB133111EB)", ">> UINT64_C(30)", ">> UINT64_C(27)", ">> UINT64_C(31)",
              ">> UINT64_C(11)", "wmr__touint(seed)"):
        assert c in src, c
    assert "static uint64_t wmr_random_splitmix64(uint64_t z)" in src


@pytest.mark.parametrize("mutation, names", [
    (("uint64_t", "int64_t"), {"u", "g", "h", "s", "sensor", "disturbance", "plant"}),  # signed shifts
    (("wmr__touint(", "(uint64_t)wmr__toint("), {"u", "g", "h"}),  # fptoui through fptosi
    ((">> UINT64_C(11)", ">> UINT64_C(12)"), {"u", "g", "sensor", "disturbance", "plant"}),
])
def test_a_wrong_rule_in_the_random_c_is_caught(draws, tmp_path, mutation, names):
    """The comparison catches a wrong rule: C built with one differs from numba."""
    tr, wrappers = random_translation()
    body = tr.source()
    old, new = mutation
    assert old in body
    helpers = tr.helper_source()
    src = ("#include <math.h>\n#include <stdint.h>\n\n" + helpers + "\n\n" + body.replace(old, new)
           + "\n" + wrappers)
    so = compile_text(src, tmp_path, COMPILERS[0], warn=False)
    bad = differing(run_c(so, draws), draws["numba"])
    assert set(bad) >= names, bad
    if "g" in names and old != "wmr__touint(":
        assert bad["u"] > 0.5  # most draws, not an edge case


# ---- on ARM (32-bit armhf, aarch64) under qemu, as the export's targets ------------

def _tool(*names):
    missing = [n for n in names if shutil.which(n) is None]
    return pytest.mark.skipif(bool(missing), reason=f"{', '.join(missing)} not installed")


def _c_array(ctype: str, name: str, values) -> str:
    if ctype == "double":
        items = [float(v).hex() for v in np.ravel(values)]
    else:
        items = [c_int(int(v)) for v in np.ravel(values)]
    return f"static const {ctype} {name}[] = {{{', '.join(items)}}};\n"


@pytest.mark.parametrize("gcc, qemu", [
    pytest.param(gcc, qemu, marks=_tool(gcc, qemu))
    for gcc, qemu in (("arm-linux-gnueabihf-gcc", "qemu-arm"), ("aarch64-linux-gnu-gcc", "qemu-aarch64"))
])
def test_on_linux_arm_under_qemu_the_draws_are_numbas(draws, tmp_path, gcc, qemu):
    seed, stream, n, ch, *_, ts, st, NP, PP = draws["in"]
    pick = np.r_[0:4000, seed.size - 1000 : seed.size]  # the edge grid and random inputs
    tpick = np.r_[0:200, ts.size - 100 : ts.size]
    want = draws["numba"]
    tr, wrappers = random_translation()
    data = (_c_array("double", "SEED", seed[pick]) + _c_array("double", "STREAM", stream[pick])
            + _c_array("int64_t", "N", n[pick]) + _c_array("int64_t", "CH", ch[pick])
            + _c_array("double", "TS", ts[tpick]) + _c_array("double", "ST", st[tpick])
            + _c_array("double", "NP", NP) + _c_array("double", "PP", PP))
    main = f"""
#include <inttypes.h>
#include <stdio.h>
#include <string.h>

{data}
#define ND {pick.size}
#define NT {tpick.size}
#define NR {NP.shape[0]}
#define PR {PP.shape[0]}
static double u[ND], g[ND], so[NR * NT * 5], dd[PR * NT * 2], po[PR * NT * 2];
static uint64_t h[ND], s[ND];

static uint64_t bits(double x) {{ uint64_t b; memcpy(&b, &x, sizeof b); return b; }}

int main(void)
{{
    int64_t j;
    many_draws(ND, SEED, STREAM, N, CH, u, g, h, s);
    many_components(NT, TS, ST, NP, NR, {NP.shape[1]}, PP, PR, {PP.shape[1]}, so, dd, po);
    for (j = 0; j < ND; j++)
        printf("%016" PRIx64 " %016" PRIx64 " %016" PRIx64 " %016" PRIx64 "\\n",
               bits(u[j]), bits(g[j]), h[j], s[j]);
    for (j = 0; j < NR * NT * 5; j++) printf("%016" PRIx64 "\\n", bits(so[j]));
    for (j = 0; j < PR * NT * 2; j++) printf("%016" PRIx64 " %016" PRIx64 "\\n", bits(dd[j]), bits(po[j]));
    return 0;
}}
"""
    src = ("#include <math.h>\n#include <stdint.h>\n\n" + tr.helper_source() + "\n\n" + tr.source()
           + wrappers + main)
    (tmp_path / "arm.c").write_text(src)
    exe = tmp_path / f"arm.{qemu}"
    subprocess.run([gcc, "-std=c99", "-O2", "-ffp-contract=off", *WARN, "-Wno-overlength-strings", "-static",
                    str(tmp_path / "arm.c"), "-o", str(exe), "-lm"], check=True, capture_output=True)
    lines = subprocess.run([qemu, str(exe)], check=True, capture_output=True, text=True,
                           timeout=300).stdout.splitlines()

    def hexes(a):
        a = np.ascontiguousarray(a)
        return [f"{int(x):016x}" for x in (a.view(np.uint64) if a.dtype == np.float64 else a).ravel()]

    nd, nt = pick.size, tpick.size
    rows = [" ".join(r) for r in zip(hexes(want["u"][pick]), hexes(want["g"][pick]), hexes(want["h"][pick]),
                                     hexes(want["s"][pick]))]
    assert lines[:nd] == rows
    assert lines[nd : nd + NP.shape[0] * nt * 5] == hexes(want["sensor"][:, tpick])
    pairs = [f"{a} {b}" for a, b in zip(hexes(want["disturbance"][:, tpick]), hexes(want["plant"][:, tpick]))]
    assert lines[nd + NP.shape[0] * nt * 5 :] == pairs
