"""``[steering] type = "mppi"`` in the batch engine: Nav2's MPPI as a sampled law.

* the engine holds the compiled cycle's commands, replayed here on the
  engine's own trace, bit for bit (state row, scratch, seed and stream);
* statistically against the NumPy restatement of Nav2 (tests/nav2_mppi.py)
  on the kinematic plant, seeds 0-2, on a held-out path;
* seeded: the same seed gives the same bits on C and numba, another seed or
  another robot's stream other bits; it runs on the Eq 3 plant too;
* bad parameters get one line each.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from nav2_mppi import after, drive_mppi
from nav2_rpp import cross_track, path_poses, rms

from wmrtrack.engine import codegen
from wmrtrack.engine.batch import Batch, concat
from wmrtrack.engine.channels import CHANNELS, METRICS
from wmrtrack.engine.run import run_batch
from wmrtrack.errors import ScenarioError
from wmrtrack.laws import mppi
from wmrtrack.model.plants import PLANT
from wmrtrack.scenario.scenario import parse_scenario

COL = {name: k for k, name in enumerate(CHANNELS)}
PERIOD = 0.05


def s_curve(spacing=0.05):
    """Held out: an S of two opposite quarter circles of radius 2 m, a vertex every ``spacing``."""
    a = np.arange(0.0, 0.5 * math.pi, spacing / 2.0)
    first = np.c_[2.0 * np.sin(a), 2.0 - 2.0 * np.cos(a)]
    second = np.c_[4.0 - 2.0 * np.cos(a[1:]), 2.0 + 2.0 * np.sin(a[1:])]
    return np.r_[first, second]


def scenario(points, t_final=30.0, dt=0.01, plant=None, velocity=None, **steering):
    data = {
        "reference": {"type": "path", "points": [list(map(float, p)) for p in points], "speed": 0.5},
        "initial": {"on_path": True},
        "steering": {"type": "mppi", **steering},
        "plant": plant or {"type": "kinematic"},
        "simulation": {"t_final": t_final, "dt": dt},
    }
    if velocity is not None:
        data["velocity"] = velocity
    return parse_scenario(data)


def trace(sc, engine, monkeypatch):
    monkeypatch.setenv("WMRTRACK_ENGINE", engine)
    codegen._KERNELS.clear()
    batch = Batch.from_scenario(sc)
    return batch, run_batch(batch, traced=(0,))


def test_the_engine_holds_the_compiled_cycle_replayed_on_its_own_trace(monkeypatch):
    sc = scenario(s_curve(), t_final=6.0, seed=4)
    batch, out = trace(sc, "numba", monkeypatch)
    rows = out.trace[0]
    path = path_poses(s_curve())
    P = sc.steering.scenario_row(sc)[None, :]
    S = sc.steering.state_row()[None, :]
    buf = mppi.scratch(P, 0, len(path))
    stream = batch.tables["plant"][0, int(PLANT.stream)]
    every = round(PERIOD / sc.simulation.dt)
    cyc = np.zeros(3)
    n = rows.shape[0] - 1
    v_in = w_in = 0.0  # at rest; then the command the robot moved at over the step before
    for k in range(0, n, every):
        r = rows[k]
        mppi.mppi_cycle(
            path,
            len(path),
            r[COL["x"]],
            r[COL["y"]],
            r[COL["theta"]],
            v_in,
            w_in,
            P,
            0,
            S,
            0,
            buf,
            4,
            stream,
            cyc,
        )
        held = rows[k : min(k + every, n)]
        assert (held[:, COL["v_c"]] == cyc[1]).all() and (held[:, COL["omega_c"]] == cyc[2]).all(), k
        v_in, w_in = rows[min(k + every, n) - 1, COL["v"]], rows[min(k + every, n) - 1, COL["omega"]]
    assert S[0, mppi.MPPI_STATE.cycle] == n // every  # one optimisation per sample


def test_it_matches_the_restatement_statistically_on_a_held_out_path():
    points = s_curve()
    mine, ref = [], []
    for seed in range(3):
        t_ref, poses, _ = drive_mppi(points, seed=seed)
        ref.append((t_ref, rms(cross_track(after(poses), points))))
        r = run_batch(
            Batch.from_scenario(scenario(points, t_final=round(1.5 * t_ref), seed=seed)), traced=(0,)
        )
        t_goal = r.metrics[0, METRICS.index("t_goal")]
        rows = r.trace[0][:-1]
        t = rows[:, COL["t"]]
        keep = (np.abs(t / PERIOD - np.round(t / PERIOD)) < 1e-9) & (t >= 5.0 - 1e-9) & (t <= t_goal + 1e-9)
        mine.append((t_goal, rms(cross_track(rows[keep][:, [COL["x"], COL["y"]]], points))))
    (t_m, ct_m), (t_r, ct_r) = np.mean(mine, axis=0), np.mean(ref, axis=0)
    print(f"t_goal {t_m:.2f} / {t_r:.2f} s; cross-track RMS from 5 s {ct_m * 1e3:.2f} / {ct_r * 1e3:.2f} mm")
    assert all(t > 0 for t, _ in mine)  # every seed reached the goal
    assert abs(t_m - t_r) <= 0.05 * t_r
    assert abs(ct_m - ct_r) <= 0.25 * ct_r + 1e-3


def test_the_same_seed_gives_the_same_bits_on_c_and_numba_and_another_seed_others(monkeypatch):
    runs = {}
    for engine in ("numba", "c"):
        for seed in (0, 1):
            _, out = trace(scenario(s_curve(), t_final=3.0, seed=seed), engine, monkeypatch)
            runs[engine, seed] = out.trace[0]
    assert runs["c", 0].tobytes() == runs["numba", 0].tobytes()
    assert runs["c", 1].tobytes() == runs["numba", 1].tobytes()
    assert not np.array_equal(runs["numba", 0], runs["numba", 1])


def test_each_robot_of_a_batch_draws_its_own_noise():
    sc = scenario(s_curve(), t_final=2.0)
    out = run_batch(Batch.from_scenarios([sc, sc], streams=[0, 1]), traced=(0, 1), threads=2)
    assert not np.array_equal(out.trace[0], out.trace[1])
    again = run_batch(Batch.from_scenarios([sc], streams=[1]), traced=(0,))
    assert np.array_equal(out.trace[1], again.trace[0], equal_nan=True)  # the stream, not the slot


def test_on_the_eq_3_plant_the_velocity_law_follows_it_to_the_goal():
    sc = scenario(s_curve(), t_final=40.0, dt=0.001, plant={"mass_scale": 1.1}, velocity={"type": "pi"})
    r = run_batch(concat([Batch.from_scenario(sc)]))
    assert r.status[0] == 0 and r.metrics[0, METRICS.index("t_goal")] > 0.0


@pytest.mark.parametrize(
    "steering,words",
    [
        ({"time_steps": 0}, "time_steps"),
        ({"batch_size": 1}, "batch_size"),
        ({"temperature": -0.3}, "temperature"),
        ({"period": 0.1}, "must equal model_dt"),
        ({"time_steps": 80}, "time_steps"),
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_parameters_get_one_line_each(steering, words):
    with pytest.raises(ScenarioError) as err:
        scenario(s_curve(), **steering)
    lines = [getattr(p, "text", str(p)) for p in err.value.issues]
    assert len(lines) == 1 and words in lines[0], lines
