"""[steering] type = "lqr": the CARE gains, their schedule over (v_d, omega_d),
the goal on the paper's start, both engines' bits and bad weights."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from cli_utils import invoke
from scipy.linalg import solve_continuous_are

import wmrtrack as w
from wmrtrack.compile import native
from wmrtrack.engine.native import CKernel
from wmrtrack.engine.batch import Batch, concat
from wmrtrack.engine.run import run_batch
from wmrtrack.errors import ScenarioError
from wmrtrack.laws import steering as S
from wmrtrack.laws.steering import LQR, Kanayama
from wmrtrack.reference.specs import CircleSpec, Figure8Spec, LineSpec
from wmrtrack.reference.table import spec_table
from wmrtrack.scenario.scenario import parse_scenario
from wmrtrack.studies.paper import cases
from wmrtrack.studies.single import simulate

WEIGHTS = {"q_x": 3.0, "q_y": 7.0, "q_theta": 0.5, "r_v": 2.0, "r_omega": 0.3}
"""Weights unlike each other, so that a Q or R entry in the wrong place shows."""


def hand_AB(v_d, omega_d):
    """The error dynamics of (x_e, y_e, theta_e) with (u1, u2) = (v_d cos(theta_e) - v,
    omega_d - omega), linearised at zero error, written out here."""
    A = np.array(
        [
            [0.0, omega_d, 0.0],
            [-omega_d, 0.0, v_d],
            [0.0, 0.0, 0.0],
        ]
    )
    B = np.array(
        [
            [1.0, 0.0],
            [0.0, 0.0],
            [0.0, 1.0],
        ]
    )
    return A, B


def QR(law):
    return np.diag([law.q_x, law.q_y, law.q_theta]), np.diag([law.r_v, law.r_omega])


def relative_residual(A, B, Q, R, P):
    """|A'P + PA - P B R^-1 B' P + Q| over the sum of its terms' norms (Frobenius)."""
    quad = P @ B @ np.linalg.solve(R, B.T) @ P
    res = A.T @ P + P @ A - quad + Q
    return np.linalg.norm(res) / (2 * np.linalg.norm(A.T @ P) + np.linalg.norm(quad) + np.linalg.norm(Q))


def law_gain(row, v_d, omega_d):
    """The 2 x 3 gain the kernel uses at (v_d, omega_d), and its derivatives in
    v_d and omega_d (the kernel's own interpolation, from Python)."""
    g = [S._lqr_gain.py_func(row[None, :], 0, k, v_d, omega_d) for k in range(6)]
    return tuple(np.array([x[j] for x in g]).reshape(2, 3) for j in range(3))


def nodes(row):
    """(v_d, omega_d) of each node of a schedule row."""
    n_v, n_w, v0, dv, w0, dw = row[:6]
    return [(v0 + a * dv, w0 + b * dw) for a in range(int(n_v)) for b in range(int(n_w))]


# --- the gains ---------------------------------------------------------------------


def test_the_gains_at_every_node_solve_the_riccati_equation_of_the_hand_written_A_and_B():
    law = LQR(**WEIGHTS)
    Q, R = QR(law)
    row = law.schedule_row((0.4, 1.6), (-1.0, 1.2))
    assert row[:2].tolist() == list(S.LQR_SPLIT)
    pts = nodes(row)
    assert len(pts) == 20
    assert len({round(v, 9) for v, _ in pts}) == 4 and len({round(o, 9) for _, o in pts}) == 5
    for v_d, omega_d in pts:
        A, B = hand_AB(v_d, omega_d)
        _, P = law.care(v_d, omega_d)
        assert np.allclose(P, P.T, rtol=0, atol=0) and np.all(np.linalg.eigvalsh(P) > 0)
        assert relative_residual(A, B, Q, R, P) <= 1e-9, (v_d, omega_d)
        used, _, _ = law_gain(row, v_d, omega_d)
        assert np.allclose(used, np.linalg.solve(R, B.T @ P), rtol=1e-12, atol=1e-14)
        assert np.linalg.eigvals(A - B @ used).real.max() < 0  # the stabilising solution


def test_the_commands_are_the_reference_plus_the_gain_times_the_errors():
    """At a node, with the errors computed here from the pose: v_c = v_d cos(theta_e)
    + K_1 (x_e, y_e, sin theta_e), omega_c = omega_d + K_2 (...), K = R^-1 B' P."""
    law = LQR(**WEIGHTS)
    Q, R = QR(law)
    v_d, omega_d = 0.9, -0.35
    A, B = hand_AB(v_d, omega_d)
    P = solve_continuous_are(A, B, Q, R)
    assert relative_residual(A, B, Q, R, P) <= 1e-9
    K = np.linalg.solve(R, B.T @ P)
    ref = np.array([1.0, -0.5, 0.4, v_d, omega_d, 0.0, 0.0])
    x, y, th = 0.7, -0.2, 0.9
    c, s = math.cos(th), math.sin(th)
    dx, dy = ref[0] - x, ref[1] - y
    err = np.array([c * dx + s * dy, -s * dx + c * dy, math.sin(ref[2] - th)])
    code, vc, wc, _, _ = law.commands(ref, x, y, th, 0.5, 0.1)
    assert code == 0
    assert vc == pytest.approx(v_d * math.cos(ref[2] - th) + K[0] @ err, rel=1e-9)
    assert wc == pytest.approx(omega_d + K[1] @ err, rel=1e-9)
    # on the reference the commands are the reference's
    code, vc, wc, _, _ = law.commands(ref, ref[0], ref[1], ref[2], v_d, omega_d)
    assert (vc, wc) == pytest.approx((v_d, omega_d), rel=1e-12)


def test_a_speed_below_the_floor_is_solved_at_the_floor():
    """At v_d = omega_d = 0, y_e is not controllable (rank [B, AB, A^2 B] = 2): the
    schedule solves the CARE at |v_d| = LQR_V_FLOOR there, and the loop is stable."""
    A0, B = hand_AB(0.0, 0.0)
    assert np.linalg.matrix_rank(np.hstack([B, A0 @ B, A0 @ A0 @ B])) == 2
    law = LQR(**WEIGHTS)
    Q, R = QR(law)
    row = law.schedule_row((1e-6, 1e-6), (0.0, 0.0))
    used, _, _ = law_gain(row, 1e-6, 0.0)
    A, B = hand_AB(S.LQR_V_FLOOR, 0.0)
    P = solve_continuous_are(A, B, Q, R)
    assert relative_residual(A, B, Q, R, P) <= 1e-9
    assert np.allclose(used, np.linalg.solve(R, B.T @ P), rtol=1e-9)
    assert np.linalg.eigvals(A - B @ used).real.max() < 0


@pytest.mark.parametrize(
    "spec",
    [CircleSpec(radius=2.5, speed=0.8), CircleSpec(direction="cw"), LineSpec(speed=1.3)],
    ids=["circle", "circle_cw", "line"],
)
def test_on_constant_curvature_the_gain_is_one_constant_the_care_gain(spec):
    law = LQR(**WEIGHTS)
    sc = parse_scenario(
        {
            "reference": spec.model_dump(),
            "steering": {"type": "lqr", **WEIGHTS},
            "simulation": {"t_final": 5.0},
        }
    )
    row = sc.steering.scenario_row(sc)
    assert row[:2].tolist() == [1.0, 1.0]  # one node
    table = spec_table(sc.reference, sc.simulation.n_steps, sc.simulation.dt)
    v_d, omega_d = float(np.median(table[:, 3])), float(np.median(table[:, 4]))
    A, B = hand_AB(v_d, omega_d)
    Q, R = QR(law)
    K = np.linalg.solve(R, B.T @ solve_continuous_are(A, B, Q, R))
    for k in (0, len(table) // 3, len(table) - 1):  # the same gain all along, no dK/dt
        used, dv, dw = law_gain(row, table[k, 3], table[k, 4])
        assert np.allclose(used, K, rtol=1e-9, atol=1e-12)
        assert not dv.any() and not dw.any()


def test_a_varying_reference_is_interpolated_between_exact_nodes():
    """figure-8: the grid spans the v_d and omega_d of the run's stage grid; between
    nodes the bicubic schedule stays within 3 % of the CARE gain at that point, and
    its derivative in v_d, omega_d is the derivative of the interpolated gain."""
    law = LQR()
    sc = parse_scenario({"reference": {"type": "figure8"}, "steering": {"type": "lqr"}})
    table = spec_table(sc.reference, sc.simulation.n_steps, sc.simulation.dt)
    t0 = time.perf_counter()
    S._care.cache_clear()
    row = sc.steering.scenario_row(sc)
    print(
        f"\nsetup of the figure-8 schedule: {1e3 * (time.perf_counter() - t0):.1f} ms; "
        f"{int(row[0])} x {int(row[1])} nodes, {S.LQR_K0 + 6 * int(row[0] * row[1])} of "
        f"{len(row)} columns used"
    )
    n_v, n_w, v0, dv, w0, dw = row[:6]
    assert (n_v, n_w) == S.LQR_SPLIT
    assert v0 == table[:, 3].min() and v0 + (n_v - 1) * dv == pytest.approx(table[:, 3].max(), rel=1e-12)
    assert w0 == table[:, 4].min() and w0 + (n_w - 1) * dw == pytest.approx(table[:, 4].max(), rel=1e-12)
    worst, h = 0.0, 1e-6
    for k in range(0, len(table), 211):
        v_d, omega_d = table[k, 3], table[k, 4]
        used, d_v, d_w = law_gain(row, v_d, omega_d)
        exact, _ = law.care(v_d, omega_d)
        worst = max(worst, np.abs(used - exact).max() / np.abs(exact).max())
        v_hi, w_hi = v0 + (n_v - 1) * dv, w0 + (n_w - 1) * dw
        if min(v_d - v0, v_hi - v_d, omega_d - w0, w_hi - omega_d) < 2 * h:
            continue  # a difference across the grid's edge
        fd_v = (law_gain(row, v_d + h, omega_d)[0] - law_gain(row, v_d - h, omega_d)[0]) / (2 * h)
        fd_w = (law_gain(row, v_d, omega_d + h)[0] - law_gain(row, v_d, omega_d - h)[0]) / (2 * h)
        assert np.allclose(d_v, fd_v, atol=1e-6) and np.allclose(d_w, fd_w, atol=1e-6)
    print(f"largest schedule error along the figure-8: {100 * worst:.2f} % of max |K|")
    assert 0 < worst < 0.03
    # beyond the grid the gain is held: the edge's value, no derivative
    top = law_gain(row, v0 + (n_v - 1) * dv, w0)
    beyond = law_gain(row, v0 + n_v * dv, w0 - dw)
    assert np.allclose(beyond[0], top[0], rtol=1e-12) and not beyond[1].any() and not beyond[2].any()


def test_the_gain_rule_sees_the_runs_schedule():
    """ISMC's rule gains (Eq 21-22) come from the initial commands: those of the
    run's own schedule, the engine's first v_c, omega_c."""
    sc = cases()["nominal"].replace(reference=Figure8Spec(), steering=LQR())
    assert sc.velocity.uses_rule
    r = simulate(sc)
    assert r.ok, r.message
    table = spec_table(sc.reference, sc.simulation.n_steps, sc.simulation.dt)
    code, vc, wc, _, _ = sc.steering.commands(table[0], *sc.initial.state(), sc.steering.scenario_row(sc))
    assert code == 0
    assert (r["v_c"][0], r["omega_c"][0]) == pytest.approx((vc, wc), rel=1e-12)


# --- the goal ----------------------------------------------------------------------


def test_goal_from_the_papers_start_on_the_default_circle_with_ismc():
    """q(0) = (3, 2, 0), v = 0, omega = -1 (the paper's start), the default circle,
    ISMC with the paper's settings and rule gains: the position error is <= 1e-4 m
    at 30 s, and RMS |p| after t_settle is at most twice Kanayama's."""
    base = cases()["nominal"].replace(reference=CircleSpec())
    laws = {"lqr": LQR(), "kanayama": Kanayama()}
    runs = {name: simulate(base.replace(steering=law)) for name, law in laws.items()}
    for name, r in runs.items():
        assert r.ok, (name, r.message)
        print(
            f"\n{name}: |p|(30 s) = {math.hypot(r.final['e1'], r.final['e2']):.3g} m, "
            f"rms_pos_after = {r.metrics['rms_pos_after']:.4g} m"
        )
    lqr = runs["lqr"]
    assert lqr["t"][-1] == pytest.approx(30.0)
    assert math.hypot(lqr.final["e1"], lqr.final["e2"]) <= 1e-4
    assert lqr.metrics["rms_pos_after"] <= 2 * runs["kanayama"].metrics["rms_pos_after"]


# --- the engines -------------------------------------------------------------------


def same_bits(a, b):
    """Equal bit for bit where not NaN, NaN where the other is NaN."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype.kind != "f":
        return bool(np.array_equal(a, b))
    nan = np.isnan(a)
    bits_a, bits_b = a[~nan].view(np.int64), b[~nan].view(np.int64)
    return bool(np.array_equal(nan, np.isnan(b)) and np.array_equal(bits_a, bits_b))


REFERENCES = {
    "figure8": {"type": "figure8"},
    "waypoints": {"type": "waypoints", "points": [[0, 0], [2, 1], [4, 0], [6, 2]], "speed": 1.5},
    "parametric": {"type": "parametric", "x": "2*t + sin(t)", "y": "cos(0.3*t)"},
    "circle": {"type": "circle", "radius": 3.0},
}


@pytest.mark.skipif(native.find_compiler() is None, reason="no C compiler on PATH")
@pytest.mark.parametrize("kind", sorted(REFERENCES))
def test_numba_and_c_give_the_same_bits(kind, monkeypatch):
    scs = [
        parse_scenario(
            {
                "reference": REFERENCES[kind],
                "steering": {"type": "lqr", **weights},
                "velocity": {"type": velocity},
                "simulation": {"t_final": 4.0, "record_every": 3},
                "initial": {"x": 0.4, "y": -0.3, "theta": 0.3, "v": 0.2},
            }
        )
        for velocity in ("ismc", "ctc")
        for weights in ({}, WEIGHTS)
    ]
    monkeypatch.setenv("WMRTRACK_ENGINE", "c")
    batches = [Batch.from_scenario(sc) for sc in scs]
    for batch in batches:
        n_nodes = batch.tables["steering"][0][0] * batch.tables["steering"][0][1]
        assert (n_nodes == 1) == (kind == "circle")  # the schedule is interpolated on the others
    # the four robots in one batch: one kernel dispatching both velocity laws, on C and on numba
    batch = concat(batches)
    assert len(batch.components["velocity"]) == 2
    kernel = batch.kernel()
    assert isinstance(kernel, CKernel)
    opts = {"traced": tuple(range(len(scs))), "band_every": 50}
    c, nb = run_batch(batch, kernel=kernel, **opts), run_batch(batch, kernel=kernel.numba_kernel, **opts)
    assert (c.status == 0).all() and all(np.ptp(tr[:, 14]) > 0.1 for tr in c.trace)  # runs, v_c varying
    for name in ("X", "final", "trace", "band", "metrics", "status", "fail_t", "fail_q"):
        assert same_bits(getattr(c, name), getattr(nb, name)), (kind, name)
    alone = run_batch(batches[1], traced=(0,), band_every=50)  # dispatching changes no bit
    assert same_bits(alone.trace[0], c.trace[1]) and same_bits(alone.final, c.final[1:2])


@pytest.mark.skipif(native.find_compiler() is None, reason="no C compiler on PATH")
def test_controller_steps_beyond_the_schedule_give_the_same_bits(monkeypatch):
    """A 2 s figure-8 run spans part of the curve's (v_d, omega_d); ``Controller.step``
    over 20 s reads it beyond, where the gains are held at the edge."""
    sc = parse_scenario(
        {"reference": {"type": "figure8"}, "steering": {"type": "lqr"}, "simulation": {"t_final": 2.0}}
    )
    monkeypatch.setenv("WMRTRACK_ENGINE", "c")
    c = w.Controller.from_scenario(sc)
    monkeypatch.setenv("WMRTRACK_ENGINE", "numba")
    nb = w.Controller.from_scenario(sc)
    assert (c.engine, nb.engine) == ("c", "numba")
    rng = np.random.default_rng(3)
    got, want = [], []
    for k in range(2000):
        state = (rng.normal(), rng.normal(), rng.normal(), rng.normal(), rng.normal())
        got.append(c.step(k * 1e-2, *state))
        want.append(nb.step(k * 1e-2, *state))
    assert len({g[0] for g in got}) > 1000
    assert same_bits(np.array(got), np.array(want))


# --- bad input ---------------------------------------------------------------------


@pytest.mark.parametrize("key", sorted(WEIGHTS))
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_a_weight_that_is_not_positive_is_one_line(key, value):
    with pytest.raises(ScenarioError) as info:
        parse_scenario({"steering": {"type": "lqr", key: value}})
    assert info.value.problems == [f"[steering] {key} = {value}: must be > 0"]


def test_check_names_each_bad_weight_on_its_line(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[reference]\ntype = "circle"\n\n[steering]\ntype = "lqr"\nq_x = 0\nr_omega = -2\n')
    out = invoke("check", path)
    assert out.code == 2 and "Traceback" not in out.err
    assert out.error_lines == [
        f"error: {path}:6: [steering] q_x = 0: must be > 0",
        f"error: {path}:7: [steering] r_omega = -2: must be > 0",
    ]
