"""The simulated ROS 2 robot's period: microseconds per control period of
``SimPlant.advance`` (effort mode) and ``SimPlant.advance_velocity``
(velocity mode, the wheel loop), the compiled period against the per-dt
Python path it replaced.

The paper's nominal case (scenarios/paper_nominal.toml) at dt = 1 ms, with
``control_period`` = dt (1 kHz: one plant step per period) and = 10 dt
(100 Hz: ten steps), replaying the commands of a closed-loop run (the
torques, or v_c and omega_c, at each control instant) so that both paths see
the same states; only the advance calls are timed.  Per case, in interleaved
rounds (each round: a whole run of ``--t-final`` seconds from a fresh plant,
by each of):

* ``SimPlant`` as it is: one compiled call per period (``period`` of
  :mod:`wmrtrack.runtime.compiled`), on the C engine (``WMRTRACK_ENGINE=c``:
  one packed ctypes call on the plant's bound context) and on numba
  (``WMRTRACK_ENGINE=numba``: one numba call);
* the per-dt Python path (:class:`PerDtPeriods`, the plant before that
  call): per ``dt`` the reference at t_k and the row writer (``record``),
  one numba RK4 step (the runtime module's ``plant_step``), the wheel angles
  in Python, and in velocity mode ``WheelLoop.torques`` (:mod:`wmrtrack.plants.wheels`).

The rows, state and wheel angles of all three are checked equal bit for bit.
Medians of the per-period times, and the medians of the per-round ratios
(per-dt path / compiled on the default engine, numba / C).

Run::

    python benchmarks/bench_sim_period.py [--repeats 7] [--t-final 5] [--json PATH] [--results [PATH]]

``--results`` writes benchmarks/results/bench_sim_period.json
(benchmarks/README.md): per case (``effort_1dt``, ``effort_10dt``,
``velocity_1dt``, ``velocity_10dt``) ``<case>_compiled_us`` (the default
engine, C where a compiler works), ``<case>_c_us``, ``<case>_numba_us``,
``<case>_per_dt_us`` (wall time per period; ``..._cpu_us`` the process's
CPU time), ``<case>_speedup`` (per-dt path over the
default engine; ``..._speedup_cpu`` of CPU times) and ``<case>_numba_over_c`` (medians of the per-round
ratios), with every round.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from pathlib import Path

import numpy as np
from _results import Results, add_results_argument

import wmrtrack as w
from wmrtrack.engine.channels import DIVERGED, LIMIT, STATE
from wmrtrack.plants.model_stepper import SimPlant
from wmrtrack.scenario.scenario import load_scenario

SCENARIO = "scenarios/paper_nominal.toml"
ROOT = Path(__file__).resolve().parents[1]


class PerDtPeriods(SimPlant):
    """The per-dt Python path of the plant before its compiled period: the same
    construction, then Python per ``dt``."""

    def __init__(self, scenario, wheel_bandwidth=50.0):
        super().__init__(scenario, wheel_bandwidth)
        self._phi_py = [0.0, 0.0]
        self._tau_py = (0.0, 0.0)
        self._step = self._module.plant_step

    def _row(self, k):
        t = k * self.dt
        self._ref_fn(t, *self._ref_args, self._ref)
        if not self.controller_outputs:
            self._out[:] = math.nan
            self._Z[:] = math.nan
        o = self._out
        o[0], o[1] = self._tau_py
        o[2], o[3] = self._tau_py[0] + self._tau_py[1], self._tau_py[1] - self._tau_py[0]
        x, y, th, v, om = self.X
        self._module.record(self._rows, k, self._ref, t, x, y, th, v, om, self._Z, o)

    def _one(self, u1, u2):
        before = self.wheel_speeds()
        q = self._step(self.k, self.dt, self.X, u1, u2, self._tables["plant"])
        if q >= 0:
            self.status, self.fail_t = DIVERGED, (self.k + 1) * self.dt
            self.message = f"state {STATE[q]} became non-finite or exceeded {LIMIT:g}"
            return False
        after = self.wheel_speeds()
        self._phi_py[0] += 0.5 * self.dt * (before[0] + after[0])
        self._phi_py[1] += 0.5 * self.dt * (before[1] + after[1])
        self.k += 1
        return True

    def advance(self, tau_l, tau_r):
        self._tau_py = (float(tau_l), float(tau_r))
        u1, u2 = self._tau_py[0] + self._tau_py[1], self._tau_py[1] - self._tau_py[0]
        for _ in range(self._steps_left()):
            self._row(self.k)
            if not self._one(u1, u2):
                return
        self._row(self.k)

    def advance_velocity(self, v_c, omega_c, steps=None):
        for _ in range(self._steps_left()):
            self._tau_py = self.wheels.torques(v_c, omega_c, self.X[3], self.X[4], self.dt)
            self._row(self.k)
            if not self._one(self._tau_py[0] + self._tau_py[1], self._tau_py[1] - self._tau_py[0]):
                return
        self._row(self.k)


def _commands(sc, mode):
    """The commands of a closed-loop run at its control instants: (tau_L, tau_R)
    or (v_c, omega_c), one row per period."""
    r = w.simulate(sc)
    per = round(sc.simulation.control_period / sc.simulation.dt)
    names = ("tau_l", "tau_r") if mode == "effort" else ("v_c", "omega_c")
    return np.column_stack([r[c][::per] for c in names])[:-1].tolist()


def _replay(plant, mode, commands):
    """(wall, CPU) seconds per period of the advance calls over the whole run."""
    fn = plant.advance if mode == "effort" else plant.advance_velocity
    t0, c0 = time.perf_counter(), time.process_time()
    for a, b in commands:
        fn(a, b)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    assert plant.done and plant.status == 0, plant.message
    return wall / len(commands), cpu / len(commands)


def _make(cls, engine, sc):
    """``cls(sc)`` made under ``WMRTRACK_ENGINE=engine`` (None: as set)."""
    before = os.environ.get("WMRTRACK_ENGINE")
    if engine is not None:
        os.environ["WMRTRACK_ENGINE"] = engine
    try:
        return cls(sc)
    finally:
        if before is None:
            os.environ.pop("WMRTRACK_ENGINE", None)
        else:
            os.environ["WMRTRACK_ENGINE"] = before


def _same(a, b):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--t-final", type=float, default=5.0)
    ap.add_argument("--json", default=None)
    add_results_argument(ap, "bench_sim_period")
    args = ap.parse_args(argv)
    rec = Results("bench_sim_period", argv=None if argv is None else [__file__, *argv])
    base = load_scenario(ROOT / SCENARIO)
    cases = {}
    for mode in ("effort", "velocity"):
        for per in (1, 10):
            sim = base.simulation.model_copy(
                update={"t_final": args.t_final, "control_period": per * base.simulation.dt}
            )
            sc = base.replace(simulation=sim)
            cases[f"{mode}_{per}dt"] = (sc, mode, _commands(sc, mode))
    methods = {"c": (SimPlant, "c"), "numba": (SimPlant, "numba"), "per_dt": (PerDtPeriods, "numba")}
    default = _make(SimPlant, None, cases["effort_1dt"][0]).engine
    times = {c: {m: [] for m in methods} for c in cases}
    cpu = {c: {m: [] for m in methods} for c in cases}
    for name, (sc, mode, cmds) in cases.items():  # warm-up and the bit check
        made = {m: _make(cls, engine, sc) for m, (cls, engine) in methods.items()}
        assert (made["c"].engine, made["numba"].engine) == ("c", "numba")
        for p in made.values():
            _replay(p, mode, cmds)
        old = made["per_dt"]
        for m in ("c", "numba"):
            new = made[m]
            assert _same(new._rows, old._rows) and _same(new.X, old.X), (name, m)
            assert _same(new._phi, old._phi_py), (name, m)
    for _ in range(args.repeats):
        for name, (sc, mode, cmds) in cases.items():
            for m, (cls, engine) in methods.items():
                plant = _make(cls, engine, sc)
                wall, used = _replay(plant, mode, cmds)
                times[name][m].append(wall * 1e6)
                cpu[name][m].append(used * 1e6)
    out = {}
    print(
        f"\nSimPlant per control period, {SCENARIO} at dt = 1 ms, t_final = {args.t_final:g} s, "
        f"{args.repeats} rounds (rows equal bit for bit); default engine {default}"
    )
    for name, (_sc, _mode, cmds) in cases.items():
        t = times[name]
        med = {m: statistics.median(v) for m, v in t.items()}
        speedups = [b / a for a, b in zip(t[default], t["per_dt"])]
        over_c = [b / a for a, b in zip(t["c"], t["numba"])]
        rec.figure(f"{name}_compiled_us", med[default], "µs", values=t[default])
        for m in methods:
            rec.figure(f"{name}_{m}_us", med[m], "µs", values=t[m])
            rec.figure(f"{name}_{m}_cpu_us", statistics.median(cpu[name][m]), "µs", values=cpu[name][m])
        rec.figure(f"{name}_speedup", statistics.median(speedups), "x", values=speedups)
        rec.figure(f"{name}_numba_over_c", statistics.median(over_c), "x", values=over_c)
        c = cpu[name]
        cpu_speedups = [b / a for a, b in zip(c[default], c["per_dt"])]
        rec.figure(f"{name}_speedup_cpu", statistics.median(cpu_speedups), "x", values=cpu_speedups)
        out[name] = {
            "median_us": med,
            "median_cpu_us": {m: statistics.median(v) for m, v in cpu[name].items()},
            "speedup": statistics.median(speedups),
            "numba_over_c": statistics.median(over_c),
            "periods": len(cmds),
        }
        print(
            f"  {name:<14} C {med['c']:7.2f} us   numba {med['numba']:7.2f} us   "
            f"per-dt Python {med['per_dt']:8.2f} us   (per-dt / {default} "
            f"{statistics.median(speedups):.1f}x, numba / C {statistics.median(over_c):.2f}x; "
            f"{len(cmds)} periods a round)"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    if args.results:
        print(f"wrote {rec.write(args.results)}")


if __name__ == "__main__":
    main()
