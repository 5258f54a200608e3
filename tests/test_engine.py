"""The RK4 engine: exactness, convergence order, batching, failures, sampling."""

import dataclasses
import math

import numpy as np
from components import null_steering, zero_torque

import wmrtrack as w
from wmrtrack.engine.batch import Batch, TimeBase, concat
from wmrtrack.engine.channels import CHANNELS, OK, SINGULAR
from wmrtrack.engine.run import run_batch
from wmrtrack.model import actuators, plants, sensors
from wmrtrack.model.layout import row
from wmrtrack.model.robot import Robot
from wmrtrack.reference.curves import GraphReference
from wmrtrack.reference.table import stage_grid
from wmrtrack.scenario.tables import Initial, PlantSpec, Simulation
from wmrtrack.studies import paper

IX = {c: k for k, c in enumerate(CHANNELS)}


def _open_loop(theta0, v, omega, dt, T):
    """Unicycle with u = 0: v and omega stay constant (ideal plant)."""
    n = int(round(T / dt))
    ref = GraphReference("0*x").evaluate(stage_grid(n, dt))
    X0 = np.array([[0.5, -1.0, theta0, v, omega, 0.0, 0.0]])
    effect_columns = {f: 0.0 for f in plants.EFFECT_PLANT_FIELDS}
    tables = {
        "steering": np.zeros((1, 0)),
        "velocity": np.zeros((1, 0)),
        "plant": row(plants.PLANT, {**Robot().plant_values(), **effect_columns})[None, :],
        "actuator": row(actuators.ACTUATOR, torque_limit=np.inf, anti_windup=0.0)[None, :],
        "sensor": row(sensors.SENSOR, noise_position=0.0, noise_heading=0.0, noise_velocity=0.0,
                      noise_omega=0.0, period=dt, seed=0, stream=0)[None, :],
    }
    components = {"steering": (null_steering,), "velocity": (zero_torque,),
                  "plant": (plants.ideal_plant,), "actuator": (actuators.no_actuator,),
                  "sensor": (sensors.exact_sensor,)}
    out = run_batch(Batch(TimeBase(dt, n), ref, X0, tables, components))
    return out.X[0]


def _arc(theta0, v, omega, T):
    th = theta0 + omega * T
    return np.array([0.5 + v / omega * (math.sin(th) - math.sin(theta0)),
                     -1.0 - v / omega * (math.cos(th) - math.cos(theta0)), th])


def test_unicycle_constant_velocity_follows_exact_arc():
    X = _open_loop(0.3, 1.5, 0.7, 0.01, 10.0)
    assert np.allclose(X[:3], _arc(0.3, 1.5, 0.7, 10.0), atol=1e-9)
    assert X[3] == 1.5 and X[4] == 0.7


def test_rk4_convergence_order_on_the_arc():
    errs = [np.linalg.norm(_open_loop(0.3, 1.5, 2.0, h, 5.0)[:2] - _arc(0.3, 1.5, 2.0, 5.0)[:2])
            for h in (0.2, 0.1, 0.05)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.7) & (orders < 4.3)), orders


def test_rk4_convergence_order_of_the_closed_loop():
    """Smooth closed loop (CTC, Eq 23): errors against dt/32 shrink ~16x per halving."""
    base = w.Scenario(velocity=w.CTC(), simulation=Simulation(t_final=4.0, dt=0.04, record_every=1))

    def final(dt):
        sc = base.replace(simulation=Simulation(t_final=4.0, dt=dt))
        return np.array(list(w.simulate(sc).final.values())[:5])

    ref = final(0.04 / 32)
    errs = [np.max(np.abs(final(h) - ref)) for h in (0.04, 0.02, 0.01)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.5) & (orders < 4.5)), orders


def test_robot_started_on_the_reference_stays_on_it():
    ref0 = GraphReference("sin(0.5*x) + 0.5*x + 1").evaluate([0.0])[0]
    start = Initial(x=ref0[0], y=ref0[1], theta=ref0[2], v=ref0[3], omega=ref0[4])
    r = w.simulate(w.Scenario(initial=start))
    assert r.ok
    pos = np.hypot(r["e1"], r["e2"])
    assert pos.max() < 1e-9
    assert np.abs(r["e3"]).max() < 1e-9
    # the dynamic model under the controller's inverse dynamics tracks v_d, omega_d
    assert np.abs(r["v"] - r["v_d"]).max() < 1e-9


def test_batch_of_different_robots_equals_single_runs():
    sc = paper.cases()["uncertain"]
    plants = [PlantSpec(mass_scale=s, inertia_scale=q) for s, q in ((1.1, 1.1), (0.9, 1.05), (1.2, 0.8))]
    starts = [Initial(), Initial(x=2.5, theta=0.2), Initial(y=1.0, omega=0.0)]
    singles = [w.simulate(sc.replace(plant=p, initial=s)) for p, s in zip(plants, starts)]
    batch = Batch.from_scenarios([sc.replace(plant=p, initial=s) for p, s in zip(plants, starts)])
    assert batch.time.dt == 0.001 and batch.time.n_steps == sc.simulation.n_steps
    out = run_batch(batch, traced=(0, 1, 2), trace_every=1, chunk=2, threads=2, pieces=3)
    for k, r in enumerate(singles):
        batch_trace = out.trace[k]
        single = np.column_stack([r[c] for c in CHANNELS])
        assert np.array_equal(batch_trace, single)
    # and the robots do differ from each other
    assert not np.array_equal(out.final[0], out.final[1])


def test_singularity_is_reported_with_time():
    sc = w.Scenario(initial=Initial(theta=math.pi / 2), velocity=w.ISMC(k1=1.0, k2=1.0))
    r = w.simulate(sc)
    assert r.status == "singular"
    assert "t = 0.0000 s" in r.message and "cos theta" in r.message


def test_divergence_is_reported_with_time_and_quantity():
    sc = w.Scenario(velocity=w.CTC(k_l=1e5, k_a=1e5), simulation=Simulation(t_final=5.0, dt=0.01))
    r = w.simulate(sc)
    assert r.status == "diverged"
    assert "state v" in r.message or "state omega" in r.message
    t_fail = float(r.message.split("t = ")[1].split(" s")[0])
    assert 0 < t_fail < 5.0
    assert np.all(np.isfinite(r["v"])) and r.t[-1] < t_fail
    assert np.all(np.diff(r.t) > 0) and len(r.t) == int(t_fail / 0.01 - 1e-9) + 1  # no rows after it


def test_failure_of_one_robot_leaves_the_others_untouched():
    sc = w.Scenario(simulation=Simulation(t_final=3.0))
    good = Batch.from_scenario(sc)
    bad = Batch.from_scenario(sc.replace(initial=Initial(theta=math.pi / 2), velocity=w.ISMC(k1=1, k2=1)))
    batch = concat([good, bad, good])
    assert batch.time.dt == 0.001 and batch.time.n_steps == 3000
    out = run_batch(batch, traced=(0,))
    assert list(out.status) == [OK, SINGULAR, OK]
    assert np.array_equal(out.final[0], out.final[2])
    assert out.final[0, IX["t"]] == 3.0


def test_zero_order_hold_holds_the_control_over_each_period():
    sc = w.Scenario(simulation=Simulation(t_final=2.0, dt=0.001, control_period=0.01))
    r = w.simulate(sc)
    u1 = r["u1"][:-1].reshape(-1, 10)
    assert np.all(u1 == u1[:, :1])  # constant within each period
    assert np.all(np.diff(u1[:, 0]) != 0)  # and updated at each sample
    cont = w.simulate(sc.replace(simulation=Simulation(t_final=2.0, dt=0.001)))
    assert r.ok and not np.allclose(r["x"], cont["x"], atol=1e-6)


def test_chunking_and_threads_do_not_change_results():
    sc = paper.cases()["uncertain"].replace(simulation=Simulation(t_final=2.0))
    batch = Batch.from_scenarios([sc] * 7)
    assert batch.time.dt == 0.001 and batch.time.n_steps == 2000
    batch.X0[:, 0] += np.linspace(-0.5, 0.5, 7)
    runs = [run_batch(batch, traced=(3,), trace_every=1, band_every=100, chunk=c, threads=t, pieces=k)
            for c, t, k in ((1, 1, 1), (64, 2, 2), (3, 2, 5))]
    for other in runs[1:]:
        for name in ("final", "metrics", "trace", "band"):
            assert np.array_equal(getattr(runs[0], name), getattr(other, name)), name


def _robot(out, i, slot=None):
    """Everything run_batch returned about robot ``i`` (and trace slot ``slot``)."""
    parts = [out.final[i], out.metrics[i], out.X[i], out.band[i].ravel(),
             np.array([out.status[i], out.fail_q[i]], dtype=float), np.array([out.fail_t[i]])]
    if slot is not None:
        parts.append(out.trace[slot].ravel())
    return np.concatenate(parts)


def test_each_robot_is_its_own_whatever_its_neighbours_slices_and_threads():
    """Held controller (hold = 7 steps, t_final not a sample time), robots that
    stop at t = 0 (singular), at the first step (v diverges) and later, among
    robots that run to the end: every output of every robot, traced or not,
    equals that robot run alone, bit for bit, for any slicing and thread count."""
    sc = paper.cases()["uncertain"].replace(simulation=Simulation(t_final=1.0, dt=0.001))
    base = Batch.from_scenarios([sc] * 6)
    base = dataclasses.replace(base, time=dataclasses.replace(base.time, hold=7, n_steps=999))
    base.X0[:, 0] += np.linspace(-0.5, 0.5, 6)
    base.X0[1, 2] = math.pi / 2  # singular at t = 0
    base.X0[3, 3] = 1e9  # v beyond LIMIT after the first step
    base.X0[4, 0] = 5e7  # far off the path: v diverges after some steps
    traced = (1, 3, 4, 5)
    runs = [run_batch(base, traced=traced, trace_every=3, band_every=50, threads=t, pieces=k)
            for t, k in ((1, 1), (2, 2), (2, 5), (1, 6))]
    out = runs[0]
    assert out.status[0] == OK and out.status[1] == SINGULAR and out.fail_t[1] == 0.0
    assert out.status[3] != OK and out.fail_q[3] == 3 and out.fail_t[3] == 0.001
    assert out.status[4] != OK and 0.005 < out.fail_t[4] < 0.999
    for other in runs[1:]:
        for name in ("final", "metrics", "X", "status", "fail_t", "fail_q", "trace", "band"):
            assert np.array_equal(getattr(out, name), getattr(other, name), equal_nan=True), name
    for i in range(6):
        alone = run_batch(base[i:i + 1], traced=(0,), trace_every=3, band_every=50)
        slot = traced.index(i) if i in traced else None
        mine = _robot(out, i, slot)
        theirs = _robot(alone, 0, 0 if slot is not None else None)
        assert np.array_equal(mine, theirs, equal_nan=True), i
    # a stopped robot's trace: the rows up to its failure, NaN after, its final row last
    tr = out.trace[traced.index(4)]
    n = int(out.fail_t[4] / 0.003 - 1e-9) + 1  # rows at t = 0, 3 ms, ... before the failure
    assert np.all(np.isfinite(tr[:n])) and np.all(np.isnan(tr[n:-1]))
    assert np.array_equal(tr[:n, IX["t"]], np.arange(n) * 0.003)
    assert np.array_equal(tr[-1], out.final[4])


def test_simulate_many_compiles_the_other_kernel_in_another_process(tmp_path, run_python):
    """On a fresh kernel cache the CTC kernel is compiled by the other process and
    loaded here from the disk cache; the numbers equal single runs.  Run in a
    process of its own on an empty cache, whatever this process compiled before.
    (numba's engine: the C engine builds in well under a second, in this process.)"""
    out = run_python("""
import os
os.environ["WMRTRACK_ENGINE"] = "numba"
import json
import numpy as np
import wmrtrack as w
from wmrtrack.engine import codegen
from wmrtrack.scenario.tables import Simulation
from wmrtrack.engine.batch import Batch
from wmrtrack.studies.single import simulate_many

short = Simulation(t_final=1.0)
cases = {"ismc": w.Scenario(simulation=short),
         "ctc": w.Scenario(velocity=w.CTC(), simulation=short)}
kernels = {name: Batch.from_scenario(sc).kernel() for name, sc in cases.items()}
cold = [codegen.kernel_is_cached(k) for k in kernels.values()]
many = simulate_many(cases)
same = []
for name, sc in cases.items():
    one = w.simulate(sc)
    same.append(bool(np.array_equal(many[name]["u1"], one["u1"]) and many[name].final == one.final))
print(json.dumps({
    "cold": cold,
    "cached": codegen.kernel_is_cached(kernels["ctc"]),
    "hits": {n: sum(k.stats.cache_hits.values()) for n, k in kernels.items()},
    "misses": {n: sum(k.stats.cache_misses.values()) for n, k in kernels.items()},
    "same": same,
    "differ": not np.array_equal(many["ismc"]["u1"], many["ctc"]["u1"]),
}))
""", tmp_path / "cache")
    assert out["cold"] == [False, False]  # an empty cache
    assert out["cached"]
    assert out["hits"] == {"ismc": 0, "ctc": 1}  # CTC loaded, not compiled here
    assert out["misses"] == {"ismc": 1, "ctc": 0}
    assert out["same"] == [True, True] and out["differ"]


def test_stage_table_is_remembered_for_read_only_references_only():
    from wmrtrack.engine.run import stage_table

    ref = np.random.default_rng(3).uniform(-3, 3, (41, 7))
    grid = stage_table(ref)
    assert np.array_equal(grid[:, :7], ref)
    from wmrtrack.compile import pmath

    assert grid[:, 7].tolist() == [pmath.cos.py_func(a) for a in ref[:, 2]]  # the portable math's
    assert grid[:, 8].tolist() == [pmath.sin.py_func(a) for a in ref[:, 2]]
    ref[:, 2] += 1.0  # a writable table may change: computed afresh
    assert stage_table(ref)[:, 8].tolist() == [pmath.sin.py_func(a) for a in ref[:, 2]]
    frozen = ref.copy()
    frozen.flags.writeable = False
    assert stage_table(frozen) is stage_table(frozen)
    assert stage_table(frozen.copy()) is not stage_table(frozen)


def test_tables_of_long_runs_are_not_remembered(monkeypatch):
    """A table above REMEMBERED_BYTES (a long run's) is used once, never kept."""
    from wmrtrack.engine import run
    from wmrtrack.reference import table
    from wmrtrack.reference.specs import LineSpec

    monkeypatch.setattr(run, "REMEMBERED_BYTES", 41 * 7 * 8)
    monkeypatch.setattr(table, "REMEMBERED_BYTES", 41 * 7 * 8)
    small, large = (np.zeros((n, 7)) for n in (41, 43))
    for t in (small, large):
        t.flags.writeable = False
    assert run.stage_table(small) is run.stage_table(small)
    assert run.stage_table(large) is not run.stage_table(large)
    spec = LineSpec(heading=0.3)
    assert table.spec_table(spec, 20, 0.01) is table.spec_table(spec, 20, 0.01)  # 41 rows: kept
    assert table.spec_table(spec, 21, 0.01) is not table.spec_table(spec, 21, 0.01)  # 43: not kept
