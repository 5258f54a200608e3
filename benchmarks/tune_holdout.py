"""The tuned gains of ``wmrtrack tune`` on held-out seeds: failures, error, torque.

Runs :func:`wmrtrack.tune` on a scenario (its ``[tune]`` table, with
``--set key=json`` overrides, e.g. ``--set 'search_margin=0.1'`` or
``--set 'constraints={"failures": 0, "min.min_cos_theta": {"min": 0.2}}'``),
then ``monte_carlo`` of the scenario's own gains and of the tuned ones on
``--samples`` (1,000) fresh samples of each of ``--seeds`` (3) root seeds that
tuning never drew from (checked), and prints per seed the failures, the p95
RMS position error after settling (failures as +inf) and the p95 and largest
peak torque, and the ratio scenario / tuned; then the tuned values' failures
over all the held-out samples with their exact one-sided 95 % upper bound, the
bound the confirmation reached, and tune's time against the engine time inside
it.

Run::

    python benchmarks/tune_holdout.py scenarios/tune_paper.toml [--set KEY=JSON ...] [--seeds S ...]
                                      [--json PATH] [--results [PATH]] [--out DIR]

``--results`` writes a results file (benchmarks/README.md, default
benchmarks/results/tune_holdout.json): ``tuned_failures`` (over every held-out
seed) with ``tuned_failures_<seed>`` and ``start_failures_<seed>`` per seed,
``held_out_samples``, ``held_out_upper_95``, ``confirm_samples``,
``confirm_failures``, ``confirm_upper_95``, ``ratio_p95_rms_<seed>``,
``tune_s``, ``engine_s``, ``tune_over_engine``; the bound's source, the
default margin, the tuned gains and the per-seed rows as notes.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from wmrtrack.scenario.scenario import load_scenario
from wmrtrack.studies.montecarlo import monte_carlo
from wmrtrack.studies.tune import tune
from wmrtrack.studies.tune.objective import failure_upper_bound

from _results import Results, add_results_argument

HELD_OUT = (900001, 900002, 900003)
"""Root seeds of the held-out checks (refused if tuning drew from one)."""


def _p95(x, ok):
    x = np.where(ok & np.isfinite(x), x, np.inf)
    return float(np.percentile(x, 95, method="higher"))


def check(scenario, samples: int, seed: int, threads: int) -> dict:
    """Failures, p95 rms_pos_after, p95 and max peak_torque of ``scenario`` on ``samples`` of ``seed``."""
    mc = monte_carlo(scenario, samples=samples, seed=seed, threads=threads)
    ok = np.asarray(mc.ok, dtype=bool)
    pk = np.asarray(mc.results["peak_torque"], dtype=float)
    return {"seed": seed, "samples": samples, "failures": int((~ok).sum()),
            "p95.rms_pos_after": _p95(np.asarray(mc.results["rms_pos_after"], dtype=float), ok),
            "p95.peak_torque": _p95(pk, ok), "max.peak_torque": float(np.max(np.where(ok, pk, np.inf)))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenario", type=Path)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=JSON", help="[tune] key override")
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--seeds", type=int, nargs="*", default=list(HELD_OUT))
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--out", metavar="DIR", help="also write the tune outputs into DIR")
    add_results_argument(ap, "tune_holdout")
    args = ap.parse_args(argv)
    rec = Results(Path(args.results).stem if args.results else "tune_holdout", script="tune_holdout.py",
                  argv=None if argv is None else [__file__, *argv])

    sc = load_scenario(args.scenario)
    table = dict(sc.extras["tune"])
    for item in args.set:
        key, value = item.split("=", 1)
        table[key] = json.loads(value)
        if table[key] is None:  # key=null: the key removed
            del table[key]
    sc = sc.replace(extras={**sc.extras, "tune": table})
    t0 = time.perf_counter()
    res = tune(sc, threads=args.threads)
    wall = time.perf_counter() - t0
    drawn = set(res.seeds["search"]) | {res.seeds["confirm"], res.seeds["holdout"]}
    if drawn & set(args.seeds):
        raise SystemExit(f"held-out seeds {sorted(drawn & set(args.seeds))} were drawn while tuning")
    c = res.bound.get("confirm", {})
    aim = (f" (failure_bound {c['target']:g}, {res.spec.bound_source}: {'reached' if c['reached'] else 'not reached'})"
           if c.get("target") is not None else "")
    margin = "none" if res.cos_margin is None else f"min_cos_theta >= {res.cos_margin['min']:.4g}"
    print(f"# {args.scenario.name} {' '.join(args.set)}: tune {wall:.1f} s, engine {res.engine_seconds:.1f} s "
          f"({wall / res.engine_seconds:.3f}x), {res.runs} runs; confirmation {c.get('failures')} of "
          f"{c.get('samples')} failed, 95 % bound {c.get('upper_95', float('nan')):.3g}{aim}; default search margin "
          f"{margin}; best {res.best}; "
          f"load {os.getloadavg()[0]:.2f}", flush=True)
    rows = []
    for seed in args.seeds:
        a = check(load_scenario(args.scenario), args.samples, seed, args.threads)
        b = check(res.scenario, args.samples, seed, args.threads)
        ratio = a["p95.rms_pos_after"] / b["p95.rms_pos_after"]
        rows.append({"seed": seed, "start": a, "tuned": b, "ratio": ratio})
        print(f"  seed {seed}: failures {a['failures']} -> {b['failures']} of {args.samples}; p95 rms_pos_after "
              f"{a['p95.rms_pos_after']:.3g} -> {b['p95.rms_pos_after']:.3g} ({ratio:.3g}x lower); p95 peak torque "
              f"{a['p95.peak_torque']:.1f} -> {b['p95.peak_torque']:.1f}, max {a['max.peak_torque']:.1f} -> "
              f"{b['max.peak_torque']:.1f} N m", flush=True)
    k = sum(r["tuned"]["failures"] for r in rows)
    n = args.samples * len(rows)
    print(f"  held-out, tuned: {k} failures of {n}, 95 % upper bound {failure_upper_bound(n, k):.3g} "
          f"(scenario's values: {sum(r['start']['failures'] for r in rows)} of {n}); load {os.getloadavg()[0]:.2f}")
    if args.results:
        rec.figure("tuned_failures", k, "", note=f"held-out failures of the tuned values over {n} samples")
        rec.figure("held_out_samples", n, "")
        rec.figure("held_out_upper_95", failure_upper_bound(n, k), "",
                   note="exact one-sided 95 % upper bound on the tuned values' failure rate, all held-out seeds")
        for r in rows:
            rec.figure(f"tuned_failures_{r['seed']}", r["tuned"]["failures"], "")
            rec.figure(f"start_failures_{r['seed']}", r["start"]["failures"], "")
            if np.isfinite(r["ratio"]):
                rec.figure(f"ratio_p95_rms_{r['seed']}", r["ratio"], "x",
                           note="held-out p95 rms_pos_after, scenario's values / tuned")
        if c:
            rec.figure("confirm_samples", c["samples"], "")
            rec.figure("confirm_failures", c["failures"], "")
            rec.figure("confirm_upper_95", c["upper_95"], "")
        rec.figure("tune_s", wall, "s")
        rec.figure("engine_s", res.engine_seconds, "s", note="engine time inside tune (its run_batch calls)")
        rec.figure("tune_over_engine", wall / res.engine_seconds, "x")
        rec.figure("runs", res.runs, "")
        notes = {"scenario": str(args.scenario), "set": args.set, "seeds": args.seeds,
                 "failure_bound": res.spec.target_bound, "failure_bound_source": res.spec.bound_source,
                 "cos_margin": res.cos_margin, "best": res.best, "bound": res.bound,
                 "held_out": rows, "comparison": res.comparison}
        rec.notes = json.loads(json.dumps(notes, default=str))
        print(f"wrote {rec.write(args.results)}")
    if args.out:
        res.save(args.out)
    if args.json:
        Path(args.json).write_text(json.dumps({"set": args.set, "tune_s": wall, "engine_s": res.engine_seconds,
                                               "runs": res.runs, "best": res.best, "bound": res.bound,
                                               "comparison": res.comparison, "held_out": rows,
                                               "history_confirm": [h for h in res.history
                                                                   if h["stage"] == "confirm"]},
                                              indent=2, default=str) + "\n")


if __name__ == "__main__":
    main()
