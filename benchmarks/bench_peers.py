"""The path followers on the same work: RPP and MPPI beside Kanayama on the kinematic plant.

The case: ``[plant] type = "kinematic"`` on the sine path of
``scenarios/compare_peers.toml`` (``scenarios/paths/sine.csv``, 17.87 m),
started ``on_path``, 45 s at dt = 1 ms; the steering law ``rpp`` (Nav2's
Regulated Pure Pursuit, sampled at 20 Hz), ``mppi`` (Nav2's MPPI at the
yaml's parameters, 20 Hz) or ``kanayama`` (tracking the path's spline at
0.5 m/s).  Measured, side by side in interleaved rounds:

* ``wmrtrack run SCENARIO --no-figures`` whole, warm (kernel caches filled by
  one untimed run first), each run a fresh process: wall and child CPU
  medians, and the ratio rpp / kanayama (of the medians and the median of
  the per-round ratios); the goal: <= 1.2 (wall).  For MPPI, the wall time
  less 3 s per cycle up to ``t_goal``; the goal: <= 10 ms;
* ``wmrtrack.simulate`` of the same scenarios in this process: the engine's
  share;
* one MPPI cycle and its split into noise, rollouts, path critics and
  update (``bench_mppi.split``); the goal: the cycle <= 5 ms;
* ``wmrtrack montecarlo`` of MPPI over 100 robots for 30 s on the Eq 3
  plant under ISMC, mass and inertia drawn within +-10 %, on all cores
  (``--mc-samples``; 0 skips it): wall time and robot-cycles per second.

Run::

    python benchmarks/bench_peers.py [--repeats 7] [--mc-samples 100] [--json PATH] [--results [PATH]]

``--results`` writes benchmarks/results/bench_peers.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from _results import Results, add_results_argument
from bench_cli import run_once

ROOT = Path(__file__).resolve().parents[1]
LAWS = ("rpp", "kanayama", "mppi")
MPPI_PERIOD = 0.05  # model_dt: one cycle per 50 ms

ON_PATH = """\
[reference]
type = "path"
file = "{path}"
speed = 0.5

[initial]
on_path = true

[steering]
type = "{law}"
"""
"""The sine path of compare_peers.toml, started on it (both cases)."""

MONTECARLO = (
    ON_PATH
    + """
[simulation]
t_final = 30.0
dt = 0.01
t_settle = 5.0

[montecarlo]
samples = {samples}
seed = 7

[montecarlo.vary]
"plant.mass_scale" = {{ uniform = [0.9, 1.1] }}
"plant.inertia_scale" = {{ uniform = [0.9, 1.1] }}
"""
)

SCENARIO = (
    """\
[plant]
type = "kinematic"

"""
    + ON_PATH
    + """
[simulation]
t_final = 45.0
dt = 0.001
t_settle = 5.0
"""
)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=7, help="interleaved rounds (default 7)")
    ap.add_argument("--mc-samples", type=int, default=100, help="MPPI Monte Carlo robots (0: skip)")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    add_results_argument(ap, "bench_peers")
    args = ap.parse_args(argv)
    rec = Results("bench_peers", argv=None if argv is None else [__file__, *argv])
    sys.path.insert(0, str(ROOT / "src"))
    import wmrtrack as w
    from wmrtrack.scenario import load_scenario

    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="wmrtrack-bench-peers-") as folder:
        tmp = Path(folder)
        env = dict(os.environ, WMRTRACK_CACHE_DIR=str(tmp / "kernels"), NUMBA_CACHE_DIR=str(tmp / "numba"))
        files = {}
        for law in LAWS:
            files[law] = tmp / f"{law}.toml"
            files[law].write_text(SCENARIO.format(path=ROOT / "scenarios" / "paths" / "sine.csv", law=law))
            run_once(["run", str(files[law]), "--no-figures", "--out", str(tmp / f"warm-{law}")], env)
        wall = {law: [] for law in LAWS}
        cpu = {law: [] for law in LAWS}
        engine = {law: [] for law in LAWS}
        t_goal = {}
        os.environ.update(
            WMRTRACK_CACHE_DIR=env["WMRTRACK_CACHE_DIR"], NUMBA_CACHE_DIR=env["NUMBA_CACHE_DIR"]
        )
        scenarios = {law: load_scenario(files[law]) for law in LAWS}
        for law in LAWS:
            w.simulate(scenarios[law])  # loaded once in this process
        for r in range(args.repeats):
            for law in LAWS if r % 2 == 0 else LAWS[::-1]:
                wl, c = run_once(
                    ["run", str(files[law]), "--no-figures", "--out", str(tmp / f"out-{law}-{r}")], env
                )
                wall[law].append(wl)
                cpu[law].append(c)
                t0 = time.perf_counter()
                result = w.simulate(scenarios[law])
                engine[law].append(time.perf_counter() - t0)
                assert result.ok and result.metrics["t_goal"] is not None, (law, result.message)
                t_goal[law] = result.metrics["t_goal"]
        from bench_mppi import split

        parts, furthest = split(100)  # in this process, on the caches above
        mc = _montecarlo(tmp, env, args.mc_samples) if args.mc_samples > 0 else None
    med = {law: statistics.median(wall[law]) for law in LAWS}
    per_round = statistics.median(a / b for a, b in zip(wall["rpp"], wall["kanayama"]))
    ratio = med["rpp"] / med["kanayama"]
    print(
        f"warm `wmrtrack run --no-figures`, kinematic plant, sine path, 45 s at 1 ms; "
        f"{args.repeats} rounds, {os.cpu_count()} cores, load {load_before:.2f} -> {os.getloadavg()[0]:.2f}"
    )
    for law in LAWS:
        print(
            f"  {law:9s} {med[law]:6.3f} s wall median (runs {', '.join(f'{x:.2f}' for x in wall[law])}), "
            f"{statistics.median(cpu[law]):.3f} s CPU; "
            f"simulate() alone {statistics.median(engine[law]) * 1e3:.1f} ms"
        )
    verdict = "met" if ratio <= 1.2 else "missed"
    print(
        f"rpp / kanayama: {ratio:.3f} of the medians, {per_round:.3f} median per round "
        f"(goal <= 1.2: {verdict})"
    )
    cycles = round(t_goal["mppi"] / MPPI_PERIOD) + 1
    per_cycle = (med["mppi"] - 3.0) / cycles
    print(
        f"mppi: {cycles} cycles to t_goal = {t_goal['mppi']:.2f} s; (wall - 3 s) / cycle = "
        f"{per_cycle * 1e3:.2f} ms (goal <= 10 ms: {'met' if per_cycle <= 0.010 else 'missed'})"
    )
    print(f"one MPPI cycle (2000 x 56), single thread, furthest vertex {furthest}: wall / CPU medians")
    for name, r in parts.items():
        print(f"  {name:16s} {r['wall_ms']:7.3f} ms {r['cpu_ms']:7.3f} ms")
    if mc is not None:
        print(
            f"montecarlo: mppi over {mc['samples']} robots x 30 s ({mc['cycles']} robot-cycles), "
            f"Eq 3 + ISMC, M and I +-10 %, {os.cpu_count()} cores: {mc['wall_s']:.1f} s wall, "
            f"{mc['cpu_s']:.1f} s CPU, {mc['cycles'] / mc['wall_s']:.0f} robot-cycles/s; "
            f"{mc['summary']}"
        )
    for law in LAWS:
        rec.figure(f"{law}_run_wall_s", med[law], "s", values=wall[law])
    rec.figure("rpp_over_kanayama", ratio, "", values=[a / b for a, b in zip(wall["rpp"], wall["kanayama"])])
    rec.figure("mppi_cycles_to_goal", cycles, "")
    rec.figure("mppi_run_ms_per_cycle", per_cycle * 1e3, "ms")
    for name, key in (
        ("cycle (numba)", "numba"),
        ("cycle (C)", "c"),
        ("noise", "noise"),
        ("rollouts", "rollouts"),
        ("path critics", "critics"),
        ("update", "update"),
    ):
        if name in parts:
            rec.figure(f"mppi_{key}_ms", parts[name]["wall_ms"], "ms")
    if mc is not None:
        rec.figure("mc_robots", mc["samples"], "")
        rec.figure("mc_wall_s", mc["wall_s"], "s")
        rec.figure("mc_cpu_s", mc["cpu_s"], "s")
        rec.figure("mc_robot_cycles_per_s", mc["cycles"] / mc["wall_s"], "")
        rec.figure("mc_cross_track_p50_mm", mc["p50_mm"], "mm")
    if args.results:
        print(f"wrote {rec.write(args.results)}")
    if args.json:
        out = {
            "load": load_before,
            "wall_s": wall,
            "cpu_s": cpu,
            "simulate_s": engine,
            "ratio_of_medians": ratio,
            "ratio_per_round": per_round,
            "mppi_per_cycle_s": per_cycle,
            "mppi_split_ms": parts,
            "montecarlo": mc,
        }
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0


def _montecarlo(tmp: Path, env: dict[str, str], samples: int) -> dict:
    """One timed ``wmrtrack montecarlo`` of MPPI (its kernel compiled by an untimed one first)."""
    spec = tmp / "mc.toml"
    spec.write_text(
        MONTECARLO.format(path=ROOT / "scenarios" / "paths" / "sine.csv", law="mppi", samples=samples)
    )
    run_once(["montecarlo", str(spec), "--samples", "2", "--out", str(tmp / "mc-warm")], env)
    wall, cpu = run_once(["montecarlo", str(spec), "--out", str(tmp / "mc")], env)
    summary = json.loads((tmp / "mc" / "summary.json").read_text())
    ct = summary["percentiles"]["cross_track_rms"]
    line = (
        f"{summary['ok']} of {summary['count']} ok, cross-track RMS p5 / p50 / p95 "
        f"{ct['p5'] * 1e3:.2f} / {ct['p50'] * 1e3:.2f} / {ct['p95'] * 1e3:.2f} mm"
    )
    return {
        "samples": samples,
        "cycles": samples * (round(30.0 / MPPI_PERIOD) + 1),
        "wall_s": wall,
        "cpu_s": cpu,
        "summary": line,
        "p50_mm": ct["p50"] * 1e3,
    }


if __name__ == "__main__":
    sys.exit(main())
