"""A ``wmrtrack`` command whole, cold and warm, each in a fresh subprocess.

Cold: fresh, empty ``WMRTRACK_CACHE_DIR`` and ``NUMBA_CACHE_DIR``, so every
kernel the command needs compiles; warm: a second run with the same
folders.  Each of the ``--repeats`` trials makes new cache folders and runs
cold once, then warm once, each into a new output folder (``{out}`` in the
command).  Figures: medians of wall time and of the child's user + system
CPU time.  ``bench_reproduce.py`` is the same for ``wmrtrack reproduce``.

Run::

    python benchmarks/bench_cli.py [--repeats 3] [--warm-only] [--results [PATH]] \\
        -- compare --out {out}
    python benchmarks/bench_cli.py -- montecarlo scenarios/montecarlo.toml --out {out}

(the command after ``--``).

``--results`` writes benchmarks/results/bench_cli_<command>.json
(benchmarks/README.md): ``cold_wall_s``, ``warm_wall_s``, ``cold_cpu_s``,
``warm_cpu_s``.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import Results, default_path

ROOT = Path(__file__).resolve().parents[1]


def command() -> list[str]:
    exe = shutil.which("wmrtrack")
    return [exe] if exe else [sys.executable, "-m", "wmrtrack.cli"]


def run_once(args: list[str], env: dict) -> tuple[float, float]:
    """(wall, child CPU) seconds of one ``wmrtrack ARGS``; exits on failure."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [*command(), *args],
        env=env,
        cwd=ROOT,
        check=False,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(
            f"wmrtrack {' '.join(args)} failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}"
        )
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="cold + warm trials (default 3)")
    ap.add_argument("--warm-only", action="store_true", help="one untimed run, then warm runs only")
    ap.add_argument(
        "--results",
        nargs="?",
        const="",
        default=None,
        metavar="PATH",
        help="write the results file (default benchmarks/results/bench_cli_<command>.json)",
    )
    ap.add_argument(
        "words", nargs="*", metavar="-- COMMAND", help="the wmrtrack command; {out}: a fresh folder"
    )
    given = sys.argv[1:] if argv is None else list(argv)
    split = given.index("--") if "--" in given else len(given)
    args = ap.parse_args(given[:split])
    words = args.words + given[split + 1 :]
    if args.repeats < 1 or not words:
        ap.error("give a wmrtrack command and --repeats >= 1")
    name = f"bench_cli_{words[0]}"
    rec = Results(name, argv=[__file__, *given], script="bench_cli.py")
    kinds = ("warm",) if args.warm_only else ("cold", "warm")
    times = {kind: {"wall": [], "cpu": []} for kind in kinds}
    with tempfile.TemporaryDirectory(prefix="wmrtrack-bench-cli-") as folder:
        tmp = Path(folder)
        env = None
        for trial in range(args.repeats):
            if env is None or not args.warm_only:
                caches = tmp / f"caches-{trial}"
                env = dict(
                    os.environ,
                    WMRTRACK_CACHE_DIR=str(caches / "kernels"),
                    NUMBA_CACHE_DIR=str(caches / "numba"),
                )
                if args.warm_only:
                    run_once([w.replace("{out}", str(tmp / "untimed")) for w in words], env)
            for kind in kinds:
                out = tmp / f"out-{trial}-{kind}"
                wall, cpu = run_once([w.replace("{out}", str(out)) for w in words], env)
                times[kind]["wall"].append(wall)
                times[kind]["cpu"].append(cpu)
                shutil.rmtree(out, ignore_errors=True)
    load = os.getloadavg()[0]
    print(f"wmrtrack {' '.join(words)}: {args.repeats} trials, {os.cpu_count()} cores, load {load:.2f}")
    for kind, t in times.items():
        med = statistics.median(t["wall"])
        print(
            f"{kind}: {med:6.2f} s wall median (runs: {', '.join(f'{w:.2f}' for w in t['wall'])}), "
            f"{statistics.median(t['cpu']):.2f} s CPU"
        )
        for key in ("wall", "cpu"):
            rec.figure(f"{kind}_{key}_s", statistics.median(t[key]), "s", values=t[key])
    rec.notes["wmrtrack_command"] = " ".join(["wmrtrack", *words])
    if args.results is not None:
        print(f"wrote {rec.write(args.results or default_path(name))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
