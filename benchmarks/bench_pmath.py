"""wmrtrack.compile.pmath, the portable math functions: accuracy and speed.

Accuracy: per function, the max and mean error in ulps (of the exact value)
against mpmath at 128 bits (or MPFR through gmpy2, ``--reference mpfr``,
much faster for 10**6 arguments), over ``--samples`` random arguments (default
10**6) over the function's stated range: half uniform, half log-uniform
magnitudes, both signs where the domain has them (seeded, so every run
measures the same arguments).  The reference values are computed in
``--workers`` processes.

Speed: ns per call of the compiled pmath function against numba's own
``math.*`` (which calls the platform's libm), each a compiled loop over the
same 100,000 typical arguments, in ``--repeats`` interleaved rounds
(median of CPU time, which other processes' load moves less than wall
time; the ratio is pmath / libm), once in random order and once sorted:
random arguments defeat the branch predictor, a simulation's slowly
varying angles do not.  ``--samples 0`` times only.  ``ndtr`` is timed against
``0.5 * math.erfc(-x / sqrt(2))``; ``ndtri`` has no libm counterpart.

Run::

    python benchmarks/bench_pmath.py [--samples 1000000] [--repeats 7] [--workers 2]
        [--reference mpmath|mpfr] [--only sin,cos,...] [--json PATH]
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import multiprocessing as mp_
import platform
import statistics
import time

import numpy as np
from numba import njit

from wmrtrack.compile import pmath as P

SQRT1_2 = 0.7071067811865476


def _cpu():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


# ---------------------------------------------------------------- arguments

def _mags(rng, n, lo, hi, logmin, signed=True):
    u = rng.uniform(lo, hi, n // 2)
    g = np.exp(rng.uniform(math.log(logmin), math.log(hi), n - n // 2))
    x = np.concatenate([u, g])
    if signed:
        x = x * rng.choice([-1.0, 1.0], n)
    return x


def _pow_args(rng, n):
    h = n // 2
    xs = np.concatenate([np.exp(rng.uniform(-700, 700, h)), np.exp(rng.uniform(-3, 3, n - h))])
    ys = np.concatenate([rng.uniform(-1, 1, h), rng.uniform(-200, 200, n - h)])
    ys[:h] *= 700.0 / np.maximum(np.abs(np.log(xs[:h])), 1.0)
    return xs, ys


def _hypot_args(rng, n):
    xs = np.exp(rng.uniform(-700, 700, n)) * rng.choice([-1.0, 1.0], n)
    with np.errstate(over="ignore"):
        ys = np.clip(xs * np.exp(rng.uniform(-40, 40, n)), -1e307, 1e307) * rng.choice([-1.0, 1.0], n)
    h = n // 2
    xs[:h] = _mags(rng, h, 0, 1e6, 1e-6)
    ys[:h] = _mags(rng, h, 0, 1e6, 1e-6)
    return xs, ys


def _atan2_args(rng, n):
    ys = _mags(rng, n, 0, 1e10, 1e-10)
    xs = _mags(rng, n, 0, 1e10, 1e-10)
    k = n // 10
    ys[:k] = np.exp(rng.uniform(-690, 690, k)) * rng.choice([-1.0, 1.0], k)
    xs[:k] = np.exp(rng.uniform(-690, 690, k)) * rng.choice([-1.0, 1.0], k)
    return ys, xs


# name: (range as printed, accuracy arguments, typical arguments for timing)
CASES = {
    "sin": ("|x| <= 2^20", lambda r, n: _mags(r, n, 0, 2.0**20, 1e-300), lambda r, n: r.uniform(-7, 7, n)),
    "cos": ("|x| <= 2^20", lambda r, n: _mags(r, n, 0, 2.0**20, 1e-300), lambda r, n: r.uniform(-7, 7, n)),
    "sincos": ("|x| <= 2^20 (bitwise sin, cos)", None, lambda r, n: r.uniform(-7, 7, n)),
    "tan": ("|x| <= 2^20", lambda r, n: _mags(r, n, 0, 2.0**20, 1e-300), lambda r, n: r.uniform(-1.5, 1.5, n)),
    "atan": ("all x", lambda r, n: _mags(r, n, 0, 10.0, 1e-300) * np.where(np.arange(n) % 2 == 0, 1.0, 1e30),
             lambda r, n: r.uniform(-10, 10, n)),
    "atan2": ("all (y, x)", _atan2_args, lambda r, n: (r.uniform(-10, 10, n), r.uniform(-10, 10, n))),
    "asin": ("[-1, 1]", lambda r, n: _mags(r, n, 0, 1.0, 1e-300), lambda r, n: r.uniform(-1, 1, n)),
    "acos": ("[-1, 1]", lambda r, n: _mags(r, n, 0, 1.0, 1e-300), lambda r, n: r.uniform(-1, 1, n)),
    "exp": ("[-745.1, 709.78]", lambda r, n: np.concatenate([r.uniform(-745.1, 709.78, n // 2),
                                                             _mags(r, n - n // 2, 0, 709.78, 1e-20)]),
            lambda r, n: r.uniform(-10, 10, n)),
    "expm1": ("(-inf, 709.78]", lambda r, n: np.concatenate([r.uniform(-50, 709.78, n // 2),
                                                             _mags(r, n - n // 2, 0, 50, 1e-300)]),
              lambda r, n: r.uniform(-2, 2, n)),
    "log": ("(0, inf), subnormals too", lambda r, n: np.concatenate([r.uniform(0, 4, n // 2),
                                                                     np.exp(r.uniform(-744, 709, n - n // 2))]),
            lambda r, n: np.exp(r.uniform(-7, 7, n))),
    "log1p": ("(-1, inf)", lambda r, n: np.concatenate([r.uniform(-1, 10, n // 2), np.exp(r.uniform(-690, 690, n // 4)),
                                                        -np.exp(r.uniform(-690, -1e-9, n - n // 2 - n // 4))]),
              lambda r, n: r.uniform(-0.9, 2, n)),
    "pow": ("x > 0 all finite results; near x = 1 with |y| > 2^31", _pow_args,
            lambda r, n: (np.exp(r.uniform(-5, 5, n)), r.uniform(-5, 5, n))),
    "sinh": ("|x| <= 710.4", lambda r, n: np.concatenate([_mags(r, n - n // 100, 0, 30.0, 1e-300),
                                                         r.uniform(-710.4, 710.4, n // 100)]),
             lambda r, n: r.uniform(-5, 5, n)),
    "cosh": ("|x| <= 710.4", lambda r, n: np.concatenate([_mags(r, n - n // 100, 0, 30.0, 1e-300),
                                                         r.uniform(-710.4, 710.4, n // 100)]),
             lambda r, n: r.uniform(-5, 5, n)),
    "tanh": ("all x", lambda r, n: _mags(r, n, 0, 25.0, 1e-300), lambda r, n: r.uniform(-5, 5, n)),
    "hypot": ("all (x, y)", _hypot_args, lambda r, n: (r.uniform(-10, 10, n), r.uniform(-10, 10, n))),
    "erf": ("all x", lambda r, n: _mags(r, n, 0, 7.0, 1e-300), lambda r, n: r.uniform(-4, 4, n)),
    "erfc": ("all x (subnormal results above 26.5)",
             lambda r, n: np.concatenate([r.uniform(-6, 27.2, n // 2), _mags(r, n - n // 2, 0, 27.2, 1e-300)]),
             lambda r, n: r.uniform(-4, 4, n)),
    "ndtr": ("all x (subnormal results below -37.5)",
             lambda r, n: np.concatenate([r.uniform(-38.4, 9, n // 2), _mags(r, n - n // 2, 0, 38.4, 1e-300)]),
             lambda r, n: r.uniform(-5, 5, n)),
    "ndtri": ("[2^-1022, 1)", lambda r, n: np.concatenate([r.uniform(0, 1, n // 2),
                                                          np.exp(r.uniform(-708, -0.7, n - n // 2))]),
              lambda r, n: r.uniform(0, 1, n)),
}
TWO_ARGS = ("atan2", "pow", "hypot")


# ---------------------------------------------------------------- references

def _reference_mpfr(name, a, b):
    """As _reference, with MPFR (gmpy2) at 128 bits: the same figures, several
    times faster."""
    import gmpy2

    gmpy2.get_context().precision = 128
    mpfr = gmpy2.mpfr
    rsqrt2 = gmpy2.rec_sqrt(mpfr(2))
    rs2pi = gmpy2.rec_sqrt(2 * gmpy2.const_pi())
    out_rd = np.empty(len(a))
    out_rem = np.empty(len(a))
    out_below = np.zeros(len(a), dtype=bool)
    out_tiny = np.zeros(len(a), dtype=bool)
    two600 = mpfr(2) ** 600
    fn = getattr(gmpy2, name, None)
    for i in range(len(a)):
        x = mpfr(float(a[i]))
        if name == "atan2":
            e = gmpy2.atan2(x, mpfr(float(b[i])))
        elif name == "pow":
            e = x ** mpfr(float(b[i]))
        elif name == "hypot":
            e = gmpy2.hypot(x, mpfr(float(b[i])))
        elif name == "ndtr":
            e = gmpy2.erfc(-x * rsqrt2) / 2
        elif name == "ndtri":
            t = mpfr(float(b[i]))
            e = t - (gmpy2.erfc(-t * rsqrt2) / 2 - x) / (gmpy2.exp(-t * t / 2) * rs2pi)
        else:
            e = fn(x)
        if e != 0 and abs(e) < 2.0**-1000:
            e = e * two600
            out_tiny[i] = True
        r = float(e)
        out_rd[i] = r
        if math.isinf(r) or math.isnan(r):
            out_rem[i] = 0.0
            continue
        d = e - r
        out_rem[i] = float(d)
        out_below[i] = d != 0 and (d < 0) == (r > 0)
    return out_rd, out_rem, out_below, out_tiny


def _reference(job):
    """Exact values (as (rd, rem, below) arrays) for one chunk of arguments:
    rd the nearest double, rem = exact - rd, below = |exact| < |rd|."""
    name, a, b, backend = job
    if backend == "mpfr":
        return _reference_mpfr(name, a, b)
    import mpmath

    mpmath.mp.prec = 128
    mpf = mpmath.mpf
    out_rd = np.empty(len(a))
    out_rem = np.empty(len(a))
    out_below = np.zeros(len(a), dtype=bool)
    out_tiny = np.zeros(len(a), dtype=bool)
    for i in range(len(a)):
        x = mpf(float(a[i]))
        if name == "atan2":
            e = mpmath.atan2(x, mpf(float(b[i])))
        elif name == "pow":
            e = x ** mpf(float(b[i]))
        elif name == "hypot":
            e = mpmath.hypot(x, mpf(float(b[i])))
        elif name == "ndtr":
            e = mpmath.ncdf(x)
        elif name == "ndtri":   # one Newton step at 128 bits from pmath's result (given in b)
            t = mpf(float(b[i]))
            e = t - (mpmath.ncdf(t) - x) / mpmath.npdf(t)
        else:
            e = getattr(mpmath, name)(x)
        if e != 0 and abs(e) < mpf(2) ** -1000:
            e = e * mpf(2) ** 600
            out_tiny[i] = True
        r = float(e)
        out_rd[i] = r
        if math.isinf(r):
            out_rem[i] = 0.0
            continue
        d = e - r
        out_rem[i] = float(d)
        out_below[i] = d != 0 and (d < 0) == (r > 0)
    return out_rd, out_rem, out_below, out_tiny


def ulp_errors(got, rd, rem, below, tiny):
    """|got - exact| in ulps of exact = rd + rem (rd, rem scaled by 2**600 where tiny)."""
    m, ex = np.frexp(rd)
    ulp = np.ldexp(1.0, np.maximum(ex - 53, -1074))
    ulp = np.where(below & (np.abs(m) == 0.5) & (ex - 54 >= -1074), ulp * 0.5, ulp)
    ulp = np.where(tiny, np.maximum(ulp, 2.0**-474), ulp)
    with np.errstate(over="ignore"):
        got = np.where(tiny, got * 2.0**600, got)
    with np.errstate(invalid="ignore"):
        err = np.abs((got - rd) - rem) / ulp
    err = np.where(np.isfinite(rd), err, np.where(got == rd, 0.0, np.inf))
    return np.where(np.isnan(got) & ~np.isnan(rd), np.inf, err)


# ---------------------------------------------------------------- loops

def _loop1(f):
    @njit
    def run(xs, out):
        for i in range(xs.size):
            out[i] = f(xs[i])
    return run


def _loop2(f):
    @njit
    def run(a, b, out):
        for i in range(a.size):
            out[i] = f(a[i], b[i])
    return run


@njit
def _sincos_pm(xs, out):
    for i in range(xs.size):
        s, c = P.sincos(xs[i])
        out[i] = s + c


@njit
def _sincos_libm(xs, out):
    for i in range(xs.size):
        out[i] = math.sin(xs[i]) + math.cos(xs[i])


@njit
def _ndtr_libm(x):
    return 0.5 * math.erfc(-x * SQRT1_2)


def _libm(name):
    if name == "ndtr":
        return _ndtr_libm
    if name == "ndtri":
        return None
    return getattr(math, name)


def accuracy(names, n, workers, backend, seed=18):
    rows = {}
    pool = mp_.get_context("spawn").Pool(workers) if workers > 1 else None
    try:
        for k, name in enumerate(names):
            rng_, gen, _ = CASES[name]
            if gen is None:
                continue
            rng = np.random.default_rng(seed + k)
            if name in TWO_ARGS:
                a, b = gen(rng, n)
                got = np.empty_like(a)
                _loop2(getattr(P, name))(a, b, got)
            else:
                a = gen(rng, n)
                got = np.empty_like(a)
                _loop1(getattr(P, name))(a, got)
                b = got if name == "ndtri" else a
            t0 = time.perf_counter()
            chunks = [(name, a[i:i + 20000], b[i:i + 20000], backend) for i in range(0, n, 20000)]
            parts = pool.map(_reference, chunks) if pool else [_reference(c) for c in chunks]
            rd = np.concatenate([p[0] for p in parts])
            rem = np.concatenate([p[1] for p in parts])
            below = np.concatenate([p[2] for p in parts])
            tiny = np.concatenate([p[3] for p in parts])
            err = ulp_errors(got, rd, rem, below, tiny)
            i = int(np.argmax(err))
            worst = (float(a[i]), float(b[i])) if name in TWO_ARGS else float(a[i])
            rows[name] = {"range": rng_, "n": n, "max_ulp": float(err.max()), "mean_ulp": float(err.mean()),
                          "worst_argument": worst, "seconds": time.perf_counter() - t0}
            print(f"  {name}: max {err.max():.3f} ulp, mean {err.mean():.3f} ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
    finally:
        if pool:
            pool.close()
    return rows


def _walk(a):
    """The same arguments sorted: a slowly varying sequence, as a simulation's
    angles and states are (branches predicted, unlike random arguments)."""
    if isinstance(a, tuple):
        order = np.argsort(a[0], kind="stable")
        return tuple(np.ascontiguousarray(v[order]) for v in a)
    return np.sort(a)


def speed(names, repeats, n=100_000, seed=7, sort=False):
    rng = np.random.default_rng(seed)
    plans = {}
    for name in names:
        _, _, typical = CASES[name]
        args = typical(rng, n)
        if sort:
            args = _walk(args)
        if name == "sincos":
            plans[name] = ((_sincos_pm, _sincos_libm), (args,))
            continue
        lib = _libm(name)
        if name in TWO_ARGS:
            plans[name] = ((_loop2(getattr(P, name)), _loop2(lib)), args)
        else:
            plans[name] = ((_loop1(getattr(P, name)), _loop1(lib) if lib else None), (args,))
    out = np.empty(n)
    times = {name: ([], []) for name in names}
    for fns, args in plans.values():          # compile and warm
        for f in fns:
            if f is not None:
                f(*args, out)
    for _ in range(repeats):
        for name, (fns, args) in plans.items():
            for j, f in enumerate(fns):
                if f is None:
                    continue
                t0 = time.process_time()
                f(*args, out)
                times[name][j].append((time.process_time() - t0) / n * 1e9)
    res = {}
    for name, (tp, tl) in times.items():
        p = statistics.median(tp)
        lib = statistics.median(tl) if tl else None
        res[name] = {"pmath_ns": p, "libm_ns": lib, "ratio": p / lib if lib else None}
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--only", default="", help="comma-separated function names")
    ap.add_argument("--reference", choices=("mpmath", "mpfr"), default="mpmath",
                    help="mpmath (default) or MPFR through gmpy2, both at 128 bits")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    names = [s for s in a.only.split(",") if s] or list(CASES)
    print(f"# pmath: {datetime.date.today()}, {_cpu()}, numba {__import__('numba').__version__}", flush=True)
    print("speed ...", flush=True)
    sp = speed(names, a.repeats)
    sps = speed(names, a.repeats, sort=True)
    acc = {}
    if a.samples:
        print(f"accuracy over {a.samples:,} arguments each ...", flush=True)
        acc = accuracy(names, a.samples, a.workers, a.reference)
    print()
    print("| function | range | max ulp | mean ulp | pmath ns (random) | libm ns (random) | ratio | "
          "pmath ns (sorted) | libm ns (sorted) | ratio |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in names:
        r = acc.get(name)
        s = sp[name]
        mx = f"{r['max_ulp']:.3f}" if r else ("= sin, cos" if name == "sincos" else "")
        mean = f"{r['mean_ulp']:.3f}" if r else ""
        cols = []
        for t in (s, sps[name]):
            lib = f"{t['libm_ns']:.1f}" if t["libm_ns"] else "n/a"
            ratio = f"{t['ratio']:.2f}" if t["ratio"] else ""
            cols.append(f"{t['pmath_ns']:.1f} | {lib} | {ratio}")
        print(f"| {name} | {CASES[name][0]} | {mx} | {mean} | {cols[0]} | {cols[1]} |")
    ref = "mpmath" if a.reference == "mpmath" else "MPFR (gmpy2)"
    print(f"\n{a.samples:,} random arguments per function against {ref} (128 bits); speed: CPU-time medians "
          f"of {a.repeats} interleaved rounds over 100,000 typical arguments (compiled loops), in random "
          f"order and sorted (slowly varying, as along a trajectory).")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"date": str(datetime.date.today()), "cpu": _cpu(), "samples": a.samples,
                       "reference": a.reference,
                       "accuracy": acc, "speed": sp, "speed_sorted": sps}, fh, indent=1)


if __name__ == "__main__":
    main()
