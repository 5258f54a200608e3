"""Cold start: ``import wmrtrack``, ``wmrtrack check``, ``wmrtrack reproduce``
warm and fresh, each in a fresh process, beside the floors of Python itself.

Every figure is the median over ``--repeats`` rounds of the wall time (and
the child's user + system CPU time) of one new process.  Each round runs,
one after another: the floors (``python -c pass``, ``import numpy``,
``import numba`` and a one-line ``cache=True`` numba function loaded from
numba's disk cache, the least any process that runs a compiled kernel
pays), then ``import wmrtrack``, ``wmrtrack check scenarios/paper_nominal.toml``,
``wmrtrack reproduce`` warm (caches filled by an untimed run first) and,
with ``--fresh`` rounds, ``wmrtrack reproduce`` on empty
``WMRTRACK_CACHE_DIR`` and ``NUMBA_CACHE_DIR`` (both kernels compile, one
in a second process).  Interleaving the rounds lets the load of a shared
machine fall on every row alike; ratios to the floors are printed beside the
times, and the load average before and after.

``--phases`` also runs a reproduction's steps in one process with a clock
between them (imports, batches, the kernel's module, the kernel loaded
from numba's cache, which brings in numba's own machinery, with the five
runs, the figures' import and drawing), warm in every round and on empty
caches once, wall and CPU time of each step: where the time goes.

Run::

    python benchmarks/bench_cold_start.py [--repeats 5] [--fresh 3] [--phases] \
        [--src LABEL=PATH ...] [--json PATH] [--results [PATH]]

``--src before=/path/to/old/src --src after=src`` runs the wmrtrack rows of
each version of the package (its ``src`` folder first on ``PYTHONPATH``)
in the same rounds, side by side.

``--results`` writes benchmarks/results/bench_cold_start.json
(benchmarks/README.md): per row ``<row>_wall_s`` and ``<row>_cpu_s``
(``check``, ``import_wmrtrack``, ``reproduce_warm``, ``reproduce_fresh``, the
floors; ``<label>_`` first with ``--src``), and with ``--phases``
``phase_<warm|fresh>_<step>_s`` and ``figures_warm_s`` (matplotlib's import
and the four figures).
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

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_nominal.toml"

GOALS = {"check": 0.6, "reproduce_warm": 1.5, "reproduce_fresh": 6.0}
"""Goals on this 2-core machine [s] (issue 13)."""

_NUMBA_FLOOR = """\
import numba


@numba.njit(cache=True)
def one(x):
    return x + 1.0


one(1.0)
"""

# the steps of wmrtrack reproduce as studies.paper.reproduce runs them (the five cases as one batch)
_PHASES = r"""
import json, sys, tempfile, time
t0, c0 = time.perf_counter(), time.process_time()
marks = {}
def mark(name):
    global t0, c0
    now, cpu = time.perf_counter(), time.process_time()
    marks[name] = [now - t0, cpu - c0]
    t0, c0 = now, cpu
import wmrtrack.cli
mark("import wmrtrack.cli")
from wmrtrack.studies import paper
from wmrtrack.engine.batch import Batch, concat
from wmrtrack.report.result import Result
from wmrtrack.engine.run import run_batch
mark("import the study and the engine")
cases = paper.cases()
batches = [Batch.from_scenario(sc) for sc in cases.values()]
mark("batches (reference, rows)")
batch = concat(batches)
batch.kernel()
mark("the kernel's module (codegen)")
out = run_batch(batch, traced=tuple(range(len(batch))))
mark("kernel load or compile + the runs")
results = {name: Result.from_batch(batch, out, k, slot=k) for k, name in enumerate(cases)}
from wmrtrack.report import plots
mark("import the figures (matplotlib)")
plots.paper_figures(results, tempfile.mkdtemp())
mark("figures")
print(json.dumps(marks))
"""


def wmrtrack_command() -> list[str]:
    exe = shutil.which("wmrtrack")
    return [exe] if exe else [sys.executable, "-m", "wmrtrack.cli"]


def timed(cmd: list[str], env: dict, cwd=None) -> tuple[float, float, str]:
    """(wall, child CPU, stdout) of one run of ``cmd``; exits on failure."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, proc.stdout


def caches(folder: Path, src: str | None = None) -> dict:
    env = dict(os.environ, WMRTRACK_CACHE_DIR=str(folder / "wmrtrack"), NUMBA_CACHE_DIR=str(folder / "numba"))
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([src, env.get("PYTHONPATH", "")])
    return env


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="rounds of the warm rows (default 5)")
    ap.add_argument("--fresh", type=int, default=3,
                    help="rounds that also run reproduce on empty caches (default 3; 0 skips it)")
    ap.add_argument("--phases", action="store_true", help="also time a warm reproduction's steps")
    ap.add_argument("--src", action="append", default=[], metavar="LABEL=PATH",
                    help="a version of the package to time (its src folder); repeatable")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    add_results_argument(ap, "bench_cold_start")
    args = ap.parse_args(argv)
    rec = Results("bench_cold_start", argv=None if argv is None else [__file__, *argv])
    if args.repeats < 1 or args.fresh < 0:
        ap.error("--repeats must be >= 1 and --fresh >= 0")
    versions = {}
    for item in args.src:
        label, sep, path = item.partition("=")
        if not sep or not Path(path, "wmrtrack", "__init__.py").is_file():
            ap.error(f"--src {item}: give LABEL=PATH, PATH a folder holding wmrtrack/")
        versions[label] = str(Path(path).resolve())
    versions = versions or {"": None}

    py = sys.executable
    wm = wmrtrack_command()
    floors = {"python -c pass": [py, "-c", "pass"], "import numpy": [py, "-c", "import numpy"],
              "import numba": [py, "-c", "import numba"], "numba: one cached function": None}
    times: dict[str, dict] = {}
    phases: dict[str, dict] = {}

    def record(name, wall, cpu):
        t = times.setdefault(name, {"wall": [], "cpu": []})
        t["wall"].append(wall)
        t["cpu"].append(cpu)

    load_before = load()
    with tempfile.TemporaryDirectory(prefix="wmrtrack-cold-") as tmp:
        tmp = Path(tmp)
        (tmp / "floor").mkdir()
        (tmp / "floor" / "numba_floor.py").write_text(_NUMBA_FLOOR)
        floors["numba: one cached function"] = [py, str(tmp / "floor" / "numba_floor.py")]
        warm = {label: caches(tmp / f"warm{k}", src) for k, (label, src) in enumerate(versions.items())}
        env0 = next(iter(warm.values()))
        timed(floors["numba: one cached function"], env0)  # fills numba's cache of the floor
        for label, env in warm.items():
            timed([*wm, "check", str(SCENARIO)], env)  # fills the path cache
            timed([*wm, "reproduce", "--out", str(tmp / f"out-{label}")], env)  # compiles the kernels
            if args.phases:
                timed([py, "-c", _PHASES], env)  # the kernel of the five cases as one batch
                fresh = tmp / f"phases-fresh-{label}"
                _, _, out = timed([py, "-c", _PHASES], caches(fresh, versions[label]))
                for step, seconds in json.loads(out.strip().splitlines()[-1]).items():
                    phases.setdefault(f"{label} fresh", {}).setdefault(step, []).append(seconds)
                shutil.rmtree(fresh, ignore_errors=True)
        for k in range(args.repeats):
            for name, cmd in floors.items():
                record(name, *timed(cmd, env0, cwd=tmp)[:2])
            for label, env in warm.items():
                tag = f" [{label}]" if label else ""
                record("import wmrtrack" + tag, *timed([py, "-c", "import wmrtrack"], env, cwd=tmp)[:2])
                record("wmrtrack check" + tag, *timed([*wm, "check", str(SCENARIO)], env, cwd=tmp)[:2])
                record("reproduce warm" + tag,
                       *timed([*wm, "reproduce", "--out", str(tmp / f"out-{label}")], env, cwd=tmp)[:2])
                if k < args.fresh:
                    fresh = tmp / f"fresh-{label}-{k}"
                    src = versions[label]
                    record("reproduce fresh" + tag,
                           *timed([*wm, "reproduce", "--out", str(fresh / "out")], caches(fresh, src))[:2])
                    shutil.rmtree(fresh, ignore_errors=True)
                if args.phases:
                    _, _, out = timed([py, "-c", _PHASES], env)
                    for step, seconds in json.loads(out.strip().splitlines()[-1]).items():
                        phases.setdefault(f"{label} warm", {}).setdefault(step, []).append(seconds)
    load_after = load()

    machine = (f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
               f"load average before {load_before}, after {load_after}")
    print(f"cold start, {args.repeats} rounds ({args.fresh} with a fresh reproduce); {machine}")
    floor_wall = statistics.median(times["python -c pass"]["wall"])
    numba_wall = statistics.median(times["numba: one cached function"]["wall"])
    print(f"{'':32s} {'wall [s]':>9s} {'CPU [s]':>8s} {'/ pass':>7s} {'/ numba fn':>10s}  goal")
    summary = {}
    for name, t in times.items():
        wall, cpu = statistics.median(t["wall"]), statistics.median(t["cpu"])
        goal = GOALS.get(name.split(" [")[0].replace("wmrtrack ", "").replace(" ", "_"))
        verdict = f"<= {goal:g} s: {'met' if wall <= goal else 'missed'}" if goal else ""
        print(f"{name:32s} {wall:9.3f} {cpu:8.3f} {wall / floor_wall:6.1f}x {wall / numba_wall:9.2f}x  {verdict}")
        summary[name] = {"wall_median": wall, "cpu_median": cpu, "wall": t["wall"], "cpu": t["cpu"],
                         "goal": goal}
    for label, steps in phases.items():
        print(f"\nreproduce by step [{label.strip()}] (one process, medians) [s]:")
        print(f"  {'':36s} {'wall':>7s} {'CPU':>7s}")
        walls = {step: statistics.median(v[0] for v in values) for step, values in steps.items()}
        cpus = {step: statistics.median(v[1] for v in values) for step, values in steps.items()}
        for step in steps:
            print(f"  {step:36s} {walls[step]:7.3f} {cpus[step]:7.3f}")
        print(f"  {'total':36s} {sum(walls.values()):7.3f} {sum(cpus.values()):7.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps({
            "machine": machine, "repeats": args.repeats, "fresh": args.fresh, "rows": summary,
            "phases": {label: {k: {"wall": statistics.median(x[0] for x in v),
                                   "cpu": statistics.median(x[1] for x in v)} for k, v in steps.items()}
                       for label, steps in phases.items()}}, indent=2) + "\n")
        print(f"wrote {args.json}")
    if args.results:
        record_results(rec, times, phases)
        print(f"wrote {rec.write(args.results)}")
    return 0


_STEPS = {"import wmrtrack.cli": "import_cli", "import the study and the engine": "import_engine",
          "batches (reference, rows)": "batches", "the kernel's module (codegen)": "codegen",
          "kernel load or compile + the runs": "kernel_and_runs",
          "import the figures (matplotlib)": "import_matplotlib", "figures": "figures"}


def _key(text: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in text.lower()).strip("_").replace("__", "_")


def record_results(rec: Results, times: dict, phases: dict) -> None:
    """The rows and steps as figures of ``rec`` (medians, with every round)."""
    names = {"wmrtrack check": "check", "reproduce warm": "reproduce_warm",
             "reproduce fresh": "reproduce_fresh", "import wmrtrack": "import_wmrtrack"}
    for name, t in times.items():
        row, _, label = name.partition(" [")
        key = names.get(row) or _key(row)
        key = f"{_key(label.rstrip(']'))}_{key}" if label else key
        for kind in ("wall", "cpu"):
            rec.figure(f"{key}_{kind}_s", statistics.median(t[kind]), "s", values=t[kind])
    for label, steps in phases.items():
        version, _, kind = label.strip().rpartition(" ")
        prefix = f"{_key(version)}_" if version else ""
        for step, values in steps.items():
            rec.figure(f"{prefix}phase_{kind}_{_STEPS.get(step, _key(step))}_s",
                       statistics.median(v[0] for v in values), "s", values=[v[0] for v in values])
        draw = [sum(v[k][0] for v in (steps["import the figures (matplotlib)"], steps["figures"]))
                for k in range(len(steps["figures"]))]
        rec.figure(f"{prefix}figures_{kind}_s", statistics.median(draw), "s", values=draw,
                   note="import matplotlib + the four figures, in one process")


if __name__ == "__main__":
    sys.exit(main())
