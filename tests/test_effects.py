"""Real-robot effects: torque limits, anti-windup, friction and disturbance in
Eq 3, seeded sensor noise and random disturbance (wmrtrack.effects, plants)."""

import math

import numpy as np
import pytest
from components import null_steering
from numba import njit

import wmrtrack as w
from wmrtrack.engine.batch import Batch, TimeBase
from wmrtrack.engine.rows import BUILDERS
from wmrtrack.engine.run import run_batch
from wmrtrack.errors import ScenarioError
from wmrtrack.model import actuators, plants, random, sensors
from wmrtrack.model.layout import row
from wmrtrack.model.robot import Robot
from wmrtrack.reference.curves import GraphReference
from wmrtrack.reference.table import stage_grid
from wmrtrack.scenario.scenario import parse_scenario


@njit(cache=True, inline="always")
def const_torque(ref, vc, wc, vcd, wcd, v, w, z1, z2, P, i):
    """u1 = P[i, 0], u2 = P[i, 1], whatever the state (open loop)."""
    return P[i, 0], P[i, 1], 0.0, 0.0, 0.0, 0.0


SHORT = {"simulation": {"t_final": 6.0}}


def _scenario(**tables):
    return parse_scenario({**SHORT, **tables})


# --- torque limits and anti-windup ------------------------------------------------

@pytest.mark.parametrize("anti_windup", [True, False])
def test_torque_limits_are_never_exceeded(anti_windup):
    free = w.simulate(_scenario())
    limit = 5.0
    assert np.abs(free["tau_l"]).max() > 3 * limit  # the limit bites
    r = w.simulate(_scenario(actuator={"torque_limit": limit, "anti_windup": anti_windup}))
    assert r.ok
    for name in ("tau_l", "tau_r"):
        peak = np.abs(r[name]).max()
        # mapping the clipped torques back to (u1, u2) may round by an ulp
        assert peak <= limit * (1 + 1e-12), (name, peak)
        assert peak > 0.999 * limit
    assert r.metrics["peak_torque"] <= limit * (1 + 1e-12)


def test_unsaturated_commands_pass_the_limiter_unchanged():
    AP = np.array([[10.0, 1.0]])
    assert actuators.torque_limiter(3.0, -4.0, 0.25, -0.5, AP, 0) == (3.0, -4.0, 0.25, -0.5)
    # tau_L = 0.5 (u1 - u2) = 12 > 10 saturates: clipped to 10, tau_R = -2 kept, z' stopped
    u1, u2, dz1, dz2 = actuators.torque_limiter(10.0, -14.0, 0.25, -0.5, AP, 0)
    assert (u1, u2, dz1, dz2) == (8.0, -12.0, 0.0, 0.0)
    AP[0, 1] = 0.0
    assert actuators.torque_limiter(10.0, -14.0, 0.25, -0.5, AP, 0) == (8.0, -12.0, 0.25, -0.5)


def test_anti_windup_keeps_the_integral_states_bounded():
    def z_peak(anti_windup):
        r = w.simulate(parse_scenario({"simulation": {"t_final": 10.0},
                                       "actuator": {"torque_limit": 3.0, "anti_windup": anti_windup}}))
        assert r.ok
        return max(np.abs(r["z1"]).max(), np.abs(r["z2"]).max()), r

    with_aw, r = z_peak(True)
    without, _ = z_peak(False)
    assert with_aw < 1.0
    assert without > 20.0
    # the integrals stop exactly while the wheels saturate
    sat = (np.abs(r["tau_l"]) >= 3.0 * (1 - 1e-12)) | (np.abs(r["tau_r"]) >= 3.0 * (1 - 1e-12))
    both = sat[:-1] & sat[1:]
    assert both.sum() > 100
    assert np.array_equal(r["z1"][1:][both], r["z1"][:-1][both])


# --- friction and disturbance enter Eq 3 as f_f and tau_f --------------------------

def _plant_row(sc, robot=Robot()):
    """The plant table row of ``robot`` with the scenario's friction and disturbance."""
    PP = BUILDERS["plant"].build(sc, np.zeros(7))
    for name, value in robot.plant_values().items():
        PP[plants.PLANT[name]] = value
    return PP


def _open_loop(tables, u1, u2, T=4.0, dt=0.001, v0=2.0, w0=1.0, robot=Robot()):
    sc = parse_scenario(tables)
    n = int(round(T / dt))
    ref = GraphReference("0*x").evaluate(stage_grid(n, dt))
    X0 = np.array([[0.0, 0.0, 0.0, v0, w0, 0.0, 0.0]])
    tables = {
        "steering": np.zeros((1, 0)),
        "velocity": np.array([[u1, u2]]),
        "plant": _plant_row(sc, robot)[None, :],
        "actuator": row(actuators.ACTUATOR, torque_limit=np.inf, anti_windup=0.0)[None, :],
        "sensor": row(sensors.SENSOR, noise_position=0.0, noise_heading=0.0, noise_velocity=0.0,
                      noise_omega=0.0, period=dt, seed=0, stream=0)[None, :],
    }
    components = {"steering": (null_steering,), "velocity": (const_torque,),
                  "plant": (plants.effects_plant,), "actuator": (actuators.no_actuator,),
                  "sensor": (sensors.exact_sensor,)}
    out = run_batch(Batch(TimeBase(dt, n), ref, X0, tables, components))
    assert out.status[0] == 0
    return out.X[0]


def test_coulomb_viscous_friction_and_constant_disturbance_follow_eq3():
    """M v' = u1/r + f_f, f_f = f_0 - F_c sign(v) - F_v v + D: a first-order
    linear ODE while v > 0, v(t) = a/b + (v0 - a/b) exp(-b t)."""
    robot = Robot(friction_force=0.4, friction_torque=-0.1, wheel_radius=0.5)
    fr = {"coulomb_force": 1.5, "viscous_force": 2.0, "coulomb_torque": 0.3, "viscous_torque": 0.8}
    dist = {"type": "constant", "force": 0.7, "torque": -0.2}
    u1, u2, T = 3.0, 1.2, 4.0
    X = _open_loop({"friction": fr, "disturbance": dist}, u1, u2, T=T, robot=robot)
    M, I, r, L = robot.mass, robot.inertia, robot.wheel_radius, robot.half_axle

    def closed_form(x0, drive, const, coulomb, viscous, inertia):
        a = (drive + const - coulomb) / inertia
        b = viscous / inertia
        return a / b + (x0 - a / b) * math.exp(-b * T)

    v = closed_form(2.0, u1 / r, 0.4 + 0.7, 1.5, 2.0, M)
    om = closed_form(1.0, L * u2 / r, -0.1 - 0.2, 0.3, 0.8, I)
    assert v > 0 and om > 0  # the sign terms stayed constant
    assert X[3] == pytest.approx(v, abs=1e-10)
    assert X[4] == pytest.approx(om, abs=1e-10)


def test_coulomb_friction_opposes_the_motion():
    X = _open_loop({"friction": {"coulomb_force": 1.0, "coulomb_torque": 1.0}}, 0.0, 0.0,
                   T=1.0, v0=-2.0, w0=1.0)
    assert X[3] == pytest.approx(-2.0 + 1.0 / 9.0, abs=1e-12)   # M = 9
    assert X[4] == pytest.approx(1.0 - 1.0 / 5.0, abs=1e-12)    # I = 5


def test_sine_disturbance_integrates_to_its_closed_form():
    F, Tq, f, ph, T = 2.0, 0.5, 0.3, 0.4, 4.0
    X = _open_loop({"disturbance": {"type": "sine", "force": F, "torque": Tq, "frequency": f,
                                    "phase": ph}}, 0.0, 0.0, T=T)
    W = 2 * math.pi * f
    swing = (math.cos(ph) - math.cos(W * T + ph)) / W
    assert X[3] == pytest.approx(2.0 + F / 9.0 * swing, abs=1e-10)
    assert X[4] == pytest.approx(1.0 + Tq / 5.0 * swing, abs=1e-10)


def test_random_disturbance_is_bounded_continuous_and_enters_as_force():
    F, Tq, f, T = 3.0, 1.0, 2.0, 4.0
    tables = {"disturbance": {"type": "random", "force": F, "torque": Tq, "frequency": f, "seed": 9}}
    sc = parse_scenario(tables)
    PP = _plant_row(sc)[None, :]
    t = np.linspace(0.0, T, 8001)
    d = np.array([plants.disturbance(x, PP, 0) for x in t])
    assert np.abs(d[:, 0]).max() <= F and np.abs(d[:, 1]).max() <= Tq
    assert np.abs(d[:, 0]).max() > 0.5 * F  # it does move
    assert np.abs(np.diff(d[:, 0])).max() < 2 * F * f * (t[1] - t[0]) * 1.01  # continuous
    knots = np.arange(0.0, T + 1e-12, 1.0 / f)
    dk = np.array([plants.disturbance(x, PP, 0) for x in knots])
    impulse = (0.5 * (dk[1:] + dk[:-1]) * np.diff(knots)[:, None]).sum(axis=0)  # exact: piecewise linear
    X = _open_loop(tables, 0.0, 0.0, T=T)
    assert X[3] == pytest.approx(2.0 + impulse[0] / 9.0, abs=1e-7)
    assert X[4] == pytest.approx(1.0 + impulse[1] / 5.0, abs=1e-7)


def test_zero_effects_are_the_ideal_components_bit_for_bit():
    sc = _scenario(friction={}, disturbance={}, actuator={"torque_limit": 1e6}, sensor={})
    batch, plain = Batch.from_scenario(sc), Batch.from_scenario(_scenario())
    assert batch.components["plant"] == (plants.effects_plant,)
    assert batch.components["actuator"] == (actuators.torque_limiter,)
    assert batch.components["sensor"] == (sensors.noisy_sensor,)
    assert batch.kernel() is not plain.kernel()
    ideal = w.simulate(_scenario())
    full = w.simulate(sc)
    for name in ("x", "y", "theta", "v", "omega", "z1", "z2", "tau_l", "tau_r"):
        assert np.array_equal(full[name], ideal[name]), name


# --- seeded randomness --------------------------------------------------------------

def test_splitmix64_is_the_published_generator():
    # splitmix64 from state 0: first output 0xE220A8397B1DCDAF (Vigna's reference code)
    assert int(random.splitmix64(np.uint64(0))) == 0xE220A8397B1DCDAF


def test_gauss_draws_are_standard_normal():
    z = np.array([random.gauss(7.0, 0.0, n, 1) for n in range(20000)])
    assert abs(z.mean()) < 0.03 and abs(z.std() - 1.0) < 0.03
    other = np.array([random.gauss(7.0, 0.0, n, 2) for n in range(20000)])
    assert abs(np.corrcoef(z, other)[0, 1]) < 0.03


def test_sensor_noise_is_held_between_samples():
    NP = np.array([[0.1, 0.02, 0.05, 0.03, 0.01, 5.0, 0.0]])
    a = sensors.noisy_sensor(0.02, 1.0, 2.0, 0.3, 1.0, 0.5, NP, 0)
    b = sensors.noisy_sensor(0.0295, 1.0, 2.0, 0.3, 1.0, 0.5, NP, 0)
    c = sensors.noisy_sensor(0.03, 1.0, 2.0, 0.3, 1.0, 0.5, NP, 0)
    assert a == b
    assert all(x != y for x, y in zip(a, c))
    NP[0, :4] = 0.0
    assert sensors.noisy_sensor(0.02, 1.0, 2.0, 0.3, 1.0, 0.5, NP, 0) == (1.0, 2.0, 0.3, 1.0, 0.5)


NOISY = {"sensor": {"noise_position": 0.02, "noise_heading": 0.01, "noise_velocity": 0.02,
                    "noise_omega": 0.02, "period": 0.01, "seed": 11},
         "disturbance": {"type": "random", "force": 2.0, "torque": 1.0, "frequency": 1.0, "seed": 5}}


def _batch(tables, threads, pieces=None, n=4):
    """n robots of one scenario, robot k drawing from stream k."""
    sc = _scenario(**tables)
    batch = Batch.from_scenarios([sc] * n, streams=range(n))
    assert list(batch.tables["sensor"][:, sensors.SENSOR.stream]) == list(range(n))
    assert list(batch.tables["plant"][:, plants.PLANT.stream]) == list(range(n))
    return run_batch(batch, traced=(0, n - 1), trace_every=1, threads=threads, pieces=pieces, chunk=2)


def test_noise_and_random_disturbance_are_bit_identical_for_a_seed_and_thread_count():
    one = _batch(NOISY, threads=1)
    two = _batch(NOISY, threads=2, pieces=3)
    assert np.array_equal(one.X, two.X) and np.array_equal(one.trace, two.trace)
    assert np.array_equal(one.metrics, two.metrics)
    again = _batch(NOISY, threads=1)
    assert np.array_equal(one.X, again.X)
    # each stream is its own draw
    assert not np.array_equal(one.X[0], one.X[1])


@pytest.mark.parametrize("table", ["sensor", "disturbance"])
def test_another_seed_gives_other_draws(table):
    base = _batch(NOISY, threads=1, n=1)
    other = {**NOISY, table: {**NOISY[table], "seed": NOISY[table]["seed"] + 1}}
    changed = _batch(other, threads=1, n=1)
    assert not np.array_equal(base.X, changed.X)


def test_noise_reaches_the_controller_not_the_truth():
    clean = w.simulate(_scenario())
    noisy = w.simulate(_scenario(sensor={"noise_position": 0.05, "seed": 1}))
    assert noisy.ok
    # the commands react to the noise; the error channels are the true state's
    assert np.abs(noisy["u1"] - clean["u1"]).max() > 1.0
    assert np.allclose(noisy["e1"], noisy["x"] - noisy["x_d"], atol=1e-12)


# --- the tables ---------------------------------------------------------------------

@pytest.mark.parametrize("tables, expected", [
    ({"actuator": {"torque_limit": -1.0}}, "[actuator] torque_limit = -1.0: must be > 0"),
    ({"actuator": {}}, "[actuator] torque_limit: is required"),
    ({"friction": {"viscous_force": -0.5}}, "[friction] viscous_force = -0.5: must be >= 0"),
    ({"friction": {"colomb_force": 1.0}}, "did you mean 'coulomb_force'?"),
    ({"disturbance": {"type": "sine", "force": 1.0}}, 'type = "sine" needs frequency'),
    ({"disturbance": {"type": "gust"}}, "[disturbance] type"),
    ({"disturbance": {"force": 1.0, "seed": 3}}, 'seed not used by type = "constant"'),
    ({"sensor": {"noise_heading": -0.1}}, "[sensor] noise_heading = -0.1: must be >= 0"),
    ({"sensor": {"seed": 2**40}}, "[sensor] seed"),
])
def test_bad_effect_tables_give_one_line_naming_the_key(tables, expected):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(tables)
    assert len(err.value.problems) == 1
    assert expected in err.value.problems[0]


def test_sensor_period_must_be_a_whole_multiple_of_dt():
    sc = _scenario(sensor={"noise_position": 0.01, "period": 0.0015})
    with pytest.raises(ScenarioError, match=r"\[sensor\] period = 0.0015 is not a whole multiple"):
        Batch.from_scenario(sc)


def test_effects_round_trip_through_the_scenario_toml():
    import tomllib

    sc = _scenario(**NOISY, actuator={"torque_limit": 4.0}, friction={"coulomb_force": 0.2})
    again = parse_scenario(tomllib.loads(sc.to_toml()))
    assert set(sc.effects) == {"sensor", "disturbance", "actuator", "friction"}
    assert again.effects == sc.effects
    assert again.extras == sc.extras
