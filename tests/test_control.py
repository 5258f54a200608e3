"""Steering law (Eq 7), the gain rule (Eq 21-22), ISMC (Eq 11-18) and CTC (Eq 23)."""

import math

import numpy as np
import pytest

import wmrtrack as w
from wmrtrack.laws.velocity import switching_gain_rule
from wmrtrack.reference.curves import GraphReference
from wmrtrack.scenario.gains import resolve_velocity


def test_gain_rule_gives_table1_gains_for_the_paper_start():
    sc = w.Scenario()
    ref0 = GraphReference("sin(0.5*x) + 0.5*x + 1").evaluate([0.0])[0]
    law = resolve_velocity(sc, ref0)
    assert law.k1 == pytest.approx(1.789, abs=5e-4)
    assert law.k2 == pytest.approx(2.625, abs=5e-4)


def test_gain_rule_formula_and_disturbance_bound():
    # ds = |e(0)| sin(pi/2 - atan c) (Eq 21); k = |d_max| + ds (Eq 22)
    assert switching_gain_rule(2.0, 0.5) == pytest.approx(2.0 * math.sin(math.pi / 2 - math.atan(0.5)))
    assert switching_gain_rule(-3.712, 1.0, d_max=0.3) == pytest.approx(0.3 + 3.712 / math.sqrt(2))


def test_given_gains_are_kept():
    sc = w.Scenario(velocity=w.ISMC(k1=1.949, k2=2.848))
    assert w.simulate(sc.replace(simulation=w.scenario.Simulation(t_final=0.1))).gains["k1"] == 1.949


def test_steering_commands_are_eq7():
    law = w.Ailon(gamma=1.5, a=2.0, b=6.0)
    row = GraphReference("sin(0.5*x) + 0.5*x + 1").evaluate([1.3])[0]
    x, y, th = 2.0, 1.0, 0.3
    code, vc, wc, _, _ = law.commands(row, x, y, th, 0.5, 0.1)
    e1, e2, e3 = x - row[0], y - row[1], th - row[2]
    assert code == 0
    assert vc == pytest.approx((row[3] * math.cos(row[2]) - 1.5 * e1) / math.cos(th))
    assert wc == pytest.approx(row[4] - 2 * e2 - 6 * e3)


def test_commanded_rates_match_finite_differences_along_a_simulated_run():
    """Along a real closed-loop run (no slip), d/dt of the logged v_c, omega_c equals
    the logged v_c', omega_c' (full Eq 15 feed-forward terms)."""
    r = w.simulate(w.Scenario(simulation=w.scenario.Simulation(t_final=8.0, dt=0.001)))
    dt = 0.001
    for name in ("v_c", "omega_c"):
        fd = (r[name][2:] - r[name][:-2]) / (2 * dt)
        exact = r[name + "_dot"][1:-1]
        scale = np.max(np.abs(exact))
        assert np.max(np.abs(fd - exact)) < 1e-3 * scale, name


def test_sliding_variables_reach_the_boundary_layer():
    r = w.simulate(w.Scenario())
    late = r.t > 5.0
    assert np.all(np.abs(r["s1"][late]) <= 0.01)
    assert np.all(np.abs(r["s2"][late]) <= 0.05)
    # they start outside it
    assert abs(r["s1"][0]) > 0.01 and abs(r["s2"][0]) > 0.05


def test_sliding_lyapunov_function_decreases_outside_the_layer():
    """V = (s1^2 + s2^2)/2 decreases while both s are outside the boundary layer."""
    r = w.simulate(w.Scenario())
    V = 0.5 * (r["s1"] ** 2 + r["s2"] ** 2)
    outside = (np.abs(r["s1"]) > 0.01) & (np.abs(r["s2"]) > 0.05)
    dV = np.diff(V)[outside[:-1]]
    assert outside.sum() > 10 and np.all(dV < 0)


def test_ismc_ablation_matches_table1_nominal_row(paper_runs):
    """Without omega_d' the nominal errors are Table 1's (NOTES); with it they vanish."""
    pub = paper_runs["nominal_as_published"].final
    full = paper_runs["nominal"].final
    assert pub["omega_e"] == pytest.approx(-0.00122, rel=0.05)
    assert pub["e2"] == pytest.approx(-0.000188, rel=0.15)
    assert abs(full["omega_e"]) < 1e-8 and abs(full["e2"]) < 1e-5


def test_ctc_with_feedforward_beats_eq23_as_printed(paper_runs):
    ff, printed = paper_runs["ctc"].final, paper_runs["ctc_as_published"].final
    assert 1e-4 < abs(ff["v_e"]) < 1e-2
    assert printed["v_e"] > 0.1  # the paper's CTC v_e is 0.3175, positive
    assert abs(printed["v_e"]) > 100 * abs(ff["v_e"])
