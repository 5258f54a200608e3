"""``wmrtrack reproduce`` whole, cold and warm, each in a fresh subprocess.

Cold: numba's disk caches are empty: ``WMRTRACK_CACHE_DIR`` (the generated
kernels) and ``NUMBA_CACHE_DIR`` (every ``cache=True`` function, including
the components) point at fresh temporary folders, so the kernel of the
paper's cases compiles (one since the cold-start work: Eq 7 with ISMC and
CTC dispatched robot by robot; two before).  ``bench_cold_start.py`` measures
the same beside its floors, with the cold-start goals.  Warm: a second run with
the same folders, so the kernels load from disk.  Each of the ``--repeats``
trials makes new cache folders, runs cold once then warm once; the figures
are medians of wall time (and of the child's user + system CPU time).

Python's own bytecode cache is whatever the installation has (it is not
part of "cold": a fresh install compiles it once at install time).

Run::

    python benchmarks/bench_reproduce.py [--repeats 3] [--json PATH] [--results [PATH]]

``--results`` writes benchmarks/results/bench_reproduce.json (benchmarks/README.md):
``cold_wall_s``, ``warm_wall_s`` (median, range, per trial) and ``*_cpu_s``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import Results, add_results_argument

GOALS = {"cold": 20.0, "warm": 6.0}
"""Goals on this 2-core machine [s]."""


def command() -> list[str]:
    exe = shutil.which("wmrtrack")
    return [exe] if exe else [sys.executable, "-m", "wmrtrack.cli"]


def run_once(env: dict, out: Path) -> tuple[float, float]:
    """(wall, child CPU) seconds of one ``wmrtrack reproduce --out OUT``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([*command(), "reproduce", "--out", str(out)], env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"wmrtrack reproduce failed ({proc.returncode}): {proc.stderr.strip()}")
    for name in ("fig5.png", "fig6.png", "fig7.png", "path.png", "table1.md", "paper_results.json"):
        if not (out / name).is_file():
            raise SystemExit(f"wmrtrack reproduce did not write {name}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="cold + warm trials (default 3)")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    add_results_argument(ap, "bench_reproduce")
    args = ap.parse_args(argv)
    rec = Results("bench_reproduce", argv=None if argv is None else [__file__, *argv])
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")

    times = {"cold": {"wall": [], "cpu": []}, "warm": {"wall": [], "cpu": []}}
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="wmrtrack-bench-") as tmp:
            tmp = Path(tmp)
            env = dict(os.environ, WMRTRACK_CACHE_DIR=str(tmp / "kernels"),
                       NUMBA_CACHE_DIR=str(tmp / "numba"))
            for kind in ("cold", "warm"):
                wall, cpu = run_once(env, tmp / f"out-{kind}")
                times[kind]["wall"].append(wall)
                times[kind]["cpu"].append(cpu)

    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    print(f"wmrtrack reproduce, {args.repeats} trials; {machine}")
    summary = {}
    for kind, t in times.items():
        med = statistics.median(t["wall"])
        summary[kind] = {"wall_median": med, "cpu_median": statistics.median(t["cpu"]),
                         "wall": t["wall"], "cpu": t["cpu"], "goal": GOALS[kind]}
        print(f"{kind}: {med:6.2f} s wall median (runs: {', '.join(f'{w:.2f}' for w in t['wall'])}), "
              f"{summary[kind]['cpu_median']:.2f} s CPU; goal <= {GOALS[kind]:g} s: "
              f"{'met' if med <= GOALS[kind] else 'missed'}")
    if args.json:
        Path(args.json).write_text(json.dumps({"machine": machine, "repeats": args.repeats,
                                               "command": " ".join(command()) + " reproduce --out DIR",
                                               **summary}, indent=2) + "\n")
        print(f"wrote {args.json}")
    if args.results:
        for kind, t in times.items():
            for key in ("wall", "cpu"):
                rec.figure(f"{kind}_{key}_s", statistics.median(t[key]), "s", values=t[key])
        print(f"wrote {rec.write(args.results)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
