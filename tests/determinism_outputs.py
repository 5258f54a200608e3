"""Write the outputs tests/test_determinism.py compares, into the folder argv[1].

Run as a child process (``python tests/determinism_outputs.py DIR [NAME ...]``)
under each environment the test plays a CPU with; also the generator of the
golden files (``python tests/determinism_outputs.py tests/golden``).  The
files hold numbers only (each CSV begins with its header; the environment
is in the JSON files beside them, not written here): ``paper_results.json``
(reproduce's summary), ``compare.csv`` (the default spec), ``samples.csv``
(500 samples of scenarios/montecarlo.toml on 2 threads), ``points.csv`` (a
small sweep of it on 2 processes' worth of shards, in-process) and
``controller.csv`` (``Controller.step`` along a closed loop on the engine's
plant, every torque as repr) and ``mppi.csv`` (MPPI's commands, sample by
sample: its noise, ziggurat and rollouts on the portable math).
"""

from __future__ import annotations

import copy
import json
import shutil
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

NAMES = ("paper_results.json", "compare.csv", "samples.csv", "points.csv", "controller.csv", "mppi.csv")


def paper_results() -> str:
    from wmrtrack.studies import paper
    from wmrtrack.studies.single import simulate_many

    return json.dumps(paper._summary(simulate_many(paper.cases())), indent=2) + "\n"


def compare_csv(folder: Path) -> str:
    from wmrtrack.studies import compare

    result = compare.run_compare(compare.load_spec())
    return compare.write_csv(result.rows, folder / "compare.csv").read_text()


def samples_csv(folder: Path) -> str:
    from wmrtrack.scenario import load_scenario
    from wmrtrack.studies.montecarlo import monte_carlo

    sc = load_scenario(ROOT / "scenarios" / "montecarlo.toml")
    result = monte_carlo(sc, samples=500, threads=2)
    return result.to_csv(folder / "samples.csv").read_text()


def sweep_scenario():
    """scenarios/montecarlo.toml at 6 s, 16 samples per point, over a log-spaced
    eps1 and the steering gain a (6 points, shards of 10)."""
    from wmrtrack.scenario.scenario import parse_scenario

    d = copy.deepcopy(tomllib.loads((ROOT / "scenarios" / "montecarlo.toml").read_text()))
    d["simulation"].update(t_final=6.0, t_settle=3.0)
    d["montecarlo"]["samples"] = 16
    d["sweep"] = {"design": "grid", "shard_samples": 10,
                  "grid": {"velocity.eps1": {"logspace": [0.02, 0.2, 3]}, "steering.a": [1.5, 2.5]}}
    return parse_scenario(d)


def points_csv(folder: Path) -> str:
    from wmrtrack.execute import InProcess
    from wmrtrack.studies.sweep import sweep

    result = sweep(sweep_scenario(), InProcess(2), out=folder / "sweep")
    return (folder / "sweep" / "points.csv").read_text()


def controller_csv() -> str:
    """Controller.step fed the engine's states at every control instant of the
    paper's uncertain case (control every 5 dt, 10 s): t and both torques."""
    from wmrtrack import Controller, simulate
    from wmrtrack.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios" / "paper_uncertain.toml")
    sim = sc.simulation.model_copy(update={"control_period": 5 * sc.simulation.dt, "t_final": 10.0})
    sc = sc.replace(simulation=sim)
    d = simulate(sc).data
    ctl = Controller.from_scenario(sc)
    lines = ["t,tau_l,tau_r"]
    for k in range(0, len(d["t"]), 5):
        tl, tr = ctl.step(d["t"][k], d["x"][k], d["y"][k], d["theta"][k], d["v"][k], d["omega"][k])
        lines.append(f"{float(d['t'][k])!r},{float(tl)!r},{float(tr)!r}")
    return "\n".join(lines) + "\n"


def mppi_csv() -> str:
    """MPPI at nav2_params.yaml's parameters (seed 0) on the kinematic plant, started
    on the sine path of tests/nav2_rpp.py, 2 s: the pose and the command at each sample."""
    from nav2_rpp import sine_points

    from wmrtrack import simulate
    from wmrtrack.scenario import parse_scenario

    sc = parse_scenario({
        "plant": {"type": "kinematic"},
        "reference": {"type": "path", "points": sine_points().tolist(), "speed": 0.5},
        "initial": {"on_path": True},
        "steering": {"type": "mppi"},
        "simulation": {"dt": 0.01, "t_final": 2.0},
    })
    d = simulate(sc).data
    lines = ["t,x,y,theta,v_c,omega_c"]
    for k in range(0, len(d["t"]) - 1, 5):
        lines.append(",".join(repr(float(d[c][k])) for c in ("t", "x", "y", "theta", "v_c", "omega_c")))
    return "\n".join(lines) + "\n"


def write(folder: Path, names=NAMES) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="determinism-work-"))
    makers = {"paper_results.json": paper_results, "compare.csv": lambda: compare_csv(work),
              "samples.csv": lambda: samples_csv(work), "points.csv": lambda: points_csv(work),
              "controller.csv": controller_csv, "mppi.csv": mppi_csv}
    try:
        for name in names:
            (folder / name).write_text(makers[name]())
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    write(Path(sys.argv[1]), tuple(sys.argv[2:]) or NAMES)
