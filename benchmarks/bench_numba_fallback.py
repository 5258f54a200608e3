"""The numba fallback (``WMRTRACK_ENGINE=numba``) against main's numba engine
as it was before the C engine, side by side: the batch engine per
robot-step, a single run and ``Controller.step``.

Each tree (``--old PATH``, a checkout of the baseline, and this one) runs in
its own child processes, with a numba cache of its own, in interleaved
rounds (old, new, new, old, ...); a round's child measures:

* ``batch``: ``run.run_batch`` on the Monte Carlo batch of the paper's
  uncertain case, as the tree's own ``benchmarks/bench_montecarlo.py``
  builds it (``engine_inputs``: ``--samples`` robots, 30 s at dt = 1 ms,
  bands kept, nothing traced), on 2 threads: ns per robot-step;
* ``single``: ``wmrtrack.simulate`` of scenarios/paper_nominal.toml (30 s,
  the full time series), median of 15 calls [ms];
* ``step``: ``Controller.step`` of the same scenario from Python, median of
  7 loops of 20,000 calls [µs per call].

The first round compiles; it is not counted.  Printed: medians per tree and
the medians of the rounds' new/old ratios.  Goal (issue "One compiled robot
per combination"): the numba fallback <= 1.10x main's on all three.

Run::

    git worktree add /tmp/wt-base 8e3ea97
    python benchmarks/bench_numba_fallback.py --old /tmp/wt-base [--samples 2000] [--rounds 5]
        [--results [PATH]]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import Results, add_results_argument

ROOT = Path(__file__).resolve().parents[1]
MEASURES = ("batch_ns_per_robot_step", "single_ms", "step_us")


def child(samples: int) -> dict:
    """The three figures of this process's tree (``sys.path`` set by the parent)."""
    from bench_montecarlo import engine_inputs

    import wmrtrack as w
    from wmrtrack.engine import run
    from wmrtrack.scenario.scenario import load_scenario

    out = {}
    sc = load_scenario(ROOT / "scenarios" / "montecarlo.toml")
    batch, kernel, _values, _valid, band_every = engine_inputs(sc, samples)
    run.run_batch(batch[:4], kernel=kernel, traced=(), band_every=band_every, threads=2)  # compiled
    t0 = time.perf_counter()
    run.run_batch(batch, kernel=kernel, traced=(), band_every=band_every, threads=2)
    out["batch_ns_per_robot_step"] = (time.perf_counter() - t0) / (len(batch) * batch.time.n_steps) * 1e9
    nominal = load_scenario(ROOT / "scenarios" / "paper_nominal.toml")
    w.simulate(nominal)
    single = []
    for _ in range(15):
        t0 = time.perf_counter()
        w.simulate(nominal)
        single.append(time.perf_counter() - t0)
    out["single_ms"] = statistics.median(single) * 1e3
    ctl = w.Controller.from_scenario(nominal)
    step = ctl.step
    ctl.step(0.0, 0.01, -0.02, 0.05, 0.1, 0.0)
    loops = []
    for _ in range(7):
        t0 = time.perf_counter()
        for k in range(20_000):
            step(k * 1e-3, 0.01, -0.02, 0.05, 0.1, 0.0)
        loops.append((time.perf_counter() - t0) / 20_000 * 1e6)
    out["step_us"] = statistics.median(loops)
    out["engine"] = getattr(ctl, "engine", "numba")
    return out


def _run_child(tree: Path, cache: Path, samples: int) -> dict:
    env = dict(os.environ)
    env.update(
        PYTHONPATH=str(tree / "src"),
        WMRTRACK_ENGINE="numba",
        WMRTRACK_CACHE_DIR=str(cache / "wmrtrack"),
        NUMBA_CACHE_DIR=str(cache / "numba"),
    )
    code = (
        f"import sys; sys.path.insert(0, {str(tree / 'benchmarks')!r}); sys.argv = ['x'];"
        f"import importlib.util as u; s = u.spec_from_file_location('fb', {str(Path(__file__).resolve())!r});"
        "m = u.module_from_spec(s); s.loader.exec_module(m);"
        f"m.ROOT = __import__('pathlib').Path({str(tree)!r});"
        f"import json; print(json.dumps(m.child({samples})))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], check=False, env=env, cwd=tree, capture_output=True, text=True
    )
    if proc.returncode != 0:
        raise SystemExit(f"{tree}: {proc.stderr.strip()[-2000:]}")
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    if r["engine"] != "numba":
        raise SystemExit(f"{tree}: the Controller ran on {r['engine']}, not numba")
    return r


def _load() -> float:
    return float(Path("/proc/loadavg").read_text().split()[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--old", type=Path, required=True, help="a checkout of the baseline (main before the C engine)"
    )
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=5, help="counted rounds, after one that compiles")
    ap.add_argument("--json", default=None)
    add_results_argument(ap, "bench_numba_fallback")
    args = ap.parse_args(argv)
    rec = Results("bench_numba_fallback", argv=None if argv is None else [__file__, *argv])
    trees = {"old": args.old.resolve(), "new": ROOT}
    runs: dict[str, list[dict]] = {"old": [], "new": []}
    loads = []
    with tempfile.TemporaryDirectory() as tmp:
        caches = {name: Path(tmp) / name for name in trees}
        for name in trees:  # the round that compiles
            _run_child(trees[name], caches[name], min(args.samples, 50))
        for k in range(args.rounds):
            order = ("old", "new") if k % 2 == 0 else ("new", "old")
            loads.append(_load())
            for name in order:
                runs[name].append(_run_child(trees[name], caches[name], args.samples))
            print(
                f"round {k + 1}: load {loads[-1]:.2f}; "
                + "; ".join(
                    f"{m} old {runs['old'][-1][m]:.3g}, new {runs['new'][-1][m]:.3g}" for m in MEASURES
                ),
                flush=True,
            )
    units = {"batch_ns_per_robot_step": "ns", "single_ms": "ms", "step_us": "µs"}
    summary: dict[str, float] = {}
    for m in MEASURES:
        per_tree = {name: [r[m] for r in runs[name]] for name in trees}
        ratios = [n / o for n, o in zip(per_tree["new"], per_tree["old"])]
        for name in trees:
            summary[f"{name}_{m}"] = statistics.median(per_tree[name])
            rec.figure(f"{name}_{m}", summary[f"{name}_{m}"], units[m], values=per_tree[name])
        summary[f"{m}_ratio"] = statistics.median(ratios)
        rec.figure(f"{m}_new_over_old", summary[f"{m}_ratio"], "x", values=ratios)
        verdict = "met" if summary[f"{m}_ratio"] <= 1.10 else "missed"
        print(
            f"{m}: old {summary[f'old_{m}']:.4g}, new {summary[f'new_{m}']:.4g}; "
            f"new/old {summary[f'{m}_ratio']:.3f} (goal <= 1.10: {verdict})"
        )
    print(f"load before the rounds: {min(loads):.2f} - {max(loads):.2f}; {args.samples} samples")
    rec.notes.update(old=str(trees["old"]), samples=args.samples, rounds=args.rounds)
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": summary, "runs": runs, "loads": loads}, indent=2))
    if args.results:
        print(f"wrote {rec.write(args.results)}")


if __name__ == "__main__":
    main()
