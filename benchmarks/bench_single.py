"""One run of the paper's nominal case: wmrtrack against python-control and scipy.

The case is ``wmrtrack.paper.cases()["nominal"]``: 30 s at dt = 1 ms, Eq 7
steering (gamma, a, b = 1, 2, 6), ISMC (Eq 11-18, sat boundary layer,
eps = 0.01, 0.05, c = 0.5, 1) with the rule gains (Eq 21-22, k1 = 1.78885,
k2 = 2.62506), plant = model (M = 9 kg, I = 5 kg m^2, r = 1 m, L = 0.5 m, no
friction), from (x, y, theta, v, omega) = (3, 2, 0, 0, -1), z = 0.

Timed in one process, one warm-up call each, then ``--repeats`` rounds that
interleave the methods (so load from other processes falls on all alike);
wall and CPU medians, and minor page faults per call:

* ``wmrtrack.simulate(scenario)`` (batch + engine + Result);
* ``Batch.from_scenario(scenario)`` alone (gain rule, tables; the reference
  table of a spec is remembered, so after the warm-up it is not re-evaluated,
  in this row as in ``simulate``);
* the bare engine call ``run.run_batch`` on a batch (and its kernel) built once;
* python-control: the closed loop as ``control.nlsys`` and
  ``control.input_output_response`` on the 1 ms grid with its default
  integrator, ``scipy.integrate.solve_ivp`` RK45, at rtol = 1e-9,
  atol = 1e-11 (the goal's peer: wmrtrack.simulate >= 300x faster);
* python-control again with ``solve_ivp_method="LSODA"`` at the same
  tolerances (the integrator of the next row, plus python-control's own
  per-call and per-output overhead);
* ``scipy.integrate.solve_ivp`` directly, LSODA, rtol = 1e-9, atol = 1e-11,
  ``t_eval`` on the 1 ms grid, no dense output (the goal's peer:
  wmrtrack.simulate >= 6x faster);
* python-control with its defaults (RK45, rtol = 1e-3, atol = 1e-6), and
  two work-precision points: LSODA at rtol = 1e-6 and wmrtrack at
  dt = 0.25 ms.

The goal for wmrtrack.simulate itself: <= 5 ms (:data:`GOAL_MS`).

The peers share one right-hand side, :func:`make_rhs`, written here in plain
Python from the paper's equations and independently of wmrtrack's code, so
the accuracy columns also cross-check wmrtrack's closed loop.

Accuracy: every method's max |error| in (x, y, theta, v, omega) over the
30 001 grid points, against ``solve_ivp`` DOP853 with rtol = atol = 1e-12.
The boundary-layer sat makes the right-hand side only Lipschitz (its
derivative jumps where |s| crosses eps), so no method keeps its full order
through a crossing; an adaptive method with error control shrinks its steps
there instead.  The reference is checked against Radau at the same
tolerances (an implicit method, unrelated to DOP853); their difference is
printed as the reference's own uncertainty.  wmrtrack's RK4 at
dt = 0.125 ms is printed too, to show that a fixed step is not tight enough
for a reference here (the crossing costs it RK4's order).

Run::

    python benchmarks/bench_single.py [--repeats 7] [--json PATH] [--skip-control] [--results [PATH]]

``--results`` writes benchmarks/results/bench_single.json (benchmarks/README.md):
``simulate_ms``, ``engine_ms`` and the peers' ``control_rk45_ratio``, ``lsoda_ratio``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import statistics
import sys
import time

import numpy as np
import scipy
from scipy.integrate import solve_ivp

import wmrtrack
from wmrtrack.engine import channels, run
from wmrtrack.engine.batch import Batch
from wmrtrack.studies import paper

from _results import Results, add_results_argument
from peer_loop import CONTROLLER, Scalar, closed_loop

STATES = ("x", "y", "theta", "v", "omega")
T_FINAL = 30.0
DT = 1e-3
GRID = np.arange(int(round(T_FINAL / DT)) + 1) * DT
X0 = [3.0, 2.0, 0.0, 0.0, -1.0, 0.0, 0.0]
PEER_RTOL, PEER_ATOL = 1e-9, 1e-11
GOAL_MS = 5.0
"""Goal: wmrtrack.simulate of the nominal case, wall milliseconds (median)."""
GOALS = {"python-control RK45 1e-9": 300.0, "scipy LSODA 1e-9": 6.0}
"""Goals: the peer's median wall time over wmrtrack.simulate's."""
REF_RTOL, REF_ATOL = 1e-12, 1e-12


def make_rhs(k1: float, k2: float, eps1=0.01, eps2=0.05):
    """The nominal closed loop X' = f(t, X), X = (x, y, theta, v, omega, z1, z2), for
    floats: :func:`peer_loop.closed_loop` with the rule gains, the nominal boundary
    layer, and the plant equal to the controller's model.  Returns a list
    (solve_ivp and python-control both accept it)."""
    c = dict(CONTROLLER, k1=k1, k2=k2, eps1=eps1, eps2=eps2)

    def rhs(t, X):
        return closed_loop(t, X, c["mass"], c["inertia"], xp=Scalar, c=c)

    return rhs


def rule_gains(c1=0.5, c2=1.0):
    """Eq 21-22 with d_max = 0, from the initial velocity errors.

    With z = 0 the last two rates of the closed loop are v_e(0) and
    omega_e(0), and the gains do not enter them.
    """
    ve0, we0 = make_rhs(0.0, 0.0)(0.0, X0)[5:]
    return abs(ve0) * math.cos(math.atan(c1)), abs(we0) * math.cos(math.atan(c2))


def time_rounds(methods: dict, repeats: int) -> dict:
    """Time every method once per round, ``repeats`` rounds, after one warm-up
    call each; rounds interleave the methods so that load from other
    processes falls on all of them alike.  Returns, per method, the wall and
    CPU (process) times [s], the minor page faults of each call and the last
    value returned."""
    out = {name: {"wall": [], "cpu": [], "faults": [], "value": fn()} for name, fn in methods.items()}
    for _ in range(repeats):
        for name, fn in methods.items():
            f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
            c0, w0 = time.process_time(), time.perf_counter()
            value = fn()
            w1, c1 = time.perf_counter(), time.process_time()
            out[name]["faults"].append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
            out[name]["wall"].append(w1 - w0)
            out[name]["cpu"].append(c1 - c0)
            out[name]["value"] = value
    return out


def max_errors(states, ref):
    """Max |error| of each of (x, y, theta, v, omega); ``states`` is (5, n)."""
    return {name: float(np.max(np.abs(np.asarray(states[q]) - ref[q]))) for q, name in enumerate(STATES)}


def wmrtrack_states(result):
    return np.array([result[name] for name in STATES])


def nominal_with_dt(scenario, dt):
    """The scenario at step ``dt``, recorded on the 1 ms grid."""
    s = scenario.simulation
    every = int(round(DT / dt))
    return scenario.replace(simulation=s.model_copy(update={"dt": dt, "record_every": every}))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=7, help="timed rounds (default 7)")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    ap.add_argument("--skip-control", action="store_true", help="leave python-control out")
    add_results_argument(ap, "bench_single")
    args = ap.parse_args(argv)
    rec = Results("bench_single", argv=None if argv is None else [__file__, *argv])
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")

    scenario = paper.cases()["nominal"]
    s = scenario.simulation
    if (s.t_final, s.dt) != (T_FINAL, DT):
        raise SystemExit("the nominal case is expected to be 30 s at 1 ms")
    batch = Batch.from_scenario(scenario)
    vel = batch.scenarios[0].velocity  # the rule gains, resolved
    k1, k2 = rule_gains()
    if abs(k1 - vel.k1) > 1e-12 or abs(k2 - vel.k2) > 1e-12:
        raise SystemExit(f"gain rule mismatch: here {k1}, {k2}; wmrtrack {vel.k1}, {vel.k2}")
    rhs = make_rhs(k1, k2)
    cols = [channels.CHANNELS.index(n) for n in STATES]
    fine_scenario = nominal_with_dt(scenario, DT / 4)

    kernel = batch.kernel()

    def engine():
        return run.run_batch(batch, kernel=kernel, traced=(0,), trace_every=s.record_every)

    def lsoda(rtol, atol):
        def run():
            sol = solve_ivp(rhs, (0.0, T_FINAL), X0, method="LSODA", t_eval=GRID, rtol=rtol, atol=atol)
            if not sol.success:
                raise RuntimeError(sol.message)
            return sol
        return run

    # name -> (callable, states of its value or None, description)
    methods = {
        "wmrtrack.simulate": (lambda: wmrtrack.simulate(scenario), wmrtrack_states,
                              "RK4, dt = 1 ms, controller at every stage; batch + engine + Result"),
        "  Batch.from_scenario only": (lambda: Batch.from_scenario(scenario), None,
                                       "Batch.from_scenario: gain rule, tables (reference table remembered "
                                       "from the warm-up)"),
        "  engine only (run_batch)": (engine, lambda out: out.trace[0][:, cols].T,
                                      "run.run_batch on a batch built once"),
    }
    if not args.skip_control:
        import control

        def updfcn(t, x, u, params):
            return rhs(t, x)

        loop = control.nlsys(updfcn, None, inputs=0, states=7, outputs=7, name="wmr_nominal")

        def run_control(**kwargs):
            return lambda: control.input_output_response(loop, GRID, 0.0, X0, **kwargs)

        methods["python-control RK45 1e-9"] = (
            run_control(solve_ivp_kwargs=dict(rtol=PEER_RTOL, atol=PEER_ATOL)),
            lambda r: np.asarray(r.states)[:5],
            f"control {control.__version__} input_output_response: its default solve_ivp RK45, "
            f"rtol {PEER_RTOL:g}, atol {PEER_ATOL:g}")
        methods["python-control, defaults"] = (
            run_control(), lambda r: np.asarray(r.states)[:5],
            "input_output_response with its defaults: RK45, rtol 1e-3, atol 1e-6")
        methods["python-control, LSODA 1e-9"] = (
            run_control(solve_ivp_method="LSODA", solve_ivp_kwargs=dict(rtol=PEER_RTOL, atol=PEER_ATOL)),
            lambda r: np.asarray(r.states)[:5],
            f"the same with solve_ivp_method='LSODA', rtol {PEER_RTOL:g}, atol {PEER_ATOL:g}")
    methods["scipy LSODA 1e-9"] = (lsoda(PEER_RTOL, PEER_ATOL), lambda sol: sol.y[:5],
                                   f"solve_ivp LSODA, rtol {PEER_RTOL:g}, atol {PEER_ATOL:g}, t_eval 1 ms grid")
    methods["scipy LSODA 1e-6"] = (lsoda(1e-6, 1e-7), lambda sol: sol.y[:5],
                                   "solve_ivp LSODA, rtol 1e-6, atol 1e-7 (looser, for work-precision)")
    methods["wmrtrack dt = 0.25 ms"] = (lambda: wmrtrack.simulate(fine_scenario), wmrtrack_states,
                                        "wmrtrack.simulate at dt = 0.25 ms (for work-precision)")

    timed = time_rounds({name: m[0] for name, m in methods.items()}, args.repeats)

    # --- tight reference ------------------------------------------------------
    t0 = time.perf_counter()
    ref = solve_ivp(rhs, (0.0, T_FINAL), X0, method="DOP853", t_eval=GRID, rtol=REF_RTOL, atol=REF_ATOL)
    ref_time = time.perf_counter() - t0
    if not ref.success:
        raise RuntimeError(ref.message)
    ref_states = ref.y[:5]
    radau = solve_ivp(rhs, (0.0, T_FINAL), X0, method="Radau", t_eval=GRID, rtol=REF_RTOL, atol=REF_ATOL)
    check_radau = max_errors(radau.y[:5], ref_states)
    check_rk4 = max_errors(wmrtrack_states(wmrtrack.simulate(nominal_with_dt(scenario, DT / 8))), ref_states)

    rows = {}
    for name, (_, states_of, description) in methods.items():
        t = timed[name]
        row = dict(description=description, wall_median=statistics.median(t["wall"]),
                   wall_min=min(t["wall"]), cpu_median=statistics.median(t["cpu"]),
                   faults_median=statistics.median(t["faults"]), wall=t["wall"], cpu=t["cpu"])
        if states_of is not None:
            S = states_of(t["value"])
            row["errors"] = max_errors(S, ref_states)
            if name == "wmrtrack.simulate":
                ev = np.abs(S[3] - ref_states[3])
                row["v_error_at_t"] = float(GRID[int(np.argmax(ev))])
                row["errors_after_2s"] = max_errors(S[:, GRID >= 2.0], ref_states[:, GRID >= 2.0])
        if hasattr(t["value"], "nfev"):
            row["nfev"] = int(t["value"].nfev)
        rows[name] = row
    base = rows["wmrtrack.simulate"]
    engine_row = rows["  engine only (run_batch)"]
    for row in rows.values():
        row["ratio_simulate"] = row["wall_median"] / base["wall_median"]
        row["ratio_engine"] = row["wall_median"] / engine_row["wall_median"]
        row["cpu_ratio_simulate"] = row["cpu_median"] / base["cpu_median"]

    # --- report ---------------------------------------------------------------
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    print(f"Nominal case, 30 s at 1 ms; {machine}; numba {__import__('numba').__version__}, "
          f"scipy {scipy.__version__}")
    print(f"{args.repeats} interleaved rounds after one warm-up; wall and CPU medians; errors are "
          f"max |error| over the 1 ms grid against DOP853 rtol = atol = {REF_RTOL:g}")
    print(f"gains k1 = {k1:.6f}, k2 = {k2:.6f} (rule, Eq 21-22)\n")
    head = (f"{'method':28s} {'wall':>9s} {'cpu':>9s} {'/simulate':>9s} {'/engine':>8s} "
            + " ".join(f"{'err ' + n:>9s}" for n in STATES))
    print(head)
    print("-" * len(head))
    for name, row in rows.items():
        errs = (" ".join(f"{row['errors'][n]:9.1e}" for n in STATES) if "errors" in row else "")
        print(f"{name:28s} {row['wall_median'] * 1e3:7.2f}ms {row['cpu_median'] * 1e3:7.2f}ms "
              f"{row['ratio_simulate']:8.1f}x {row['ratio_engine']:7.1f}x {errs}")
    print()
    for name, row in rows.items():
        extra = f"; {row['nfev']} RHS calls" if "nfev" in row else ""
        extra += f"; {row['faults_median']:.0f} minor page faults per call"
        print(f"  {name.strip()}: {row['description']}{extra}")
    print(f"\nreference: DOP853 ({ref.nfev} RHS calls, {ref_time:.1f} s); max difference from Radau at the "
          "same tolerances: " + ", ".join(f"{n} {check_radau[n]:.0e}" for n in STATES))
    print("  (wmrtrack's RK4 at dt = 0.125 ms is not tight enough for a reference here: its errors are "
          + ", ".join(f"{n} {check_rk4[n]:.0e}" for n in STATES) + ")")
    print(f"wmrtrack's largest v error is at t = {base['v_error_at_t']:.3f} s; for t >= 2 s its errors are "
          + ", ".join(f"{n} {base['errors_after_2s'][n]:.0e}" for n in STATES))

    goals = {f"{name} / wmrtrack.simulate": (name, goal) for name, goal in GOALS.items() if name in rows}
    print()
    sim_ms = base["wall_median"] * 1e3
    print(f"wmrtrack.simulate: {sim_ms:.2f} ms median wall (goal <= {GOAL_MS:g} ms: "
          f"{'met' if sim_ms <= GOAL_MS else 'missed'}); load average {os.getloadavg()[0]:.2f}")
    w_err = max(base["errors"].values())
    ratios = {}
    for label, (name, goal) in goals.items():
        row = rows[name]
        ratios[label] = row["ratio_simulate"]
        err = max(row["errors"].values())
        print(f"{label}: {row['ratio_simulate']:.1f}x wall, {row['cpu_ratio_simulate']:.1f}x CPU "
              f"(goal >= {goal:g}x: {'met' if row['ratio_simulate'] >= goal else 'missed'}); "
              f"worst-state error {err:.1e} against wmrtrack's {w_err:.1e} "
              f"({'wmrtrack equal or better' if w_err <= err else 'wmrtrack less accurate'})")

    if args.json:
        payload = {
            "case": "nominal", "t_final": T_FINAL, "dt": DT, "repeats": args.repeats,
            "machine": machine, "gains": {"k1": k1, "k2": k2},
            "reference": {"method": "DOP853", "rtol": REF_RTOL, "atol": REF_ATOL, "nfev": int(ref.nfev),
                          "max_diff_from_radau": check_radau, "rk4_dt_0.125ms_errors": check_rk4},
            "methods": {name.strip(): row for name, row in rows.items()},
            "ratios": ratios, "goal_ms": GOAL_MS, "goals": GOALS, "load_average": os.getloadavg(),
        }
        with open(args.json, "w") as fh:
            json.dump(payload, fh, indent=2)
            fh.write("\n")
        print(f"\nwrote {args.json}")
    if args.results:
        record_results(rec, rows, goals)
        print(f"wrote {rec.write(args.results)}")
    return 0


_KEYS = {"python-control RK45 1e-9": "control_rk45", "scipy LSODA 1e-9": "lsoda"}


def record_results(rec: Results, rows: dict, goals: dict) -> None:
    """``simulate_ms``, ``engine_ms`` (wall medians with every round) and the goals' ratios."""
    for name, key in (("wmrtrack.simulate", "simulate"), ("  engine only (run_batch)", "engine")):
        rec.figure(f"{key}_ms", rows[name]["wall_median"] * 1e3, "ms",
                   values=[x * 1e3 for x in rows[name]["wall"]])
    for _, (name, _goal) in goals.items():
        rec.figure(f"{_KEYS.get(name, name)}_ratio", rows[name]["ratio_simulate"], "x",
                   note=f"median wall of {name.strip()} / wmrtrack.simulate's")


if __name__ == "__main__":
    sys.exit(main())
