"""The cost of the portable math: this tree against 0.2.0 (libm, NumPy's SIMD ufuncs, ``arcp``).

Three long-lived child processes: 0.2.0, this tree with ``libm_math.install()``
(libm's functions under the portable math's names, no ``arcp``: what the
portable math alone costs) and this tree as it is, one per version (``--baseline`` is a source
tree of 0.2.0, e.g. ``git worktree add /tmp/wmrtrack-0.2.0 v0.2.0`` or commit
7112865), each compiled and warmed up first; then rounds that interleave the
two versions, so that load from other processes falls on both alike.  Each
round measures, in each version:

* the batch engine: ``run.run_batch`` of ``--samples`` robots of the paper's
  uncertain case over 30 s at dt = 1 ms (the Monte Carlo batch of
  ``bench_montecarlo.py``, 2 threads, no trace, bands as monte_carlo keeps
  them): ns per robot-step, by the wall clock and by CPU time;
* a single run: ``wmrtrack.simulate`` of ``scenarios/paper_uncertain.toml`` (30 s), warm;
* ``Controller.step`` from Python: µs per call, replaying 6,001 states.

Medians over ``--repeats`` rounds and the ratios portable / 0.2.0 (goal:
each <= 1.15) and portable / libm.

Run::

    python benchmarks/bench_portable.py --baseline /tmp/wmrtrack-0.2.0 [--repeats 5] [--samples 2000]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

CHILD = r'''
import json, statistics, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
if sys.argv[4] == "libm":  # before anything else of wmrtrack's is imported
    import libm_math
    libm_math.install()
import bench_montecarlo as bm
import wmrtrack as w
from wmrtrack.engine import run
from wmrtrack.scenario.scenario import load_scenario

samples = int(sys.argv[2])
sc = bm.scenario(samples)
batch, kernel, _, _, band_every = bm.engine_inputs(sc, samples)
steps = batch.time.n_steps * len(batch.X0)

def engine():
    c0, w0 = time.process_time(), time.perf_counter()
    run.run_batch(batch, kernel=kernel, traced=(), band_every=band_every, threads=2)
    return (time.perf_counter() - w0) / steps * 1e9, (time.process_time() - c0) / steps * 1e9

single_sc = load_scenario(sys.argv[3])

def single():
    w0 = time.perf_counter()
    w.simulate(single_sc)
    return time.perf_counter() - w0

ctl_sc = load_scenario(sys.argv[3])
ctl_sc = ctl_sc.replace(simulation=ctl_sc.simulation.model_copy(update={"control_period": 5 * ctl_sc.simulation.dt}))
r = w.simulate(ctl_sc)
states = np.column_stack([r[c][::5] for c in ("t", "x", "y", "theta", "v", "omega")]).tolist()
ctl = w.Controller.from_scenario(ctl_sc)

def controller():
    ctl.reset()
    step = ctl.step
    w0 = time.perf_counter()
    for s in states:
        step(*s)
    return (time.perf_counter() - w0) / len(states) * 1e6

engine(); single(); controller()  # compile and warm up
print("ready", flush=True)
for line in sys.stdin:
    what = line.strip()
    value = {"engine": engine, "single": single, "controller": controller}[what]()
    print(json.dumps(value), flush=True)
'''


def start(src: Path, samples: int, extra: dict, math: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(src / "src"), **extra}
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(HERE), str(samples),
                             str(ROOT / "scenarios" / "paper_uncertain.toml"), math],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=src)
    line = proc.stdout.readline()
    if line.strip() != "ready":
        raise SystemExit(f"the child on {src} did not start: {line!r}")
    return proc


def ask(proc: subprocess.Popen, what: str):
    proc.stdin.write(what + "\n")
    proc.stdin.flush()
    return json.loads(proc.stdout.readline())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", type=Path, required=True, help="a source tree of wmrtrack 0.2.0")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--samples", type=int, default=2000,
                    help="robots of the engine batch (the cost per robot-step does not depend on it)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    # libm's functions compile into caches of their own: numba keys a cached
    # function by its file, not by what the names it calls stood for
    scratch = Path(tempfile.mkdtemp(prefix="bench-portable-libm-"))
    libm = {"NUMBA_CACHE_DIR": str(scratch / "numba"), "WMRTRACK_CACHE_DIR": str(scratch / "wmrtrack")}
    versions = {"0.2.0": (args.baseline.resolve(), {}), "libm": (ROOT, libm), "portable": (ROOT, {})}
    procs = {name: start(src, args.samples, env, "libm" if name == "libm" else "portable")
             for name, (src, env) in versions.items()}
    got = {name: {"engine_wall": [], "engine_cpu": [], "single": [], "controller": []} for name in procs}
    for _ in range(args.repeats):
        for what in ("engine", "single", "controller"):
            for name, proc in procs.items():
                value = ask(proc, what)
                if what == "engine":
                    got[name]["engine_wall"].append(value[0])
                    got[name]["engine_cpu"].append(value[1])
                else:
                    got[name][what].append(value)
    for proc in procs.values():
        proc.stdin.close()
        proc.wait()
    shutil.rmtree(scratch, ignore_errors=True)
    med = {name: {k: statistics.median(v) for k, v in d.items()} for name, d in got.items()}
    units = {"engine_wall": "ns/robot-step (wall)", "engine_cpu": "ns/robot-step (CPU)",
             "single": "s per simulate", "controller": "us per Controller.step"}
    print(f"# portable math against 0.2.0, {platform.processor() or platform.machine()}, "
          f"load {os.getloadavg()[0]:.1f}, {args.repeats} interleaved rounds, medians")
    print("| measure | 0.2.0 | libm, no arcp | portable | portable / 0.2.0 | portable / libm | goal <= 1.15 |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for k, unit in units.items():
        a, m, b = med["0.2.0"][k], med["libm"][k], med["portable"][k]
        print(f"| {unit} | {a:.4g} | {m:.4g} | {b:.4g} | {b / a:.3f} | {b / m:.3f} | "
              f"{'met' if b / a <= 1.15 else 'missed'} |")
    if args.json:
        args.json.write_text(json.dumps({"runs": got, "medians": med}, indent=2))


if __name__ == "__main__":
    main()
