"""wmrtrack.compile.pmath: the portable math functions.

* accuracy: <= 1 ulp against mpmath (128 bits) on 10**4 random arguments
  per function over its stated range, evaluated by the compiled functions;
* special values (zeros, infinities, NaN, quadrants, overflow, underflow);
* the compiled functions give the bits of the same source run as plain
  Python (no contraction, no reassociation by the compiler), and
  ``sincos(x) == (sin(x), cos(x))`` bit for bit;
* the same bits in a child process that plays another CPU (glibc without
  AVX/AVX2/FMA, numba compiling for a generic x86-64).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numba import njit

mpmath = pytest.importorskip("mpmath")

from wmrtrack.compile import pmath as P  # noqa: E402

mp = mpmath.mp
N = 10_000
SRC = Path(P.__file__)


# ------------------------------------------------------------ helpers

def _loop1(f):
    @njit
    def run(xs):
        out = np.empty_like(xs)
        for i in range(xs.size):
            out[i] = f(xs[i])
        return out
    return run


def _loop2(f):
    @njit
    def run(ys, xs):
        out = np.empty_like(xs)
        for i in range(xs.size):
            out[i] = f(ys[i], xs[i])
        return out
    return run


@njit
def _sincos_loop(xs):
    s = np.empty_like(xs)
    c = np.empty_like(xs)
    for i in range(xs.size):
        s[i], c[i] = P.sincos(xs[i])
    return s, c


LOOPS = {}


def compiled(name):
    """A compiled loop applying pmath.<name> to arrays."""
    if name not in LOOPS:
        fn = getattr(P, name)
        LOOPS[name] = _loop2(fn) if name in ("atan2", "pow", "hypot") else _loop1(fn)
    return LOOPS[name]


TINY = mpmath.mpf(2) ** -1000
SCALE = mpmath.mpf(2) ** 600


def ulp_errors(got, exact):
    """|got - exact| in ulps of the exact value (exact: mpf values), for each pair.

    exact = rd + rem with rd the double nearest to it; |got - rd| is exact in
    double arithmetic (both within a few ulps), the ulp is that of the exact
    value (2**-1074 at least).  Exact values below 2**-1000 are scaled by
    2**600 first (rem would underflow), got with them (exactly)."""
    got = np.asarray(got, dtype=np.float64)
    rd = np.empty(len(got))
    rem = np.empty(len(got))
    below = np.zeros(len(got), dtype=bool)   # |exact| < |rd| (ulp halves at a power of 2)
    tiny = np.zeros(len(got), dtype=bool)    # |exact| < 2**-1000: rd, rem scaled by 2**600
    for i, e in enumerate(exact):
        if e != 0 and abs(e) < TINY:
            e = e * SCALE
            tiny[i] = True
        r = float(e)
        rd[i] = r
        if math.isinf(r):
            rem[i] = 0.0
            continue
        d = e - r
        rem[i] = float(d)
        below[i] = (d < 0) == (r > 0) and d != 0
    m, ex = np.frexp(rd)
    ulp = np.ldexp(1.0, np.maximum(ex - 53, -1074))
    ulp = np.where(below & (np.abs(m) == 0.5) & (ex - 54 >= -1074), ulp * 0.5, ulp)
    ulp = np.where(tiny, np.maximum(ulp, 2.0**-474), ulp)   # 2**-1074 scaled
    with np.errstate(over="ignore"):
        got = np.where(tiny, got * 2.0**600, got)                # exact
    with np.errstate(invalid="ignore"):
        err = np.abs((got - rd) - rem) / ulp
    finite = np.isfinite(rd)
    err = np.where(finite, err, np.where(got == rd, 0.0, np.inf))
    return np.where(np.isnan(got) & ~np.isnan(rd), np.inf, err)


def magnitudes(rng, n, lo, hi, logmin, signed=True):
    """Half uniform on [lo, hi], half log-uniform on [logmin, hi]; random signs."""
    u = rng.uniform(lo, hi, n // 2)
    g = np.exp(rng.uniform(math.log(logmin), math.log(hi), n - n // 2))
    x = np.concatenate([u, g])
    if signed:
        x = x * rng.choice([-1.0, 1.0], n)
    return x





def _ndtri_newton(p, x):
    """ndtri(p) exactly enough (128 bits): one Newton step from x, a double
    within a few ulps of it (the error squares: ~1e-31 relative)."""
    t = mpmath.mpf(float(x))
    return t - (mpmath.ncdf(t) - p) / mpmath.npdf(t)


# name: (mpmath function, argument generator)
def _cases():
    return {
        "sin": (mpmath.sin, lambda r: magnitudes(r, N, 0, 2.0**20, 1e-300)),
        "cos": (mpmath.cos, lambda r: magnitudes(r, N, 0, 2.0**20, 1e-300)),
        "tan": (mpmath.tan, lambda r: magnitudes(r, N, 0, 2.0**20, 1e-300)),
        "atan": (mpmath.atan, lambda r: magnitudes(r, N, 0, 10.0, 1e-300)[::-1] *
                 np.where(np.arange(N) % 2 == 0, 1.0, 1e30)),
        "exp": (mpmath.exp, lambda r: np.concatenate([r.uniform(-745.1, 709.78, N // 2),
                                                      magnitudes(r, N - N // 2, 0, 709.78, 1e-20)])),
        "expm1": (mpmath.expm1, lambda r: np.concatenate([r.uniform(-50, 709.78, N // 2),
                                                          magnitudes(r, N - N // 2, 0, 50, 1e-300)])),
        "log": (mpmath.log, lambda r: np.concatenate([r.uniform(0, 4, N // 2),
                                                      np.exp(r.uniform(-744, 709, N - N // 2))])),
        "tanh": (mpmath.tanh, lambda r: magnitudes(r, N, 0, 25.0, 1e-300)),
        "asin": (mpmath.asin, lambda r: magnitudes(r, N, 0, 1.0, 1e-300)),
        "acos": (mpmath.acos, lambda r: magnitudes(r, N, 0, 1.0, 1e-300)),
        "log1p": (mpmath.log1p, lambda r: np.concatenate([r.uniform(-1, 10, N // 2),
                                                          np.exp(r.uniform(-690, 690, N // 4)),
                                                          -np.exp(r.uniform(-690, -1e-9, N - N // 2 - N // 4))])),
        "sinh": (mpmath.sinh, lambda r: np.concatenate([magnitudes(r, N - 100, 0, 30.0, 1e-300),
                                                        r.uniform(-710.4, 710.4, 100)])),
        "cosh": (mpmath.cosh, lambda r: np.concatenate([magnitudes(r, N - 100, 0, 30.0, 1e-300),
                                                        r.uniform(-710.4, 710.4, 100)])),
        "erf": (mpmath.erf, lambda r: magnitudes(r, N, 0, 7.0, 1e-300)),
        "erfc": (mpmath.erfc, lambda r: np.concatenate([r.uniform(-6, 27.2, N // 2),
                                                        magnitudes(r, N - N // 2, 0, 27.2, 1e-300)])),
        "ndtr": (mpmath.ncdf, lambda r: np.concatenate([r.uniform(-38.4, 9, N // 2),
                                                        magnitudes(r, N - N // 2, 0, 38.4, 1e-300)])),
        "ndtri": (None, lambda r: np.concatenate([r.uniform(0, 1, N // 2),
                                                       np.exp(r.uniform(-708, -0.7, N - N // 2))])),
    }


@pytest.fixture(scope="module", autouse=True)
def _precision():
    old = mp.prec
    mp.prec = 128
    yield
    mp.prec = old


CASES = _cases()


@pytest.mark.parametrize("name", sorted(CASES))
def test_within_one_ulp(name):
    ref, gen = CASES[name]
    rng = np.random.default_rng(18_000 + sorted(CASES).index(name))
    xs = gen(rng)
    got = compiled(name)(xs)
    if name == "ndtri":
        exact = [_ndtri_newton(mpmath.mpf(float(p)), g) for p, g in zip(xs, got)]
    else:
        exact = [ref(mpmath.mpf(float(x))) for x in xs]
    errs = ulp_errors(got, exact)
    worst = int(np.argmax(errs))
    assert errs.max() <= 1.0, (name, float(xs[worst]), float(got[worst]), errs.max())


def test_atan2_within_one_ulp():
    rng = np.random.default_rng(18_100)
    ys = magnitudes(rng, N, 0, 1e10, 1e-10)
    xs = magnitudes(rng, N, 0, 1e10, 1e-10)
    ys[: N // 10] = np.exp(rng.uniform(-690, 690, N // 10)) * rng.choice([-1.0, 1.0], N // 10)
    xs[: N // 10] = np.exp(rng.uniform(-690, 690, N // 10)) * rng.choice([-1.0, 1.0], N // 10)
    got = compiled("atan2")(ys, xs)
    errs = ulp_errors(got, [mpmath.atan2(mpmath.mpf(float(y)), mpmath.mpf(float(x)))
                            for y, x in zip(ys, xs)])
    worst = int(np.argmax(errs))
    assert errs.max() <= 1.0, (float(ys[worst]), float(xs[worst]), errs.max())


@pytest.mark.parametrize("name", ["sin", "cos", "tan"])
def test_large_arguments(name):
    """Within 1 ulp for 2**20 <= |x| < 2**61 too (the exact three-piece
    reduction); beyond, bounded (and deterministic)."""
    rng = np.random.default_rng(18_103)
    xs = np.exp(rng.uniform(math.log(2.0**20), math.log(2.0**61), 600)) * rng.choice([-1.0, 1.0], 600)
    got = compiled(name)(xs)
    assert ulp_errors(got, [getattr(mpmath, name)(mpmath.mpf(float(x))) for x in xs]).max() <= 1.0
    huge = np.exp(rng.uniform(math.log(2.0**61), math.log(1.7e308), 300))
    out = compiled(name)(np.concatenate([huge, -huge]))
    assert np.isfinite(out).all()
    if name != "tan":
        assert (np.abs(out) <= 1.0).all()


def test_pow_within_one_ulp():
    rng = np.random.default_rng(18_101)
    n = N // 2
    xs = np.concatenate([np.exp(rng.uniform(-700, 700, n)), np.exp(rng.uniform(-3, 3, n))])
    ys = np.concatenate([rng.uniform(-1, 1, n), rng.uniform(-200, 200, n)])
    ys[: n] *= 700.0 / np.maximum(np.abs(np.log(xs[: n])), 1.0)    # results over the whole range
    near1 = 1.0 + rng.uniform(-2.0**-21, 2.0**-20, 200)            # |y| > 2**31 near x = 1
    xs[-200:] = near1
    ys[-200:] = rng.uniform(2.0**31, 2.0**40, 200) * rng.choice([-1.0, 1.0], 200)
    ys[-200:] *= np.minimum(1.0, 600.0 / np.abs(ys[-200:] * np.log(near1)))
    neg = rng.integers(0, 2, N).astype(bool) & (np.arange(N) < 1000)  # negative x, integer y
    xs[neg] = -xs[neg]
    ys[neg] = np.round(ys[neg])
    got = compiled("pow")(xs, ys)
    errs = ulp_errors(got, [mpmath.mpf(float(x)) ** mpmath.mpf(float(y)) if x > 0 else
                            (-1) ** int(y) * mpmath.mpf(-float(x)) ** mpmath.mpf(float(y))
                            for x, y in zip(xs, ys)])
    worst = int(np.argmax(errs))
    assert errs.max() <= 1.0, (float(xs[worst]), float(ys[worst]), errs.max())


def test_hypot_within_one_ulp():
    rng = np.random.default_rng(18_102)
    xs = np.exp(rng.uniform(-700, 700, N)) * rng.choice([-1.0, 1.0], N)
    with np.errstate(over="ignore"):
        ys = np.clip(xs * np.exp(rng.uniform(-40, 40, N)), -1e307, 1e307) * rng.choice([-1.0, 1.0], N)
    ys[: N // 2] = magnitudes(rng, N // 2, 0, 1e6, 1e-6)
    xs[: N // 2] = magnitudes(rng, N // 2, 0, 1e6, 1e-6)
    got = compiled("hypot")(xs, ys)
    errs = ulp_errors(got, [mpmath.hypot(mpmath.mpf(float(x)), mpmath.mpf(float(y))) for x, y in zip(xs, ys)])
    worst = int(np.argmax(errs))
    assert errs.max() <= 1.0, (float(xs[worst]), float(ys[worst]), errs.max())


def test_a_wrong_function_fails_the_accuracy_check():
    """The ulp count sees a last-bit error (the check is not vacuous)."""
    xs = np.linspace(0.1, 3.0, 100)
    got = compiled("sin")(xs) * (1.0 + 2.0**-51)
    assert ulp_errors(got, [mpmath.sin(mpmath.mpf(float(x))) for x in xs]).max() > 1.0


# ------------------------------------------------------- special values

def bits(x):
    return np.float64(x).tobytes()


def same(a, b):
    return bits(a) == bits(b) or (a != a and b != b)


INF = math.inf
NAN = math.nan


@pytest.mark.parametrize("name, x, want", [
    ("sin", 0.0, 0.0), ("sin", -0.0, -0.0), ("sin", INF, NAN), ("sin", -INF, NAN), ("sin", NAN, NAN),
    ("cos", 0.0, 1.0), ("cos", -0.0, 1.0), ("cos", INF, NAN), ("cos", NAN, NAN),
    ("tan", -0.0, -0.0), ("tan", 0.0, 0.0), ("tan", INF, NAN), ("tan", NAN, NAN),
    ("atan", -0.0, -0.0), ("atan", INF, math.pi / 2), ("atan", -INF, -math.pi / 2), ("atan", NAN, NAN),
    ("atan", 1.0, math.pi / 4), ("atan", 1e300, math.pi / 2),
    ("exp", 0.0, 1.0), ("exp", -0.0, 1.0), ("exp", INF, INF), ("exp", -INF, 0.0), ("exp", NAN, NAN),
    ("exp", 709.8, INF), ("exp", 1000.0, INF), ("exp", -746.0, 0.0), 
    ("exp", -745.0, 5e-324),
    ("expm1", -0.0, -0.0), ("expm1", 0.0, 0.0), ("expm1", -INF, -1.0), ("expm1", INF, INF),
    ("expm1", NAN, NAN), ("expm1", 710.0, INF), ("expm1", -40.0, -1.0), ("expm1", 1e-300, 1e-300),
    ("log", 1.0, 0.0), ("log", 0.0, -INF), ("log", -0.0, -INF), ("log", -1.0, NAN), ("log", -INF, NAN),
    ("log", INF, INF), ("log", NAN, NAN), ("log", 5e-324, -744.4400719213812),
    ("tanh", 0.0, 0.0), ("tanh", -0.0, -0.0), ("tanh", INF, 1.0), ("tanh", -INF, -1.0),
    ("tanh", 22.0, 1.0), ("tanh", -30.0, -1.0), ("tanh", 1e300, 1.0), ("tanh", NAN, NAN),
    ("tanh", 5e-324, 5e-324),
    ("asin", 0.0, 0.0), ("asin", -0.0, -0.0), ("asin", 1.0, math.pi / 2), ("asin", -1.0, -math.pi / 2),
    ("asin", 1.5, NAN), ("asin", -INF, NAN), ("asin", NAN, NAN),
    ("acos", 1.0, 0.0), ("acos", -1.0, math.pi), ("acos", 0.0, math.pi / 2), ("acos", -0.0, math.pi / 2),
    ("acos", 2.0, NAN), ("acos", INF, NAN), ("acos", NAN, NAN),
    ("log1p", 0.0, 0.0), ("log1p", -0.0, -0.0), ("log1p", -1.0, -INF), ("log1p", -2.0, NAN),
    ("log1p", INF, INF), ("log1p", -INF, NAN), ("log1p", NAN, NAN), ("log1p", 1e-300, 1e-300),
    ("sinh", 0.0, 0.0), ("sinh", -0.0, -0.0), ("sinh", INF, INF), ("sinh", -INF, -INF), ("sinh", 711.0, INF),
    ("sinh", -711.0, -INF), ("sinh", NAN, NAN), ("sinh", 5e-324, 5e-324),
    ("cosh", 0.0, 1.0), ("cosh", -0.0, 1.0), ("cosh", INF, INF), ("cosh", -INF, INF), ("cosh", 711.0, INF),
    ("cosh", NAN, NAN),
    ("erf", 0.0, 0.0), ("erf", -0.0, -0.0), ("erf", INF, 1.0), ("erf", -INF, -1.0), ("erf", 6.0, 1.0),
    ("erf", NAN, NAN), ("erf", 5e-324, 5e-324),
    ("erfc", 0.0, 1.0), ("erfc", -0.0, 1.0), ("erfc", INF, 0.0), ("erfc", -INF, 2.0), ("erfc", 30.0, 0.0),
    ("erfc", -30.0, 2.0), ("erfc", NAN, NAN),
    ("ndtr", 0.0, 0.5), ("ndtr", -0.0, 0.5), ("ndtr", INF, 1.0), ("ndtr", -INF, 0.0), ("ndtr", 40.0, 1.0),
    ("ndtr", -40.0, 0.0), ("ndtr", NAN, NAN),
    ("ndtri", 0.0, -INF), ("ndtri", 1.0, INF), ("ndtri", 0.5, 0.0), ("ndtri", -0.1, NAN), ("ndtri", 1.1, NAN),
    ("ndtri", -INF, NAN), ("ndtri", NAN, NAN),
])
def test_special_values(name, x, want):
    got = getattr(P, name)(x)
    assert same(got, want), (name, x, got, want)


@pytest.mark.parametrize("y, x, want", [
    (0.0, 0.0, 0.0), (-0.0, 0.0, -0.0), (0.0, -0.0, math.pi), (-0.0, -0.0, -math.pi),
    (0.0, 1.0, 0.0), (-0.0, 1.0, -0.0), (0.0, -1.0, math.pi), (-0.0, -1.0, -math.pi),
    (1.0, 0.0, math.pi / 2), (1.0, -0.0, math.pi / 2), (-1.0, 0.0, -math.pi / 2), (-1.0, -0.0, -math.pi / 2),
    (INF, INF, math.pi / 4), (-INF, INF, -math.pi / 4), (INF, -INF, 3 * math.pi / 4),
    (-INF, -INF, -3 * math.pi / 4), (1.0, INF, 0.0), (-1.0, INF, -0.0), (1.0, -INF, math.pi),
    (-1.0, -INF, -math.pi), (INF, 1.0, math.pi / 2), (-INF, -1.0, -math.pi / 2),
    (NAN, 1.0, NAN), (1.0, NAN, NAN), (1.0, 1.0, math.pi / 4), (-1.0, -1.0, -3 * math.pi / 4),
    (1.0, -1.0, 3 * math.pi / 4), (1e-300, -1e300, math.pi), (1e300, 1e-300, math.pi / 2),
    (1e-300, 1e300, 0.0), (5e-324, 1.0, 5e-324), (-5e-324, 1.0, -5e-324),
])
def test_atan2_quadrants_and_signed_zeros(y, x, want):
    got = P.atan2(y, x)
    assert same(got, want), (y, x, got, want)
    assert same(got, math.atan2(y, x))  # C99 Annex F, as libm


@pytest.mark.parametrize("x, y, want", [
    (2.0, 0.0, 1.0), (NAN, 0.0, 1.0), (NAN, -0.0, 1.0), (1.0, NAN, 1.0), (1.0, INF, 1.0), (-1.0, INF, 1.0),
    (-1.0, -INF, 1.0), (NAN, 1.0, NAN), (2.0, NAN, NAN), (-8.0, 1.0 / 3.0, NAN), (-1.0, 0.5, NAN),
    (-2.0, 3.0, -8.0), (-2.0, 2.0, 4.0), (-2.0, -1.0, -0.5), (2.0, 10.0, 1024.0), (10.0, -3.0, 0.001),
    (0.0, -1.0, INF), (-0.0, -1.0, -INF), (-0.0, -2.0, INF), (-0.0, 3.0, -0.0), (-0.0, 2.5, 0.0),
    (0.0, 3.0, 0.0), (-0.0, 0.5, 0.0), (INF, -1.0, 0.0), (INF, 0.5, INF), (-INF, 3.0, -INF),
    (-INF, -3.0, -0.0), (-INF, 2.0, INF), (2.0, 1024.0, INF), (-2.0, 1025.0, -INF), (2.0, -1075.0, 0.0),
    (2.0, -1074.0, 5e-324), (0.5, INF, 0.0), (0.5, -INF, INF), (2.0, -INF, 0.0), (2.0, INF, INF),
    (4.0, 0.5, 2.0), (1.0 + 2.0**-30, 2.0**62, INF), (1.0 - 2.0**-30, 2.0**62, 0.0),
    (1.0 + 2.0**-52, 2.0**70, INF), (1.0 - 2.0**-53, 2.0**70, 0.0), (-1.0, 2.0**60, 1.0),
])
def test_pow_special_values(x, y, want):
    got = P.pow(x, y)
    assert same(got, want), (x, y, got, want)


@pytest.mark.parametrize("x, y, want", [
    (3.0, 4.0, 5.0), (-3.0, -4.0, 5.0), (0.0, -0.0, 0.0), (INF, NAN, INF), (NAN, -INF, INF), (NAN, 1.0, NAN),
    (1.0, NAN, NAN), (1e308, 1e308, math.hypot(1e308, 1e308)), (5e-324, 5e-324, 5e-324), (0.0, -2.0, 2.0),
    (1e300, 1.0, 1e300),
])
def test_hypot_special_values(x, y, want):
    got = P.hypot(x, y)
    assert same(got, want), (x, y, got, want)


def test_normal_tails():
    """ndtr in the far left tail is tiny and accurate (relative error), and
    ndtri inverts it."""
    xs = np.array([-38.0, -37.5, -30.0, -20.0, -10.0, -5.0, 5.0, 8.0])
    got = compiled("ndtr")(xs)
    assert got[0] > 0.0
    assert ulp_errors(got, [mpmath.ncdf(mpmath.mpf(float(x))) for x in xs]).max() <= 1.0
    back = compiled("ndtri")(got[1:6])               # ndtr(-38) is subnormal: outside ndtri's 1 ulp
    assert np.allclose(back, xs[1:6], rtol=1e-15, atol=0)


def test_exp_subnormal_results_and_log_of_subnormals():
    xs = np.linspace(-745.1, -708.5, 2001)
    got = compiled("exp")(xs)
    assert (got > 0).all() and (got[xs < -708.4] < 2.2250738585072014e-308).all()
    assert ulp_errors(got, [mpmath.exp(mpmath.mpf(float(x))) for x in xs]).max() <= 1.0
    sub = np.array([5e-324, 1e-320, 2.2250738585072009e-308, 1e-310])
    assert ulp_errors(compiled("log")(sub), [mpmath.log(mpmath.mpf(float(x))) for x in sub]).max() <= 1.0


def test_tanh_saturates_monotonically():
    xs = np.linspace(15.0, 23.0, 4001)
    t = compiled("tanh")(xs)
    assert (np.diff(t) >= 0).all() and t[-1] == 1.0 and (t < 1.0).any()
    assert (compiled("tanh")(-xs) == -t).all()


# ----------------------------------------------------- bits: compiled = Python

def pure_python_module():
    """pmath's source executed as plain Python (njit replaced by the identity)."""
    src = SRC.read_text().replace("from wmrtrack.jit import njit",
                                  "def njit(*a, **k):\n    return lambda f: f")
    ns = {"__name__": "pmath_pure"}
    exec(compile(src, str(SRC), "exec"), ns)
    return ns


def test_compiled_equals_pure_python_bitwise():
    py = pure_python_module()
    rng = np.random.default_rng(18_200)
    for name, (_, gen) in CASES.items():
        xs = gen(rng)[:: N // 150]
        got = compiled(name)(xs)
        want = np.array([py[name](float(x)) for x in xs])
        assert got.tobytes() == want.tobytes(), name
    ys = magnitudes(rng, 300, 0, 1e6, 1e-6)
    xs = magnitudes(rng, 300, 0, 1e6, 1e-6)
    for name in ("atan2", "hypot", "pow"):
        a = np.abs(xs) if name == "pow" else xs
        b = ys / 1e4 if name == "pow" else ys
        got = compiled(name)(a, b)
        want = np.array([py[name](float(u), float(v)) for u, v in zip(a, b)])
        assert got.tobytes() == want.tobytes(), name


def test_module_constants_are_assigned_once():
    """Each UPPER_CASE constant is bound once (a second binding would change
    another function's coefficients)."""
    import re

    names = re.findall(r"^([A-Z][A-Z0-9_]*) = ", SRC.read_text(), flags=re.M)
    assert len(names) == len(set(names)), sorted(n for n in set(names) if names.count(n) > 1)


def test_sincos_is_sin_and_cos_bitwise():
    rng = np.random.default_rng(18_300)
    xs = np.concatenate([magnitudes(rng, 5000, 0, 2.0**20, 1e-300), magnitudes(rng, 500, 0, 1e300, 1e-300),
                         [0.0, -0.0, INF, -INF, NAN, 2.0**-27, 2.0**-26, math.pi / 4, 1e-310]])
    s, c = _sincos_loop(xs)
    assert s.tobytes() == compiled("sin")(xs).tobytes()
    assert c.tobytes() == compiled("cos")(xs).tobytes()


LIBM_SCRIPT = """
import sys
sys.path.insert(0, sys.argv[1])
from wmrtrack.compile import pmath
before = pmath.MATH, pmath.sin.__module__
import libm_math
if sys.argv[2] == "late":
    import wmrtrack.laws.steering
try:
    libm_math.install()
except RuntimeError as e:
    print("refused", e)
else:
    print(*before, pmath.MATH, pmath.sin.__module__, pmath.ndtri.__module__)
"""


@pytest.mark.parametrize("when", ["early", "late"])
def test_libm_comes_in_only_through_the_benchmarks_install(when):
    """WMRTRACK_MATH in the environment changes nothing; benchmarks/libm_math.py's
    install() swaps libm's functions in (not ndtri), and refuses once a module
    that binds pmath's names is loaded."""
    env = {**os.environ, "WMRTRACK_MATH": "libm", "PYTHONPATH": str(SRC.parents[2])}
    out = subprocess.run([sys.executable, "-c", LIBM_SCRIPT, str(SRC.parents[3] / "benchmarks"), when],
                         env=env, capture_output=True, text=True, timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    if when == "late":
        assert out.stdout.startswith("refused") and "must come before" in out.stdout
    else:
        want = ["portable", "wmrtrack.compile.pmath", "libm", "libm_math", "wmrtrack.compile.pmath"]
        assert out.stdout.split() == want


# ----------------------------------------------- bits: another CPU, a child process

HASH_SCRIPT = """
import hashlib
import numpy as np
from numba import njit
from wmrtrack.compile import pmath as P
rng = np.random.default_rng(18)
# arguments built exactly (np.exp would itself differ between the environments)
xs = np.concatenate([rng.uniform(-10, 10, 2000), np.ldexp(rng.uniform(1, 2, 2000), rng.integers(-60, 60, 2000))])
xs = np.concatenate([xs, -xs])
ys = xs[::-1].copy()
@njit
def table(xs, ys):
    out = np.empty((22, xs.size))
    for i in range(xs.size):
        x = xs[i]
        y = ys[i]
        u = abs(x)
        p = x / (1.0 + u)
        s, c = P.sincos(x)
        out[0, i] = P.sin(x)
        out[1, i] = P.cos(x)
        out[2, i] = s - c
        out[3, i] = P.tan(x)
        out[4, i] = P.atan(x)
        out[5, i] = P.atan2(x, y)
        out[6, i] = P.exp(x)
        out[7, i] = P.expm1(x)
        out[8, i] = P.log(u)
        out[9, i] = P.log1p(u)
        out[10, i] = P.tanh(x)
        out[11, i] = P.sinh(x)
        out[12, i] = P.cosh(x)
        out[13, i] = P.asin(p)
        out[14, i] = P.acos(p)
        out[15, i] = P.pow(u, y / 1e4)
        out[16, i] = P.hypot(x, y)
        out[17, i] = P.erf(x)
        out[18, i] = P.erfc(x)
        out[19, i] = P.ndtr(x)
        out[20, i] = P.ndtri(0.5 + 0.5 * p)
        out[21, i] = P.ndtri(abs(p))
    return out
print(hashlib.sha256(table(xs, ys).tobytes()).hexdigest())
"""


def _child_hash(extra_env):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC.parents[2])] + [p for p in sys.path if p])
    env.update(extra_env)
    out = subprocess.run([sys.executable, "-c", HASH_SCRIPT], env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_same_bits_on_another_cpu(capsys):
    """SHA-256 of the outputs over fixed arguments: this process and a child
    playing a CPU without AVX/AVX2/FMA, whose code numba compiles for a
    generic x86-64, give the same digest."""
    exec(compile(HASH_SCRIPT, "hash", "exec"), {"__name__": "hash"})
    here = capsys.readouterr().out.strip()
    other = _child_hash({"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX", "NUMBA_CPU_NAME": "generic"})
    assert len(here) == 64 and here == other
