"""The paper's graph reference (Eq 4-5) with exact derivatives."""

import numpy as np
import pytest

from wmrtrack.reference.expressions import ExpressionError, parse_expression
from wmrtrack.reference.curves import GraphReference
from wmrtrack.reference.specs import GraphSpec


def test_paper_path_initial_row_is_table1():
    row = GraphReference("sin(0.5*x) + 0.5*x + 1").evaluate([0.0])[0]
    x, y, th, vd, wd = row[:5]
    assert (x, y) == (0.0, 1.0)
    assert th == pytest.approx(np.pi / 4)
    assert vd == pytest.approx(np.sqrt(2))
    assert wd == pytest.approx(0.0, abs=1e-15)


def test_paper_path_closed_form():
    t = np.linspace(0, 30, 301)
    ref = GraphReference("sin(0.5*x) + 0.5*x + 1").evaluate(t)
    yd = 0.5 * np.cos(0.5 * t) + 0.5
    ydd = -0.25 * np.sin(0.5 * t)
    assert np.allclose(ref[:, 1], np.sin(0.5 * t) + 0.5 * t + 1)
    assert np.allclose(ref[:, 3], np.sqrt(1 + yd**2))
    assert np.allclose(ref[:, 4], ydd / (1 + yd**2))  # Eq 5 with x' = 1, x'' = 0


def test_derivatives_match_finite_differences():
    ref = GraphReference("sin(0.5*x) + 0.5*x + 1", speed=1.3)
    t = np.linspace(0.5, 20, 40)
    h = 1e-5
    f = lambda tt: ref.evaluate(tt)  # noqa: E731
    lo, mid, hi = f(t - h), f(t), f(t + h)
    d = (hi - lo) / (2 * h)
    # x_d' = v_d cos(theta_d), y_d' = v_d sin(theta_d), theta_d' = omega_d (Eq 4)
    assert np.allclose(d[:, 0], mid[:, 3] * np.cos(mid[:, 2]), atol=1e-8)
    assert np.allclose(d[:, 1], mid[:, 3] * np.sin(mid[:, 2]), atol=1e-8)
    assert np.allclose(d[:, 2], mid[:, 4], atol=1e-8)
    assert np.allclose(d[:, 3], mid[:, 5], atol=1e-7)
    assert np.allclose(d[:, 4], mid[:, 6], atol=1e-7)


def test_theta_is_continuous_through_pi():
    # speed -1: the robot drives towards -x, theta_d near pi with y oscillating
    ref = GraphReference("0.5*sin(x)", speed=-1.0).evaluate(np.linspace(0, 20, 2001))
    assert np.max(np.abs(np.diff(ref[:, 2]))) < 0.1


@pytest.mark.parametrize("text,fragment", [("sin(0.5*", "cannot parse"), ("y + 1", "only x"),
                                           ("foo(x)", "unknown function"), ("", "empty")])
def test_bad_expressions(text, fragment):
    with pytest.raises(ExpressionError, match=fragment):
        parse_expression(text, "x")


def test_zero_speed_refused():
    with pytest.raises(ValueError, match="non-zero"):
        GraphSpec(speed=0.0)


@pytest.mark.parametrize("x", ["(t - 1)**2", "(t - 1.00037)**2"])
def test_reference_whose_speed_reaches_zero_is_refused(x):
    """The path reverses at t = 1: on a grid point (v_d = 0) or between two
    (theta_d jumps by pi)."""
    from wmrtrack.errors import ScenarioError
    from wmrtrack.reference.curves import ParametricReference
    from wmrtrack.reference.table import reference_table

    with pytest.raises(ScenarioError, match=r"speed v_d reaches zero at t = 1\.000"):
        reference_table(ParametricReference(x, "0.5*(t - 1)**2"), 2000, 0.001)


def test_compiled_derivative_code_takes_powers_to_powi_sqrt_and_pow():
    """sympy prints x**(-1.0), x**(3/2), x**1.5: whole exponents become powi,
    1/2 the square root, the rest the portable pow; the compiled table agrees
    with NumPy's evaluate."""
    import numpy as np

    from wmrtrack.reference.compiled import numba_source, powi
    from wmrtrack.reference.curves import ParametricReference

    ref = ParametricReference("t + 1/(1 + t**2)", "(2 + t)**1.5 + sqrt(1 + t**2)")
    source = numba_source(ref.derivative_source)
    assert "powi(" in source and "pmath.pow(" in source and "**" not in source
    t = np.linspace(0.0, 5.0, 41)
    assert np.allclose(ref.table(t)[:, :7], ref.evaluate(t), rtol=1e-12, atol=1e-12)
    x = 1.0 + 2.0 ** -30
    assert powi(x, 5) == x * ((x * x) * (x * x)) and powi(x, -2) == 1.0 / (x * x)
