"""`wmrtrack identify`: time to fit a 60 s log at 1 kHz, and the accuracy figures of docs/identify.md.

The logs are runs of the excitation design (``wmrtrack identify --design``,
studies/identify/design.py) on the model plant with M = 9.9 kg, I = 6 kg m^2
(the controller's nominal robot 9 kg, 5 kg m^2), r = 1 m, L = 0.5 m, 60 s at
dt = 1 ms (60,001 samples):

* ``fit_ms``: ``wmrtrack.identify(result)`` of M and I on the sampled
  controller's log (control_period = dt), after imports and one warm-up
  call, figures excluded: median of ``--repeats`` rounds (goal <= 1 s,
  :data:`GOAL_S`); ``fit_friction_ms`` the same with the constant, Coulomb and
  viscous terms; ``fit_folder_ms`` from the run's folder (reading
  timeseries.parquet included); ``fit_poses_ms`` from x, y, theta only (three
  smoothing splines);
* accuracy, noise-free: the largest relative error of M and I from the
  sampled log (``clean_rel_err``), from the continuous loop's log
  (``continuous_rel_err``, torques linear between samples), from poses only
  (``poses_rel_err``), and of the eight terms with friction
  (``friction_rel_err``, M and I apart: ``friction_mi_rel_err``); each also in
  per cent (``*_pct``);
* interval coverage: over ``--coverage`` seeded copies of the clean log with
  white noise (0.01 m/s on v, 0.02 rad/s on omega), the share of 95 %
  intervals that hold the true M and I (``coverage_mass_pct``,
  ``coverage_inertia_pct``);
* MuJoCo (``--mujoco``): the design on scenarios/mujoco_paper.toml's robot;
  relative error of M and I against ``effective_robot``, and the held-out
  prediction RMS of the identified plant over that of a mis-specified robot
  (M x 0.7, I x 1.4), for v and omega.

Run::

    python benchmarks/bench_identify.py [--repeats 7] [--coverage 400] [--mujoco] [--results [PATH]]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import wmrtrack
from wmrtrack.scenario.scenario import parse_scenario
from wmrtrack.studies.identify import Log, identify
from wmrtrack.studies.identify.design import design_scenario
from wmrtrack.studies.identify.run import fit_log

from _results import ROOT, Results, add_results_argument

GOAL_S = 1.0
TRUE = {"mass": 9.9, "inertia": 6.0}
FRICTION = {"coulomb_force": 0.5, "viscous_force": 0.8, "coulomb_torque": 0.3, "viscous_torque": 0.4}
CONSTANT = {"friction_force": 0.2, "friction_torque": -0.1}


def base(control_period: float | None = 0.001, friction=None, constant=None):
    sim = {"control_period": control_period} if control_period else {}
    return parse_scenario(
        {
            "robot": {"mass": 9.0, "inertia": 5.0, **(constant or {})},
            "plant": {"mass_scale": 1.1, "inertia_scale": 1.2},
            "friction": friction or {"coulomb_force": 0.0},
            "simulation": sim,
        }
    )


def rel_err(ident, truth) -> float:
    return max(abs(ident.value(k) / v - 1.0) for k, v in truth.items())


def timed(fn, repeats: int) -> list[float]:
    fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--coverage", type=int, default=400)
    ap.add_argument("--mujoco", action="store_true", help="also the MuJoCo robot (about 15 s more)")
    add_results_argument(ap, "bench_identify")
    args = ap.parse_args(argv)
    rec = Results("bench_identify")

    clean = wmrtrack.simulate(design_scenario(base()))
    full = TRUE | FRICTION | CONSTANT
    rough = wmrtrack.simulate(design_scenario(base(None)))
    fric = wmrtrack.simulate(
        design_scenario(base(0.001, FRICTION, CONSTANT), friction=("constant", "coulomb", "viscous"))
    )
    d = clean.data
    poses = Log.checked(
        t=d["t"], t_torque=d["t"], tau_l=d["tau_l"], tau_r=d["tau_r"], x=d["x"], y=d["y"], theta=d["theta"]
    )
    print(f"log: {len(clean):,} samples, t = 0 .. {clean['t'][-1]:g} s")

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "run"
        clean.save(folder, figures=False)
        rows = {
            "fit_ms": lambda: identify(clean),
            "fit_friction_ms": lambda: identify(fric),
            "fit_folder_ms": lambda: identify(folder),
            "fit_poses_ms": lambda: identify(poses, scenario=clean.scenario),
        }
        for name, fn in rows.items():
            values = [1e3 * x for x in timed(fn, args.repeats)]
            med = statistics.median(values)
            rec.figure(name, med, "ms", values=values)
            print(f"{name:16s} median {med:.1f} ms  (range {min(values):.1f} .. {max(values):.1f})")
    met = rec.figures["fit_ms"]["median"] <= 1e3 * GOAL_S
    print(f"goal: fit <= {GOAL_S} s: {'met' if met else 'NOT met'}")

    accuracy = {
        "clean_rel_err": rel_err(identify(clean), TRUE),
        "continuous_rel_err": rel_err(identify(rough), TRUE),
        "poses_rel_err": rel_err(identify(poses, scenario=clean.scenario), TRUE),
        "friction_rel_err": rel_err(identify(fric), full),
        "friction_mi_rel_err": rel_err(identify(fric), TRUE),
    }
    for name, value in accuracy.items():
        rec.figure(name, value, "")
        rec.figure(name.replace("rel_err", "pct"), 100.0 * value, "%")
        print(f"{name:22s} {value:.3g}")

    ident0 = identify(clean)
    r, L = clean.scenario.robot.wheel_radius, clean.scenario.robot.half_axle
    hits = {"mass": 0, "inertia": 0}
    for seed in range(args.coverage):
        rng = np.random.default_rng(seed)
        log = Log(
            t=d["t"],
            t_torque=d["t"],
            tau_l=d["tau_l"],
            tau_r=d["tau_r"],
            v=d["v"] + rng.normal(0.0, 0.01, len(clean)),
            omega=d["omega"] + rng.normal(0.0, 0.02, len(clean)),
        )
        ident = fit_log(log, ident0.spec, r, L, clean.scenario)
        for k, truth in TRUE.items():
            lo, hi = ident.intervals[k]
            hits[k] += lo <= truth <= hi
    for k, n in hits.items():
        rec.figure(
            f"coverage_{k}_pct", 100.0 * n / args.coverage, "%", note=f"of {args.coverage} seeded logs"
        )
        print(f"coverage {k}: {n}/{args.coverage} = {n / args.coverage:.3f}")

    if args.mujoco:
        from wmrtrack.model.mujoco_model import effective_robot

        sc = design_scenario(wmrtrack.load_scenario(ROOT / "scenarios" / "mujoco_paper.toml"))
        run = wmrtrack.simulate(sc)
        truth = effective_robot(run.scenario.plant)
        ident = identify(run)
        good = ident.prediction_rms()
        bad = ident.prediction_rms({"mass": 0.7 * truth.mass, "inertia": 1.4 * truth.inertia})
        figs = {
            "mujoco_mass_rel_err": abs(ident.value("mass") / truth.mass - 1.0),
            "mujoco_inertia_rel_err": abs(ident.value("inertia") / truth.inertia - 1.0),
            "mujoco_v_rms_ratio": good[0] / bad[0],
            "mujoco_omega_rms_ratio": good[1] / bad[1],
        }
        for name, value in figs.items():
            rec.figure(name, value, "")
            if name.endswith("rel_err"):
                rec.figure(name.replace("rel_err", "pct"), 100.0 * value, "%")
            print(f"{name:24s} {value:.3g}")
        rec.notes["mujoco_truth"] = {"mass": truth.mass, "inertia": truth.inertia}

    if args.results:
        print(f"wrote {rec.write(args.results)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
