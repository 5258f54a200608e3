"""wmrtrack tune: the whole tune against the engine time of exactly the runs it made.

The scenario is ``scenarios/tune_paper.toml`` by default (``--scenario``):
the paper's uncertain case with a ``[tune]`` table of 7 gains (gamma, a, b of
Eq 7; c1, c2, eps1, eps2 of the ISMC law), CMA-ES, 500 candidates x 32
samples, the leaders checked on more samples, the held-out comparison on
1,000.  ``--set KEY=JSON`` changes a ``[tune]`` key (``--set failure_bound=0.001
--set confirm=null``; null removes a key).

Each round, in this process (the kernel loaded once before):

1. ``tune(..., record=True)`` and writing its folder (tuned.toml,
   history.csv, summary.json, comparison.md and the figures), timed whole:
   what ``wmrtrack tune`` does after its start-up;
2. at once after, every batch that tune ran (search, confirmation,
   held-out comparison), run again through ``run_batch`` alone with the same
   kernel, threads and slices, timed batch by batch and summed: the engine
   time of exactly those runs;

and prints the ratio whole / engine (goal <= 1.2), beside the engine time
measured inside tune itself.  The held-out goals of the first round are
printed too (p95 RMS after settling scenario / tuned, failures, torques).

Run::

    python benchmarks/bench_tune.py [--scenario PATH] [--set KEY=JSON ...] [--repeats 1] [--budget N]
                                    [--threads N] [--json PATH] [--results [PATH]] [--out DIR]

``--results`` writes a results file (benchmarks/README.md, default
benchmarks/results/bench_tune.json): ``whole_s``, ``engine_s`` (the replay),
``engine_in_tune_s``, ``whole_over_engine``, ``tune_over_engine_in_tune``
(medians, with every round), ``runs``, ``batches``, ``confirm_samples``,
``confirm_failures``, ``confirm_upper_95``, ``held_out_failures``,
``held_out_samples``, ``p95_rms_ratio``; the bound's source, the default
margin and the tuned gains as notes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import wmrtrack
from wmrtrack.engine.run import run_batch
from wmrtrack.scenario.scenario import load_scenario
from wmrtrack.studies.montecarlo import monte_carlo
from wmrtrack.studies.tune import TuneSpec, outputs, tune
from wmrtrack.studies.tune.evaluate import pieces_of

from _results import Results, add_results_argument

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "tune_paper.toml"


def engine_time(batches, kernel, threads: int) -> float:
    """Wall seconds of ``run_batch`` over ``batches``, as tune ran them."""
    total = 0.0
    for batch in batches:
        t0 = time.perf_counter()
        run_batch(batch, kernel=kernel, traced=(), threads=threads, pieces=pieces_of(len(batch), threads))
        total += time.perf_counter() - t0
    return total


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", type=Path, default=SCENARIO)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=JSON", help="[tune] key override")
    ap.add_argument("--repeats", type=int, default=1, help="rounds (default 1; each takes minutes)")
    ap.add_argument("--budget", type=int, default=None, help="candidates (default: the scenario's)")
    ap.add_argument("--threads", type=int, default=os.cpu_count(), help="engine threads (all cores)")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    ap.add_argument("--out", metavar="DIR", help="write the first round's tune folder into DIR")
    add_results_argument(ap, "bench_tune")
    args = ap.parse_args(argv)
    rec = Results(Path(args.results).stem if args.results else "bench_tune", script="bench_tune.py",
                  argv=None if argv is None else [__file__, *argv])

    sc = load_scenario(args.scenario)
    table = dict(sc.extras["tune"])
    for item in args.set:
        key, value = item.split("=", 1)
        table[key] = json.loads(value)
        if table[key] is None:
            del table[key]
    sc = sc.replace(extras={**sc.extras, "tune": table})
    n_steps = sc.simulation.n_steps
    spec = TuneSpec.of(sc)
    print(f"# wmrtrack tune, {args.scenario.name} {' '.join(args.set)}: {len(spec.params)} gains, budget "
          f"{args.budget or spec.max_candidates} x {spec.samples} samples, {sc.simulation.t_final:g} s at "
          f"{sc.simulation.dt * 1e3:g} ms; {args.threads} threads; load {os.getloadavg()[0]:.2f}")
    monte_carlo(sc, samples=4, threads=args.threads)  # load the kernel outside the timing

    rounds, first = [], None
    for r in range(args.repeats):
        folder = Path(args.out) if (args.out and r == 0) else Path(tempfile.mkdtemp(prefix="bench_tune_"))
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        res = tune(sc, budget=args.budget, threads=args.threads, record=True)
        outputs.save(res, folder)
        whole = time.perf_counter() - t0
        kernel = res.batches[0].kernel()
        engine = engine_time(res.batches, kernel, args.threads)
        stages = {}
        for row in res.history:
            stages[row["stage"]] = stages.get(row["stage"], 0) + row["samples"]
        entry = {"whole_s": whole, "tune_s": res.seconds, "engine_s": engine,
                 "engine_in_tune_s": res.engine_seconds, "ratio": whole / engine,
                 "ratio_in_tune": res.seconds / res.engine_seconds, "runs": res.runs,
                 "batches": len(res.batches), "search_runs": stages.get("search", 0),
                 "confirm_runs": stages.get("confirm", 0),
                 "ns_per_robot_step": engine / (res.runs * n_steps) * 1e9,
                 "load": [load0, os.getloadavg()[0]]}
        rounds.append(entry)
        first = first or res
        res.batches = None
        print(f"  round {r + 1}: tune + folder {whole:.1f} s; the same {res.runs} runs ({entry['batches']} "
              f"batches) in the engine alone {engine:.1f} s: ratio {entry['ratio']:.3f} (engine inside tune "
              f"{res.engine_seconds:.1f} s, tune / that {entry['ratio_in_tune']:.3f}); load "
              f"{load0:.1f} -> {entry['load'][1]:.1f}", flush=True)

    med = {k: statistics.median(e[k] for e in rounds) for k in rounds[0] if k != "load"}
    s, t = first.comparison["start"], first.comparison["tuned"]
    improvement = s["p95.rms_pos_after"] / t["p95.rms_pos_after"]
    c = first.bound.get("confirm") or {}
    h = first.bound["holdout"]
    print()
    print("| measure | value |")
    print("|---|---|")
    print(f"| whole tune and its folder [s] | {med['whole_s']:.1f} |")
    print(f"| engine alone, the same {med['runs']:.0f} runs ({med['search_runs']:.0f} search, "
          f"{med['confirm_runs']:.0f} confirmation, the rest held-out) [s] | {med['engine_s']:.1f} "
          f"({med['ns_per_robot_step']:.1f} ns per robot-step) |")
    print(f"| whole / engine | **{med['ratio']:.3f}** (goal <= 1.2) |")
    print(f"| tune / engine time inside tune | {med['ratio_in_tune']:.3f} |")
    print(f"| confirmation: failures of the tuned values, 95 % upper bound | {c.get('failures')} of "
          f"{c.get('samples')}, {c.get('upper_95', float('nan')):.3g} |")
    print(f"| held-out: failures scenario / tuned, 95 % upper bound (tuned) | {s['failures']} / {t['failures']} "
          f"of {t['samples']}, {h['upper_95']:.3g} |")
    print(f"| held-out p95 rms_pos_after, scenario -> tuned [m] | {s['p95.rms_pos_after']:.3g} -> "
          f"{t['p95.rms_pos_after']:.3g}: {improvement:.3g}x lower (goal >= 3) |")
    print(f"| held-out p95 / max peak torque, tuned [N m] | {t['p95.peak_torque']:.1f} / "
          f"{t['max.peak_torque']:.1f} |")
    print(f"| tuned gains | {', '.join(f'{k} = {v:.5g}' for k, v in first.best.items())} |")
    if args.results:
        for key, unit in (("whole_s", "s"), ("engine_s", "s"), ("engine_in_tune_s", "s")):
            rec.figure(key, med[key], unit, values=[e[key] for e in rounds])
        rec.figure("whole_over_engine", med["ratio"], "x", values=[e["ratio"] for e in rounds],
                   note="tune and its folder / the same batches again through run_batch alone (goal <= 1.2)")
        rec.figure("tune_over_engine_in_tune", med["ratio_in_tune"], "x",
                   values=[e["ratio_in_tune"] for e in rounds], note="tune / its own run_batch calls")
        for key in ("runs", "batches", "search_runs", "confirm_runs"):
            rec.figure(key, int(med[key]), "")
        if c:
            rec.figure("confirm_samples", c["samples"], "")
            rec.figure("confirm_failures", c["failures"], "")
            rec.figure("confirm_upper_95", c["upper_95"], "")
        rec.figure("held_out_failures", t["failures"], "")
        rec.figure("held_out_samples", t["samples"], "")
        if improvement == improvement and improvement not in (float("inf"), 0.0):
            rec.figure("p95_rms_ratio", improvement, "x", note="held-out p95 rms_pos_after, scenario / tuned")
        rec.notes = json.loads(json.dumps(
            {"scenario": str(args.scenario), "set": args.set, "rounds": rounds,
             "failure_bound": first.spec.target_bound, "failure_bound_source": first.spec.bound_source,
             "cos_margin": first.cos_margin, "best": first.best, "bound": first.bound}, default=str))
        print(f"wrote {rec.write(args.results)}")
    if args.json:
        report = {"machine": f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
                             f"Python {platform.python_version()}",
                  "scenario": str(args.scenario), "set": args.set, "version": wmrtrack.__version__,
                  "rounds": rounds, "median": med, "comparison": first.comparison, "bound": first.bound,
                  "best": first.best, "improvement": improvement}
        Path(args.json).write_text(json.dumps(report, indent=2, default=str) + "\n")


if __name__ == "__main__":
    main()
