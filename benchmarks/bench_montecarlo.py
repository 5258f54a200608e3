"""Monte Carlo batches of the paper's uncertain case: wmrtrack against NumPy and python-control.

The case is ``wmrtrack.paper.cases()["uncertain"]``: 30 s at dt = 1 ms,
Eq 7 steering (gamma, a, b = 1, 2, 6), ISMC (Eq 11-18, sat boundary layer,
eps = 0.1, 0.5, c = 0.5, 1, k = 1.949, 2.848), controller model M = 9 kg,
I = 5 kg m^2, r = 1 m, L = 0.5 m, from (3, 2, 0, 0, -1).  Each sample draws
its plant mass and inertia scales from U[1.0, 1.2] and its initial x from
N(3, 0.2) truncated to [2.5, 3.5] (``[montecarlo.vary]``, :data:`VARY`).

Reported, in one run:

* ``wmrtrack.monte_carlo`` end to end (draws, per-robot rows, engine, metrics,
  bands; no files), ``--samples`` samples (10,000), and the engine alone
  (``run.run_batch`` on the batch monte_carlo builds, ``Batch.build`` of the
  same sample scenarios, in one call), as wall seconds and ns per
  robot-step, medians over ``--repeats`` runs; peak memory (max RSS) of a
  fresh process running the Monte Carlo;
* a hand-fused numba loop of the same closed loop (``peer_fused.py``, written
  independently of wmrtrack's code: reference tabulated once with its cos
  and sin, gains as constants, each robot's state in registers and its step
  loop innermost, no metrics, recording or failure checks) on the same
  robots and threads, timed in rounds interleaved with the engine's: ns per
  robot-step, the engine's ratio to it and the goal (engine <= 35 ns per
  robot-step on 2 threads), and the largest difference of their final states;
* a plain NumPy RK4 of the same closed loop, vectorised over robots
  (:func:`closed_loop`, written here from the paper's equations, independently
  of wmrtrack's code), controller at every stage like wmrtrack; ns per
  robot-step on ``--samples`` robots over ``--numpy-t`` seconds (the cost per
  step does not depend on t), and its largest difference from wmrtrack's
  states as a cross-check;
* python-control's ``input_output_response`` on the same loop for one robot
  (``control.nlsys``, its default ``solve_ivp`` RK45 with rtol 1e-3, atol
  1e-6), seconds per run, extrapolated to ``--samples`` runs;
* growth with the sample count: ``--scaling`` counts (100 to 100,000), each
  in a fresh process over ``--scaling-t`` seconds (3 s: 100,000 samples of
  30 s would take minutes), wall, engine and setup seconds, ns per
  robot-step and peak memory; the 30 s figure for each count is the
  measured one times 30 / ``--scaling-t`` (stated as extrapolated).

Run::

    python benchmarks/bench_montecarlo.py [--repeats 3] [--samples 10000] [--json PATH] [--results [PATH]]

``--results`` writes benchmarks/results/bench_montecarlo.json
(benchmarks/README.md): ``monte_carlo_wall_s``, ``engine_wall_s``,
``engine_ns_per_robot_step``, ``fused_ns_per_robot_step`` (medians with every
round), ``engine_over_fused`` (median of the rounds' ratios),
``fresh_process_rss_mb``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time

import numpy as np

import wmrtrack
from wmrtrack.engine import channels, run
from wmrtrack.studies import paper
from wmrtrack.studies.montecarlo import FINAL_COLUMNS, MonteCarloSpec, monte_carlo
from wmrtrack.studies.montecarlo.columns import STATUS

from _results import Results, add_results_argument
from peer_fused import reference_grid, run_fused
from peer_loop import Scalar, closed_loop

T_FINAL = 30.0
DT = 1e-3
GOAL_NS = 35.0
"""Goal: the engine's wall ns per robot-step on 2 threads."""
VARY = {
    "plant.mass_scale": {"uniform": [1.0, 1.2]},
    "plant.inertia_scale": {"uniform": [1.0, 1.2]},
    "initial.x": {"normal": [3.0, 0.2], "truncate": [2.5, 3.5]},
}
def scenario(samples: int, t_final: float = T_FINAL, seed: int = 7):
    """The uncertain case with the Monte Carlo table of this benchmark."""
    sc = paper.cases()["uncertain"]
    sim_ = sc.simulation.model_copy(update={"t_final": t_final})
    mc = MonteCarloSpec.model_validate({"samples": samples, "seed": seed, "vary": VARY})
    return sc.replace(simulation=sim_, extras={**sc.extras, "montecarlo": mc})


def numpy_rk4(X0, plant_mass, plant_inertia, n_steps, dt=DT):
    """RK4 of :func:`closed_loop` on all robots at once; X0 is (7, N)."""
    X = np.array(X0, dtype=np.float64)
    f = lambda t, S: np.array(closed_loop(t, S, plant_mass, plant_inertia))  # noqa: E731
    for k in range(n_steps):
        t = k * dt
        k1 = f(t, X)
        k2 = f(t + 0.5 * dt, X + 0.5 * dt * k1)
        k3 = f(t + 0.5 * dt, X + 0.5 * dt * k2)
        k4 = f(t + dt, X + dt * k3)
        X = X + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return X


# --- wmrtrack -------------------------------------------------------------------------

def engine_inputs(sc, samples):
    """The batch monte_carlo runs, built as it builds it (``Batch.build`` of the
    sample scenarios on the reference table evaluated once), its kernel, the
    drawn values and the samples that are rows of the batch (in row order),
    and the band step monte_carlo uses."""
    import math

    from wmrtrack.engine.batch import Batch
    from wmrtrack.errors import ScenarioError
    from wmrtrack.reference.table import reference_table
    from wmrtrack.studies.montecarlo import draw_values
    from wmrtrack.studies.montecarlo.keep import BAND_BYTES, BAND_POINTS
    from wmrtrack.studies.montecarlo.samples import Sampler

    spec = MonteCarloSpec.of(sc)
    keys = tuple(spec.vary)
    s = sc.simulation
    with np.errstate(all="ignore"):
        table = reference_table(sc.reference.build(), s.n_steps, s.dt)
    values = draw_values(spec, samples, spec.seed)
    sampler = Sampler(sc, keys)
    drawn, scenarios = [], []
    for k in range(samples):
        try:
            scenarios.append(sampler(values[k]))
        except ScenarioError:
            continue
        drawn.append(k)
    batch, errors = Batch.build(scenarios, streams=drawn, ref=table)
    valid = [k for n, k in enumerate(drawn) if n not in errors]
    band_points = int(max(2, min(BAND_POINTS, BAND_BYTES / (12.0 * max(1, len(valid))))))
    band_every = max(1, math.ceil(s.n_steps / band_points))
    return batch, batch.kernel(), values, valid, band_every


def short(batch, n_steps):
    """``batch`` over its first ``n_steps`` steps (same reference table)."""
    return dataclasses.replace(batch, time=dataclasses.replace(batch.time, n_steps=n_steps))


def timed(fn, repeats):
    """Wall and CPU seconds of ``repeats`` calls (after one warm-up call)."""
    value = fn()
    wall, cpu = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        value = fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return wall, cpu, value


def interleaved(fns: dict, repeats: int) -> dict:
    """Per name, the wall and CPU seconds of ``repeats`` calls and the last value,
    one warm-up call each, the calls of each round interleaved (so that load from
    other processes falls on all alike)."""
    out = {name: ([], [], fn()) for name, fn in fns.items()}
    for _ in range(repeats):
        for name, fn in fns.items():
            c0, w0 = time.process_time(), time.perf_counter()
            value = fn()
            out[name][0].append(time.perf_counter() - w0)
            out[name][1].append(time.process_time() - c0)
            out[name] = (out[name][0], out[name][1], value)
    return out


def peak_rss_mb() -> float:
    """Peak resident memory of this process [MB]: VmHWM (ru_maxrss on Linux
    keeps the parent's high-water mark across fork and exec)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def child(samples: int, t_final: float) -> dict:
    """One Monte Carlo in this process (run by the parent in a fresh one)."""
    sc = scenario(samples, t_final)
    monte_carlo(scenario(4, 0.01))  # load the kernel, outside the timing
    w0 = time.perf_counter()
    mc = monte_carlo(sc)
    wall = time.perf_counter() - w0
    return {"samples": samples, "t_final": t_final, "wall": wall, "engine": mc.engine_seconds,
            "setup": wall - mc.engine_seconds, "failures": mc.failures(),
            "max_rss_mb": peak_rss_mb()}


def in_fresh_process(samples: int, t_final: float) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", str(samples), str(t_final)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per measurement (default 3)")
    ap.add_argument("--samples", type=int, default=10_000, help="samples of the headline (10000)")
    ap.add_argument("--threads", type=int, default=os.cpu_count(), help="engine threads (all cores)")
    ap.add_argument("--numpy-t", type=float, default=1.0, help="seconds simulated by the NumPy RK4 (1)")
    ap.add_argument("--scaling", default="100,1000,10000,100000", help="sample counts for the growth")
    ap.add_argument("--scaling-t", type=float, default=3.0, help="t_final of the growth runs [s] (3)")
    ap.add_argument("--skip-control", action="store_true", help="leave python-control out")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    ap.add_argument("--child", nargs=2, metavar=("SAMPLES", "T_FINAL"), help=argparse.SUPPRESS)
    add_results_argument(ap, "bench_montecarlo")
    args = ap.parse_args(argv)
    rec = Results("bench_montecarlo", argv=None if argv is None else [__file__, *argv])
    if args.child:
        print(json.dumps(child(int(args.child[0]), float(args.child[1]))))
        return
    N, R = args.samples, args.repeats
    n_steps = int(round(T_FINAL / DT))
    steps = N * n_steps
    report = {"machine": f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
                         f"Python {platform.python_version()}",
              "load_average": os.getloadavg(), "samples": N, "t_final": T_FINAL, "dt": DT,
              "threads": args.threads, "version": wmrtrack.__version__}
    print(f"# Monte Carlo, paper's uncertain case, {N} samples x {T_FINAL:g} s at {DT * 1e3:g} ms "
          f"= {steps:.3g} robot-steps; {args.threads} threads; load {os.getloadavg()[0]:.2f}")

    # --- wmrtrack end to end, and the engine alone -------------------------------
    sc = scenario(N)
    wall, cpu, mc = timed(lambda: monte_carlo(sc, threads=args.threads), R)
    report["monte_carlo"] = {"wall": wall, "cpu": cpu, "median_wall": statistics.median(wall),
                             "ns_per_robot_step": statistics.median(wall) / steps * 1e9,
                             "failures": mc.failures()}
    batch, kernel, values, valid, band_every = engine_inputs(sc, N)

    def engine(threads):
        return lambda: run.run_batch(batch, kernel=kernel, traced=(), band_every=band_every,
                                     threads=threads, pieces=max(threads, 8))
    mass = 9.0 * values[valid, 0]
    inertia = 5.0 * values[valid, 1]
    grid = reference_grid(n_steps, DT)

    def fused():
        return run_fused(grid, DT, n_steps, batch.X0, mass, inertia, threads=args.threads)

    rounds = interleaved({"engine": engine(args.threads), "fused": fused}, R)
    (e_wall, e_cpu, out), (f_wall, f_cpu, X_fused) = rounds["engine"], rounds["fused"]
    # bit for bit: the same statuses, and every final column of every sample monte_carlo completed
    ok = [n for n, k in enumerate(valid) if mc.status[k] == "ok"]
    same = bool([STATUS[int(q)] for q in out.status] == [mc.status[k] for k in valid]
                and all(np.array_equal(out.final[ok, channels.CHANNELS.index(c)],
                                       mc.results[c][[valid[n] for n in ok]]) for c in FINAL_COLUMNS))
    report["engine"] = {"wall": e_wall, "cpu": e_cpu, "median_wall": statistics.median(e_wall),
                        "ns_per_robot_step": statistics.median(e_wall) / steps * 1e9,
                        "cpu_ns_per_robot_step": statistics.median(e_cpu) / steps * 1e9,
                        "same_numbers_as_monte_carlo": same}
    e_ns = statistics.median(e_wall) / steps * 1e9
    f_ns = statistics.median(f_wall) / steps * 1e9
    ratios = [e / f for e, f in zip(e_wall, f_wall)]
    report["fused_peer"] = {"wall": f_wall, "cpu": f_cpu, "median_wall": statistics.median(f_wall),
                            "ns_per_robot_step": f_ns,
                            "cpu_ns_per_robot_step": statistics.median(f_cpu) / steps * 1e9,
                            "engine_over_fused": e_ns / f_ns, "engine_over_fused_per_round": ratios,
                            "max_final_state_difference_from_engine":
                                float(np.max(np.abs(X_fused[:, :5] - out.X[:, :5])))}
    report["goal"] = {"engine_ns_per_robot_step": GOAL_NS, "met": e_ns <= GOAL_NS}
    one = max(1, N // 10)
    o_wall, _, _ = timed(lambda: run.run_batch(batch[:one], kernel=kernel, traced=(), threads=1), R)
    report["engine_1_thread"] = {"samples": one,
                                 "ns_per_robot_step": statistics.median(o_wall) / (one * n_steps) * 1e9}
    mem = in_fresh_process(N, T_FINAL)
    report["fresh_process"] = mem
    print(f"wmrtrack.monte_carlo      {report['monte_carlo']['median_wall']:7.2f} s  "
          f"{report['monte_carlo']['ns_per_robot_step']:6.1f} ns/robot-step (wall)")
    print(f"  engine (run_batch)      {report['engine']['median_wall']:7.2f} s  "
          f"{report['engine']['ns_per_robot_step']:6.1f} ns/robot-step (wall), "
          f"{report['engine']['cpu_ns_per_robot_step']:.1f} CPU; same numbers: {same}")
    print(f"  engine, 1 thread        {report['engine_1_thread']['ns_per_robot_step']:6.1f} ns/robot-step "
          f"({one} samples)")
    fp = report["fused_peer"]
    print(f"hand-fused numba loop     {fp['median_wall']:7.2f} s  {f_ns:6.1f} ns/robot-step (wall), "
          f"{fp['cpu_ns_per_robot_step']:.1f} CPU; max |final state - engine| = "
          f"{fp['max_final_state_difference_from_engine']:.1e}")
    print(f"  engine / fused          {e_ns / f_ns:6.2f}x (median of rounds {statistics.median(ratios):.2f}x); "
          f"goal engine <= {GOAL_NS:g} ns/robot-step on {args.threads} threads: "
          f"{'met' if e_ns <= GOAL_NS else 'missed'} ({e_ns:.1f} ns)")
    print(f"  fresh process           {mem['wall']:7.2f} s, peak RSS {mem['max_rss_mb']:.0f} MB")
    rec.figure("monte_carlo_wall_s", statistics.median(wall), "s", values=wall)
    rec.figure("engine_wall_s", statistics.median(e_wall), "s", values=e_wall)
    rec.figure("engine_ns_per_robot_step", e_ns, "ns", values=[x / steps * 1e9 for x in e_wall])
    rec.figure("fused_ns_per_robot_step", f_ns, "ns", values=[x / steps * 1e9 for x in f_wall])
    rec.figure("engine_over_fused", statistics.median(ratios), "x", values=ratios,
               note="engine wall / fused loop wall, per interleaved round")
    rec.figure("fresh_process_rss_mb", mem["max_rss_mb"], "MB")

    # --- NumPy, vectorised over robots --------------------------------------------
    n_np = int(round(args.numpy_t / DT))
    X0 = batch.X0.T.copy()
    np_wall, _, X_np = timed(lambda: numpy_rk4(X0, mass, inertia, n_np), max(1, R))
    check = run.run_batch(short(batch[:50], n_np), kernel=kernel, traced=())
    diff = float(np.max(np.abs(check.X[:, :5] - X_np[:5, :50].T)))
    report["numpy"] = {"samples": N, "t_final": args.numpy_t, "wall": np_wall,
                       "ns_per_robot_step": statistics.median(np_wall) / (N * n_np) * 1e9,
                       "max_state_difference_from_wmrtrack": diff}
    print(f"NumPy RK4, vectorised     {report['numpy']['ns_per_robot_step']:6.1f} ns/robot-step "
          f"({N} robots x {args.numpy_t:g} s); max |state - wmrtrack| = {diff:.1e}")

    # --- python-control, one robot -------------------------------------------------
    if not args.skip_control:
        import control

        grid = np.arange(n_steps + 1) * DT
        x0 = batch.X0[0]

        def updfcn(t, x, u, params):
            return closed_loop(t, x, mass[0], inertia[0], xp=Scalar)

        loop = control.nlsys(updfcn, None, inputs=0, states=7, outputs=7, name="wmr_uncertain")
        c_wall, _, resp = timed(lambda: control.input_output_response(loop, grid, 0.0, x0), max(1, R))
        per_run = statistics.median(c_wall)
        single = run.run_batch(batch[:1], kernel=kernel, traced=())
        cdiff = float(np.max(np.abs(np.asarray(resp.states)[:5, -1] - single.X[0, :5])))
        report["python_control"] = {"version": control.__version__, "per_run": per_run, "wall": c_wall,
                                    "extrapolated": per_run * N,
                                    "ns_per_robot_step": per_run / n_steps * 1e9,
                                    "final_state_difference_from_wmrtrack": cdiff}
        print(f"python-control {control.__version__}    {per_run:7.2f} s per run (RK45, rtol 1e-3), "
              f"x {N} = {per_run * N / 3600:.1f} h extrapolated; "
              f"max |final state - wmrtrack| = {cdiff:.1e}")

    # --- growth with the sample count ------------------------------------------------
    growth = []
    print(f"growth, each in a fresh process, t_final = {args.scaling_t:g} s "
          f"(the 30 s column is x {T_FINAL / args.scaling_t:g}, extrapolated):")
    print("  samples   wall [s]  engine [s]  setup [s]  ns/robot-step  30 s (extrap.) [s]  peak RSS [MB]")
    for n in (int(x) for x in args.scaling.split(",")):
        g = in_fresh_process(n, args.scaling_t)
        g["ns_per_robot_step"] = g["engine"] / (n * round(args.scaling_t / DT)) * 1e9
        g["extrapolated_30s"] = g["setup"] + g["engine"] * T_FINAL / args.scaling_t
        growth.append(g)
        print(f"  {n:7d}  {g['wall']:9.2f}  {g['engine']:10.2f}  {g['setup']:9.2f}  "
              f"{g['ns_per_robot_step']:13.1f}  {g['extrapolated_30s']:18.1f}  {g['max_rss_mb']:13.0f}")
    report["growth"] = growth
    report["load_average_end"] = os.getloadavg()
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    if args.results:
        print(f"wrote {rec.write(args.results)}")


if __name__ == "__main__":
    main()
