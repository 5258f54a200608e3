"""``[steering] type = "rpp"`` in the batch engine: a sampled law with state
and its path as run data.

* the engine's held commands are, sample by sample, the compiled cycle
  (``laws.rpp.rpp_cycle``) replayed in Python on the engine's own trace,
  with a state row carried from sample to sample; ``t_goal`` is the first
  sample that reports the goal;
* the C engine gives numba's bits, alone and in a batch that dispatches
  between rpp and Kanayama;
* ``[goal]`` reaches the law's row; bad input gets one line each;
"""

from __future__ import annotations

import numpy as np
import pytest

from wmrtrack.compile.native import find_compiler
from wmrtrack.engine.batch import Batch, concat
from wmrtrack.engine.channels import CHANNELS, METRICS
from wmrtrack.engine.run import run_batch
from wmrtrack.errors import ScenarioError
from wmrtrack.laws import rpp
from wmrtrack.laws.path_follow import path_array
from wmrtrack.scenario.scenario import parse_scenario

COL = {name: k for k, name in enumerate(CHANNELS)}


def sine_points(step=0.05, end=15.0):
    x = np.arange(0.0, end + 0.5 * step, step)
    return np.column_stack([x, np.sin(0.5 * x) + 0.5 * x + 1.0]).tolist()


def scenario(t_final=45.0, steering=None, goal=None, points=None, **sim):
    data = {
        "reference": {"type": "path", "points": points or sine_points(), "speed": 0.5},
        "initial": {"on_path": True},
        "steering": {"type": "rpp", **(steering or {})},
        "velocity": {"type": "ismc"},
        "simulation": {"t_final": t_final, "dt": 0.001, "control_period": 0.01, **sim},
    }
    if goal is not None:
        data["goal"] = goal
    return parse_scenario(data)


def traced(sc, engine, monkeypatch):
    monkeypatch.setenv("WMRTRACK_ENGINE", engine)
    batch = Batch.from_scenario(sc)
    return batch, run_batch(batch, trace_every=1)


def test_the_engine_holds_the_compiled_cycle_replayed_on_its_own_trace(monkeypatch):
    sc = scenario()
    batch, out = traced(sc, "numba", monkeypatch)
    rows = out.trace[0]
    path = path_array(sine_points())
    P = sc.steering.scenario_row(sc)[None, :]
    S = rpp.state_row()[None, :]
    every = round(sc.steering.period / sc.simulation.dt)
    cycle = np.zeros(3)
    goal_at, samples = None, 0
    n = rows.shape[0] - 1  # the last row is the final pass
    for k in range(0, n, every):
        r = rows[k]
        rpp.rpp_cycle(path, len(path), r[COL["x"]], r[COL["y"]], r[COL["theta"]], r[COL["v"]],
                      r[COL["omega"]], P, 0, S, 0, cycle)
        held = rows[k : min(k + every, n)]
        assert (held[:, COL["v_c"]] == cycle[1]).all() and (held[:, COL["omega_c"]] == cycle[2]).all(), k
        assert (held[:, COL["v_c_dot"]] == 0.0).all() and (held[:, COL["omega_c_dot"]] == 0.0).all()
        if goal_at is None and cycle[0] == rpp.GOAL:
            goal_at = r[COL["t"]]
        samples += 1
    assert samples == 900 and goal_at is not None
    t_goal = out.metrics[0, METRICS.index("t_goal")]
    print(f"t_goal {t_goal:.2f} s; goal distance then "
          f"{np.hypot(*(rows[round(t_goal / 0.001), [COL['x'], COL['y']]] - path[-1, :2])):.3f} m")
    assert t_goal == goal_at and 30.0 < t_goal < 45.0
    late = rows[round(t_goal / 0.001) :]
    assert (late[:-1, COL["v_c"]] == 0.0).all() and (late[:-1, COL["omega_c"]] == 0.0).all()


def test_t_goal_is_null_off_a_path_and_before_the_goal():
    import wmrtrack as w

    circle = parse_scenario({"steering": {"type": "kanayama"}, "simulation": {"t_final": 2.0}})
    r = w.simulate(circle)
    assert r.status == "ok" and r.metrics["t_goal"] is None and r.metrics["cross_track_rms"] is None
    r = w.simulate(scenario(t_final=5.0))
    assert r.metrics["t_goal"] is None and abs(r.data["v_c"][-2] - 0.5) < 1e-12  # cruising, no goal yet


def test_a_time_parametrized_law_on_a_path_stops_at_its_goal():
    """Kanayama on the path: the goal checker looks every [goal] period; from
    t_goal the command is (0, 0) and the path window has ended."""
    import wmrtrack as w

    on_path = {**scenario(t_final=40.0).to_dict(), "steering": {"type": "kanayama"}}
    r = w.simulate(parse_scenario(on_path))
    t_goal = r.metrics["t_goal"]
    path = path_array(sine_points())
    k = round(t_goal / 0.001)
    gap = np.hypot(r.data["x"][k] - path[-1, 0], r.data["y"][k] - path[-1, 1])
    print(f"kanayama: t_goal {t_goal:.2f} s, {gap:.3f} m from the goal; "
          f"cross-track RMS {r.metrics['cross_track_rms'] * 1e3:.3f} mm")
    assert 34.0 < t_goal < 36.0 and round(t_goal / 0.05) * 0.05 == pytest.approx(t_goal)  # a look of the checker
    assert gap <= 0.25
    assert (r.data["v_c"][k:-1] == 0.0).all() and (r.data["omega_c"][k:-1] == 0.0).all()
    assert (r.data["v_c"][: k - 100] != 0.0).all() and abs(r.data["v"][-1]) < 0.05  # brought to rest
    later = parse_scenario({**on_path, "goal": {"period": 0.5}})
    assert w.simulate(later).metrics["t_goal"] >= t_goal
    with pytest.raises(ScenarioError, match=r"\[goal\] period = 0.0005 s is not a whole multiple of dt"):
        Batch.from_scenario(parse_scenario({**on_path, "goal": {"period": 0.0005}}))


def test_the_along_track_lag_and_the_errors_at_the_goal():
    """Kanayama on the path from off its start: the along-track lag is the
    reference's lead on the robot along the nearest segment (brute force here
    over the trace), RMS over t_settle..t_goal; the steady-state errors are
    those at t_goal, where the time-based windows end; a sampled law has no lag."""
    from wmrtrack.engine.metrics import steady_state, summarize

    data = {**scenario(t_final=40.0).to_dict(), "steering": {"type": "kanayama"}}
    data["initial"] = {"x": -0.3, "y": 0.9, "theta": 0.2}
    sc = parse_scenario(data)
    b = Batch.from_scenario(sc)
    out = run_batch(b, traced=(0,))
    m = summarize(out.metrics, out.time.t_final, out.time.dt)
    rows = out.trace[0][:-1]
    t_goal = float(m["t_goal"][0])
    col = {name: q for q, name in enumerate(CHANNELS)}
    t = rows[:, col["t"]]
    window = (t >= sc.simulation.t_settle) & (t <= t_goal)
    pts = path_array(sine_points())[:, :2]
    a, d = pts[:-1], np.diff(pts, axis=0)
    pos = rows[window][:, [col["x"], col["y"]]]
    rel = pos[:, None, :] - a[None]
    u = np.clip((rel * d).sum(-1) / (d * d).sum(-1), 0.0, 1.0)
    seg = np.hypot(*(rel - u[..., None] * d).transpose(2, 0, 1)).argmin(axis=1)
    lead = -rows[window][:, [col["e1"], col["e2"]]]  # reference - robot
    lag = (lead * d[seg]).sum(-1) / np.hypot(d[seg, 0], d[seg, 1])
    assert np.sqrt(np.mean(lag**2)) == pytest.approx(m["along_track_lag_rms"][0], rel=1e-9)
    assert m["along_track_lag_rms"][0] > 1e-4  # it started behind: a lag to measure
    k = round(t_goal / sc.simulation.dt)
    at_goal = steady_state(out.final, out.metrics)
    assert at_goal["ss_pos"][0] == np.hypot(rows[k, col["e1"]], rows[k, col["e2"]])
    assert at_goal["ss_e3"][0] == abs(rows[k, col["e3"]])
    assert steady_state(out.final)["ss_pos"][0] != at_goal["ss_pos"][0]  # t_final's differ
    rp = run_batch(Batch.from_scenario(scenario(t_final=40.0)))
    assert np.isnan(summarize(rp.metrics, rp.time.t_final, rp.time.dt)["along_track_lag_rms"][0])


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler on PATH")
def test_c_gives_numbas_bits_alone_and_dispatching_with_kanayama(monkeypatch):
    rp = scenario(t_final=12.0, steering={"use_dynamic_window": True, "lookahead_rule": "euclidean"})
    rk = parse_scenario({**rp.to_dict(), "steering": {"type": "kanayama"}})
    both = {}
    for engine in ("numba", "c"):
        monkeypatch.setenv("WMRTRACK_ENGINE", engine)
        b = concat([Batch.from_scenario(rp), Batch.from_scenario(rk), Batch.from_scenario(rp)])
        assert len(b.components["steering"]) == 2  # one kernel dispatching robot by robot
        out = run_batch(b, traced=(0, 1, 2), trace_every=7)
        alone = run_batch(Batch.from_scenario(rp), trace_every=7)
        both[engine] = (out, alone)
        assert np.array_equal(out.trace[0], out.trace[2], equal_nan=True)  # each robot its own path data
        assert np.array_equal(out.trace[0], alone.trace[0], equal_nan=True)  # dispatching changes no bit
        assert not np.array_equal(out.trace[0], out.trace[1], equal_nan=True)
    for a, b in zip(both["numba"], both["c"]):
        for name in ("X", "final", "trace", "metrics", "status"):
            x, y = getattr(a, name), getattr(b, name)
            assert x.tobytes() == y.tobytes() or np.array_equal(x, y, equal_nan=True), name


def test_goal_reaches_the_laws_row_and_changes_the_stop():
    base = scenario(t_final=45.0)
    tight = scenario(t_final=45.0, goal={"xy_goal_tolerance": 0.05, "yaw_goal_tolerance": 0.1})
    col = rpp.RPP.xy_goal_tolerance
    assert base.steering.scenario_row(base)[col] == 0.25 and tight.steering.scenario_row(tight)[col] == 0.05
    import wmrtrack as w

    a, b = w.simulate(base).metrics["t_goal"], w.simulate(tight).metrics["t_goal"]
    assert a is not None and (b is None or b > a)


@pytest.mark.parametrize(
    "change, words",
    [
        ({"steering": {"type": "rpp", "period": 0.0125}}, "not a whole multiple of dt = 0.001 s"),
        ({"steering": {"type": "rpp", "period": 0.055}}, "not a whole multiple of [simulation] control_period"),
        ({"steering": {"type": "rpp", "lookahead_dist": -0.6}}, "lookahead_dist"),
        ({"steering": {"type": "rpp", "min_lookahead_dist": 1.0}}, "exceeds max_lookahead_dist"),
        ({"steering": {"type": "rpp", "lookahead_rule": "nearest"}}, "lookahead_rule"),
        ({"goal": {"xy_goal_tolerance": 0.0}}, "xy_goal_tolerance"),
        ({"goal": {"xy_tolerance": 0.2}}, "xy_tolerance"),
        ({"reference": {"type": "circle"}, "initial": {}}, 'follows a path: give [reference] type = "path"'),
    ],
)
def test_bad_input_gets_one_line(change, words):
    data = scenario(t_final=1.0).to_dict()
    data.update(change)
    with pytest.raises(ScenarioError) as err:
        Batch.from_scenario(parse_scenario(data))
    assert len(err.value.problems) == 1 and words in err.value.problems[0], err.value.problems
