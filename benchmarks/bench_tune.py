"""wmrtrack tune on the paper's uncertainty scenario: time, and the goals of the held-out comparison.

The scenario is ``scenarios/tune_paper.toml``: ``scenarios/montecarlo.toml``
as written (the paper's gains, t_final 30 s, dt 1 ms, t_settle 15 s, plant
mass and inertia, friction and the start drawn) with a ``[tune]`` table: 7
gains (gamma, a, b of Eq 7; c1, c2, eps1, eps2 of the ISMC law), CMA-ES,
500 candidates x 32 samples per candidate (16,000 runs of 30 s), p95 of
the RMS position error after settling, no failure, p95 peak torque <= 115 N m
(1.25 x the paper gains'), every sample's peak torque <= 250 N m.

Reported, medians over ``--repeats`` runs of :func:`wmrtrack.tune` (each in
this process, the kernel loaded once before):

* the search's wall seconds (500 candidates; goal <= 60 s), the whole
  ``tune`` (search, the leaders on 512 more samples, the held-out comparison
  on 1,000 fresh samples), runs and ns per robot-step;
* side by side, the floor: ``monte_carlo`` of the same number of runs
  (``--peer-samples``, 16,000 by default) of scenarios/montecarlo.toml, one
  batch, so the ratio is what the search costs beyond its simulations;
* the held-out comparison of the first run: p95 RMS position error after
  settling of the paper's gains over the tuned ones (goal >= 3x, stretch
  30x), held-out failures (goal 0), p95 peak torque tuned / paper (goal <= 1.25).

Run::

    python benchmarks/bench_tune.py [--repeats 1] [--peer-samples 16000] [--budget 500] [--json PATH] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import wmrtrack
from wmrtrack.scenario.scenario import load_scenario
from wmrtrack.studies.montecarlo import monte_carlo
from wmrtrack.studies.tune import tune

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "tune_paper.toml"
PEER = ROOT / "scenarios" / "montecarlo.toml"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=1, help="tune runs (default 1; each takes about a minute)")
    ap.add_argument("--budget", type=int, default=None, help="candidates (default: the scenario's 500)")
    ap.add_argument("--peer-samples", type=int, default=16_000,
                    help="runs of the monte_carlo floor (default 16000; 0 leaves it out)")
    ap.add_argument("--threads", type=int, default=os.cpu_count(), help="engine threads (all cores)")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    ap.add_argument("--out", metavar="DIR", help="also write the first run's tune outputs into DIR")
    args = ap.parse_args(argv)

    sc = load_scenario(SCENARIO)
    spec = sc.extras["tune"]
    peer = load_scenario(PEER)
    n_steps = sc.simulation.n_steps
    print(f"# wmrtrack tune, {SCENARIO.name}: {len(spec['params'])} gains, budget "
          f"{args.budget or spec['budget']} x {spec['samples']} samples, {sc.simulation.t_final:g} s at "
          f"{sc.simulation.dt * 1e3:g} ms; {args.threads} threads; load {os.getloadavg()[0]:.2f}")
    monte_carlo(peer, samples=4, threads=args.threads)  # load the kernel outside the timing

    rounds = []
    first = None
    for r in range(args.repeats):
        t0 = time.perf_counter()
        res = tune(sc, budget=args.budget, threads=args.threads)
        wall = time.perf_counter() - t0
        search_runs = sum(1 for row in res.history if row["stage"] == "search") * res.spec.samples
        entry = {"search_s": res.search_seconds, "tune_s": wall, "candidates": res.evaluated,
                 "search_runs": search_runs, "runs": res.runs,
                 "search_ns_per_robot_step": res.search_seconds / (search_runs * n_steps) * 1e9}
        if args.peer_samples:
            t0 = time.perf_counter()
            mc = monte_carlo(peer, samples=args.peer_samples, threads=args.threads)
            entry["peer_s"] = time.perf_counter() - t0
            entry["peer_engine_s"] = mc.engine_seconds
            entry["peer_ns_per_robot_step"] = entry["peer_s"] / (args.peer_samples * n_steps) * 1e9
        rounds.append(entry)
        first = first or res
        print(f"  round {r + 1}: search {entry['search_s']:.1f} s ({res.evaluated} candidates, "
              f"{search_runs} runs), tune {wall:.1f} s ({res.runs} runs)"
              + (f"; monte_carlo of {args.peer_samples}: {entry['peer_s']:.1f} s" if args.peer_samples else ""))

    med = {k: statistics.median(e[k] for e in rounds) for k in rounds[0]}
    s, t = first.comparison["start"], first.comparison["tuned"]
    ratio = s["p95.rms_pos_after"] / t["p95.rms_pos_after"]
    torque = t["p95.peak_torque"] / s["p95.peak_torque"]
    print()
    print("| measure | value |")
    print("|---|---|")
    print(f"| search, {med['candidates']:.0f} candidates x {first.spec.samples} samples [s] | "
          f"{med['search_s']:.1f} (goal <= 60) |")
    print(f"| search, ns per robot-step | {med['search_ns_per_robot_step']:.1f} |")
    if args.peer_samples:
        print(f"| monte_carlo of {args.peer_samples} runs, side by side [s] | {med['peer_s']:.1f} "
              f"({med['peer_ns_per_robot_step']:.1f} ns per robot-step) |")
        print(f"| search / monte_carlo, per robot-step | "
              f"{med['search_ns_per_robot_step'] / med['peer_ns_per_robot_step']:.2f} |")
    print(f"| whole tune (search, {first.spec.leaders} leaders x {first.spec.confirm}, held-out 2 x "
          f"{first.spec.holdout}) [s] | {med['tune_s']:.1f} |")
    print(f"| held-out p95 rms_pos_after, paper -> tuned [m] | {s['p95.rms_pos_after']:.3g} -> "
          f"{t['p95.rms_pos_after']:.3g}: {ratio:.0f}x lower (goal >= 3, stretch 30) |")
    print(f"| held-out p95 itae, paper -> tuned [m s^2] | {s['p95.itae']:.3g} -> {t['p95.itae']:.3g} |")
    print(f"| held-out failures, paper / tuned | {s['failures']} / {t['failures']} of {t['samples']} (goal 0) |")
    print(f"| held-out p95 peak torque, tuned / paper | {t['p95.peak_torque']:.1f} / "
          f"{s['p95.peak_torque']:.1f} N m = {torque:.2f} (goal <= 1.25) |")
    print(f"| held-out max peak torque, paper -> tuned [N m] | {s['max.peak_torque']:.1f} -> "
          f"{t['max.peak_torque']:.1f} |")
    print(f"| tuned gains | {', '.join(f'{k} = {v:.4g}' for k, v in first.best.items())} |")
    if args.out:
        from wmrtrack.studies.tune import outputs

        outputs.save(first, args.out)
    if args.json:
        report = {"machine": f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
                             f"Python {platform.python_version()}",
                  "load_average": os.getloadavg(), "version": wmrtrack.__version__, "rounds": rounds,
                  "median": med, "comparison": first.comparison, "best": first.best,
                  "p95_ratio": ratio, "torque_ratio": torque}
        Path(args.json).write_text(json.dumps(report, indent=2, default=str) + "\n")


if __name__ == "__main__":
    main()
