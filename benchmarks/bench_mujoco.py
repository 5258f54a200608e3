"""The MuJoCo plant on the paper's path: accuracy and time of a 30 s run.

``scenarios/mujoco_paper.toml``: the paper's path, Eq 7 + ISMC with the
paper's gains (rule k1, k2), the 9 kg MuJoCo robot (8 kg box chassis, two
0.4 kg wheels r = 0.1 m at L = 0.25 m, two casters), physics step 1 ms
(RK4), the controller every 1 ms with M_eff, I_eff from the model
(``[robot] from_plant = true``), t_settle = 15 s.

Rounds interleave (medians of wall time):

* ``wmrtrack.simulate`` of the scenario (MuJoCo, the Controller at every
  physics step, a row recorded every step, metrics) end to end;
* the bare MuJoCo loop: ``mj_step`` 30,000 times on the same model with
  constant torques (the floor of any loop on this model);
* ``wmrtrack.simulate`` of the ideal model (Eq 3) with the same r, L,
  M_eff, I_eff (the engine).

Printed: RMS and max position error after 15 s, peak torque and wheel slip
of both plants, and whether two runs of the MuJoCo scenario are equal bit
for bit.  Goals (issue 11): RMS after 15 s <= 3 mm; the 30 s run <= 1.5 s.

``--figure PATH`` also draws docs/mujoco.md's figure (path, position
error, torques, wheel slip of both plants) and prints its table, with two
more MuJoCo rows: the controller at 5 ms (``control_period = 0.005``) and
MuJoCo's default contact softness (``contact_time_constant = 0.02``).

Run::

    python benchmarks/bench_mujoco.py [--repeats 5] [--json PATH] [--figure docs/img/mujoco.png]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import wmrtrack as w
from wmrtrack.scenario.scenario import load_scenario, parse_scenario

PATH = "scenarios/mujoco_paper.toml"


def ideal_twin(sc):
    """The scenario on the engine's ideal plant with the MuJoCo robot's nominal model."""
    d = sc.to_dict()
    del d["plant"]
    d["robot"].pop("from_plant", None)
    return parse_scenario(d)


def bare_loop(sc):
    import mujoco

    from wmrtrack.model.mujoco_model import load_model

    model, _ = load_model(sc.plant, sc.simulation.dt)
    data = mujoco.MjData(model)
    data.ctrl[:] = (0.2, 0.3)

    def run():
        mujoco.mj_resetData(model, data)
        for _ in range(sc.simulation.n_steps):
            mujoco.mj_step(model, data)

    return run


def variant(sc, plant=None, simulation=None):
    d = sc.to_dict()
    if plant:
        d["plant"].update(plant)
    d["simulation"].update(simulation or {})
    return parse_scenario(d)


def figure(path, mj, ideal):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    ax = axes[0, 0]
    ax.plot(mj["x_d"], mj["y_d"], "k--", lw=1, label="reference")
    ax.plot(ideal["x"], ideal["y"], lw=1.2, label="ideal model (Eq 3)")
    ax.plot(mj["x"], mj["y"], lw=1.2, label="MuJoCo")
    ax.set(xlabel="x [m]", ylabel="y [m]", title="path")
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    for r, label in ((ideal, "ideal model"), (mj, "MuJoCo")):
        ax.semilogy(r.t, np.hypot(r["e1"], r["e2"]), lw=1, label=label)
    ax.axvline(15.0, color="grey", lw=0.8, ls=":")
    ax.set(xlabel="t [s]", ylabel="|(e1, e2)| [m]", title="position error")
    ax.legend(fontsize=8)
    ax = axes[1, 0]
    for r, label in ((ideal, "ideal"), (mj, "MuJoCo")):
        ax.plot(r.t, r["tau_l"], lw=1, label=f"tau_L, {label}")
        ax.plot(r.t, r["tau_r"], lw=1, label=f"tau_R, {label}")
    ax.set(xlabel="t [s]", ylabel="[N m]", title="wheel torques", xlim=(0, 6))
    ax.legend(fontsize=7)
    ax = axes[1, 1]
    for name in ("slip_l", "slip_r", "lateral"):
        ax.plot(mj.t, 1e3 * mj[name], lw=0.8, label=name)
    ax.set(xlabel="t [s]", ylabel="[mm/s]", title="MuJoCo wheel slip")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def table(runs):
    print("\n| run | RMS pos after 15 s [mm] | max after 15 s [mm] | peak torque [N m] | RMS torque [N m] "
          "| RMS slip L, R [mm/s] | max lateral [mm/s] |")
    print("|---|---|---|---|---|---|---|")
    for name, r in runs.items():
        m = r.metrics
        slip = (f"{1e3 * m['rms_slip_l']:.3f}, {1e3 * m['rms_slip_r']:.3f}" if "rms_slip_l" in m else "-")
        lat = f"{1e3 * m['max_lateral']:.3f}" if "max_lateral" in m else "-"
        print(f"| {name} | {1e3 * m['rms_pos_after']:.3f} | {1e3 * m['max_pos_after']:.3f} | "
              f"{m['peak_torque']:.3f} | {m['rms_torque']:.3f} | {slip} | {lat} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", default=None)
    ap.add_argument("--figure", default=None)
    args = ap.parse_args(argv)
    sc = load_scenario(PATH)
    ideal = ideal_twin(sc)
    methods = {"simulate (MuJoCo)": lambda: w.simulate(sc), "bare mj_step loop": bare_loop(sc),
               "simulate (ideal model)": lambda: w.simulate(ideal)}
    results = {name: f() for name, f in methods.items()}  # warm-up (compiles)
    times = {name: [] for name in methods}
    for _ in range(args.repeats):
        for name, f in methods.items():
            t0 = time.perf_counter()
            f()
            times[name].append(time.perf_counter() - t0)
    med = {name: statistics.median(v) for name, v in times.items()}
    a, b = w.simulate(sc), w.simulate(sc)
    identical = all(np.array_equal(a[c], b[c]) for c in a.data)
    print(f"{PATH}: {sc.simulation.t_final:g} s at dt = {sc.simulation.dt:g} s, {args.repeats} rounds")
    for name, v in med.items():
        print(f"  {name:<24} {v:7.3f} s   ({v / med['bare mj_step loop']:.2f} x the bare loop)")
    rows = {}
    for name, r in (("MuJoCo", results["simulate (MuJoCo)"]), ("ideal model", results["simulate (ideal model)"])):
        m = r.metrics
        rows[name] = {k: m.get(k) for k in ("rms_pos_after", "max_pos_after", "peak_torque", "rms_torque",
                                            "rms_slip_l", "max_slip_l", "max_lateral")}
        print(f"  {name:<12} RMS pos after 15 s {1e3 * m['rms_pos_after']:.3f} mm, max "
              f"{1e3 * m['max_pos_after']:.3f} mm, peak torque {m['peak_torque']:.3f} N m"
              + (f", RMS slip L {1e3 * m['rms_slip_l']:.3f} mm/s, max lateral "
                 f"{1e3 * m['max_lateral']:.3f} mm/s" if "rms_slip_l" in m else ""))
    print(f"  two MuJoCo runs bit-identical: {identical}")
    print(f"  goals: RMS <= 3 mm: {results['simulate (MuJoCo)'].metrics['rms_pos_after'] <= 3e-3}; "
          f"30 s run <= 1.5 s: {med['simulate (MuJoCo)'] <= 1.5}")
    if args.figure:
        mj, ideal_run = results["simulate (MuJoCo)"], results["simulate (ideal model)"]
        figure(args.figure, mj, ideal_run)
        table({"ideal model (Eq 3, M_eff, I_eff)": ideal_run, "MuJoCo": mj,
               "MuJoCo, controller at 5 ms": w.simulate(variant(sc, simulation={"control_period": 0.005})),
               "ideal model, controller at 5 ms": w.simulate(variant(ideal, simulation={"control_period": 0.005})),
               "MuJoCo, default contact softness (0.02 s)":
                   w.simulate(variant(sc, plant={"contact_time_constant": 0.02}))})
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"median_s": med, "metrics": rows, "bit_identical": identical}, f, indent=2)


if __name__ == "__main__":
    main()
