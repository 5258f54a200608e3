"""Regulated Pure Pursuit's core (wmrtrack.laws.rpp) and the path handler and goal
checker it shares (wmrtrack.laws.path_follow).

* Nav2's own unit tests, the cases that need no costmap, at navigation2 commit
  a3a97043ee93: test_regulated_pp.cpp, test_dwpp_functions.cpp, nav2_util's
  test_controller_utils.cpp and nav2_controller's SimpleGoalChecker and path
  handler cases (their inputs and expected values restated), plus the
  carrot-past-the-goal cases of Kilted's test_regulated_pp.cpp for the
  ``euclidean`` rule;
* the path handler's and goal checker's rules, case by case;
* closed loop against an independent restatement of Nav2's cycle in plain
  Python (tests/nav2_rpp.py, written from Nav2's source apart from wmrtrack's code):
  an ideal unicycle at 20 Hz on a sine path and on a grid staircase of it;
* the C translation of one cycle gives numba's bits.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from nav2_rpp import cross_track, drive, drive_restatement, rms, sine_points, staircase_points

from wmrtrack.compile import native
from wmrtrack.compile.translate import F, I, Translator, arr
from wmrtrack.laws import path_follow as pf
from wmrtrack.laws import rpp
from wmrtrack.model.layout import names

FLOAT_EPS = float(np.finfo(np.float32).eps)  # Nav2's EPSILON in the extrapolation cases
CYCLE_TYPES = [arr(2), I, F, F, F, F, F, arr(2), I, arr(2), I, arr(1)]


def P(**kw):
    return rpp.params_row(**kw)[None, :]


def fresh_state():
    return rpp.state_row()[None, :]


def straight(length, spacing, x0=0.0, y0=0.0):
    """path_utils' Straight: the start, then floor(length / spacing) steps of
    ``spacing`` along +x, each added to the previous pose."""
    xs = [x0]
    for _ in range(math.floor(length / spacing)):
        xs.append(xs[-1] + spacing)
    return np.c_[xs, np.full(len(xs), y0), np.zeros(len(xs))]


def expect_double_eq(a, b):
    """gtest's EXPECT_DOUBLE_EQ: within 4 ulps."""
    assert a == b or abs(a - b) <= 4 * np.spacing(max(abs(a), abs(b)))


# --- the layouts -------------------------------------------------------------


def test_a_followers_rows_start_with_the_path_followers_columns():
    assert names(rpp.RPP)[: len(pf.PATH_FOLLOW)] == names(pf.PATH_FOLLOW)
    assert names(rpp.RPP_STATE)[: len(pf.PATH_STATE)] == names(pf.PATH_STATE)
    assert set(rpp.DEFAULTS) == set(names(rpp.RPP))


def test_params_row_takes_nav2s_defaults_and_refuses_unknown_names():
    row = rpp.params_row()
    assert row[rpp.RPP.max_linear_vel] == 0.5 and row[rpp.RPP.lookahead_dist] == 0.6
    assert row[rpp.RPP.rotate_to_heading_min_angle] == 0.785 and row[rpp.RPP.max_angular_accel] == 3.2
    assert row[rpp.RPP.prune_distance] == 2.0 and row[rpp.RPP.max_robot_pose_search_dist] == 1.5
    assert rpp.params_row(lookahead_rule="euclidean")[rpp.RPP.lookahead_rule] == pf.EUCLIDEAN
    assert rpp.params_row(allow_reversing=True)[rpp.RPP.allow_reversing] == 1.0
    with pytest.raises(ValueError, match="unknown parameter 'lookahead'"):
        rpp.params_row(lookahead=1.0)
    with pytest.raises(ValueError, match="lookahead_rule 'chord'"):
        rpp.params_row(lookahead_rule="chord")


def test_path_array_gives_each_vertex_its_outgoing_direction():
    path = pf.path_array([[0, 0], [1, 0], [1, 1], [0, 1]])
    assert path[:, 2] == pytest.approx([0.0, math.pi / 2, math.pi, math.pi])
    assert pf.path_array([[0, 0, 0.3], [1, 0, 0.2]])[:, 2].tolist() == [0.3, 0.2]
    for bad, words in [
        ([[0, 0]], "at least 2"),
        ([[0, 0], [0, 0], [1, 0]], "repeats"),
        ([[0, 0], [np.nan, 1]], "finite"),
    ]:
        with pytest.raises(ValueError, match=words):
            pf.path_array(bad)


# --- Nav2: test_regulated_pp.cpp ---------------------------------------------


def test_lookahead_api():
    assert rpp.lookahead_distance(0.0, P(), 0) == 0.6  # default lookahead_dist
    assert rpp.lookahead_distance(10.0, P(), 0) == 0.6  # not a function of speed
    scaled = P(use_velocity_scaled_lookahead_dist=True)
    assert rpp.lookahead_distance(10.0, scaled, 0) == 0.9  # maxes out at max_lookahead_dist
    assert rpp.lookahead_distance(0.35, scaled, 0) == pytest.approx(0.525, abs=1e-4)  # 1.5 * 0.35
    assert rpp.lookahead_distance(0.0, scaled, 0) == 0.3  # min_lookahead_dist


def test_should_rotate_to_path():
    assert not rpp.should_rotate_to_path(0.0, 0.0, 1.0, P(), 0)[0]
    assert not rpp.should_rotate_to_path(0.5, 0.25, 1.0, P(), 0)[0]
    assert rpp.should_rotate_to_path(0.5, 1.0, 1.0, P(), 0)[0]
    assert not rpp.should_rotate_to_path(0.5, 1.0, 1.0, P(use_rotate_to_heading=False), 0)[0]


@pytest.mark.parametrize("stateful", [False, True])
def test_should_rotate_to_goal_heading(stateful):
    """The robot at the origin, a plan of one pose (the goal, at yaw 1.0) 0.24 m
    (inside the 0.25 m tolerance) or 0.26 m (outside) away."""
    params = P(stateful=stateful)
    S = fresh_state()

    def xy(goal_y):
        return bool(pf.goal_xy_reached(0.0, 0.0, 0.0, goal_y, 0.0, params, 0, S, 0))

    assert xy(0.26) is False
    assert xy(0.24) is True
    assert xy(0.26) is stateful  # stateful: the XY test latched


def test_rotate_to_heading():
    assert rpp.rotate_to_heading(0.4, 1.75, P(), 0) == 1.6  # hits the slow-down limit
    assert rpp.rotate_to_heading(-0.4, -1.75, P(), 0) == -1.6
    # kinematic clamping: from rest, accelerating, decelerating
    assert rpp.rotate_to_heading(0.4, 0.0, P(), 0) == pytest.approx(0.16, abs=0.01)
    assert rpp.rotate_to_heading(0.4, 1.0, P(), 0) == pytest.approx(1.16, abs=0.01)
    assert rpp.rotate_to_heading(-0.4, 1.0, P(), 0) == pytest.approx(0.84, abs=0.01)


def test_apply_constraints():
    far = straight(0.6 + 1.0, 0.1)  # no approach scaling on it
    remaining = pf.plan_length(far, 0, far.shape[0])
    lx, ly = far[-1, 0], far[-1, 1]
    assert rpp.apply_constraints(0.5, 0.0, remaining, lx, ly, 1.0, P(), 0) == 0.25  # min set speed
    assert rpp.apply_constraints(0.7407, 1.0, remaining, lx, ly, 1.0, P(), 0) == pytest.approx(0.5, abs=0.01)
    assert rpp.apply_constraints(1000.0, 1.0, remaining, lx, ly, 1.0, P(), 0) == pytest.approx(0.25, abs=0.01)
    # approach scaling on a plan of one pose, at the robot: min approach velocity
    assert rpp.apply_constraints(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, P(), 0) == pytest.approx(0.05, abs=0.01)


def test_compute_velocity_by_dwpp():
    """A 2 m straight plan ahead of the robot at rest: the dynamic window allows
    max_linear_accel * 0.05 s of speed and no turn."""
    plan = straight(2.0, 0.1)
    S = fresh_state()
    out = np.zeros(3)
    rpp.rpp_cycle(plan, plan.shape[0], 0.0, 0.0, 0.0, 0.0, 0.0, P(use_dynamic_window=True), 0, S, 0, out)
    assert out.tolist() == [rpp.TRACK, 0.125, 0.0]
    assert (S[0, rpp.RPP_STATE.last_v], S[0, rpp.RPP_STATE.last_w]) == (0.125, 0.0)


# --- Nav2: test_dwpp_functions.cpp --------------------------------------------

DW_LIMITS = (0.5, -0.5, 1.0, -1.0, 0.5, -1.0, 1.0, -2.0, 1.0 / 20.0)


@pytest.mark.parametrize(
    "v,w,expected",
    [
        (0.5, 0.2, (0.5, 0.45, 0.25, 0.10)),  # clipped by max linear vel
        (0.3, -0.2, (0.325, 0.25, -0.1, -0.25)),
        (0.0, -0.0, (0.025, -0.025, 0.05, -0.05)),
        (-0.3, 0.2, (-0.25, -0.325, 0.25, 0.10)),
        (-0.5, -0.2, (-0.45, -0.5, -0.1, -0.25)),  # clipped by min linear vel
    ],
)
def test_compute_dynamic_window(v, w, expected):
    assert rpp.dynamic_window(v, w, *DW_LIMITS) == expected


@pytest.mark.parametrize(
    "v_reg,window,expected",
    [
        (0.3, (0.5, 0.4), (0.4, 0.4)),
        (0.3, (0.4, 0.2), (0.3, 0.2)),
        (0.3, (0.2, 0.1), (0.2, 0.1)),
        (0.3, (0.1, -0.2), (0.1, 0.0)),
        (0.3, (-0.1, -0.3), (-0.1, -0.1)),
        (-0.3, (0.3, 0.1), (0.1, 0.1)),
        (-0.3, (0.1, -0.2), (0.0, -0.2)),
        (-0.3, (-0.2, -0.3), (-0.2, -0.3)),
        (-0.3, (-0.2, -0.4), (-0.2, -0.3)),
        (-0.3, (-0.4, -0.5), (-0.4, -0.4)),
    ],
)
def test_apply_regulation_to_dynamic_window(v_reg, window, expected):
    assert rpp.regulate_window(v_reg, *window) == expected


@pytest.mark.parametrize(
    "sign,kappa,window,expected",
    [
        (1.0, 0.0, (0.3, 0.1, 0.1, -0.1), (0.3, 0.0)),
        (1.0, 0.0, (0.3, 0.1, 0.3, 0.1), (0.3, 0.1)),
        (1.0, 1.0, (0.2, 0.0, 0.3, 0.1), (0.2, 0.2)),
        (1.0, 1.0, (0.4, 0.3, 0.2, 0.1), (0.3, 0.2)),
        (-1.0, 0.0, (0.3, 0.1, 0.1, -0.1), (0.1, 0.0)),
        (-1.0, 0.0, (0.3, 0.1, 0.3, 0.1), (0.1, 0.1)),
        (-1.0, 1.0, (0.2, 0.0, 0.3, 0.1), (0.1, 0.1)),
        (-1.0, 1.0, (0.4, 0.3, 0.2, 0.1), (0.3, 0.2)),
    ],
)
def test_compute_optimal_velocity_within_dynamic_window(sign, kappa, window, expected):
    """``window`` is (v_max, v_min, w_max, w_min)."""
    assert rpp.optimal_in_window(*window, kappa, sign) == expected


# --- Nav2: nav2_util's test_controller_utils.cpp ------------------------------

SEGMENT_CASES = [  # p1, p2, r, the circle's intersection
    ((0.0, 0.0), (2.0, 0.0), 1.0, (1.0, 0.0)),
    ((0.0, 0.0), (-2.0, 0.0), 1.0, (-1.0, 0.0)),
    ((0.0, 0.0), (0.0, 2.0), 1.0, (0.0, 1.0)),
    ((0.0, 0.0), (0.0, -2.0), 1.0, (0.0, -1.0)),
    ((4.0, 0.0), (-1.0, 0.0), 2.0, (2.0, 0.0)),
    ((0.0, 4.0), (0.0, -0.5), 2.0, (0.0, 2.0)),
    ((2.0, 0.0), (0.0, 0.0), 2.0, (2.0, 0.0)),
    ((0.0, 0.0), (0.0, 2.0), 2.0, (0.0, 2.0)),
    ((0.0, 0.0), (6.0, 8.0), 5.0, (3.0, 4.0)),
    ((0.0, 0.0), (-6.0, -8.0), 5.0, (-3.0, -4.0)),
    ((0.0, 0.0), (-6.0, 8.0), 5.0, (-3.0, 4.0)),
    ((0.0, 0.0), (6.0, -8.0), 5.0, (3.0, -4.0)),
]
INTERPOLATION_CASES = [  # p1, p2, distance from p1, the point; where it differs from above
    *SEGMENT_CASES[:6],
    ((2.0, 0.0), (0.0, 0.0), 2.0, (0.0, 0.0)),
    *SEGMENT_CASES[7:],
]


@pytest.mark.parametrize("p1,p2,r,expected", SEGMENT_CASES)
def test_circle_segment_intersection(p1, p2, r, expected):
    x, y = pf.circle_segment_intersection(*p1, *p2, r)
    expect_double_eq(x, expected[0])
    expect_double_eq(y, expected[1])
    expect_double_eq(r, math.hypot(x, y))


@pytest.mark.parametrize("p1,p2,d,expected", INTERPOLATION_CASES)
def test_linear_interpolation(p1, p2, d, expected):
    x, y = pf.linear_interpolation(*p1, *p2, d)
    expect_double_eq(x, expected[0])
    expect_double_eq(y, expected[1])
    expect_double_eq(d, math.hypot(p1[0] - x, p1[1] - y))


def carrot_at_origin(points, dist, rule, after_goal=False):
    """The carrot on a plan given in the robot's frame (the robot at the origin, heading +x)."""
    plan = np.array([[px, py, 0.0] for px, py in points])
    return pf.carrot(plan, 0, plan.shape[0], 0.0, 0.0, 1.0, 0.0, dist, rule, after_goal)


@pytest.mark.parametrize("rule", [pf.ARC, pf.EUCLIDEAN])
def test_lookahead_interpolation(rule):
    """Both rules: nav2_util's test (arc length) and Kilted's (straight-line
    distance) on the same plan along +x."""
    points = [(float(k), 0.0) for k in range(10)]
    assert carrot_at_origin(points, 1.0, rule)[0] == 1.0  # an exact hit
    assert carrot_at_origin(points, 3.8, rule)[0] == 3.8  # interpolated


EXTRAPOLATION_CASES = [  # the plan, then the carrot at 10 m past its end by the arc rule
    ([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (3.0, 0.0)], (10.0, 0.0)),
    ([(2.0, 0.0), (3.0, 0.0)], (12.0, 0.0)),
    (
        [(2.0, 2.0), (3.0, 3.0)],
        (2.0 + math.cos(math.radians(45)) * 10, 2.0 + math.sin(math.radians(45)) * 10),
    ),
    (
        [(0.0, 2.0), (0.0, 3.0)],
        (0.0 + math.cos(math.radians(90)) * 10, 2.0 + math.sin(math.radians(90)) * 10),
    ),
    (
        [(-2.0, 2.0), (-3.0, 3.0)],
        (-2.0 + math.cos(math.radians(135)) * 10, 2.0 + math.sin(math.radians(135)) * 10),
    ),
    ([(-2.0, 0.0), (-3.0, 0.0)], (-12.0, 0.0)),
    (
        [(-2.0, -2.0), (-3.0, -3.0)],
        (-2.0 + math.cos(math.radians(-135)) * 10, -2.0 + math.sin(math.radians(-135)) * 10),
    ),
    (
        [(0.0, -2.0), (0.0, -3.0)],
        (0.0 + math.cos(math.radians(-90)) * 10, -2.0 + math.sin(math.radians(-90)) * 10),
    ),
    (
        [(2.0, -2.0), (3.0, -3.0)],
        (2.0 + math.cos(math.radians(-45)) * 10, -2.0 + math.sin(math.radians(-45)) * 10),
    ),
]


@pytest.mark.parametrize("points,expected", EXTRAPOLATION_CASES)
def test_lookahead_extrapolation_arc(points, expected):
    x, y = carrot_at_origin(points, 10.0, pf.ARC, after_goal=True)
    assert abs(x - expected[0]) <= FLOAT_EPS and abs(y - expected[1]) <= FLOAT_EPS


@pytest.mark.parametrize(
    "points,expected",
    [
        ([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (3.0, 0.0)], (10.0, 0.0)),
        ([(2.0, 0.0), (3.0, 0.0)], (10.0, 0.0)),
        ([(2.0, 2.0), (3.0, 3.0)], (math.cos(math.radians(45)) * 10, math.sin(math.radians(45)) * 10)),
        ([(0.0, 2.0), (0.0, 3.0)], (math.cos(math.radians(90)) * 10, math.sin(math.radians(90)) * 10)),
        ([(-2.0, 2.0), (-3.0, 3.0)], (math.cos(math.radians(135)) * 10, math.sin(math.radians(135)) * 10)),
        ([(-2.0, 0.0), (-3.0, 0.0)], (-10.0, 0.0)),
        (
            [(-2.0, -2.0), (-3.0, -3.0)],
            (math.cos(math.radians(-135)) * 10, math.sin(math.radians(-135)) * 10),
        ),
        ([(0.0, -2.0), (0.0, -3.0)], (math.cos(math.radians(-90)) * 10, math.sin(math.radians(-90)) * 10)),
        ([(2.0, -2.0), (3.0, -3.0)], (math.cos(math.radians(-45)) * 10, math.sin(math.radians(-45)) * 10)),
    ],
)
def test_kilted_project_carrot_past_goal(points, expected):
    """Kilted's test_regulated_pp.cpp, projectCarrotPastGoal: these plans point
    away from the robot along a ray through it, so the carrot 10 m out is on it."""
    x, y = carrot_at_origin(points, 10.0, pf.EUCLIDEAN, after_goal=True)
    assert abs(x - expected[0]) <= FLOAT_EPS and abs(y - expected[1]) <= FLOAT_EPS


def test_the_carrot_without_extrapolation_is_the_last_vertex():
    for rule in (pf.ARC, pf.EUCLIDEAN):
        assert carrot_at_origin([(0.0, 0.0), (1.0, 0.5)], 10.0, rule) == (1.0, 0.5)


def test_arc_and_euclidean_carrots_differ_where_the_robot_is_off_the_path():
    """The robot 0.3 m to the side of a straight plan: by arc length the carrot
    is 0.6 m along from the nearest vertex, by distance where |carrot| = 0.6 m."""
    points = [(0.1 * k, 0.3) for k in range(20)]
    ax, ay = carrot_at_origin(points, 0.6, pf.ARC)
    ex, ey = carrot_at_origin(points, 0.6, pf.EUCLIDEAN)
    assert (ax, ay) == pytest.approx((0.6, 0.3))
    assert (ex, ey) == pytest.approx((math.sqrt(0.6**2 - 0.3**2), 0.3))


# --- the path handler and the goal checker -----------------------------------


def test_prune_takes_the_later_of_two_equally_near_vertices_and_never_the_last():
    path = straight(3.0, 1.0)
    assert pf.prune(path, 4, 0, 0.5, 0.0, 1.5, 2.0)[0] == 1  # 0.5 m from vertices 0 and 1
    assert pf.prune(path, 4, 0, 0.49, 0.0, 1.5, 2.0)[0] == 0
    assert pf.prune(path, 4, 2, 3.2, 0.0, 1.5, 2.0)[0] == 2  # vertex 3 is the last


def test_prune_never_goes_back_and_searches_only_its_window():
    # out along y = 0 for 3 m, back along y = 0.2
    out = [(0.1 * k, 0.0) for k in range(31)]
    back = [(3.0 - 0.1 * k, 0.2) for k in range(31)]
    path = pf.path_array(out + back)
    n = path.shape[0]
    assert pf.prune(path, n, 5, 0.0, 0.0, 1.5, 2.0)[0] == 5  # behind the prune index
    # (0.1, 0.15) is nearer the way back, 4 m along the path: outside the 1.5 m window
    assert pf.prune(path, n, 0, 0.1, 0.15, 1.5, 2.0)[0] == 1
    assert pf.prune(path, n, 0, 0.1, 0.15, -1.0, 2.0)[0] == n - 2  # a negative window: all of it
    # the window ends before the first vertex more than 1.5 m along
    assert pf.prune(path, n, 0, 1.6, 0.0, 1.45, 2.0)[0] == 14
    assert pf.prune(path, n, 0, 1.6, 0.0, 1.55, 2.0)[0] == 15


def test_the_local_plan_is_at_most_prune_distance_long():
    rng = np.random.default_rng(3)
    pts = np.cumsum(rng.uniform(0.02, 0.3, (80, 2)), axis=0)
    path = pf.path_array(pts)
    n = path.shape[0]
    for begin in range(0, n - 1, 7):
        for d in (0.0, 0.5, 2.0, 100.0):
            k, e = pf.prune(path, n, begin, path[begin, 0], path[begin, 1], 1.5, d)
            assert k == begin and k < e <= n
            assert pf.plan_length(path, k, e) <= d or e == k + 1
            assert e == n or pf.plan_length(path, k, e + 1) > d


# --- Nav2: nav2_controller's plugins/test/goal_checker.cpp and path_handler.cpp (SimpleGoalChecker,
# FeasiblePathHandler; the velocities they pass are not read by SimpleGoalChecker)

TOL = 0.25
EPS = float(np.finfo(float).eps)


@pytest.mark.parametrize(
    "pose,goal,expected",
    [
        ((0, 0, 0), (0, 0, 0), True),  # two_checks
        ((0, 0, 0), (1, 0, 0), False),
        ((0, 0, 0), (0, 1, 0), False),
        ((0, 0, 0), (0, 0, 1), False),
        ((0, 0, 3.14), (0, 0, -3.14), True),
        ((TOL, 0, 0), (0, 0, 0), True),  # is_reached: the tolerance away
        ((TOL + EPS, 0, 0), (0, 0, 0), False),
        ((TOL / math.sqrt(2), TOL / math.sqrt(2), 0), (0, 0, 0), True),
        ((TOL / math.sqrt(2) + EPS, TOL / math.sqrt(2) + EPS, 0), (0, 0, 0), False),
        ((0, 0, TOL), (0, 0, 0), True),
        ((0, 0, TOL + 1e-15), (0, 0, 0), False),
        ((0, 0, TOL + math.pi), (0, 0, 0), False),
    ],
)
def test_simple_goal_checker(pose, goal, expected):
    """A plan of the goal alone (0 m long)."""
    _, reached = pf.goal_reached(*map(float, pose), *map(float, goal), 0.0, P(), 0, fresh_state(), 0)
    assert bool(reached) is expected


def test_simple_goal_checker_on_a_looping_plan():
    """The robot 0.01 m from the goal, but the local plan loops out 8 m first."""
    plan = np.array([[9.55, 7.77, 0.0], [13.7, 7.84, 0.0], [9.54, 7.77, 0.0]])
    length = pf.plan_length(plan, 0, 3)
    assert not pf.goal_reached(9.55, 7.77, 0.25, 9.54, 7.77, 0.0, length, P(), 0, fresh_state(), 0)[1]


def test_feasible_path_handler_bounds():
    """TestBounds (an unbounded search finds vertex 25 of a path along x) and
    SearchDistanceSmallerThanPoseSpacing (a 0.5 m search on 1 m spacing keeps the
    first vertex, and the local plan runs to the end)."""
    path = straight(99.0, 1.0)
    assert pf.prune(path, 100, 0, 25.0, 0.0, 99999.9, 2.0)[0] == 25
    path = straight(2.0, 1.0)
    assert pf.prune(path, 3, 0, 0.9, 0.0, 0.5, 2.0) == (0, 3)


def test_the_goal_checker_looks_only_once_the_local_plan_is_short():
    params = P()
    S = fresh_state()
    assert not pf.goal_xy_reached(1.0, 0.0, 1.0, 0.0, 1.01, params, 0, S, 0)  # at the goal, 1.01 m of plan
    assert S[0, pf.PATH_STATE.check_xy] == 1.0
    assert pf.goal_xy_reached(1.0, 0.0, 1.0, 0.0, 1.0, params, 0, S, 0)
    assert S[0, pf.PATH_STATE.check_xy] == 0.0
    assert not pf.goal_xy_reached(5.0, 0.0, 1.0, 0.0, 1.01, params, 0, S, 0)  # latched, but the gate holds


def test_the_goal_needs_the_yaw_too():
    path = pf.path_array([[0.0, 0.0], [0.5, 0.0]])
    for th, reached in [(0.2, True), (0.3, False), (-0.2, True), (2 * math.pi + 0.1, True)]:
        S = fresh_state()
        k, e, _, xy, ok = pf.path_update(path, 2, 0.45, 0.05, th, P(), 0, S, 0)
        assert (k, e, xy, bool(ok)) == (0, 2, True, reached)
        assert S[0, pf.PATH_STATE.goal] == float(reached)


def test_after_the_goal_the_command_is_zero_and_nothing_changes():
    path = pf.path_array([[0.0, 0.0], [0.5, 0.0]])
    S = fresh_state()
    out = np.zeros(3)
    rpp.rpp_cycle(path, 2, 0.5, 0.0, 0.0, 0.3, 0.1, P(), 0, S, 0, out)
    assert out.tolist() == [rpp.GOAL, 0.0, 0.0] and S[0, rpp.RPP_STATE.goal] == 1.0
    before = S.copy()
    rpp.rpp_cycle(path, 2, 3.0, 3.0, 1.0, 0.3, 0.1, P(), 0, S, 0, out)
    assert out.tolist() == [rpp.GOAL, 0.0, 0.0] and np.array_equal(S, before)


def test_rotation_in_place_toward_the_path_and_at_the_goal():
    path = pf.path_array(straight(3.0, 0.05)[:, :2])
    out = np.zeros(3)
    S = fresh_state()  # facing +y, the path along +x: turn right, 3.2 rad/s^2 x 0.05 s from rest
    rpp.rpp_cycle(path, path.shape[0], 0.0, 0.0, math.pi / 2, 0.0, 0.0, P(), 0, S, 0, out)
    assert out.tolist() == [rpp.ROTATE_TO_PATH, 0.0, 0.0 - 3.2 * 0.05]
    S = fresh_state()  # at the end (pruned to near it), 0.4 rad off the goal's yaw: rotate to it
    S[0, rpp.RPP_STATE.begin] = 55.0
    rpp.rpp_cycle(path, path.shape[0], 2.95, 0.0, 0.4, 0.0, -1.0, P(), 0, S, 0, out)
    assert out.tolist() == [rpp.ROTATE_TO_GOAL, 0.0, -1.0 - 3.2 * 0.05]
    S = fresh_state()  # without rotate-to-heading it drives on
    rpp.rpp_cycle(
        path, path.shape[0], 0.0, 0.0, math.pi / 2, 0.0, 0.0, P(use_rotate_to_heading=False), 0, S, 0, out
    )
    assert out[0] == rpp.TRACK and out[1] > 0.0 and out[2] < 0.0


def test_the_odometry_thresholds():
    assert pf.thresholded(1e-4, 1e-4) == 0.0 and pf.thresholded(-1e-4, 1e-4) == 0.0
    assert pf.thresholded(1.1e-4, 1e-4) == 1.1e-4 and pf.thresholded(-0.3, 1e-4) == -0.3
    # measured omega of 5e-5 rad/s reads 0: the rotation starts from rest
    path = pf.path_array(straight(3.0, 0.05)[:, :2])
    out = np.zeros(3)
    rpp.rpp_cycle(path, path.shape[0], 0.0, 0.0, math.pi / 2, 0.0, 5e-5, P(), 0, fresh_state(), 0, out)
    assert out[2] == 0.0 - 3.2 * 0.05


def test_reversing_follows_a_path_behind():
    path = pf.path_array([[-0.05 * k, 0.0] for k in range(60)])
    out = np.zeros(3)
    rpp.rpp_cycle(
        path, path.shape[0], 0.0, 0.0, 0.0, 0.0, 0.0, P(allow_reversing=True), 0, fresh_state(), 0, out
    )
    assert out.tolist() == [rpp.TRACK, -0.5, -0.0]
    rpp.rpp_cycle(path, path.shape[0], 0.0, 0.0, 0.0, 0.0, 0.0, P(), 0, fresh_state(), 0, out)
    assert out[0] == rpp.ROTATE_TO_PATH  # forward only: turn around first


def test_curvature_regulation_and_the_carrot_curvature():
    assert rpp.curvature(0.0, 0.0) == 0.0 and rpp.curvature(0.03, 0.0) == 0.0  # within 0.001 m^2
    assert rpp.curvature(0.3, 0.4) == 2 * 0.4 / 0.25
    assert rpp.curvature_constraint(0.5, 0.0, 0.9) == 0.5  # straight: infinite radius
    assert rpp.curvature_constraint(0.5, 1 / 0.45, 0.9) == pytest.approx(0.25)
    assert rpp.curvature_constraint(0.5, -1 / 0.45, 0.9) == pytest.approx(0.25)


# --- closed loop against a restatement of Nav2 ---------------------------------


def drive_wmrtrack(points, rk4=False, **params):
    path = pf.path_array(points)
    row, S, out = P(**params), fresh_state(), np.zeros(3)

    def step(x, y, th, v, w):
        rpp.rpp_cycle(path, path.shape[0], x, y, th, v, w, row, 0, S, 0, out)
        return None if out[0] == rpp.GOAL else (int(out[0]), out[1], out[2])

    return drive(step, path, rk4=rk4)


@pytest.mark.parametrize(
    "name,rule,dynamic_window,scaled",
    [
        ("sine", "arc", False, False),
        ("sine", "euclidean", False, False),
        ("staircase", "arc", False, False),
        ("staircase", "euclidean", False, False),
        ("sine", "arc", True, True),
        ("staircase", "euclidean", True, False),
    ],
)
def test_closed_loop_matches_the_restatement(name, rule, dynamic_window, scaled):
    points = sine_points() if name == "sine" else staircase_points()
    t_mine, poses_mine, _ = drive_wmrtrack(
        points,
        lookahead_rule=rule,
        use_dynamic_window=dynamic_window,
        use_velocity_scaled_lookahead_dist=scaled,
    )
    t_ref, poses_ref, _ = drive_restatement(
        points, rule=rule, dynamic_window=dynamic_window, scaled_lookahead=scaled
    )
    mine, ref = rms(cross_track(poses_mine, points)), rms(cross_track(poses_ref, points))
    assert abs(mine - ref) <= 0.02 * ref + 2e-4
    assert abs(t_mine - t_ref) <= 0.1
    assert 30.0 < t_mine < 45.0 and mine < 0.05  # it followed the path to its end


def test_the_figures_quoted_for_nav2s_algorithm():
    """With the unicycle integrated by RK4 over each held period, the published
    figures of the restatement: 2.0 mm and 35.6 s on the sine path; 18.7 mm
    (max 88 mm) and 9 rotation cycles at the goal on the staircase."""
    points = sine_points()
    t_goal, poses, modes = drive_wmrtrack(points, rk4=True)
    assert round(rms(cross_track(poses, points)) * 1e3, 1) == 2.0 and round(t_goal, 2) == 35.6
    assert rpp.ROTATE_TO_GOAL not in modes and rpp.ROTATE_TO_PATH not in modes
    points = staircase_points()
    _, poses, modes = drive_wmrtrack(points, rk4=True)
    ct = cross_track(poses, points)
    assert round(rms(ct) * 1e3, 1) == 18.7 and round(ct.max() * 1e3) == 88
    assert modes.count(rpp.ROTATE_TO_GOAL) == 9


# --- C translation --------------------------------------------------------------


def test_one_cycle_translates_to_c_without_libm():
    """The translator takes the cycle whole (no compiler needed); the
    transcendental functions are the portable math's, not libm's."""
    tr = Translator()
    fn = tr.function(rpp.rpp_cycle, CYCLE_TYPES)
    code = tr.source()
    assert fn.cname in code and "atan2" in code
    assert not re.search(r"(?<![\w])(atan2|sin|cos|hypot)\(", code)


def random_case(rng):
    n = int(rng.integers(2, 40))
    steps = rng.uniform(0.02, 0.3, n - 1)
    heading = np.cumsum(rng.normal(0.0, 0.6, n - 1))
    pts = np.zeros((n, 2))
    pts[1:] = np.cumsum(np.c_[steps * np.cos(heading), steps * np.sin(heading)], axis=0)
    path = np.full((n + 3, 3), 1e9)  # rows past n are never read
    path[:n] = pf.path_array(pts)
    kw = {
        "lookahead_rule": float(rng.integers(2)),
        "use_velocity_scaled_lookahead_dist": bool(rng.integers(2)),
        "use_fixed_curvature_lookahead": bool(rng.integers(2)),
        "interpolate_curvature_after_goal": bool(rng.integers(2)),
        "use_rotate_to_heading": bool(rng.random() < 0.8),
        "use_regulated_linear_velocity_scaling": bool(rng.random() < 0.8),
        "allow_reversing": bool(rng.integers(2)),
        "use_dynamic_window": bool(rng.integers(2)),
        "stateful": bool(rng.random() < 0.8),
        "period": float(rng.choice([0.05, 0.1])),
        "max_robot_pose_search_dist": float(rng.choice([1.5, 0.3, -1.0])),
    }
    for key in (
        "lookahead_dist",
        "max_linear_vel",
        "xy_goal_tolerance",
        "path_length_tolerance",
        "prune_distance",
    ):
        kw[key] = rpp.DEFAULTS[key] * float(rng.uniform(0.5, 2.0))
    S = fresh_state()
    S[0, rpp.RPP_STATE.begin] = float(rng.integers(0, n - 1))
    S[0, rpp.RPP_STATE.check_xy] = float(rng.integers(2))
    S[0, rpp.RPP_STATE.goal] = float(rng.random() < 0.05)
    S[0, rpp.RPP_STATE.last_v], S[0, rpp.RPP_STATE.last_w] = rng.normal(0.0, 0.4, 2)
    near = path[int(rng.integers(n))]
    x, y = near[:2] + rng.normal(0.0, 0.3, 2)
    th = near[2] + rng.normal(0.0, 1.5) + 2 * math.pi * float(rng.integers(-1, 2))
    v, w = (rng.choice([rng.normal(0.0, 0.5), 5e-5, -1e-4, 0.0]) for _ in range(2))
    return path, n, float(x), float(y), float(th), float(v), float(w), P(**kw), S


def same_bits(a, b):
    return (
        a.shape == b.shape
        and np.array_equal(np.isnan(a), np.isnan(b))
        and np.array_equal(a[~np.isnan(a)].view(np.int64), b[~np.isnan(b)].view(np.int64))
    )


@pytest.mark.skipif(native.find_compiler() is None, reason="no C compiler on PATH")
def test_c_gives_numbas_bits(monkeypatch):
    monkeypatch.setenv("WMRTRACK_ENGINE", "c")
    c_cycle = native.native_function(rpp.rpp_cycle, CYCLE_TYPES)
    assert isinstance(c_cycle, native.CFunction)
    rng = np.random.default_rng(11)
    modes = set()
    for _ in range(400):
        path, n, x, y, th, v, w, row, S = random_case(rng)
        S_c, out_c, out_nb = S.copy(), np.zeros(3), np.zeros(3)
        for _ in range(3):  # three cycles, the state carried
            rpp.rpp_cycle(path, n, x, y, th, v, w, row, 0, S, 0, out_nb)
            c_cycle(path, n, x, y, th, v, w, row, 0, S_c, 0, out_c)
            assert same_bits(out_c, out_nb) and same_bits(S_c, S)
            modes.add(int(out_nb[0]))
            x, y, th = (
                x + 0.05 * out_nb[1] * math.cos(th),
                y + 0.05 * out_nb[1] * math.sin(th),
                th + 0.05 * out_nb[2],
            )
            v, w = out_nb[1], out_nb[2]
    assert modes == {rpp.TRACK, rpp.ROTATE_TO_PATH, rpp.ROTATE_TO_GOAL, rpp.GOAL}
    # and a whole run on the sine path
    path = pf.path_array(sine_points())

    def run(engine):
        row, S, out = P(lookahead_rule="euclidean", use_dynamic_window=True), fresh_state(), np.zeros(3)

        def step(x, y, th, v, w):
            engine(path, path.shape[0], x, y, th, v, w, row, 0, S, 0, out)
            return None if out[0] == rpp.GOAL else (int(out[0]), out[1], out[2])

        return drive(step, path)

    (t_c, poses_c, _), (t_nb, poses_nb, _) = run(c_cycle), run(rpp.rpp_cycle)
    assert t_c == t_nb and same_bits(poses_c, poses_nb)
