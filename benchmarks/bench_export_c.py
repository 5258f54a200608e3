"""The exported C controller: ``wmr_step`` nanoseconds per call, beside
``Controller.step`` from Python, and the time of ``export_c``.

For ``scenarios/paper_nominal.toml`` (Eq 7 + ISMC, the paper's path) and
``scenarios/paper_ctc.toml``:

* ``wmr_step``: ``benchmarks/bench_export_c.c`` compiled with the folder
  (``cc -std=c99 -O2 -ffp-contract=off``), 10^6 calls, one per control
  period, on the poses of the folder's vectors, median of 1,000 batches of
  1,000 calls;
* ``Controller.step`` from Python: median per call over the same inputs
  (6 rounds of the vectors, one call per control period);
* ``export_c``: seconds for a second export in this process (kernels and path
  derivatives cached), and ``wmrtrack export c`` as a fresh process with the
  caches warm; the translation alone (``controller_sources``).

Rounds interleave; medians of ``--repeats`` rounds.  Goals (issue 19):
``wmr_step`` <= 0.2 us median; export <= 2 s with the path derivatives cached.

With ``arm-none-eabi-gcc`` on the PATH, also the Cortex-M4F object's size
(``make -C DIR m4``: text and data of ``wmrtrack_controller.m4.o``).

Run::

    nice -n 10 python benchmarks/bench_export_c.py [--repeats 5] [--json PATH] [--results [PATH]]

``--results`` writes benchmarks/results/bench_export_c.json
(benchmarks/README.md): per case ``<case>_wmr_step_us``,
``<case>_controller_step_us``, ``<case>_export_s``, ``<case>_cli_export_s``,
``<case>_translate_s`` (medians with every round) and ``<case>_m4_bytes``
(text + data).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _results import Results, add_results_argument

import wmrtrack as w
from wmrtrack.export.c import controller_sources, export_c
from wmrtrack.scenario.scenario import load_scenario

HERE = Path(__file__).resolve().parent
CASES = {"ismc": "scenarios/paper_nominal.toml", "ctc": "scenarios/paper_ctc.toml"}


def c_bench(folder: Path) -> dict:
    exe = folder / "bench"
    subprocess.run([os.environ.get("CC", "cc"), "-std=c99", "-O2", "-ffp-contract=off",
                    "-I", str(folder), str(HERE / "bench_export_c.c"),
                    str(folder / "wmrtrack_controller.c"), "-o", str(exe), "-lm"], check=True)
    return json.loads(subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout)


def py_bench(scenario, folder: Path) -> float:
    rows = np.loadtxt(folder / "vectors.csv", delimiter=",", skiprows=1)
    ctl = w.Controller.from_scenario(scenario)
    times = []
    for _ in range(6):
        ctl.reset()
        t0 = time.perf_counter()
        for k, r in enumerate(rows):
            ctl.step(k * ctl.period, r[1], r[2], r[3], r[4], r[5])
        times.append((time.perf_counter() - t0) / len(rows))
    return statistics.median(times) * 1e9


def m4_size(folder: Path) -> dict | None:
    """text, data, bss of the folder's Cortex-M4F object (``make m4``), or None without the compiler."""
    if shutil.which("arm-none-eabi-gcc") is None:
        return None
    out = subprocess.run(["make", "-C", str(folder), "m4"], check=True, capture_output=True, text=True).stdout
    for line in out.splitlines():
        fields = line.split()
        if len(fields) >= 4 and line.rstrip().endswith("wmrtrack_controller.m4.o") and fields[0].isdigit():
            text, data, bss = map(int, fields[:3])
            return {"text": text, "data": data, "bss": bss,
                    "compiler": subprocess.run(["arm-none-eabi-gcc", "--version"], check=True,
                                               capture_output=True, text=True).stdout.splitlines()[0]}
    raise SystemExit(f"make m4: no size line in {out!r}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path)
    add_results_argument(ap, "bench_export_c")
    args = ap.parse_args(argv)
    rec = Results("bench_export_c", argv=None if argv is None else [__file__, *argv])
    root = Path(tempfile.mkdtemp(prefix="bench-export-c-"))
    results = {}
    try:
        for name, path in CASES.items():
            sc = load_scenario(path)
            t0 = time.perf_counter()
            export_c(sc, root / f"{name}-first")
            first = time.perf_counter() - t0
            r = {"first_export_s": first, "wmr_step_ns": [], "controller_step_ns": [],
                 "export_s": [], "cli_export_s": [], "translate_s": []}
            for k in range(args.repeats):
                out = root / f"{name}-{k}"
                t0 = time.perf_counter()
                export_c(sc, out)
                r["export_s"].append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                controller_sources(sc)
                r["translate_s"].append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "wmrtrack.cli", "export", "c", path, "--out",
                                str(root / f"{name}-cli-{k}")], check=True, capture_output=True)
                r["cli_export_s"].append(time.perf_counter() - t0)
                r["wmr_step_ns"].append(c_bench(out)["median_ns"])
                r["controller_step_ns"].append(py_bench(sc, out))
            results[name] = {key: (statistics.median(v) if isinstance(v, list) else v)
                             for key, v in r.items()}
            for key, v in r.items():
                if key.endswith("_ns"):
                    rec.figure(f"{name}_{key[:-3]}_us", statistics.median(v) / 1000, "µs",
                               values=[x / 1000 for x in v])
                elif isinstance(v, list):
                    rec.figure(f"{name}_{key}", statistics.median(v), "s", values=v)
            size = m4_size(root / f"{name}-first")
            if size is not None:
                results[name]["m4_size"] = size
                rec.figure(f"{name}_m4_bytes", size["text"] + size["data"], "B",
                           note=f"text {size['text']} + data {size['data']}, {size['compiler']}")
                print(f"{name}: Cortex-M4F object {size['text']} + {size['data']} bytes (text + data)")
            m = results[name]
            print(f"{name}: wmr_step {m['wmr_step_ns']:.1f} ns median, Controller.step "
                  f"{m['controller_step_ns'] / 1000:.2f} us; export_c {m['export_s']:.2f} s in-process "
                  f"(translation {m['translate_s']:.3f} s), {m['cli_export_s']:.2f} s as a command; "
                  f"first export in this process {m['first_export_s']:.2f} s")
    finally:
        shutil.rmtree(root, ignore_errors=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    if args.results:
        print(f"wrote {rec.write(args.results)}")


if __name__ == "__main__":
    main()
