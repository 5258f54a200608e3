"""A long `wmrtrack run` (the paper's nominal case for 3,000 s at 1 ms: 3 M
recorded samples of 28 channels) and its result files, beside other writers.

1. ``wmrtrack run SCENARIO --out DIR --format F`` whole, in a fresh process
   per run and format (``parquet``, ``csv``): wall time and the process's
   peak RSS (``os.wait4``: the child's own ``getrusage``), rounds
   interleaved; and, in another fresh process running the very calls the
   command makes (``simulate``, ``Result.save(..., figures=False)``,
   ``Result.plot``), the time and peak RSS after each phase: simulate,
   write, figures.  The same for a 30 s run, for scale.
2. Writers side by side on the same time series (saved once to a .npy file,
   each writer in a fresh process that loads it): the Parquet and CSV
   writers of ``wmrtrack.report.timeseries``; the csv-module writer that
   ``Result.to_csv`` used before (``csv.writer`` over ``tolist()`` rows);
   pandas ``DataFrame.to_csv``; ``numpy.savetxt`` with ``%.17g``: seconds,
   file size, memory added while writing (peak RSS minus RSS once loaded),
   and each one's ratio to the Parquet writer and to the CSV writer.
   Every file is read back and checked equal bit for bit (NaN aside).

Kernels are compiled (or loaded) once before timing, in the cache folders
of the environment.  Run::

    python benchmarks/bench_long_run.py [--repeats 3] [--t-final 3000]
        [--peers parquet,csv,csv_module,pandas,savetxt] [--peer-repeats 1] [--json PATH]
        [--results [PATH]]

``--results`` writes benchmarks/results/bench_long_run.json
(benchmarks/README.md): ``long_<format>_wall_s`` and ``long_<format>_rss_gb``
(the ``--t-final`` run; ``short_`` the 30 s one), medians with every round,
and ``writer_<peer>_s`` per writer.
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
import time
from pathlib import Path

from _results import Results, add_results_argument

ROOT = Path(__file__).resolve().parents[1]
GOALS = {"wall": 10.0, "rss_gb": 2.0}
"""The 3,000 s `wmrtrack run`: at most 10 s and 2 GB peak RSS."""

PHASES = r"""
import json, resource, sys, time
t0 = time.perf_counter()
from wmrtrack.scenario.scenario import load_scenario
from wmrtrack.studies.single import simulate
sc = load_scenario(sys.argv[1])
out = {}
def mark(name, since):
    now = time.perf_counter()
    out[name] = {"s": now - since, "rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20}
    return now
t = mark("import", t0)
result = simulate(sc)
t = mark("simulate", t)
result.save(sys.argv[2], figures=False, format=sys.argv[3])
t = mark("write", t)
result.plot(sys.argv[2])
t = mark("figures", t)
print(json.dumps(out))
"""

WRITER = r"""
import json, resource, sys, time
import numpy as np
kind, src, dst = sys.argv[1:4]
from wmrtrack.engine.channels import CHANNELS
trace = np.load(src)
data = {c: trace[:, q] for q, c in enumerate(CHANNELS)}  # the engine's layout: column views
from wmrtrack.provenance import environment
from wmrtrack.report import timeseries
import pandas, pyarrow.parquet, csv  # imports outside the timing
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
if kind == "parquet":
    timeseries.write_parquet(dst, data, environment())
elif kind == "csv":
    timeseries.write_csv(dst, data)
elif kind == "csv_module":  # Result.to_csv before: csv.writer over tolist() rows
    with open(dst, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CHANNELS)
        cols = np.column_stack([data[c] for c in CHANNELS])
        w.writerows(cols.tolist())
elif kind == "pandas":
    pandas.DataFrame(data).to_csv(dst, index=False)
elif kind == "savetxt":
    np.savetxt(dst, trace, fmt="%.17g", delimiter=",", header=",".join(CHANNELS), comments="")
seconds = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
if kind == "parquet":
    back, _ = timeseries.read_timeseries(dst)
    back = np.column_stack([back[c] for c in CHANNELS])
else:
    back, _ = timeseries.read_timeseries(dst) if kind == "csv" else (None, None)
    if back is None:
        import pyarrow as pa, pyarrow.csv as pcsv
        table = pcsv.read_csv(dst, convert_options=pcsv.ConvertOptions(
            column_types={c: pa.float64() for c in CHANNELS}))
        back = {c: table.column(c).to_numpy() for c in CHANNELS}
    back = np.column_stack([back[c] for c in CHANNELS])
same = bool(np.array_equal(back, trace, equal_nan=True))
print(json.dumps({"s": seconds, "added_gb": (peak - base) / 2**20, "bytes": __import__("os").path.getsize(dst),
                  "exact": same}))
"""

PEERS = ("parquet", "csv", "csv_module", "pandas", "savetxt")
SUFFIX = {"parquet": ".parquet"}


def command() -> list[str]:
    exe = shutil.which("wmrtrack")
    return [exe] if exe else [sys.executable, "-m", "wmrtrack.cli"]


def scenario(folder: Path, t_final: float) -> Path:
    text = (ROOT / "scenarios" / "paper_nominal.toml").read_text()
    path = folder / f"nominal_{t_final:g}s.toml"
    path.write_text(text.replace("t_final = 30.0", f"t_final = {t_final:g}"))
    return path


def child(argv: list[str]) -> tuple[float, float, str]:
    """(wall s, peak RSS GB, stdout) of one fresh process."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    out, err = proc.stdout.read(), proc.stderr.read()
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, argv))} failed ({proc.returncode}): {err.strip()}")
    return wall, usage.ru_maxrss / 2**20, out


def median(xs):
    return statistics.median(xs) if xs else float("nan")


def run_cases(tmp: Path, cases: dict, repeats: int) -> dict:
    res = {case: {fmt: {"wall": [], "rss_gb": [], "phases": []} for fmt in ("parquet", "csv")}
           for case in cases}
    for _ in range(repeats):
        for k, (case, sc) in enumerate(cases.items()):
            for fmt in ("parquet", "csv"):
                out = tmp / f"out-{k}-{fmt}"
                wall, rss, _ = child([*command(), "run", str(sc), "--out", str(out), "--force",
                                      "-q", "--format", fmt])
                res[case][fmt]["wall"].append(wall)
                res[case][fmt]["rss_gb"].append(rss)
                shutil.rmtree(out)
                _, _, text = child([sys.executable, "-c", PHASES, str(sc), str(out), fmt])
                res[case][fmt]["phases"].append(json.loads(text))
                shutil.rmtree(out)
    return res


def run_peers(tmp: Path, sc: Path, peers, repeats: int) -> dict:
    npy = tmp / "trace.npy"
    code = ("import sys, numpy as np\nfrom wmrtrack.scenario.scenario import load_scenario\n"
            "from wmrtrack.studies.single import simulate\nfrom wmrtrack.engine.channels import CHANNELS\n"
            "r = simulate(load_scenario(sys.argv[1]))\n"
            "np.save(sys.argv[2], np.column_stack([r[c] for c in CHANNELS]))\n")
    child([sys.executable, "-c", code, str(sc), str(npy)])
    res = {p: [] for p in peers}
    for _ in range(repeats):
        for p in peers:
            dst = tmp / f"peer-{p}{SUFFIX.get(p, '.csv')}"
            _, _, text = child([sys.executable, "-c", WRITER, p, str(npy), str(dst)])
            res[p].append(json.loads(text))
            dst.unlink()
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="rounds of the `wmrtrack run` cases")
    ap.add_argument("--t-final", type=float, default=3000.0, help="the long run [s] (default 3000)")
    ap.add_argument("--peers", default=",".join(PEERS), help=f"writers to compare ({','.join(PEERS)})")
    ap.add_argument("--peer-repeats", type=int, default=1, help="rounds of the writers (default 1)")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    add_results_argument(ap, "bench_long_run")
    args = ap.parse_args(argv)
    rec = Results("bench_long_run", argv=None if argv is None else [__file__, *argv])
    peers = [p for p in args.peers.split(",") if p]
    if args.repeats < 1 or args.peer_repeats < 0 or any(p not in PEERS for p in peers):
        ap.error(f"--repeats >= 1, --peer-repeats >= 0, --peers among {','.join(PEERS)}")

    with tempfile.TemporaryDirectory(prefix="wmrtrack-bench-long-") as tmp:
        tmp = Path(tmp)
        long = scenario(tmp, args.t_final)
        cases = {f"{args.t_final:g} s": long, "30 s": scenario(tmp, 30.0)}
        child([*command(), "run", str(long), "--out", str(tmp / "warm"), "-q", "--no-figures"])
        shutil.rmtree(tmp / "warm")  # kernels compiled or loaded: not timed
        t0 = time.perf_counter()
        runs = run_cases(tmp, cases, args.repeats)
        writers = run_peers(tmp, long, peers, args.peer_repeats) if peers and args.peer_repeats else {}
        seconds = time.perf_counter() - t0

    load = os.getloadavg()
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    print(f"wmrtrack run, {args.repeats} rounds; {machine}; load {load[0]:.2f} {load[1]:.2f} "
          f"{load[2]:.2f} (1/5/15 min) after {seconds:.0f} s")
    print()
    print("| case | format | wall [s] | peak RSS [GB] | import [s] | simulate [s] | write [s] "
          "| figures [s] | RSS after simulate / write / figures [GB] |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---|")
    table = {}
    for case, by_fmt in runs.items():
        for fmt, r in by_fmt.items():
            ph = {k: median([p[k]["s"] for p in r["phases"]]) for k in r["phases"][0]}
            rss = [median([p[k]["rss_gb"] for p in r["phases"]]) for k in ("simulate", "write", "figures")]
            row = {"wall": median(r["wall"]), "rss_gb": median(r["rss_gb"]), "phases": ph,
                   "rss_after_gb": rss, "all": r}
            table.setdefault(case, {})[fmt] = row
            tag = "short" if case == "30 s" else "long"
            rec.figure(f"{tag}_{fmt}_wall_s", row["wall"], "s", values=r["wall"])
            rec.figure(f"{tag}_{fmt}_rss_gb", row["rss_gb"], "GB", values=r["rss_gb"])
            print(f"| {case} | {fmt} | {row['wall']:.2f} | {row['rss_gb']:.2f} | {ph['import']:.2f} "
                  f"| {ph['simulate']:.2f} | {ph['write']:.2f} | {ph['figures']:.2f} "
                  f"| {' / '.join(f'{x:.2f}' for x in rss)} |")
    main_case = table[f"{args.t_final:g} s"]["parquet"]
    print()
    print(f"goal: the {args.t_final:g} s run <= {GOALS['wall']:g} s and <= {GOALS['rss_gb']:g} GB: "
          f"{main_case['wall']:.2f} s, {main_case['rss_gb']:.2f} GB (parquet)")
    peer_rows = {}
    if writers:
        print()
        print(f"writers on the same {args.t_final:g} s time series ({args.peer_repeats} round(s), "
              "each in a fresh process):")
        print()
        print("| writer | seconds | file [MB] | memory added [GB] | exact | × parquet | × csv |")
        print("|---|---:|---:|---:|---|---:|---:|")
        med = {p: median([x["s"] for x in v]) for p, v in writers.items()}
        for p, v in writers.items():
            row = {"s": med[p], "mb": v[0]["bytes"] / 1e6, "added_gb": median([x["added_gb"] for x in v]),
                   "exact": all(x["exact"] for x in v)}
            ratio = lambda ref: f"{med[p] / med[ref]:.1f}" if ref in med else "-"  # noqa: E731
            peer_rows[p] = row
            rec.figure(f"writer_{p}_s", row["s"], "s", values=[x["s"] for x in v])
            print(f"| {p} | {row['s']:.2f} | {row['mb']:.0f} | {row['added_gb']:.2f} | {row['exact']} "
                  f"| {ratio('parquet')} | {ratio('csv')} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"machine": machine, "load": load, "runs": table,
                                               "writers": peer_rows, "goals": GOALS}, indent=2) + "\n")
    if args.results:
        print(f"wrote {rec.write(args.results)}")


if __name__ == "__main__":
    main()
