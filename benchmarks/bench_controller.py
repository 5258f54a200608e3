"""``wmrtrack.Controller.step`` called from Python: microseconds per call, on
the C engine and on numba side by side.

The controller of ``scenarios/paper_nominal.toml`` (Eq 7 + ISMC, the rule
gains) and of ``scenarios/paper_ctc.toml`` (Eq 7 + CTC), each replaying the
states of a ``simulate`` run with ``control_period = 5 dt`` (so the calls see
the states a loop would, and the torques are checked against the engine's,
max |difference| printed, and C's against numba's bit for bit).  Rounds
interleave, medians of per-call times (each round: one replay of the 30 s
run, 6,001 calls, by each of):

* ``Controller.step`` on the C engine (``WMRTRACK_ENGINE=c``: one ctypes call
  on the controller's bound context, :mod:`wmrtrack.runtime.cstep`);
* ``Controller.step`` on numba (``WMRTRACK_ENGINE=numba``: two numba calls);
* the C step called with the six inputs as ctypes float arguments
  (``wmrtrack_step``: what the packed call saves);
* numba's two compiled calls alone: the reference at t, the control update;
* a numba function taking the same arguments and doing nothing (the floor
  of a numba call from Python with these arguments).

The ratio is numba's step over C's: of the medians, and the median of the
per-round ratios.

Goal (issue 11): <= 20 us per call.

Run::

    python benchmarks/bench_controller.py [--repeats 7] [--json PATH] [--results [PATH]]

``--results`` writes benchmarks/results/bench_controller.json
(benchmarks/README.md): ``<case>_step_us`` (the default engine, C where a
compiler works), ``<case>_step_c_us``, ``<case>_step_numba_us``,
``<case>_step6_c_us``, ``<case>_numba_over_c`` (the median of the per-round
ratios) and numba's compiled calls ``<case>_reference_us``,
``<case>_update_us``, ``<case>_noop_us``, medians with every round.
"""

from __future__ import annotations

import argparse
import json
import os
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


def _controller(sc, engine):
    """The scenario's Controller made under ``WMRTRACK_ENGINE=engine``."""
    before = os.environ.get("WMRTRACK_ENGINE")
    os.environ["WMRTRACK_ENGINE"] = engine
    try:
        return w.Controller.from_scenario(sc)
    finally:
        if before is None:
            del os.environ["WMRTRACK_ENGINE"]
        else:
            os.environ["WMRTRACK_ENGINE"] = before


def _methods(c, nb):
    """The callables timed: the whole step on C and on numba, C's step with
    float arguments, numba's two compiled calls, the numba call floor."""
    ref, fn, ra = nb._ref, nb._ref_fn, nb._ref_args
    H, Z, o = nb._H, nb._Z, nb._out
    s, vl, p, a, n = nb._tables
    step6, address = c._cstep.step6, c._c_address

    def c_arguments(t, x, y, th, v, om):
        step6(address, t, x, y, th, v, om)

    def reference_only(t, x, y, th, v, om):
        fn(t, *ra, ref)

    def update_only(t, x, y, th, v, om):
        nb._update(ref, t, x, y, th, v, om, s, vl, p, a, n, H, Z, o)

    def floor(t, x, y, th, v, om):
        _nothing(ref, t, x, y, th, v, om, s, vl, p, a, n, H, Z, o)

    return {
        "step, C": c.step,
        "step, numba": nb.step,
        "C, float arguments": c_arguments,
        "reference at t": reference_only,
        "control update": update_only,
        "no-op numba call": floor,
    }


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
        c, nb = _controller(sc, "c"), _controller(sc, "numba")
        assert (c.engine, nb.engine) == ("c", "numba")
        rows = states.tolist()
        got_c = np.array([c.step(*row) for row in rows])
        got_nb = np.array([nb.step(*row) for row in rows])
        err = float(np.abs(got_c - torques).max())
        err_nb = float(np.abs(got_nb - torques).max())
        same = got_c.tobytes() == got_nb.tobytes()
        methods = _methods(c, nb)
        for f in methods.values():  # warm-up
            c.reset()
            nb.reset()
            _time_replay(f, states[:100])
        times = {m: [] for m in methods}
        for _ in range(args.repeats):
            for m, f in methods.items():
                c.reset()
                nb.reset()
                times[m].append(_time_replay(f, states))
        med = {m: statistics.median(v) for m, v in times.items()}
        ratios = [b / a for a, b in zip(times["step, C"], times["step, numba"])]
        ratio = statistics.median(ratios)
        for m, key in _KEYS.items():
            rec.figure(f"{name}_{key}_us", med[m], "µs", values=times[m])
        default = "step, C" if w.Controller.from_scenario(sc).engine == "c" else "step, numba"
        rec.figure(f"{name}_step_us", med[default], "µs", values=times[default])
        rec.figure(f"{name}_numba_over_c", ratio, "", values=ratios)
        out[name] = {
            "median_us": med,
            "numba_over_c": ratio,
            "numba_over_c_rounds": ratios,
            "max_torque_difference_Nm": {"c": err, "numba": err_nb},
            "c_equals_numba": same,
            "calls_per_round": len(states),
        }
        print(
            f"\n{name} ({path}), {len(states)} calls per round, {args.repeats} rounds; "
            f"max |tau - engine| = {err:.2e} N m (C), {err_nb:.2e} N m (numba); "
            f"C {'==' if same else '!='} numba bit for bit"
        )
        for m, v in med.items():
            print(f"  {m:<20} {v:7.2f} us   ({v / med['step, C']:.2f} x C's step)")
        print(
            f"  numba's step / C's: {med['step, numba'] / med['step, C']:.2f} (medians), "
            f"{ratio:.2f} (median of the rounds' ratios)"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    if args.results:
        print(f"wrote {rec.write(args.results)}")


_KEYS = {
    "step, C": "step_c",
    "step, numba": "step_numba",
    "C, float arguments": "step6_c",
    "reference at t": "reference",
    "control update": "update",
    "no-op numba call": "noop",
}


if __name__ == "__main__":
    main()
