"""Robot model: parameters, wheel-torque mapping, kinematics (Eq 2), dynamics (Eq 3)."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from wmrtrack.model.robot import Robot
from wmrtrack.model.kinematics import nonholonomic_residual, torque_sum_difference, wheel_torques
from wmrtrack.model.angles import wrap_angle
from wmrtrack.model.layout import row
from wmrtrack.model.plants import EFFECT_PLANT_FIELDS, PLANT, ideal_plant


def _plant_table(robot):
    """A one-robot plant table: the robot's columns, no friction or disturbance."""
    return row(PLANT, {**robot.plant_values(), **{f: 0.0 for f in EFFECT_PLANT_FIELDS}})[None, :]


def test_plant_values_are_the_robot_columns_of_the_plant_table():
    r = Robot(mass=2.0, inertia=3.0, wheel_radius=0.5, half_axle=0.4, friction_force=-1.0,
              friction_torque=0.6)
    P = _plant_table(r)
    assert (P[0, PLANT.mass], P[0, PLANT.inertia], P[0, PLANT.wheel_radius], P[0, PLANT.half_axle],
            P[0, PLANT.friction_force], P[0, PLANT.friction_torque]) == (2.0, 3.0, 0.5, 0.4, -1.0, 0.6)


def test_derived_gains_are_eq13():
    r = Robot(mass=9.0, inertia=5.0, wheel_radius=0.5, half_axle=0.25)
    assert r.alpha == pytest.approx(1 / (9.0 * 0.5))
    assert r.beta == pytest.approx(0.25 / (5.0 * 0.5))


@pytest.mark.parametrize("field,value", [("mass", -1.0), ("mass", 0.0), ("inertia", -5.0),
                                         ("wheel_radius", 0.0), ("half_axle", -0.1),
                                         ("mass", float("nan")), ("inertia", float("inf"))])
def test_invalid_parameters_are_refused_by_name(field, value):
    with pytest.raises(ValidationError) as err:
        Robot(**{field: value})
    assert field in str(err.value)


def test_unknown_parameter_is_refused():
    with pytest.raises(ValidationError, match="mas"):
        Robot(mas=9.0)


def test_robot_is_frozen():
    r = Robot()
    with pytest.raises(ValidationError):
        r.mass = 3.0


def test_wheel_torque_mapping_round_trip_and_convention():
    tl, tr = wheel_torques(3.0, 1.0)  # u1 = tl + tr, u2 = tr - tl
    assert (tl, tr) == (1.0, 2.0)
    assert torque_sum_difference(tl, tr) == (3.0, 1.0)


def test_right_wheel_pushing_harder_turns_counter_clockwise():
    P = _plant_table(Robot())
    u1, u2 = torque_sum_difference(1.0, 2.0)  # tau_R > tau_L
    vdot, wdot = ideal_plant(0.0, 0.0, 0.0, 0.0, u1, u2, P, 0)
    assert wdot > 0 and vdot > 0


def test_dynamics_follow_eq3_with_friction():
    r = Robot(mass=2.0, inertia=3.0, wheel_radius=0.5, half_axle=0.4, friction_force=-1.0,
              friction_torque=0.6)
    P = _plant_table(r)
    vdot, wdot = ideal_plant(0.0, 0.0, 0.0, 0.0, 4.0, 2.0, P, 0)
    # M v' - f_f = u1 / r ; I w' - tau_f = L u2 / r
    assert 2.0 * vdot - (-1.0) == pytest.approx(4.0 / 0.5)
    assert 3.0 * wdot - 0.6 == pytest.approx(0.4 * 2.0 / 0.5)


def test_nonholonomic_residual_zero_for_rolling_motion_only():
    th = np.linspace(-3, 3, 7)
    assert np.allclose(nonholonomic_residual(2 * np.cos(th), 2 * np.sin(th), th), 0)
    assert not np.allclose(nonholonomic_residual(-np.sin(th), np.cos(th), th), 0)  # sideways slip


def test_wrap_angle_range():
    a = np.array([-math.pi, math.pi, 3 * math.pi, -3 * math.pi + 0.1, 0.5])
    w = wrap_angle(a)
    assert np.all(w > -math.pi) and np.all(w <= math.pi)
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))


def _wrap_by_formula(a):
    """wrap's formula without its |a| <= 3 shortcut."""
    w = a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))
    return math.pi if w == -math.pi else w


def test_compiled_wrap_equals_its_formula_bit_for_bit():
    """The compiled wrap returns |a| <= 3 unchanged; the full formula must give
    the same bits there and beyond (signed zero and the +-3 edge included)."""
    from wmrtrack.model.angles import wrap

    rng = np.random.default_rng(3)
    edges = [0.0, -0.0, 3.0, -3.0, math.nextafter(3.0, 4.0), -math.nextafter(3.0, 4.0), math.pi, -math.pi]
    args = np.concatenate([edges, rng.uniform(-3.5, 3.5, 20_000), rng.uniform(-50.0, 50.0, 2_000)])
    for a in args.tolist():
        got, want = wrap(a), _wrap_by_formula(a)
        assert math.copysign(1.0, got) == math.copysign(1.0, want) and got == want, a
