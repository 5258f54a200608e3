"""A sweep in this process against the same sweep on a Dask LocalCluster, beside plain Monte Carlo.

The case: scenarios/montecarlo.toml (the paper's uncertain case, 7 drawn keys,
30 s at dt = 1 ms), swept over ``velocity.eps1`` (5 values) x ``steering.a``
(4 values): 20 points x ``--samples`` (1,000) samples, ``--shard`` (1,000)
samples per shard.  Side by side in one process, each ``--repeats`` times:

* ``monte_carlo`` of the base scenario with 20 x samples samples in this
  process on every core (the peer: the same robot-steps, no sweep);
* ``sweep`` in this process (every core, shards one after another), no files;
* ``sweep`` on a ``distributed.LocalCluster`` of ``--workers`` (2) one-thread
  worker processes, started once before the timing, writing the shards to a
  folder as they arrive (the whole ``wmrtrack sweep`` path).

Reported (medians): wall seconds; robot-steps per second per core (cores =
the engine threads in process, the worker processes on Dask) and its ratio
to plain Monte Carlo's (goal >= 0.9); and on Dask the scheduling and
serialisation overhead per shard: (workers x wall - sum of the shards'
compute, as each task timed itself) / shards, as a fraction of a shard's
mean compute (goal <= 5 %).

Run::

    python benchmarks/bench_sweep.py [--samples 1000] [--shard 1000] [--repeats 3] [--json PATH]
"""

from __future__ import annotations

import argparse
import copy
import json
import logging
import os
import statistics
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import wmrtrack
from wmrtrack.execute import InProcess
from wmrtrack.provenance import environment
from wmrtrack.scenario.scenario import parse_scenario
from wmrtrack.studies.montecarlo import monte_carlo
from wmrtrack.studies.sweep import sweep

ROOT = Path(__file__).resolve().parents[1]


def case(samples: int, shard: int):
    d = tomllib.loads((ROOT / "scenarios" / "montecarlo.toml").read_text())
    d["montecarlo"]["samples"] = samples
    d["sweep"] = {"design": "grid", "shard_samples": shard,
                  "grid": {"velocity.eps1": [0.02, 0.05, 0.1, 0.2, 0.4], "steering.a": [1.5, 2.0, 2.5, 3.0]}}
    base = copy.deepcopy(d)
    del base["sweep"]
    base["montecarlo"]["samples"] = 20 * samples
    return parse_scenario(d), parse_scenario(base)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--shard", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    from distributed import Client, LocalCluster

    sc, base = case(args.samples, args.shard)
    cores = os.cpu_count() or 1
    steps = base.simulation.n_steps * base.extras["montecarlo"]["samples"]
    monte_carlo(base, samples=64)  # compile or load the kernel before timing
    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    started = time.perf_counter() - t0
    client.run(lambda: __import__("wmrtrack.studies.montecarlo.run"))  # the imports, once per worker

    rows = {"montecarlo": [], "sweep in-process": [], "sweep dask": []}
    overhead = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        monte_carlo(base, threads=cores)
        rows["montecarlo"].append(time.perf_counter() - t)
        t = time.perf_counter()
        sweep(sc, InProcess(cores))
        rows["sweep in-process"].append(time.perf_counter() - t)
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            r = sweep(sc, client, out=Path(tmp) / "sweep")
            wall = time.perf_counter() - t
        rows["sweep dask"].append(wall)
        compute = sum(r.shard_seconds.values())
        n = len(r.shard_seconds)
        overhead.append((args.workers * wall - compute) / n / (compute / n))
    client.close()
    cluster.close()

    med = {k: statistics.median(v) for k, v in rows.items()}
    per_core = {"montecarlo": steps / med["montecarlo"] / cores,
                "sweep in-process": steps / med["sweep in-process"] / cores,
                "sweep dask": steps / med["sweep dask"] / args.workers}
    out = {
        "case": f"20 points x {args.samples} samples x 30 s, {args.shard} samples per shard",
        "robot_steps": steps, "cores": cores, "dask_workers": args.workers,
        "cluster_start_s": started, "wall_s": med, "all_wall_s": rows,
        "robot_steps_per_s_per_core": per_core,
        "ratio_to_montecarlo": {k: v / per_core["montecarlo"] for k, v in per_core.items()},
        "dask_overhead_per_shard": statistics.median(overhead),
        "environment": environment(), "wmrtrack": wmrtrack.__version__,
    }
    print(f"{out['case']}; {steps:.3g} robot-steps; medians of {args.repeats}")
    print(f"{'':18s} {'wall s':>8s} {'Msteps/s/core':>14s} {'vs MC':>6s}")
    for k in rows:
        print(f"{k:18s} {med[k]:8.2f} {per_core[k] / 1e6:14.2f} {out['ratio_to_montecarlo'][k]:6.3f}")
    print(f"dask: overhead per shard {100 * out['dask_overhead_per_shard']:.1f} % of its compute "
          f"(goal <= 5 %); LocalCluster start {started:.2f} s (not in the walls)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    sys.exit(main() and 0)
