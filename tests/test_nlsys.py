"""wmrtrack.to_nlsys: the closed loop, the controller, the plant and the
reference as python-control systems, on the engine's compiled components."""

import numpy as np
import pytest

import wmrtrack as w
from wmrtrack.interop.control import initial_state
from wmrtrack.scenario.scenario import load_scenario

control = pytest.importorskip("control")

TIGHT = {"solve_ivp_method": "DOP853", "solve_ivp_kwargs": {"rtol": 1e-10, "atol": 1e-12}}


def _paper(t_final, path="scenarios/paper_nominal.toml"):
    sc = load_scenario(path)
    return sc.replace(simulation=sc.simulation.model_copy(update={"t_final": t_final}))


@pytest.mark.parametrize("path", ["scenarios/paper_nominal.toml", "scenarios/paper_ctc.toml"])
def test_closed_loop_response_equals_simulate(path):
    sc = _paper(6.0, path)
    r = w.simulate(sc)
    k = slice(None, None, 20)
    resp = control.input_output_response(w.to_nlsys(sc), r.t[k], 0, initial_state(sc), **TIGHT)
    y = resp.outputs
    assert np.abs(y[0] - r["x"][k]).max() <= 1e-6
    assert np.abs(y[1] - r["y"][k]).max() <= 1e-6
    assert np.abs(y[2] - r["theta"][k]).max() <= 1e-6
    assert np.ptp(y[1]) > 1.0  # the robot moves
    assert list(resp.output_labels) == ["x", "y", "theta", "v", "omega", "z1", "z2", "tau_l", "tau_r"]


def test_controller_outputs_are_the_engines_torques():
    """At the engine's recorded states (continuous mode: the controller at each state),
    the controller system's outputs are the recorded torques and its state rates
    the velocity errors that ISMC integrates (Eq 11)."""
    sc = _paper(3.0)
    r = w.simulate(sc)
    ctl = w.to_nlsys(sc, "controller")
    assert ctl.ninputs == 12 and ctl.noutputs == 2 and ctl.nstates == 2
    assert list(ctl.input_labels[:5]) == ["x", "y", "theta", "v", "omega"]
    for k in range(0, len(r.t), 97):
        u = [r[c][k] for c in ("x", "y", "theta", "v", "omega", "x_d", "y_d", "theta_d", "v_d",
                               "omega_d")]
        t = r.t[k]
        ref = sc.reference.build().evaluate([t])[0]
        u += [ref[5], ref[6]]
        z = [r["z1"][k], r["z2"][k]]
        assert ctl.output(t, z, u) == pytest.approx([r["tau_l"][k], r["tau_r"][k]], abs=1e-12)
        assert ctl.dynamics(t, z, u) == pytest.approx([r["v_e"][k], r["omega_e"][k]], abs=1e-12)


def test_plant_is_eq3():
    sc = _paper(1.0, "scenarios/paper_ctc.toml")  # plant M, I 1.1 times the nominal robot's
    plant = w.to_nlsys(sc, "plant")
    robot = sc.plant.resolve(sc.robot)
    x = np.array([1.0, 2.0, 0.3, 0.7, -0.2])
    tl, tr = 2.0, 5.0
    dx = plant.dynamics(0.0, x, [tl, tr])
    r, L = robot.wheel_radius, robot.half_axle
    expected = [0.7 * np.cos(0.3), 0.7 * np.sin(0.3), -0.2,
                (tl + tr) / r / robot.mass, L * (tr - tl) / r / robot.inertia]
    assert dx == pytest.approx(expected, rel=1e-14)
    assert robot.mass == pytest.approx(9.9)


def test_interconnected_parts_equal_the_closed_loop():
    sc = _paper(2.0)
    parts = [w.to_nlsys(sc, p) for p in ("reference", "controller", "plant")]
    outs = ["x", "y", "theta", "v", "omega", "tau_l", "tau_r"]
    loop = control.interconnect(parts, inplist=[], outlist=outs)
    T = np.linspace(0.0, 2.0, 201)
    x0 = np.concatenate([initial_state(sc, "controller"), initial_state(sc, "plant")])
    a = control.input_output_response(loop, T, 0, x0, **TIGHT)
    b = control.input_output_response(w.to_nlsys(sc), T, 0, initial_state(sc), **TIGHT)
    assert np.abs(a.outputs[:5] - b.outputs[:5]).max() <= 1e-6
    assert np.abs(a.outputs[5:] - b.outputs[7:]).max() <= 1e-3


def test_linearised_at_a_point():
    sc = _paper(1.0)
    ctl = w.to_nlsys(sc, "controller")
    ref = sc.reference.build().evaluate([0.0])[0]
    u = [3.0, 2.0, 0.0, 0.0, -1.0, *ref]
    lin = control.linearize(ctl, [0.0, 0.0], u)
    # z' = (v - v_c, omega - omega_c): dz1'/dv = 1, dz2'/domega = 1
    assert lin.B[0, 3] == pytest.approx(1.0, abs=1e-6)
    assert lin.B[1, 4] == pytest.approx(1.0, abs=1e-6)


def test_unknown_part_is_refused():
    with pytest.raises(ValueError, match="part = 'loop'"):
        w.to_nlsys(_paper(1.0), "loop")


def test_a_mujoco_plant_exports_its_controller_only():
    pytest.importorskip("mujoco")
    sc = load_scenario("scenarios/mujoco_paper.toml")
    with pytest.raises(ValueError, match='part = .closed-loop.: a .plant. type = "mujoco"'):
        w.to_nlsys(sc)
    ctl = w.to_nlsys(sc, "controller")
    u = [3.0, 2.0, 0.0, 0.0, -1.0, *sc.reference.build().evaluate([0.0])[0]]
    tl, tr = ctl.output(0.0, [0.0, 0.0], u)
    assert (tl, tr) == w.Controller.from_scenario(sc).step(0.0, 3.0, 2.0, 0.0, 0.0, -1.0)
