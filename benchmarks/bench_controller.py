"""``wmrtrack.Controller.step`` called from Python: microseconds per call.

The controller of ``scenarios/paper_nominal.toml`` (Eq 7 + ISMC, the rule
gains) and of ``scenarios/paper_ctc.toml`` (Eq 7 + CTC), each replaying the
states of a ``simulate`` run with ``control_period = 5 dt`` (so the calls see
the states a loop would, and the torques are checked against the engine's,
max |difference| printed).  Rounds interleave, medians of per-call times
(each round: one replay of the 30 s run, 6,001 calls):

* ``Controller.step`` whole;
* its two compiled calls alone: the reference at t, the control update;
* a numba function taking the same arguments and doing nothing (the floor
  of a call from Python with these arguments).

Goal (issue 11): <= 20 us per call.

Run::

    python benchmarks/bench_controller.py [--repeats 7] [--json PATH] [--results [PATH]]

``--results`` writes benchmarks/results/bench_controller.json
(benchmarks/README.md): ``<case>_step_us`` and the compiled calls'
``<case>_reference_us``, ``<case>_update_us``, ``<case>_noop_us``, medians
with every round.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
from _results import Results, add_results_argument
from numba import njit

import wmrtrack as w
from wmrtrack.scenario.scenario import load_scenario

CASES = {"ismc": "scenarios/paper_nominal.toml", "ctc": "scenarios/paper_ctc.toml"}


@njit(cache=True)
def _nothing(ref, t, x, y, th, v, om, s, vl, p, a, n, H, Z, out):
    return None


def _case(path):
    sc = load_scenario(path)
    sc = sc.replace(simulation=sc.simulation.model_copy(update={"control_period": 5 * sc.simulation.dt}))
    r = w.simulate(sc)
    k = slice(0, None, 5)
    states = np.column_stack([r[c][k] for c in ("t", "x", "y", "theta", "v", "omega")])
    return sc, states, np.column_stack([r["tau_l"][k], r["tau_r"][k]])


def _time_replay(fn, states):
    rows = states.tolist()
    t0 = time.perf_counter()
    for row in rows:
        fn(*row)
    return (time.perf_counter() - t0) / len(rows) * 1e6


def _methods(ctl):
    """The callables timed: the whole step, its two compiled calls, the call floor."""
    ref, fn, ra = ctl._ref, ctl._ref_fn, ctl._ref_args
    H, Z, o = ctl._H, ctl._Z, ctl._out
    s, vl, p, a, n = ctl._tables

    def reference_only(t, x, y, th, v, om):
        fn(t, *ra, ref)

    def update_only(t, x, y, th, v, om):
        ctl._update(ref, t, x, y, th, v, om, s, vl, p, a, n, H, Z, o)

    def floor(t, x, y, th, v, om):
        _nothing(ref, t, x, y, th, v, om, s, vl, p, a, n, H, Z, o)

    return {"Controller.step": ctl.step, "reference at t": reference_only,
            "control update": update_only, "no-op numba call": floor}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", default=None)
    add_results_argument(ap, "bench_controller")
    args = ap.parse_args(argv)
    rec = Results("bench_controller", argv=None if argv is None else [__file__, *argv])
    out = {}
    for name, path in CASES.items():
        sc, states, torques = _case(path)
        ctl = w.Controller.from_scenario(sc)
        got = np.array([ctl.step(*row) for row in states.tolist()])
        err = float(np.abs(got - torques).max())
        methods = _methods(ctl)
        for f in methods.values():  # warm-up
            ctl.reset()
            _time_replay(f, states[:100])
        times = {m: [] for m in methods}
        for _ in range(args.repeats):
            for m, f in methods.items():
                ctl.reset()
                times[m].append(_time_replay(f, states))
        med = {m: statistics.median(v) for m, v in times.items()}
        for m, key in _KEYS.items():
            rec.figure(f"{name}_{key}_us", med[m], "µs", values=times[m])
        out[name] = {"median_us": med, "max_torque_difference_Nm": err, "calls_per_round": len(states)}
        print(f"\n{name} ({path}), {len(states)} calls per round, {args.repeats} rounds; "
              f"max |tau - engine| = {err:.2e} N m")
        for m, v in med.items():
            print(f"  {m:<20} {v:7.2f} us   ({v / med['Controller.step']:.2f} x step)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    if args.results:
        print(f"wrote {rec.write(args.results)}")


_KEYS = {"Controller.step": "step", "reference at t": "reference", "control update": "update",
         "no-op numba call": "noop"}


if __name__ == "__main__":
    main()
