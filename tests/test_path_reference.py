"""[reference] type = "path": a polyline's smoothing spline at a speed, and
[initial] on_path (wmrtrack.reference.path)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from cli_utils import invoke

from wmrtrack.reference.curves import WaypointReference
from wmrtrack.reference.path import PathReference
from wmrtrack.scenario.scenario import load_scenario, parse_scenario

X = np.arange(0.0, 15.0 + 1e-9, 0.05)
SINE = np.column_stack([X, np.sin(0.5 * X) + 0.5 * X + 1.0])
"""The sine path, a vertex every 0.05 m in x (17.87 m)."""


def _staircase(points: np.ndarray, cell: float = 0.05) -> np.ndarray:
    """A grid planner's path of the same curve: cells of ``cell`` [m], moves along the axes."""
    out: list[tuple[float, float]] = []
    for a, b in np.round(points / cell) * cell:
        if out and out[-1][0] != a:
            out.append((a, out[-1][1]))
        if not out or out[-1] != (a, b):
            out.append((a, b))
    return np.array(out)


def _distance_to_polyline(p: np.ndarray, P: np.ndarray) -> np.ndarray:
    a, ab = P[:-1], np.diff(P, axis=0)
    ap = p[:, None, :] - a[None]
    u = np.clip((ap * ab[None]).sum(-1) / (ab * ab).sum(-1)[None], 0.0, 1.0)
    q = a[None] + u[..., None] * ab[None]
    return np.hypot(p[:, None, 0] - q[..., 0], p[:, None, 1] - q[..., 1]).min(axis=1)


def test_the_spline_follows_a_dense_path_at_the_speed():
    ref = PathReference(SINE, 0.5)
    t = np.linspace(0.0, ref.duration, 4000)
    e = ref.evaluate(t)
    assert _distance_to_polyline(e[:, :2], SINE).max() < 2e-3
    assert np.abs(e[:, 3] - 0.5).max() < 0.005  # the second fit's arc length: v_d within 1 %
    length = np.hypot(*np.diff(SINE, axis=0).T).sum()
    assert ref.duration == pytest.approx(length / 0.5, rel=1e-3)
    # held to the first and last vertex
    np.testing.assert_allclose(ref.evaluate([0.0, ref.duration])[:, :2], SINE[[0, -1]], atol=1e-12)


def test_an_open_path_goes_straight_on_past_its_end():
    ref = PathReference(SINE, 0.5)
    T = ref.duration
    end, after = ref.evaluate([T, T + 4.0])
    heading = end[2]
    assert after[3] == pytest.approx(end[3]) and end[3] > 0.45  # v_d never falls to 0
    np.testing.assert_allclose(
        after[:2], end[:2] + 4.0 * end[3] * np.array([math.cos(heading), math.sin(heading)])
    )
    assert abs(after[4]) < 1e-9 and after[2] == pytest.approx(heading)


def test_a_grid_staircase_is_smoothed_where_interpolation_would_spin():
    stairs = _staircase(SINE)
    ref = PathReference(stairs, 0.5)
    e = ref.evaluate(np.linspace(0.0, ref.duration, 20000))
    # within half a cell of the true curve, turning at the curve's own rate (|kappa| v < 0.15 rad/s)
    assert _distance_to_polyline(e[:, :2], SINE).max() < 0.05
    assert np.abs(e[:, 4]).max() < 0.2 and np.abs(e[:, 3] - 0.5).max() < 0.01
    through = WaypointReference(stairs, 0.5).evaluate(np.linspace(0.0, 30.0, 20000))
    assert np.abs(through[:, 4]).max() > 10.0  # the interpolating spline turns at every stair


def test_a_closed_path_is_periodic():
    th = np.linspace(0.0, 2 * math.pi, 80, endpoint=False)
    ref = PathReference(np.column_stack([2 * np.cos(th), 2 * np.sin(th)]), 0.5, closed=True)
    t = np.linspace(0.0, ref.duration, 500)
    a, b = ref.evaluate(t), ref.evaluate(t + ref.duration)
    np.testing.assert_allclose(b[:, :2], a[:, :2], atol=1e-9)
    np.testing.assert_allclose(b[:, 3:], a[:, 3:], atol=1e-9)
    assert np.abs(np.hypot(a[:, 0], a[:, 1]) - 2.0).max() < 3e-3
    assert np.abs(a[:, 4] - 0.25).max() < 0.005  # omega_d = v / R


def test_the_fit_has_the_same_bits_on_a_second_call():
    a, b = PathReference(SINE, 0.5), PathReference(SINE.copy(), 0.5)
    assert a.coefficients.tobytes() == b.coefficients.tobytes() and a.knots.tobytes() == b.knots.tobytes()


def test_on_path_starts_at_the_first_vertex_at_rest(tmp_path):
    (tmp_path / "plan.csv").write_text("x,y,yaw\n1,1,0\n2,2,0.5\n4,2,0\n6,3,0.2\n")
    (tmp_path / "s.toml").write_text(
        '[reference]\ntype = "path"\nfile = "plan.csv"\nspeed = 0.4\n[initial]\non_path = true\n'
        '[steering]\ntype = "kanayama"\n'
    )
    sc = load_scenario(tmp_path / "s.toml")  # the file beside the scenario
    assert sc.initial.state() == (1.0, 1.0, math.atan2(1.0, 1.0), 0.0, 0.0)
    assert sc.reference.vertices()[-1] == [6.0, 3.0, 0.2]
    again = parse_scenario(sc.to_dict())
    assert again.initial.state() == sc.initial.state() and sc.to_dict()["initial"] == {"on_path": True}
    # another reference: its pose at t = 0
    circle = parse_scenario({"reference": {"type": "circle", "radius": 2.0}, "initial": {"on_path": True}})
    row = circle.reference.build().evaluate([0.0])[0]
    assert circle.initial.state() == (row[0], row[1], row[2], 0.0, 0.0)


def test_a_path_runs_through_the_engine(tmp_path):
    from wmrtrack.studies.single import simulate

    sc = parse_scenario(
        {
            "reference": {"type": "path", "points": SINE[::10].tolist(), "speed": 0.5},
            "initial": {"on_path": True},
            "steering": {"type": "kanayama"},
            "simulation": {"t_final": 20.0, "dt": 0.002},
        }
    )
    r = simulate(sc)
    assert r.ok
    pos = np.column_stack([r.data["x"], r.data["y"]])
    assert _distance_to_polyline(pos, SINE).max() < 0.01


@pytest.mark.parametrize(
    "body, message",
    [
        ("points = [[0, 0]]", "a path needs at least 2 points, got 1"),
        ("points = [[0, 0], [1, nan]]", "must be a finite number"),
        ("points = [[0, 0], [1, 1], [1, 1]]", "points 1 and 2 coincide"),
        ("", "give the path's points or a file, one of the two"),
        ('points = [[0, 0], [1, 1]]\nfile = "p.csv"', "one of the two"),
        ('file = "missing.csv"', "file: cannot read"),
        ("points = [[0, 0], [1, 1, 2, 3]]", "each point is [x, y] or [x, y, yaw]"),
        ("points = [[0, 0], [1, 1]]\nknot_spacing = 0", "knot_spacing = 0: must be > 0"),
        (
            "points = [[0, 0], [1, 1]]\n[initial]\non_path = true\nx = 1",
            "on_path = true sets the start; drop x",
        ),
    ],
)
def test_a_bad_path_gets_one_line(tmp_path, body, message):
    (tmp_path / "p.csv").write_text("x,y\n0,0\n1,1\n")
    path = tmp_path / "bad.toml"
    path.write_text(f'[reference]\ntype = "path"\n{body}\n')
    out = invoke("check", path)
    assert out.code != 0 and len(out.error_lines) == 1 and message in out.error_lines[0], out.err


@pytest.mark.parametrize("closed", [False, True])
def test_the_vectorised_basis_is_the_scalar_one_bit_for_bit(closed):
    from wmrtrack.reference import path
    from wmrtrack.reference.spline import _basis_derivatives

    knots, nc, _ = path._knots(10.0, 17, closed)
    x = np.concatenate([[0.0, 5.0], np.random.default_rng(1).uniform(0.0, 10.0, 2000)])
    spans, B = path._basis(knots, nc, x)
    one = np.array([_basis_derivatives(knots, path.K, int(m), float(v), 0)[0] for m, v in zip(spans, x)])
    assert one.tobytes() == B.tobytes()


def test_a_scenario_without_on_path_dumps_as_before():
    """Digests of scenarios (a sweep's shard names, cache keys) are those of 0.2.0."""
    sc = load_scenario("scenarios/paper_nominal.toml")
    assert "on_path" not in sc.to_dict()["initial"] and "on_path" not in sc.to_toml()
