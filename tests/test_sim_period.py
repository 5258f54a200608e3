"""The simulated ROS 2 robot (:class:`wmrtrack.plants.model_stepper.SimPlant`) against
the per-dt Python path it replaces, bit for bit.

:class:`PerDtPlant` is that path written out here: one Python iteration per
``dt``, the RK4 step of the held controls on the runtime module's
``plant_rates`` (the plant at t_k + a_s dt, Eq 2 and Eq 3 with the effects),
the velocity mode's wheel loop by :class:`~wmrtrack.plants.wheels.WheelLoop`,
the wheel angles by the trapezoidal rule and each row by the runtime module's
``record`` with the reference at t_k.  Both plants are driven by the same
loop (the sim node's: measure, ``Controller.step``, ``~/tracking``, advance)
and must give the same rows, state, wheel angles and outcome, NaN where NaN.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from wmrtrack.engine.channels import DIVERGED, LIMIT, NCH, STATE
from wmrtrack.plants.tracking import TRACKING_FIELDS
from wmrtrack.plants.wheels import WheelLoop
from wmrtrack.runtime.compiled import OUT_FIELDS, Z_FIELDS
from wmrtrack.scenario.scenario import parse_scenario


class PerDtPlant:
    """The plant stepped one ``dt`` at a time from Python (the reference)."""

    def __init__(self, scenario, wheel_bandwidth=50.0):
        from wmrtrack.engine.batch import Batch
        from wmrtrack.engine.codegen import kernel_for
        from wmrtrack.engine.rows import KINDS
        from wmrtrack.runtime.compiled import module_for
        from wmrtrack.runtime.reference import REF_WIDTH, compiled_reference

        batch = Batch.from_scenario(scenario)
        comps = [batch.components[k][0] for k in KINDS]
        kernel = kernel_for(*comps, engine="numba")
        self._kernel = sys.modules[getattr(kernel, "py_func", kernel).__module__]
        self._module = module_for(*comps)
        tables = batch.engine_tables()
        self._tables = {k: np.ascontiguousarray(tables[k][:1], dtype=np.float64) for k in KINDS}
        self.scenario = batch.scenarios[0]
        sim = self.scenario.simulation
        self.dt, self.n = sim.dt, sim.n_steps
        self.per_control = round((sim.control_period or sim.dt) / sim.dt)
        self._ref_fn, self._ref_args, _ = compiled_reference(self.scenario.reference.build())
        self._ref = np.zeros(REF_WIDTH)
        self._rows = np.zeros((self.n + 1, NCH))
        self._Z = np.zeros(len(Z_FIELDS))
        self._out = np.zeros(len(OUT_FIELDS))
        robot = self.scenario.robot
        self.wheels = WheelLoop(
            robot.mass, robot.inertia, robot.wheel_radius, robot.half_axle, wheel_bandwidth
        )
        self.X = np.array(self.scenario.initial.state()[:5], dtype=np.float64)
        self.k = 0
        self._phi = [0.0, 0.0]
        self.status, self.fail_t, self.message = 0, math.nan, "completed"
        self.controller_outputs = False
        self.tau = (0.0, 0.0)
        self._dX = np.zeros(5)
        self._S = np.zeros(5)
        self._record_row(0)

    @property
    def t(self):
        return self.k * self.dt

    @property
    def done(self):
        return self.k >= self.n or self.status != 0

    def set_tracking(self, data):
        g = {name: i for i, name in enumerate(TRACKING_FIELDS)}
        o = self._out
        for name in OUT_FIELDS:
            if name in g:
                o[OUT_FIELDS.index(name)] = data[g[name]]
        o[OUT_FIELDS.index("code")] = 0.0
        Z = self._Z
        Z[0], Z[1], Z[2] = data[g["z1"]], data[g["z2"]], data[g["t"]]
        Z[3], Z[4], Z[5], Z[6] = data[g["z1_dot"]], data[g["z2_dot"]], 1.0, self.dt
        self.controller_outputs = True

    def _record_row(self, k, applied=True):
        t = k * self.dt
        self._ref_fn(t, *self._ref_args, self._ref)
        if not self.controller_outputs:
            self._out[:] = math.nan
            self._Z[:] = math.nan
            applied = True
        o = self._out
        if applied:
            o[0], o[1] = self.tau
            o[2], o[3] = self.tau[0] + self.tau[1], self.tau[1] - self.tau[0]
        x, y, th, v, w = self.X
        self._module.record(self._rows, k, self._ref, t, x, y, th, v, w, self._Z, o)

    def finish(self, effort=True):
        self._record_row(self.k, applied=not effort)

    def measure(self):
        t = self.t
        X = self.X
        return (t, *self._kernel.sensor(t, X[0], X[1], X[2], X[3], X[4], self._tables["sensor"], 0))

    def _speeds(self):
        r, L = self.wheels.wheel_radius, self.wheels.half_axle
        v, w = self.X[3], self.X[4]
        return (v - L * w) / r, (v + L * w) / r

    def _rk4(self, tl, tr):
        """The kernel's RK4 step k with the torques held: -1 or the failed state index."""
        dt, S, dX = self.dt, self._S, self._dX
        h6 = dt / 6.0
        t0 = self.k * dt
        s = [float(q) for q in self.X]
        acc = [0.0] * 5
        kk = [0.0] * 5
        new = s
        for st in range(4):
            a = (0.0, 0.5, 0.5, 1.0)[st] * dt
            for q in range(5):
                S[q] = s[q] if st == 0 else s[q] + a * kk[q]
            self._module.plant_rates(t0 + a, S, tl, tr, self._tables["plant"], dX)
            kk = [float(q) for q in dX]
            if st == 0:
                acc = list(kk)
            elif st < 3:
                acc = [acc[q] + 2.0 * kk[q] for q in range(5)]
            else:
                new = [s[q] + h6 * (acc[q] + kk[q]) for q in range(5)]
        for q in range(5):
            if not abs(new[q]) <= LIMIT:
                return q
        self.X[:] = new
        return -1

    def _one(self, tl, tr):
        before = self._speeds()
        q = self._rk4(tl, tr)
        if q >= 0:
            self.status, self.fail_t = DIVERGED, (self.k + 1) * self.dt
            self.message = (
                f"state {STATE[q]} became non-finite or exceeded {LIMIT:g} at t = {self.fail_t:.4f} s"
            )
            return False
        after = self._speeds()
        self._phi[0] += 0.5 * self.dt * (before[0] + after[0])
        self._phi[1] += 0.5 * self.dt * (before[1] + after[1])
        self.k += 1
        return True

    def advance(self, tau_l, tau_r):
        self.tau = (float(tau_l), float(tau_r))
        self.advance_held(min(self.per_control, self.n - self.k))

    def advance_velocity(self, v_c, omega_c, steps=None):
        n = min(self.per_control, self.n - self.k) if steps is None else min(steps, self.n - self.k)
        for _ in range(n):
            self.tau = self.wheels.torques(v_c, omega_c, self.X[3], self.X[4], self.dt)
            self._record_row(self.k)
            if not self._one(*self.tau):
                return
        self._record_row(self.k)

    def advance_held(self, steps=1):
        for _ in range(min(steps, self.n - self.k)):
            self._record_row(self.k)
            if not self._one(*self.tau):
                return
        self._record_row(self.k)


def _tracking(ctl, t, v, w):
    """A ``~/tracking`` message's data, as the controller node makes it."""
    o = ctl.outputs
    z1, z2 = ctl.z
    values = {
        **o,
        "t": t,
        "status": 0.0,
        "z1": z1,
        "z2": z2,
        "z1_dot": float(ctl._Z[3]),
        "z2_dot": float(ctl._Z[4]),
        "v_e": v - o["v_c"],
        "omega_e": w - o["omega_c"],
        "path_sec": 0.0,  # the scenario's reference, no path followed
        "path_nanosec": 0.0,
        "t_goal": math.nan,  # off a path
    }
    return [float(values[name]) for name in TRACKING_FIELDS]


def _drive(plant, mode, held=None, tracking=True, command=None, bandwidth=None):
    """The sim node's loop on ``plant``: measure, the controller, ~/tracking, then
    one period (lockstep), or ``held`` = a cycle of step counts per command (real time).
    ``command(t, ctl_command)`` may replace the controller's command."""
    from wmrtrack.runtime.controller import Controller

    if bandwidth is not None:  # as the sim node sets its parameter
        plant.wheels.bandwidth = bandwidth
        plant.wheels.__post_init__()
    ctl = Controller.from_scenario(plant.scenario)
    periods = 0
    while True:
        t, x, y, th, v, w = plant.measure()
        tl, tr = ctl.step(t, x, y, th, v, w)
        cmd = (tl, tr) if mode == "effort" else (ctl.outputs["v_c"], ctl.outputs["omega_c"])
        if command is not None:
            cmd = command(t, cmd)
        if tracking:
            plant.set_tracking(_tracking(ctl, t, v, w))
        if plant.done:
            plant.finish(mode == "effort")
            break
        if held is None:
            if mode == "effort":
                plant.advance(*cmd)
            else:
                plant.advance_velocity(*cmd)
        else:
            steps = held[periods % len(held)]
            if mode == "effort":
                plant.tau = cmd
                plant.advance_held(steps)
            else:
                plant.advance_velocity(*cmd, steps=steps)
        periods += 1
        if plant.status:
            break
    return periods


NOISY = {
    "sensor": {
        "noise_position": 0.02,
        "noise_heading": 0.01,
        "noise_velocity": 0.02,
        "noise_omega": 0.02,
        "period": 0.01,
        "seed": 11,
    },
    "disturbance": {"type": "random", "force": 2.0, "torque": 1.0, "frequency": 1.0, "seed": 5},
    "friction": {"coulomb_force": 0.3, "viscous_force": 0.5, "coulomb_torque": 0.1, "viscous_torque": 0.2},
}


WAYPOINTS = {"reference": {"type": "waypoints", "points": [[3.0, 2.0], [6.0, 3.0], [9.0, 1.5]]}}


def _growing(t, cmd):
    """Torques that grow without bound: the state diverges within the run."""
    g = math.exp(40.0 * t)
    return cmd[0] * g, -cmd[1] * g


def _nan_after(t, cmd):
    """A NaN torque from t = 0.5 s on: the state is non-finite at the next step."""
    return (cmd[0], math.nan) if t > 0.5 else cmd


def _runaway(t, cmd):
    """A forward speed command growing without bound (velocity mode)."""
    return cmd[0] * math.exp(30.0 * t), cmd[1]


CASES = {
    # name: (scenario tables, control_period in dt, drive keywords)
    "effort": ({}, 10, {"mode": "effort"}),
    "effort_every_dt": ({}, 1, {"mode": "effort"}),
    "velocity": ({}, 10, {"mode": "velocity", "bandwidth": 40.0}),
    "held_effort": ({}, 10, {"mode": "effort", "held": [1, 3, 10, 7, 1]}),
    "held_velocity": ({}, 5, {"mode": "velocity", "held": [2, 5, 1, 9]}),
    "effects_effort": (NOISY, 10, {"mode": "effort"}),
    "effects_velocity": (NOISY, 4, {"mode": "velocity"}),
    "no_tracking": (NOISY, 10, {"mode": "effort", "tracking": False}),
    "waypoints": (WAYPOINTS, 10, {"mode": "velocity"}),
    "diverging": ({}, 10, {"mode": "effort", "command": _growing}),
    "nan_command": ({}, 10, {"mode": "effort", "command": _nan_after}),
    "diverging_velocity": ({}, 10, {"mode": "velocity", "command": _runaway}),
}


def _scenario(tables, per):
    dt = 0.001
    return parse_scenario({**tables, "simulation": {"t_final": 2.0, "dt": dt, "control_period": per * dt}})


def _same(a, b):
    """Bitwise equality, NaN where NaN (signed zeros distinct)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


def _compiler_or_skip(engine):
    from wmrtrack.compile.native import find_compiler

    if engine == "c" and find_compiler() is None:
        pytest.skip("no C compiler here: the C engine cannot be had")


@pytest.mark.parametrize("engine", ["c", "numba"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_the_compiled_period_is_the_per_dt_path_bit_for_bit(case, engine, monkeypatch):
    from wmrtrack.plants.model_stepper import SimPlant

    _compiler_or_skip(engine)
    monkeypatch.setenv("WMRTRACK_ENGINE", engine)
    tables, per, kw = CASES[case]
    sc = _scenario(tables, per)
    new, old = SimPlant(sc), PerDtPlant(sc)
    assert new.engine == engine
    periods = _drive(new, **kw)
    assert _drive(old, **kw) == periods > 1
    assert new.k == old.k and new.status == old.status and new.message == old.message
    assert _same(new.fail_t, old.fail_t)
    rows_new, rows_old = new._rows[: new.k + 1], old._rows[: old.k + 1]
    assert _same(rows_new, rows_old), np.argwhere(~((rows_new == rows_old) | np.isnan(rows_old)))[:5]
    assert _same(new.X, old.X)
    assert _same(new.wheel_angles()[:2], old._phi)
    assert _same(new.measure(), old.measure())
    if case.startswith("diverging") or case == "nan_command":
        assert new.status == DIVERGED and 0 < new.k < new.n
    else:
        assert new.status == 0 and new.k == new.n
    if case == "no_tracking":
        assert np.isnan(rows_new[:, 1:]).any()


@pytest.mark.parametrize("case", ["effects_velocity", "held_effort", "no_tracking", "diverging"])
def test_the_c_period_gives_numbas_bits(case, monkeypatch):
    from wmrtrack.plants.model_stepper import SimPlant

    _compiler_or_skip("c")
    tables, per, kw = CASES[case]
    sc = _scenario(tables, per)
    plants = {}
    for engine in ("c", "numba"):
        monkeypatch.setenv("WMRTRACK_ENGINE", engine)
        plants[engine] = p = SimPlant(sc)
        assert p.engine == engine
        _drive(p, **kw)
    c, nb = plants["c"], plants["numba"]
    assert (c.k, c.status, c.message) == (nb.k, nb.status, nb.message)
    assert _same(c._rows, nb._rows) and _same(c.X, nb.X) and _same(c._phi, nb._phi)
    assert _same(c.wheels.array, nb.wheels.array) and _same(c._tau, nb._tau)


def test_without_a_compiler_the_period_runs_on_numba_after_one_notice(monkeypatch, tmp_path, capsys):
    from wmrtrack.compile import native
    from wmrtrack.errors import ScenarioError
    from wmrtrack.plants import model_stepper as plant

    monkeypatch.setattr(plant, "_PERIODS", {})
    monkeypatch.setattr(native, "_NOTICES", set())
    monkeypatch.setenv("PATH", str(tmp_path))  # no cc, gcc or clang
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.delenv("WMRTRACK_ENGINE", raising=False)
    native._find.cache_clear()
    try:
        assert native.find_compiler() is None
        sc = _scenario({}, 10)
        p = plant.SimPlant(sc)
        assert p.engine == "numba"
        p.advance(1.0, 2.0)
        assert p.k == 10 and np.isfinite(p._rows[:11, :6]).all() and p._rows[10, 4] > 0  # v grew
        assert "no C compiler found" in capsys.readouterr().err
        monkeypatch.setattr(plant, "_PERIODS", {})
        monkeypatch.setenv("WMRTRACK_ENGINE", "c")
        with pytest.raises(ScenarioError, match="WMRTRACK_ENGINE=c: no C compiler found"):
            plant.SimPlant(sc)
    finally:
        native._find.cache_clear()


class _EvaluateOnly:
    """A reference known only by its ``evaluate`` (as a plugin's may be)."""

    def __init__(self, reference):
        self._reference = reference

    def evaluate(self, t):
        return self._reference.evaluate(t)


@pytest.mark.parametrize("kind", ["expression", "waypoints", "python"])
def test_the_reference_grid_is_the_reference_at_each_step_time(kind):
    from wmrtrack.plants.model_stepper import _reference_grid
    from wmrtrack.reference.compiled import _kind
    from wmrtrack.runtime.reference import REF_WIDTH, compiled_reference

    sc = _scenario(WAYPOINTS if kind == "waypoints" else {}, 10)
    reference = sc.reference.build()
    if kind == "python":
        reference = _EvaluateOnly(reference)
    assert _kind(reference) == kind
    fn, args, compiled = compiled_reference(reference)
    assert compiled == (kind != "python")
    n, dt = 1500, 0.001
    grid = _reference_grid(reference, fn, args, compiled, n, dt)
    one = np.zeros(REF_WIDTH)
    for k in range(n + 1):
        fn(k * dt, *args, one)
        assert _same(grid[k], one), k
