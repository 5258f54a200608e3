"""One MPPI control cycle (wmrtrack.laws.mppi) at nav2_params.yaml's parameters
(2000 samples x 56 steps), single thread: the whole cycle on numba and on the
C engine, and its passes on numba: the noise, the rollouts (with the critics
that need no furthest vertex and the control cost), the path critics
(PathAlign, PathFollow, PathAngle) and the update (softmax, weighted mean,
Savitzky-Golay, clamps, shift).  The robot is mid-way along the sine path of
tests/nav2_rpp.py, reached by 200 closed-loop cycles.  Wall and CPU
(thread) medians of interleaved rounds, in ms.

    python benchmarks/bench_mppi.py [--repeats 200] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time

import numpy as np

from wmrtrack.compile import native
from wmrtrack.compile.translate import F, I, arr
from wmrtrack.laws import mppi
from wmrtrack.laws import path_follow as pf

TYPES = [arr(2), I, F, F, F, F, F, arr(2), I, arr(2), I, arr(1), I, I, arr(1)]


def sine_path():
    xs = np.arange(301) * 0.05
    return pf.path_array(np.c_[xs, np.sin(0.5 * xs) + 0.5 * xs + 1.0])


def split(repeats: int = 200) -> tuple[dict[str, dict[str, float]], int]:
    """Wall and CPU medians [ms] of the whole cycle (numba, C) and of its passes,
    over ``repeats`` interleaved rounds; and the furthest vertex reached."""
    path = sine_path()
    n = path.shape[0]
    P = mppi.params_row()[None, :]
    S = mppi.state_row()[None, :]
    buf = mppi.scratch(P, 0, n)
    out = np.zeros(3)
    x, y, th = path[0]
    v = w = 0.0
    for _ in range(200):
        mppi.mppi_cycle(path, n, x, y, th, v, w, P, 0, S, 0, buf, 0, 0, out)
        v, w = out[1], out[2]
        x, y, th = x + v * math.cos(th) * 0.05, y + v * math.sin(th) * 0.05, th + w * 0.05
    S0 = S.copy()
    k, e, length, _, _ = pf.path_update(path, n, x, y, th, P, 0, S0.copy(), 0)
    sv, sw = S0[0, mppi.MPPI_STATE.last_v], S0[0, mppi.MPPI_STATE.last_w]
    furthest = [0]

    old = os.environ.get("WMRTRACK_ENGINE")
    os.environ["WMRTRACK_ENGINE"] = "c"
    c_cycle = native.native_function(mppi.mppi_cycle, TYPES) if native.find_compiler() else None
    if old is None:
        os.environ.pop("WMRTRACK_ENGINE")
    else:
        os.environ["WMRTRACK_ENGINE"] = old

    def cycle():
        S[:] = S0
        mppi.mppi_cycle(path, n, x, y, th, v, w, P, 0, S, 0, buf, 0, 0, out)

    def cycle_c():
        S[:] = S0
        c_cycle(path, n, x, y, th, v, w, P, 0, S, 0, buf, 0, 0, out)

    def noise():
        mppi.mppi_noise(P, 0, S0, 0, buf, 0, 0)

    def rollouts():
        furthest[0] = mppi.mppi_rollouts(path, k, e, length, x, y, th, sv, sw, P, 0, S0, 0, buf, True)

    def critics():
        mppi.mppi_critics(path, k, e, length, x, y, th, furthest[0], P, 0, buf)

    def update():
        S[:] = S0
        mppi.mppi_update(sv, sw, P, 0, S, 0, buf)

    parts = {"cycle (numba)": cycle}
    if c_cycle is not None:
        parts["cycle (C)"] = cycle_c
    parts.update({"noise": noise, "rollouts": rollouts, "path critics": critics, "update": update})
    for f in parts.values():  # compile and warm
        f()
    cycle()  # the distances of the local plan in the scratch, for the passes
    wall = {name: [] for name in parts}
    cpu = {name: [] for name in parts}
    for _ in range(repeats):
        for name, f in parts.items():
            t0, c0 = time.perf_counter(), time.thread_time()
            f()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.thread_time() - c0)
    res = {
        name: {"wall_ms": statistics.median(wall[name]) * 1e3, "cpu_ms": statistics.median(cpu[name]) * 1e3}
        for name in parts
    }
    return res, furthest[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    res, furthest = split(args.repeats)
    print(f"MPPI cycle, batch 2000 x 56 steps, furthest vertex {furthest}, load {os.getloadavg()[0]:.1f}")
    print(f"{'part':16s} {'wall ms':>9s} {'cpu ms':>9s}")
    for name, r in res.items():
        print(f"{name:16s} {r['wall_ms']:9.3f} {r['cpu_ms']:9.3f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
