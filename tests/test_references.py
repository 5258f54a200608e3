"""Reference trajectories: exact derivatives, continuity, refusal of bad specs."""

import math

import numpy as np
import pytest

from wmrtrack.errors import ScenarioError
from wmrtrack.reference.specs import (
    REFERENCES, CircleSpec, Figure8Spec, GraphSpec, LineSpec, ParametricSpec, PathSpec, WaypointsSpec,
)
from wmrtrack.reference.curves import WaypointReference
from wmrtrack.reference.table import reference_table
from wmrtrack.scenario.scenario import parse_scenario

SPECS = {
    "graph": GraphSpec(),
    "line": LineSpec(start=(1.0, -2.0), heading=2.5, speed=0.7),
    "circle_ccw": CircleSpec(radius=1.5, speed=0.8, center=(1.0, 2.0), start_angle=0.3),
    "circle_cw": CircleSpec(radius=3.0, speed=1.2, direction="cw"),
    "figure8": Figure8Spec(size=2.5, period=15.0, center=(-1.0, 0.5)),
    "parametric": ParametricSpec(x="2*cos(0.3*t) + 0.1*t", y="sin(0.6*t)"),
    "waypoints": WaypointsSpec(points=[(0, 0), (2, 1), (3, 3), (1, 4), (-1, 3)], speed=0.8),
    "waypoints_closed": WaypointsSpec(points=[(0, 0), (3, 0), (3, 2), (0, 2)], speed=1.0, closed=True),
    "path": PathSpec(points=[[0, 0], [1, 0.2], [2, 1], [3, 1.2], [4, 0.5], [5, 0.6]], speed=0.6),
    "path_closed": PathSpec(points=[[0, 0], [3, 0], [3, 2], [0, 2]], speed=0.8, closed=True, knot_spacing=0.7),
}

H = 1e-4
"""Step of the central differences [s].  Their truncation error is h^2/6 |f'''|,
about 2e-9 for |f'''| <= 10 (every curve here), and rounding adds ~eps |f| / h,
about 1e-11; TOL leaves a wide margin above both while any wrong term in a
derivative (a missing factor, sign or chain-rule term) is off by 1e-3 or more."""
TOL = 1e-6


def central(f, h=H):
    return (f[2:] - f[:-2]) / (2 * h)


def test_every_registered_type_is_covered():
    assert {"graph", "line", "circle", "figure8", "parametric", "waypoints", "path"} <= set(REFERENCES)
    assert {type(s).model_fields["type"].default for s in SPECS.values()} == set(REFERENCES)


@pytest.mark.parametrize("name", SPECS)
def test_derivatives_match_finite_differences(name):
    ref = SPECS[name].build()
    # covers the end of the open waypoint paths (straight continuation) and more than one lap
    t = np.arange(0.0, 25.0, H)
    R = ref.evaluate(t)
    x, y, th, vd, wd, vd_dot, wd_dot = R.T
    inner = slice(1, -1)
    assert np.max(np.abs(central(x) - (vd * np.cos(th))[inner])) < TOL
    assert np.max(np.abs(central(y) - (vd * np.sin(th))[inner])) < TOL
    assert np.max(np.abs(central(th) - wd[inner])) < TOL
    assert np.max(np.abs(central(vd) - vd_dot[inner])) < TOL
    smooth = np.ones(len(t) - 2, dtype=bool)
    if isinstance(ref, WaypointReference) and not ref.closed:
        # omega_d' is continuous where an open path turns straight, but has a
        # corner there (the fourth derivative jumps), so a difference across it errs by O(h)
        smooth &= np.abs(t[inner] - ref.duration) > 2 * H
    assert np.max(np.abs(central(wd) - wd_dot[inner])[smooth]) < TOL
    assert np.all(vd > 0)


@pytest.mark.parametrize("name", ["circle_ccw", "circle_cw", "figure8", "waypoints_closed"])
def test_theta_d_is_continuous_over_laps(name):
    ref = SPECS[name].build()
    t = np.arange(0.0, 60.0, 1e-3)
    R = ref.evaluate(t)
    steps = np.abs(np.diff(R[:, 2]))
    # no 2 pi jumps: each step is what omega_d turns in 1 ms
    assert np.max(steps) <= 1.01 * np.max(np.abs(R[:, 4])) * 1e-3 + 1e-12
    if name != "figure8":  # a loop turns a full 2 pi each lap
        assert np.ptp(R[:, 2]) > 2 * math.pi


def test_closed_forms():
    line = SPECS["line"].build().evaluate(np.array([0.0, 2.0]))
    assert line[:, 0] == pytest.approx([1.0, 1.0 + 1.4 * math.cos(2.5)])
    assert line[:, 3] == pytest.approx([0.7, 0.7])
    ccw = SPECS["circle_ccw"].build().evaluate(np.linspace(0, 10, 11))
    assert np.hypot(ccw[:, 0] - 1.0, ccw[:, 1] - 2.0) == pytest.approx(np.full(11, 1.5))
    assert ccw[:, 4] == pytest.approx(np.full(11, 0.8 / 1.5))
    assert ccw[0, :2] == pytest.approx([1.0 + 1.5 * math.cos(0.3), 2.0 + 1.5 * math.sin(0.3)])
    cw = SPECS["circle_cw"].build().evaluate(np.linspace(0, 10, 11))
    assert cw[:, 4] == pytest.approx(np.full(11, -0.4))
    f8 = SPECS["figure8"]
    R = f8.build().evaluate(np.linspace(0, f8.period, 20001))
    assert R[:, 3].min() == pytest.approx(f8.min_speed, rel=1e-6)
    assert R[-1, :2] == pytest.approx(R[0, :2], abs=1e-9)  # closes after one period


def test_waypoints_pass_through_points_at_chord_times():
    spec = SPECS["waypoints"]
    ref = spec.build()
    P = np.array(spec.points, dtype=float)
    chords = np.hypot(*np.diff(P, axis=0).T)
    times = np.concatenate([[0.0], np.cumsum(chords)]) / spec.speed
    assert ref.evaluate(times)[:, :2] == pytest.approx(P, abs=1e-12)


def _jumps_at(ref, times, col, gap=1e-7):
    a = ref.evaluate(times - gap)[:, col]
    b = ref.evaluate(times + gap)[:, col]
    return np.abs(b - a)


def test_waypoints_omega_d_dot_is_continuous():
    # at every waypoint, the end of an open path and the seam of a closed one;
    # a cubic spline (C2) would jump there by O(1e-1) here
    for name in ("waypoints", "waypoints_closed"):
        ref = SPECS[name].build()
        knots = ref.times[1:] if name == "waypoints" else ref.times
        assert np.max(_jumps_at(ref, knots, 6)) < 1e-5
    # and the test can tell: a cubic spline's third derivative does jump
    from scipy.interpolate import make_interp_spline

    ref = SPECS["waypoints"].build()
    cubic = make_interp_spline(ref.times, ref.points, k=3)
    gap = 1e-7
    jump = np.abs(cubic(ref.times[1:-1] + gap, nu=3) - cubic(ref.times[1:-1] - gap, nu=3))
    assert np.max(jump) > 1e-2


def test_open_waypoints_continue_straight():
    ref = SPECS["waypoints"].build()
    T = ref.duration
    R = ref.evaluate(np.array([T, T + 5.0]))
    assert abs(R[1, 4]) < 1e-12 and abs(R[1, 6]) < 1e-12  # zero up to the end conditions' rounding
    assert R[1, 2] == pytest.approx(R[0, 2])
    assert R[1, :2] == pytest.approx(R[0, :2] + 5.0 * R[0, 3] * np.array([math.cos(R[0, 2]), math.sin(R[0, 2])]))


def _problems(table):
    with pytest.raises(ScenarioError) as info:
        parse_scenario({"reference": table})
    return info.value.problems


@pytest.mark.parametrize(
    "table, words",
    [
        ({"type": "line", "speed": 0.0}, ["speed", "> 0"]),
        ({"type": "circle", "speed": -1.0}, ["speed", "> 0"]),
        ({"type": "circle", "radius": 0.0}, ["radius", "> 0"]),
        ({"type": "figure8", "period": 0.0}, ["period", "> 0"]),
        ({"type": "figure8", "size": -2.0}, ["size", "> 0"]),
        ({"type": "parametric", "x": "3", "y": "1 + 2"}, ["do not change with t"]),
        ({"type": "parametric", "x": "t**2", "y": "0"}, ["zero at t = 0"]),
        ({"type": "parametric", "x": "t + s", "y": "t"}, ["x", "s"]),
        ({"type": "parametric", "x": "t", "y": "foo(t)"}, ["y", "foo"]),
        ({"type": "waypoints", "points": [[1, 2]]}, ["points", "2"]),
        ({"type": "waypoints", "points": [[0, 0], [1, 1], [1, 1]]}, ["points 1 and 2 coincide"]),
        ({"type": "waypoints", "points": [[0, 0], [2, 0], [1, 0]]}, ["almost stops"]),
        ({"type": "waypoints", "points": [[0, 0], [2, 0]], "closed": True}, ["at least 3"]),
        ({"type": "waypoints", "speed": 0}, ["speed", "> 0"]),
    ],
)
def test_bad_specs_are_refused_with_one_line(table, words):
    problems = _problems(table)
    assert len(problems) == 1, problems
    line = problems[0]
    assert line.startswith("[reference]") and "\n" not in line
    for w in words:
        assert w in line, line


def test_speed_reaching_zero_later_is_refused_on_the_grid():
    spec = ParametricSpec(x="t - t**2/20", y="0.5")  # v_d = 1 - t/10, zero at t = 10 s
    with pytest.raises(ScenarioError) as info, np.errstate(all="ignore"):
        reference_table(spec.build(), n_steps=15000, dt=1e-3)
    (line,) = info.value.problems
    # at v_d = 0 exactly omega_d = 0/0, so the grid check may name either cause
    assert line.startswith("[reference]") and "t = 10.0000 s" in line
    reference_table(spec.build(), n_steps=9000, dt=1e-3)  # stops before: fine


def test_waypoint_reference_direct_errors():
    with pytest.raises(ValueError, match="at least 2"):
        WaypointReference([(0, 0)], 1.0)
    with pytest.raises(ValueError, match="speed"):
        WaypointReference([(0, 0), (1, 0)], 0.0)


def test_bad_reference_in_a_file_exits_2_with_one_line(tmp_path, capsys):
    from wmrtrack.cli import main

    path = tmp_path / "bad.toml"
    path.write_text('[reference]\ntype = "circle"\nradius = 0.0\n')
    with pytest.raises(SystemExit) as info:
        main(["run", str(path), "--out", str(tmp_path / "out")])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "radius" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name", SPECS)
def test_specs_round_trip_through_toml(name):
    import tomllib

    from wmrtrack.scenario.scenario import Scenario

    spec = SPECS[name]
    back = parse_scenario(tomllib.loads(Scenario(reference=spec).to_toml()))
    assert back.reference == spec
    assert np.array_equal(back.reference.build().evaluate(np.linspace(0, 5, 11)),
                          spec.build().evaluate(np.linspace(0, 5, 11)))
