"""The C engine against numba's, side by side in one process: the batch engine
per robot-step, a single run, and the bits.

* ``batch``: ``run.run_batch`` on the Monte Carlo batch of the paper's uncertain
  case (``bench_montecarlo.engine_inputs``: ``--samples`` robots, 30 s at
  dt = 1 ms, bands kept, nothing traced) on ``--threads`` threads, by numba's
  kernel, the C kernel built by ``cc`` (gcc on Debian) and, where found, by
  ``clang``, each with the engine's flags (``wmrtrack.compile.native.FLAGS``);
  ns per robot-step, medians of ``--repeats`` interleaved rounds, and each
  C kernel's ratio to numba's (the median of the rounds' ratios);
* ``single``: ``wmrtrack.simulate`` of the paper's nominal case (30 s, the
  full time series), each engine, medians of ``--single`` interleaved calls;
* ``same bits``: every output array of each C kernel's batch equals numba's
  bit for bit (a benchmark that got faster by computing something else is
  refused).

``--variant NAME=CC:FLAG,...`` (repeatable) adds the C kernel built by CC with
the engine's flags plus those (a ``-O`` level replaces ``-O2``) to the
interleaved rounds, to try flags; its bits are checked like the others'.

Run::

    python benchmarks/bench_engines.py [--samples 10000] [--repeats 5] [--threads 2]
        [--single 30] [--variant gcc_O3=cc:-O3] [--no-clang] [--no-single] [--results [PATH]]

``--results`` writes benchmarks/results/bench_engines.json
(benchmarks/README.md): ``<engine>_ns_per_robot_step``, ``<engine>_over_numba``
(engines ``numba``, ``gcc``, ``clang``), ``<engine>_single_ms``,
``c_single_over_numba``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import time

import numpy as np
from _results import Results, add_results_argument

OUTPUTS = ("X", "final", "metrics", "status", "fail_t", "fail_q", "band")


def c_kernel(numba_kernel, cc: str, flags: tuple[str, ...] | None = None):
    """The C kernel of ``numba_kernel`` built by the compiler ``cc`` (with
    ``flags``, default the engine's)."""
    from wmrtrack.compile import native
    from wmrtrack.engine.native import KERNEL_ENTRY, CKernel, kernel_riders, kernel_types

    old = os.environ.get("CC")
    os.environ["CC"] = cc
    native._find.cache_clear()
    try:
        return native._c_function(
            numba_kernel, kernel_types(), KERNEL_ENTRY, flags, kind=CKernel, riders=kernel_riders()
        )
    finally:
        if old is None:
            os.environ.pop("CC", None)
        else:
            os.environ["CC"] = old
        native._find.cache_clear()


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=10_000, help="robots in the batch (default 10,000)")
    ap.add_argument("--repeats", type=int, default=5, help="interleaved rounds (default 5)")
    ap.add_argument("--threads", type=int, default=2, help="threads of the batch runs (default 2)")
    ap.add_argument("--single", type=int, default=30, help="interleaved single runs per engine (default 30)")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=CC:FLAG,FLAG",
                    help="also time the C kernel built by CC with the engine's flags and these "
                         "(a flag -Ox replaces -O2), as NAME (repeatable); e.g. gcc_O3=cc:-O3")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="time the batch rounds by the wall clock (default) or by the process's CPU time "
                         "(all threads; less swayed by other processes on a loaded machine)")
    ap.add_argument("--no-clang", action="store_true", help="leave clang out")
    ap.add_argument("--no-single", action="store_true", help="leave the single runs out")
    add_results_argument(ap, "bench_engines")
    args = ap.parse_args(argv)
    rec = Results("bench_engines", argv=None if argv is None else [__file__, *argv])

    os.environ["WMRTRACK_ENGINE"] = "numba"  # the batch's own kernel: numba's; C ones built below
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_montecarlo import engine_inputs, scenario

    import wmrtrack
    from wmrtrack.engine import run
    from wmrtrack.studies import paper

    batch, numba_kernel, _, _, band_every = engine_inputs(scenario(args.samples), args.samples)
    kernels = {"numba": numba_kernel, "gcc": c_kernel(numba_kernel, shutil.which("cc") or "gcc")}
    if shutil.which("clang") and not args.no_clang:
        kernels["clang"] = c_kernel(numba_kernel, shutil.which("clang"))
    from wmrtrack.compile.native import FLAGS

    for item in args.variant:
        name, _, spec = item.partition("=")
        cc, _, extra = spec.partition(":")
        more = [f for f in extra.split(",") if f]
        level = [f for f in more if f.startswith("-O")]
        base = [f for f in FLAGS if not (level and f.startswith("-O"))]
        name = name.replace("-", "_")  # a figure's name: letters, digits and _
        if not name or not cc or name in kernels:
            ap.error(f"--variant {item!r}: expected a new NAME=CC:FLAG,FLAG")
        kernels[name] = c_kernel(numba_kernel, shutil.which(cc) or cc, tuple(base + more))
    for name, k in kernels.items():
        if name != "numba":
            print(f"{name}: {k.info['identity']}, {' '.join(k.info['flags'])}", file=sys.stderr)

    def one(kernel):
        return run.run_batch(batch, kernel=kernel, traced=(), band_every=band_every, threads=args.threads)

    outs = {name: one(k) for name, k in kernels.items()}  # warm-up (numba compiles here), and the bits
    same = {name: all(same_bits(getattr(outs[name], f), getattr(outs["numba"], f)) for f in OUTPUTS)
            for name in kernels}
    steps = len(batch) * batch.time.n_steps
    walls = {name: [] for name in kernels}
    clock = time.process_time if args.clock == "cpu" else time.perf_counter
    for r in range(args.repeats):
        for name, k in kernels.items():
            t0 = clock()
            one(k)
            walls[name].append(clock() - t0)
        times = ", ".join(f"{n} {w[-1]:.2f} s" for n, w in walls.items())
        print(f"  round {r + 1}: {times}", file=sys.stderr)

    # single runs: simulate() as a user calls it, the engine chosen by WMRTRACK_ENGINE
    nominal = paper.cases()["nominal"]
    single: dict = {"numba": [], "c": []}
    for engine in single if not args.no_single else ():
        os.environ["WMRTRACK_ENGINE"] = engine
        wmrtrack.simulate(nominal)  # warm
    for _ in range(0 if args.no_single else args.single):
        for engine in single:
            os.environ["WMRTRACK_ENGINE"] = engine
            t0 = time.perf_counter()
            wmrtrack.simulate(nominal)
            single[engine].append(time.perf_counter() - t0)

    print(f"\nBatch engine, {args.samples} robots x {batch.time.n_steps} steps, {args.threads} threads, "
          f"medians of {args.repeats} interleaved rounds, {args.clock} time (load {os.getloadavg()[0]:.1f})")
    for name, w in walls.items():
        ns = statistics.median(w) * 1e9 / steps * (args.threads if args.clock == "wall" else 1)
        ratio = statistics.median(a / b for a, b in zip(w, walls["numba"]))
        print(f"  {name:6s} {ns:7.1f} ns per robot-step (x threads)  {statistics.median(w):6.2f} s  "
              f"x{ratio:.3f} numba's  same bits: {same[name]}")
        rec.figure(f"{name}_ns_per_robot_step", ns, "ns", values=[x * 1e9 / steps * args.threads for x in w])
        if name != "numba":
            rec.figure(f"{name}_over_numba", ratio, "x", values=[a / b for a, b in zip(w, walls["numba"])])
    if not args.no_single:
        print(f"Single run of the nominal case (simulate, 30 s), medians of {args.single} interleaved calls")
        for engine, w in single.items():
            print(f"  {engine:6s} {statistics.median(w) * 1e3:7.2f} ms")
            rec.figure(f"{engine}_single_ms", statistics.median(w) * 1e3, "ms", values=[x * 1e3 for x in w])
        ratios = [a / b for a, b in zip(single["c"], single["numba"])]
        print(f"  c / numba: x{statistics.median(ratios):.3f}")
        rec.figure("c_single_over_numba", statistics.median(ratios), "x", values=ratios)
    if not all(same.values()):
        print("error: a C kernel's outputs differ from numba's", file=sys.stderr)
        return 1
    if args.results:
        print(f"wrote {rec.write(args.results)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
