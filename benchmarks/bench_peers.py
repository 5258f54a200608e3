"""The path followers on the same work: RPP beside Kanayama on the kinematic plant.

The case: ``[plant] type = "kinematic"`` on the sine path of
``scenarios/compare_peers.toml`` (``scenarios/paths/sine.csv``, 17.87 m),
started ``on_path``, 45 s at dt = 1 ms; the steering law ``rpp`` (Nav2's
Regulated Pure Pursuit, sampled at 20 Hz) or ``kanayama`` (tracking the
path's spline at 0.5 m/s).  Measured, side by side in interleaved rounds:

* ``wmrtrack run SCENARIO --no-figures`` whole, warm (kernel caches filled by
  one untimed run first), each run a fresh process: wall and child CPU
  medians, and the ratio rpp / kanayama (of the medians and the median of
  the per-round ratios); the goal: <= 1.2 (wall);
* ``wmrtrack.simulate`` of the same scenarios in this process: the engine's
  share.

Run::

    python benchmarks/bench_peers.py [--repeats 7] [--json PATH]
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

from bench_cli import run_once

ROOT = Path(__file__).resolve().parents[1]
LAWS = ("rpp", "kanayama")

SCENARIO = """\
[plant]
type = "kinematic"

[reference]
type = "path"
file = "{path}"
speed = 0.5

[initial]
on_path = true

[steering]
type = "{law}"

[simulation]
t_final = 45.0
dt = 0.001
t_settle = 5.0
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=7, help="interleaved rounds (default 7)")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    args = ap.parse_args(argv)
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
    if args.json:
        out = {
            "load": load_before,
            "wall_s": wall,
            "cpu_s": cpu,
            "simulate_s": engine,
            "ratio_of_medians": ratio,
            "ratio_per_round": per_round,
        }
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
