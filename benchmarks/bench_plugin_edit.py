"""Editing a plugin law: ``wmrtrack run`` after a one-line edit of the law,
against a warm run, by each engine.

The law and the scenario are docs/plugins.md's own (its first ``python`` and
``toml`` blocks: ``mylaw.py``, ``mine.toml``).  Each round, for each engine
(``WMRTRACK_ENGINE=c`` and ``numba``, each with a cache folder of its own,
filled by an untimed first run): a warm ``wmrtrack run mine.toml --plugin
mylaw.py --no-figures`` (nothing to build), then the law's gain line edited
(``g = P[i, MYLAW.gain]`` multiplied by a factor new in each round, so that
the law's source, hence the kernel, is new) and the same command again.
Wall seconds of each fresh process, medians of ``--repeats`` interleaved
rounds, and the edited run's ratio to the warm one (median of the rounds'
ratios).

Run::

    python benchmarks/bench_plugin_edit.py [--repeats 5] [--results [PATH]]

``--results`` writes benchmarks/results/bench_plugin_edit.json
(benchmarks/README.md): ``<engine>_warm_s``, ``<engine>_edited_s``,
``<engine>_edited_over_warm``.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import ROOT, Results, add_results_argument

ENGINES = ("c", "numba")
GAIN_LINE = "    g = P[i, MYLAW.gain]\n"


def blocks(kind: str) -> list[str]:
    text = (ROOT / "docs" / "plugins.md").read_text()
    return re.findall(rf"```{kind}\n(.*?)```", text, re.S)


def wmrtrack(folder: Path, cache: Path, engine: str, out: str) -> float:
    env = dict(os.environ, WMRTRACK_ENGINE=engine, WMRTRACK_CACHE_DIR=str(cache / "wmrtrack"),
               NUMBA_CACHE_DIR=str(cache / "numba"))
    cmd = [sys.executable, "-m", "wmrtrack.cli", "run", "mine.toml", "--plugin", "mylaw.py",
           "--out", out, "--force", "--no-figures", "--quiet"]
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=folder, env=env, check=True, capture_output=True, text=True)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="interleaved rounds (default 5)")
    add_results_argument(ap, "bench_plugin_edit")
    args = ap.parse_args(argv)
    rec = Results("bench_plugin_edit", argv=None if argv is None else [__file__, *argv])
    law, scenario = blocks("python")[0], blocks("toml")[0]
    if law.count(GAIN_LINE) != 1:
        ap.error(f"docs/plugins.md's law has no line {GAIN_LINE.strip()!r} to edit")
    root = Path(tempfile.mkdtemp(prefix="wmrtrack-bench-plugin-"))
    try:
        folders = {}
        for engine in ENGINES:
            folder = root / engine
            folder.mkdir()
            (folder / "mylaw.py").write_text(law)
            (folder / "mine.toml").write_text(scenario)
            wmrtrack(folder, root / f"cache-{engine}", engine, "out")  # fills the caches
            folders[engine] = folder
        warm = {e: [] for e in ENGINES}
        edited = {e: [] for e in ENGINES}
        for r in range(args.repeats):
            for engine, folder in folders.items():
                cache = root / f"cache-{engine}"
                warm[engine].append(wmrtrack(folder, cache, engine, "out"))
                factor = f"{1.0 + 0.01 * (r + 1):.2f}"
                (folder / "mylaw.py").write_text(law.replace(GAIN_LINE, f"    g = {factor} * P[i, MYLAW.gain]\n"))
                edited[engine].append(wmrtrack(folder, cache, engine, "out"))
                print(f"  round {r + 1}: {engine:5s} warm {warm[engine][-1]:.2f} s, "
                      f"edited {edited[engine][-1]:.2f} s", file=sys.stderr)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print(f"wmrtrack run of docs/plugins.md's law, wall seconds, medians of {args.repeats} rounds "
          f"(load {os.getloadavg()[0]:.1f})")
    for engine in ENGINES:
        ratios = [b / a for a, b in zip(warm[engine], edited[engine])]
        w, e, q = statistics.median(warm[engine]), statistics.median(edited[engine]), statistics.median(ratios)
        print(f"  {engine:5s} warm {w:5.2f} s  after an edit {e:5.2f} s  x{q:.2f} (goal <= 1.3x)")
        rec.figure(f"{engine}_warm_s", w, "s", values=warm[engine])
        rec.figure(f"{engine}_edited_s", e, "s", values=edited[engine])
        rec.figure(f"{engine}_edited_over_warm", q, "x", values=ratios)
    if args.results:
        print(f"wrote {rec.write(args.results)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
