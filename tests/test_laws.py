"""Steering and velocity laws: derivatives, hand values, convergence, chattering."""

import dataclasses
import math

import numpy as np
import pytest

from wmrtrack.engine.batch import Batch, concat
from wmrtrack.engine.channels import CHANNELS
from wmrtrack.engine.run import run_batch
from wmrtrack.model.robot import Robot
from wmrtrack.studies.paper import cases
from wmrtrack.reference.specs import CircleSpec, Figure8Spec, GraphSpec, LineSpec, ParametricSpec, WaypointsSpec
from wmrtrack.studies.single import simulate
from wmrtrack.scenario.tables import Initial, Simulation
from wmrtrack.scenario.scenario import Scenario
from wmrtrack.laws.steering import LQR, STEERING_LAWS, Ailon, FierroLewis, Kanayama
from wmrtrack.laws.velocity import CTC, ISMC, PI, VELOCITY_LAWS, SuperTwisting

REFS = {
    "graph": GraphSpec(),
    "line": LineSpec(start=(0.0, 1.0), heading=0.3),
    "circle": CircleSpec(),
    "figure8": Figure8Spec(),
    "parametric": ParametricSpec(x="t", y="0.5*sin(0.5*t)"),
    "waypoints": WaypointsSpec(),
}
_BUILT = {}


def built(name):
    if name not in _BUILT:
        _BUILT[name] = REFS[name].build()
    return _BUILT[name]


def ref_row(name, t=0.0):
    return built(name).evaluate(np.array([t]))[0]


def test_registered():
    assert {"ailon", "kanayama", "fierro_lewis", "lqr"} <= set(STEERING_LAWS)
    assert {"ismc", "super_twisting", "ctc", "pi"} <= set(VELOCITY_LAWS)


# --- steering laws ----------------------------------------------------------

def test_kanayama_on_the_reference_commands_the_reference():
    row = ref_row("figure8", 3.0)
    code, vc, wc, _, _ = Kanayama().commands(row, row[0], row[1], row[2], row[3], row[4])
    assert code == 0 and vc == pytest.approx(row[3]) and wc == pytest.approx(row[4])


def test_kanayama_hand_values():
    # reference at the origin heading +x at 1 m/s, turning at 0.2 rad/s; the
    # robot 0.1 m to the right (y = -0.1) and 0.3 m behind, heading 0.2 rad
    row = np.array([0.0, 0.0, 0.0, 1.0, 0.2, 0.0, 0.0])
    law = Kanayama(k_x=2.0, k_y=4.0, k_theta=3.0)
    x, y, th = -0.3, -0.1, 0.2
    c, s = math.cos(th), math.sin(th)
    xe = c * 0.3 + s * 0.1
    ye = -s * 0.3 + c * 0.1
    code, vc, wc, _, _ = law.commands(row, x, y, th, 0.5, 0.0)
    assert vc == pytest.approx(math.cos(-0.2) + 2.0 * xe, rel=1e-12)
    assert wc == pytest.approx(0.2 + 1.0 * (4.0 * ye + 3.0 * math.sin(-0.2)), rel=1e-12)


def test_fierro_lewis_is_kanayama_with_renamed_gains():
    row = ref_row("graph", 2.0)
    pose = (row[0] + 0.2, row[1] - 0.3, row[2] + 0.4, 0.7, -0.2)
    k = Kanayama(k_x=1.5, k_y=3.0, k_theta=2.5).commands(row, *pose)
    f = FierroLewis(k1=1.5, k2=3.0, k3=2.5).commands(row, *pose)
    assert f == k
    assert FierroLewis(k1=1.5, k2=3.5, k3=2.5).commands(row, *pose)[2] != k[2]


def _trace(steering, reference, velocity, dt, t_final=10.0):
    r0 = ref_row(reference)
    initial = Initial(x=r0[0] + 0.4, y=r0[1] - 0.3, theta=r0[2] + 0.4, v=0.2, omega=-0.5)
    sc = Scenario(reference=REFS[reference], steering=steering, velocity=velocity,
                  initial=initial, simulation=Simulation(t_final=t_final, dt=dt))
    r = simulate(sc, reference=built(reference))
    assert r.ok, r.message
    return r


@pytest.mark.parametrize("steering, reference", [(Kanayama(), "figure8"), (Kanayama(), "graph"),
                                                 (Ailon(), "graph"), (LQR(), "figure8"), (LQR(), "waypoints")])
def test_command_derivatives_match_finite_differences_along_a_run(steering, reference):
    """v_c', omega_c' against central differences of v_c, omega_c on a
    closed-loop trace (CTC keeps v, omega smooth).  The central difference
    errs by h^2/6 |f'''|; |f'''| is bounded by the trace's own third
    differences, and the tolerance is twice that bound (a wrong term in a
    derivative is off by 1e-2 or more, far above it)."""
    dt = 1e-3
    r = _trace(steering, reference, CTC(), dt)
    for name in ("v_c", "omega_c"):
        f = r[name]
        fd = (f[2:] - f[:-2]) / (2 * dt)
        exact = r[name + "_dot"][1:-1]
        bound = dt ** 2 / 6 * np.max(np.abs(np.diff(f, 3))) / dt ** 3
        assert np.max(np.abs(fd - exact)) < 2 * bound + 1e-10, name
        assert bound < 1e-4  # the check is tight, not vacuous


# --- velocity laws ----------------------------------------------------------

REF9 = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.3, 1.0, 0.0])
ROBOT = Robot()


def test_super_twisting_hand_values():
    law = SuperTwisting(c1=0.5, c2=1.0, lambda1=2.0, lambda2=3.0, w1=0.7, w2=0.9)
    P = law.params_row(ROBOT)[None, :]
    vc, wc, vcd, wcd, v, w, z1, z2 = 1.0, 0.2, 0.1, -0.05, 1.04, 0.11, 0.02, -0.01
    u1, u2, s1, s2, dz1, dz2 = SuperTwisting.kernel(REF9, vc, wc, vcd, wcd, v, w, z1, z2, P, 0)
    assert (s1, s2) == pytest.approx((0.04, -0.09))
    assert u1 == pytest.approx((0.1 - 0.5 * 0.04 - 2.0 * math.sqrt(0.04) + 0.02) / ROBOT.alpha)
    assert u2 == pytest.approx((-0.05 + 1.0 * 0.09 + 3.0 * math.sqrt(0.09) - 0.01) / ROBOT.beta)
    assert (dz1, dz2) == (-0.7, 0.9)


def test_pi_hand_values_and_feedforward_switch():
    vc, wc, vcd, wcd, v, w, z1, z2 = 1.0, 0.2, 0.1, -0.05, 1.04, 0.11, 0.02, -0.01
    for ff in (False, True):
        law = PI(kp_v=3.0, ki_v=2.0, kp_omega=5.0, ki_omega=4.0, feedforward=ff)
        P = law.params_row(ROBOT)[None, :]
        u1, u2, s1, s2, dz1, dz2 = PI.kernel(REF9, vc, wc, vcd, wcd, v, w, z1, z2, P, 0)
        k = 1.0 if ff else 0.0
        assert u1 == pytest.approx((k * 0.1 - 3.0 * 0.04 - 2.0 * 0.02) / ROBOT.alpha)
        assert u2 == pytest.approx((k * -0.05 + 5.0 * 0.09 + 4.0 * 0.01) / ROBOT.beta)
        assert (dz1, dz2) == pytest.approx((0.04, -0.09))


def test_super_twisting_rejects_the_matched_uncertainty():
    """On the paper's M, I +10 % case the boundary layer (Eq 18) leaves a
    velocity error of about 1e-4 to 1e-3; super-twisting, continuous too,
    drives it to the integration noise."""
    unc = cases()["uncertain"]
    ismc = simulate(unc)
    sta = simulate(unc.replace(velocity=SuperTwisting()))
    assert ismc.ok and sta.ok
    assert max(abs(ismc.final["v_e"]), abs(ismc.final["omega_e"])) > 1e-4
    assert max(abs(sta.final["v_e"]), abs(sta.final["omega_e"])) < 1e-5


def test_pi_feedforward_removes_the_lag():
    nominal = cases()["nominal"]
    plain = simulate(nominal.replace(velocity=PI()))
    ff = simulate(nominal.replace(velocity=PI(feedforward=True)))
    assert abs(plain.final["omega_e"]) > 1e-4  # a PI lags a moving command
    assert max(abs(ff.final["v_e"]), abs(ff.final["omega_e"])) < 1e-8


# --- every law brings the robot onto every reference -------------------------

VELOCITIES = [ISMC(), SuperTwisting(), CTC(), PI()]
CONVERGENCE = (
    # ailon is singular at cos(theta) = 0, which a circle or figure-eight passes
    [(Ailon(), ref, vel) for ref in ("graph", "line", "parametric", "waypoints") for vel in VELOCITIES]
    + [(Kanayama(), ref, vel) for ref in REFS for vel in VELOCITIES]
    + [(FierroLewis(), ref, vel) for ref in ("graph", "circle") for vel in VELOCITIES]
)
T_FINAL = 20.0
BOUND = 0.01
"""Final position error bound [m] at T_FINAL, from any start in the region
below with the reference velocities (the worst seen at the region's corners
is about 5e-3 m at 15 s, with ailon)."""


STARTS = np.array([(dx, dy, dth) for dx in (-0.5, 0.5) for dy in (-0.5, 0.5) for dth in (-0.5, 0.5)]
                  + list(np.random.default_rng(11).uniform(-0.5, 0.5, size=(8, 3))))
"""Starting errors (dx [m], dy [m], dth [rad]): the region's eight corners,
where the errors are largest, and eight seeded points inside it."""


def _convergence_batches():
    """One batch per reference, every law pair of CONVERGENCE from every start,
    joined so that all references run one kernel (laws dispatched robot by robot)."""
    parts = {}
    for steering, reference, velocity in CONVERGENCE:
        r0 = ref_row(reference)
        for dx, dy, dth in STARTS:
            initial = Initial(x=r0[0] + dx, y=r0[1] + dy, theta=r0[2] + dth, v=r0[3], omega=r0[4])
            sc = Scenario(reference=REFS[reference], steering=steering, velocity=velocity,
                          initial=initial, simulation=Simulation(t_final=T_FINAL, dt=0.002, t_settle=10.0))
            parts.setdefault(reference, []).append(((steering.type, velocity.type, dx, dy, dth), sc))
    batches = {ref: Batch.from_scenarios([sc for _, sc in runs], reference=built(ref))
               for ref, runs in parts.items()}
    first = next(iter(batches.values()))
    joined = concat(dataclasses.replace(b, ref=first.ref) for b in batches.values())
    return parts, batches, joined


def test_converges_from_starting_errors():
    """Every law pair on every reference it can follow, from each start of
    STARTS with v = v_d(0), omega = omega_d(0): all robots of one batch per
    reference, through one kernel; each ends within BOUND of the reference."""
    parts, batches, joined = _convergence_batches()
    kernel = joined.kernel()
    e1, e2 = CHANNELS.index("e1"), CHANNELS.index("e2")
    first = 0
    for reference, runs in parts.items():
        part = dataclasses.replace(joined[first:first + len(runs)], ref=batches[reference].ref)
        first += len(runs)
        out = run_batch(part, kernel=kernel, traced=())
        for (label, _), status, message, final in zip(runs, out.status, out.messages, out.final):
            assert status == 0, (reference, label, message)
            assert math.hypot(final[e1], final[e2]) < BOUND, (reference, label)


def test_a_convergence_robot_equals_its_single_run():
    """The joined batch runs each robot as a single run would, bit for bit."""
    parts, batches, joined = _convergence_batches()
    first = 0
    for reference, runs in parts.items():
        if reference in ("graph", "circle"):
            k = len(runs) - 1  # the last robot (fierro_lewis, pi, a seeded start)
            part = dataclasses.replace(joined[first + k:first + k + 1], ref=batches[reference].ref)
            one = simulate(runs[k][1], reference=built(reference))
            out = run_batch(part, kernel=joined.kernel(), traced=())
            assert out.final[0, CHANNELS.index("e1")] == one.final["e1"]
            assert out.final[0, CHANNELS.index("omega_e")] == one.final["omega_e"]
        first += len(runs)


# --- chattering -------------------------------------------------------------

def test_chattering_ranks_sign_above_sat_above_super_twisting():
    """The paper's uncertain case (M, I +10 %, k = 1.949, 2.848, eps = 0.1, 0.5).

    sign chatters (the index is two orders of magnitude up); the boundary
    layer and super-twisting are both continuous, and differ mostly in the
    reaching phase, where sat enters and leaves saturation.  (The nominal
    case cannot rank sign: there the RK4 stages alternate the sign so that
    the step average is the equivalent control and s stays frozen near zero,
    with the same torque at every step time.)
    """
    unc = cases()["uncertain"]
    chat = {
        "sign": simulate(unc.replace(velocity=unc.velocity.model_copy(update={"switching": "sign"}))),
        "sat": simulate(unc),
        "super_twisting": simulate(unc.replace(velocity=SuperTwisting())),
    }
    assert all(r.ok for r in chat.values())
    c = {k: r.metrics["chattering"] for k, r in chat.items()}
    assert c["sign"] > 10 * c["sat"]
    assert c["sat"] > c["super_twisting"]


@pytest.mark.parametrize("law", [Kanayama(k_x=1.5), FierroLewis(k3=2.0), LQR(q_x=3.0, r_omega=0.5),
                                 SuperTwisting(w2=0.7), PI(feedforward=True, ki_v=3.0)])
def test_laws_round_trip_through_toml(law):
    import tomllib

    from wmrtrack.scenario.scenario import parse_scenario

    table = "steering" if law.type in STEERING_LAWS else "velocity"
    sc = Scenario().replace(**{table: law})
    assert getattr(parse_scenario(tomllib.loads(sc.to_toml())), table) == law
