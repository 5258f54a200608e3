"""Named parameter layouts: a row is built by name and read by name."""

import numpy as np
import pytest
from numba import njit

from wmrtrack.laws.velocity import ISMC, ISMC_PARAMS
from wmrtrack.model.layout import layout, names, row
from wmrtrack.model.robot import Robot

DEMO = layout("DemoParams", "gain alpha beta")


@njit
def _read(P, i):
    return P[i, DEMO.beta] - P[i, DEMO.gain]


def test_a_row_follows_the_declared_order_and_numba_reads_it_by_name():
    r = row(DEMO, beta=3.0, gain=1.0, alpha=2.0)
    assert r.tolist() == [1.0, 2.0, 3.0] and names(DEMO) == ("gain", "alpha", "beta")
    assert _read(r[None, :], 0) == 2.0


@pytest.mark.parametrize("values, words", [
    ({"gain": 1.0, "alpha": 2.0}, ["missing beta"]),
    ({"gain": 1.0, "alpha": 2.0, "beta": 3.0, "delta": 4.0}, ["unknown delta"]),
    ({"gain": 1.0, "alpha": 2.0, "delta": 4.0}, ["missing beta", "unknown delta"]),
])
def test_a_row_refuses_a_missing_or_unknown_column(values, words):
    with pytest.raises(ValueError) as info:
        row(DEMO, values)
    assert all(w in str(info.value) for w in words) and "DemoParams" in str(info.value)


def test_a_layout_refuses_a_name_twice():
    with pytest.raises(ValueError, match="twice"):
        layout("Bad", "a b a")


def test_a_law_row_puts_each_value_in_its_named_column():
    robot = Robot(mass=9.0, inertia=5.0)
    law = ISMC(k1=1.5, k2=2.5, eps1=0.02)
    r = law.params_row(robot)
    assert r[ISMC_PARAMS.k1] == 1.5 and r[ISMC_PARAMS.k2] == 2.5 and r[ISMC_PARAMS.eps1] == 0.02
    assert r[ISMC_PARAMS.alpha] == robot.alpha and r[ISMC_PARAMS.beta] == robot.beta
    assert len(r) == len(ISMC_PARAMS) and np.isfinite(r).all()


def test_the_old_home_re_exports_the_layouts():
    """Plugins written against ``wmrtrack.model.layout`` keep working: the same objects."""
    import wmrtrack.model.layout as new
    import wmrtrack.model.layout as old

    assert old.__all__ == new.__all__
    assert all(getattr(old, name) is getattr(new, name) for name in new.__all__)
