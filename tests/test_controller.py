"""wmrtrack.Controller: the engine's control update, one call per control instant.

The torques equal simulate's in sampled-data mode ([simulation] control_period),
bit for bit, when the Controller is fed the engine's recorded states at the
control instants: its reference at t and the engine's grid come from one
compiled function on the portable math."""

import math

import numpy as np
import pytest

import wmrtrack as w
from wmrtrack.reference.curves import from_derivatives
from wmrtrack.reference.specs import REFERENCES
from wmrtrack.runtime.reference import _python_at, compiled_reference
from wmrtrack.scenario.scenario import load_scenario, parse_scenario

SCENARIOS = {"ismc": "scenarios/paper_nominal.toml", "ctc": "scenarios/paper_ctc.toml"}


def _sampled(path, m, **tables):
    sc = load_scenario(path)
    sim = sc.simulation.model_copy(update={"control_period": m * sc.simulation.dt, "t_final": 20.0})
    return sc.replace(simulation=sim, **tables)


def _replay(ctl, result, m):
    """Feed ``ctl`` the recorded states at every m-th step; (torque, z) errors per instant."""
    d = result.data
    errs, zerrs = [], []
    for k in range(0, len(d["t"]), m):
        tl, tr = ctl.step(d["t"][k], d["x"][k], d["y"][k], d["theta"][k], d["v"][k], d["omega"][k])
        errs.append(max(abs(tl - d["tau_l"][k]), abs(tr - d["tau_r"][k])))
        z1, z2 = ctl.z
        zerrs.append(max(abs(z1 - d["z1"][k]), abs(z2 - d["z2"][k])))
    return np.array(errs), np.array(zerrs)


@pytest.mark.parametrize("law", sorted(SCENARIOS))
@pytest.mark.parametrize("m", [1, 5])
def test_torques_equal_the_engine_in_sampled_data_mode(law, m):
    sc = _sampled(SCENARIOS[law], m)
    result = w.simulate(sc)
    assert result.ok
    err, zerr = _replay(w.Controller.from_scenario(sc), result, m)
    assert err.max() == 0.0
    assert zerr.max() == 0.0
    # the torques move: equality is not that of two constants
    assert np.ptp(result["tau_l"]) > 1.0


@pytest.mark.parametrize("name, kw", [
    ("graph", {}), ("figure8", {}), ("waypoints", {"closed": True, "points": [(0, 0), (4, 1), (3, 4), (0, 3)]}),
])
def test_the_controllers_reference_is_the_engines_grid_bit_for_bit(name, kw):
    from wmrtrack.engine.run import stage_table
    from wmrtrack.reference.table import reference_table

    ref = REFERENCES[name](**kw).build()
    grid = stage_table(reference_table(ref, 2000, 0.01))
    fn, args, _ = compiled_reference(ref)
    out = np.zeros(9)
    for k in range(0, grid.shape[0], 7):
        fn(k * 0.005, *args, out)
        assert out.tobytes() == grid[k].tobytes(), k


@pytest.mark.parametrize("anti_windup", [True, False])
def test_torque_limits_and_anti_windup_as_the_engine(anti_windup):
    sc = _sampled(SCENARIOS["ismc"], 5)
    sc = parse_scenario({**sc.to_dict(), "actuator": {"torque_limit": 6.0, "anti_windup": anti_windup}})
    result = w.simulate(sc)
    err, zerr = _replay(w.Controller.from_scenario(sc), result, 5)
    assert np.abs(result["tau_l"]).max() == pytest.approx(6.0)  # the limit is reached
    assert err.max() == 0.0 and zerr.max() == 0.0


def test_an_unset_control_period_means_every_dt():
    sc = load_scenario(SCENARIOS["ismc"])
    ctl = w.Controller.from_scenario(sc)
    assert ctl.period == sc.simulation.dt == ctl.dt


def test_reset_starts_over_and_the_integrals_follow_the_held_rates():
    sc = _sampled(SCENARIOS["ismc"], 5)
    ctl = w.Controller.from_scenario(sc)
    first = [ctl.step(0.005 * k, 3.0 + 0.01 * k, 2.0, 0.05, 0.3, -0.5) for k in range(20)]
    assert ctl.z != (0.0, 0.0)
    ctl.reset()
    assert ctl.z == (0.0, 0.0)
    assert [ctl.step(0.005 * k, 3.0 + 0.01 * k, 2.0, 0.05, 0.3, -0.5) for k in range(20)] == first
    # off the dt grid the integrals advance linearly with the rates held since the last update
    ctl.reset()
    ctl.step(0.0, 3.0, 2.0, 0.0, 0.0, -1.0)
    rates = ctl.outputs["v_c"], ctl.outputs["omega_c"]
    ctl.step(0.0123456, 3.0, 2.0, 0.0, 0.0, -1.0)
    assert ctl.z[0] == pytest.approx((0.0 - rates[0]) * 0.0123456, rel=1e-12)
    assert ctl.z[1] == pytest.approx((-1.0 - rates[1]) * 0.0123456, rel=1e-12)


def test_singular_steering_is_reported():
    ctl = w.Controller.from_scenario(load_scenario(SCENARIOS["ismc"]))
    ctl.step(0.0, 3.0, 2.0, math.pi / 2, 0.0, 0.0)
    assert ctl.singular
    ctl.step(0.001, 3.0, 2.0, 0.0, 0.0, 0.0)
    assert not ctl.singular


@pytest.mark.parametrize("name, kw", [
    ("graph", {}), ("circle", {"direction": "cw"}), ("figure8", {}), ("line", {"heading": 0.3}),
    ("parametric", {"x": "2*t + sin(t)", "y": "cos(0.3*t)"}),
    ("waypoints", {}), ("waypoints", {"closed": True, "points": [(0, 0), (4, 1), (3, 4), (0, 3)]}),
])
def test_the_compiled_reference_equals_evaluate_at_any_time(name, kw):
    ref = REFERENCES[name](**kw).build()
    fn, args, compiled = compiled_reference(ref)
    assert compiled
    ts = np.linspace(-2.0, 37.0, 389) + 1e-3 * np.sqrt(2.0)  # off any grid, before and after the path
    expected = ref.evaluate(ts)
    out = np.zeros(9)
    for t, row in zip(ts, expected):
        fn(t, *args, out)
        assert out[[0, 1, 3, 4, 5, 6]] == pytest.approx(row[[0, 1, 3, 4, 5, 6]], rel=1e-11, abs=1e-11)
        assert math.remainder(out[2] - row[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        assert (out[7], out[8]) == pytest.approx((math.cos(row[2]), math.sin(row[2])), abs=1e-12)


def test_eq5_compiled_equals_from_derivatives():
    from numba import njit

    from wmrtrack.runtime.reference import eq5

    call = njit(lambda d, out: eq5(d[0], d[1], d[2], d[3], d[4], d[5], out))
    rng = np.random.default_rng(3)
    out = np.zeros(9)
    for d in rng.normal(size=(50, 6)):
        call(d, out)
        vd, wd, vdd, wdd = from_derivatives(*d)
        assert out[3:7] == pytest.approx([vd, wd, vdd, wdd], rel=1e-13)
        assert out[2] == pytest.approx(math.atan2(d[3], d[0]))


def test_a_reference_object_without_compiled_form_is_evaluated_from_python():
    class Shifted:
        def __init__(self, inner):
            self.inner = inner

        def evaluate(self, t):
            return self.inner.evaluate(t) + np.array([1.0, 0, 0, 0, 0, 0, 0])

    inner = REFERENCES["graph"]().build()
    fn, args, compiled = compiled_reference(Shifted(inner))
    out = np.zeros(9)
    fn(2.5, *args, out)
    assert not compiled and out[0] == pytest.approx(inner.evaluate([2.5])[0, 0] + 1.0)
