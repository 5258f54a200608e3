"""The tuned gains of ``wmrtrack tune`` on held-out seeds: failures, error, torque.

Runs :func:`wmrtrack.tune` on a scenario (its ``[tune]`` table, with
``--set key=json`` overrides, e.g. ``--set 'search_margin=0.1'`` or
``--set 'constraints={"failures": 0, "min.min_cos_theta": {"min": 0.2}}'``),
then ``monte_carlo`` of the scenario's own gains and of the tuned ones on
``--samples`` (1,000) fresh samples of each of ``--seeds`` (3) root seeds that
tuning never drew from (checked), and prints per seed the failures, the p95
RMS position error after settling (failures as +inf) and the p95 and largest
peak torque, and the ratio scenario / tuned.

Run::

    python benchmarks/tune_holdout.py scenarios/tune_paper.toml [--set KEY=JSON ...] [--json PATH] [--out DIR]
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
    args = ap.parse_args(argv)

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
    print(f"# {args.scenario.name} {' '.join(args.set)}: tune {wall:.1f} s, engine {res.engine_seconds:.1f} s, "
          f"{res.runs} runs; confirmation {c.get('failures')} of {c.get('samples')} failed, 95 % bound "
          f"{c.get('upper_95', float('nan')):.3g}; best {res.best}")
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
