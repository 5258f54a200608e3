"""Cold compile time of one kernel (one combination of components).

Each measurement is a fresh Python process with fresh, empty
``WMRTRACK_CACHE_DIR`` and ``NUMBA_CACHE_DIR``, so the kernel is generated and
compiled from scratch, by each engine of ``--engines`` (``WMRTRACK_ENGINE``:
``c``, the C engine, translator plus the system compiler; ``numba``).  The
process times, in CPU seconds (``time.process_time``, all threads, plus the
CPU of child processes, ``RUSAGE_CHILDREN``: the C compiler):

* ``import``: ``import wmrtrack`` and building the scenario;
* ``prepare``: a first ``Batch.from_scenario(scenario).kernel()`` (reference,
  gains, tables; the kernel module is generated but not compiled yet);
* ``simulate``: the first ``wmrtrack.simulate(scenario)``, whose cost is the
  kernel's compilation (t_final = dt: one step);
* ``compile``: the process CPU time at the end minus ``import``, the figure
  of a user's first run.

Combinations:

* ``paper``: Eq 7 steering + ISMC, ideal plant, no actuator, exact sensor
  (``paper.cases()["nominal"]``);
* ``ctc``: Eq 7 + computed torque (``paper.cases()["ctc"]``);
* ``effects``: the paper's case with ``[friction]``, ``[actuator]`` and
  ``[sensor]`` tables (effects plant, torque limiter, noisy sensor).

``--src LABEL=PATH`` (repeatable) times the package found at PATH (a folder
holding ``wmrtrack/``, put first on ``PYTHONPATH``) instead of the installed
one, so that two versions of the engine can be compared on the same
machine; rounds interleave the versions and combinations so that load from
other processes falls on all of them alike.  Medians of ``--repeats`` runs.

Run::

    python benchmarks/bench_compile.py [--repeats 5] [--cases paper,ctc,effects] [--engines c,numba]
        [--src before=/tmp/old/src --src after=src] [--json PATH] [--results [PATH]]

``--results`` writes benchmarks/results/bench_compile.json (benchmarks/README.md):
``<engine>_<case>_compile_cpu_s`` per engine and combination (and
``<label>_<engine>_<case>_...`` with ``--src``), and ``numba_over_c_<case>``.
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

from _results import Results, add_results_argument

CASES = ("paper", "ctc", "effects")

ENGINES = ("c", "numba")

CHILD = r"""
import json, resource, sys, time

def cpu():
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + kids.ru_utime + kids.ru_stime

c0 = cpu()
import wmrtrack
from wmrtrack.scenario.scenario import parse_scenario
from wmrtrack.engine.batch import Batch
from wmrtrack.studies import paper

case = sys.argv[1]
sc = paper.cases()["ctc" if case == "ctc" else "nominal"]
sc = sc.replace(simulation=sc.simulation.model_copy(update={"t_final": sc.simulation.dt}))
if case == "effects":
    d = sc.to_dict()
    d["friction"] = {"coulomb_force": 0.5, "viscous_force": 0.2}
    d["actuator"] = {"torque_limit": 10.0, "anti_windup": True}
    d["sensor"] = {"noise_position": 0.01, "noise_heading": 0.005, "seed": 2}
    sc = parse_scenario(d)
c1 = cpu()
kernel = Batch.from_scenario(sc).kernel()
c2 = cpu()
result = wmrtrack.simulate(sc)
c3 = cpu()
print(json.dumps({"import": c1 - c0, "prepare": c2 - c1, "simulate": c3 - c2, "compile": c3 - c1,
                  "package": wmrtrack.__file__, "status": str(result.status),
                  "kernel": type(kernel).__name__}))
"""


def run_once(case: str, src: str | None, engine: str) -> dict:
    """One cold measurement in a fresh process with fresh, empty caches."""
    root = tempfile.mkdtemp(prefix="wmrtrack-bench-compile-")
    try:
        env = dict(os.environ, WMRTRACK_CACHE_DIR=os.path.join(root, "kernels"),
                   NUMBA_CACHE_DIR=os.path.join(root, "numba"), WMRTRACK_ENGINE=engine)
        if src:
            env["PYTHONPATH"] = os.pathsep.join([os.path.abspath(src)] + (
                [env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        out = subprocess.run([sys.executable, "-c", CHILD, case], env=env, check=True,
                             capture_output=True, text=True)
        return json.loads(out.stdout.strip().splitlines()[-1])
    finally:
        shutil.rmtree(root, ignore_errors=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="runs per combination (default 5)")
    ap.add_argument("--engines", default=",".join(ENGINES), help="comma-separated, of " + ", ".join(ENGINES))
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated, of " + ", ".join(CASES))
    ap.add_argument("--src", action="append", default=[], metavar="LABEL=PATH",
                    help="time the package at PATH under LABEL (repeatable; default: the installed one)")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    add_results_argument(ap, "bench_compile")
    args = ap.parse_args(argv)
    rec = Results("bench_compile", argv=None if argv is None else [__file__, *argv])
    cases = [c for c in args.cases.split(",") if c]
    engines = [e for e in args.engines.split(",") if e]
    if any(c not in CASES for c in cases) or any(e not in ENGINES for e in engines) or args.repeats < 1:
        ap.error(f"--cases must be of {', '.join(CASES)}; --engines of {', '.join(ENGINES)}; --repeats >= 1")
    versions = {}
    for item in args.src:
        label, sep, path = item.partition("=")
        if not sep or not os.path.isdir(os.path.join(path, "wmrtrack")):
            ap.error(f"--src {item!r}: expected LABEL=PATH with PATH/wmrtrack a folder")
        versions[label] = path
    versions = versions or {"installed": None}
    # a version x engine is one column of the tables below
    columns = {f"{label}/{engine}": (src, engine) for label, src in versions.items() for engine in engines}

    runs = {(v, c): [] for v in columns for c in cases}
    for r in range(args.repeats):
        for case in cases:
            for label, (src, engine) in columns.items():
                m = run_once(case, src, engine)
                runs[label, case].append(m)
                print(f"  round {r + 1}: {label:16s} {case:8s} compile {m['compile']:6.2f} s "
                      f"(simulate {m['simulate']:.2f}, prepare {m['prepare']:.2f}, import {m['import']:.2f}; "
                      f"{m['kernel']})", file=sys.stderr)

    def med(label, case, key):
        return statistics.median(m[key] for m in runs[label, case])

    print(f"Cold compile, CPU seconds, medians of {args.repeats} fresh processes with empty caches; "
          f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    head = (f"{'version/engine':16s} {'case':8s} {'compile':>8s} {'simulate':>9s} {'prepare':>8s} "
            f"{'import':>7s}")
    print(head)
    print("-" * len(head))
    for case in cases:
        for label in columns:
            print(f"{label:16s} {case:8s} {med(label, case, 'compile'):8.2f} "
                  f"{med(label, case, 'simulate'):9.2f} {med(label, case, 'prepare'):8.2f} "
                  f"{med(label, case, 'import'):7.2f}")
    labels = list(columns)
    if len(labels) > 1:
        base = labels[0]
        for label in labels[1:]:
            print(f"\n{label} / {base}, compile: " + ", ".join(
                f"{case} {med(label, case, 'compile') / med(base, case, 'compile'):.2f}" for case in cases))
    if args.json:
        keys = ("compile", "simulate", "prepare", "import")
        payload = {"repeats": args.repeats, "versions": dict(versions), "engines": engines,
                   "runs": {f"{v}/{c}": runs[v, c] for v, c in runs},
                   "medians": {f"{v}/{c}": {k: med(v, c, k) for k in keys} for v, c in runs}}
        with open(args.json, "w") as fh:
            json.dump(payload, fh, indent=2)
            fh.write("\n")
        print(f"\nwrote {args.json}")
    if args.results:
        for (label, case), ms in runs.items():
            version, engine = label.split("/")
            prefix = f"{engine}_" if version == "installed" else f"{version}_{engine}_"
            for key in ("compile", "simulate"):
                rec.figure(f"{prefix}{case}_{key}_cpu_s", med(label, case, key), "s",
                           values=[m[key] for m in ms])
        if "installed" in versions and set(engines) == set(ENGINES):
            for case in cases:
                ratios = [n["compile"] / c["compile"] for n, c in zip(runs["installed/numba", case],
                                                                        runs["installed/c", case])]
                rec.figure(f"numba_over_c_{case}", statistics.median(ratios), "x", values=ratios)
        print(f"wrote {rec.write(args.results)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
