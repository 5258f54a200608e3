"""The controller update, compiled from the engine's own closed-loop evaluation.

:func:`module_for` generates (and caches on disk, like the kernels, with
:func:`wmrtrack.compile.modules.load_generated`) a module whose ``update``
runs, at one control instant, the ``evaluate`` of the kernel module
generated for the same components (:func:`wmrtrack.engine.codegen.kernel_for`):
sensor, steering law, velocity law and actuator with anti-windup, exactly as
the engine's zero-order hold runs them at a sample (``control_now`` and
``hold_outputs``).  Nothing of the control math is written here.

``update(ref, t, x, y, th, v, w, steer, vel, plant, actuator, sensor, H, Z, out)``:

* ``ref``: the reference at t, nine columns (:mod:`wmrtrack.runtime.reference`);
* the five parameter tables, one row each (``rows.KINDS`` order; the plant
  row is read by the ideal plant, whose accelerations are not used);
* ``H`` (1, 6): the held outputs u1, u2, s1, s2, z1', z2' (the kernel's);
* ``Z`` (:data:`Z_FIELDS`): the velocity law's own states and how they are
  advanced.  Before each update after the first, z is advanced over the
  time since the previous one with the held z' as the engine's held mode
  advances it: one RK4 step of a constant rate per ``dt`` (the engine's
  arithmetic, so the integrals equal the engine's bit for bit) when the
  elapsed time is a whole number of ``dt``, else z += z' (t - t_prev);
* ``out`` (:data:`OUT_FIELDS`).

On a path (a sampled steering law, or a continuous one whose goal is
checked), ``update_path(ref, t, ..., H, Z, out, paths, S, scratch, Hs,
G)`` runs first what the kernel runs before a step's stages: at each
instant of the sampled law's period, its sample (``steer_sample``, on the
path ``paths`` (n x, y, yaw vertices, flat), its state row ``S``, the
working memory ``scratch`` and the plant row's random stream), the
commands held in ``Hs`` (v_c, omega_c, and zero derivatives); for a
continuous law, the goal checker (its row at the start of ``S``) every
``[goal] period``; from the goal on the command (0, 0).  Its own state is
``G`` (:data:`G_FIELDS`): the instants are the first update's time plus
whole periods, an update counting as at one within half a control period,
so that updates at the engine's instants sample where the engine does.

No allocation: every array is the caller's.

The same module has the continuous closed loop and the plant alone, for
:func:`wmrtrack.interop.control.to_nlsys`:

* ``rates(ref, t, X, steer, vel, plant, actuator, sensor, H, dX, tau)``:
  the time derivative of the engine state ``X`` = (x, y, theta, v, omega,
  z1, z2) with the controller evaluated at t, as the kernel's continuous
  mode (``hold = 0``) evaluates it at every RK4 stage, and the wheel
  torques (tau_L, tau_R) it applies;
* ``plant_rates(t, X, tau_l, tau_r, plant, dX)``: Eq 2 and the plant's
  accelerations (Eq 3, with its effects) under the given wheel torques.

and, for plants simulated elsewhere (:mod:`wmrtrack.plants.mujoco`),
``record(rows, k, ref, t, x, y, th, v, w, Z, out)``: the kernel's own
``write`` of row k of ``rows`` (``channels.CHANNELS``) at t, the tracking errors from the pose
and the reference at t, the controller's outputs held since its last
update, the integrals advanced to t.

For the simulated robot of :mod:`wmrtrack.plants.model_stepper`, the plant alone over
one control period:

* ``plant_step(k, dt, X, u1, u2, plant)``: the kernel's RK4 step k (t_k =
  k dt [s]) of X = (x, y, theta, v, omega) with u1, u2 [N m] held over its
  four stages, the plant evaluated at t_k + a_s dt; returns -1, or the index
  of the first new state entry non-finite or beyond ``channels.LIMIT`` (X
  then unchanged);
* ``measure(t, X, sensor)``: (x, y, theta, v, omega) through the sensor;
* ``period(k0, steps, dt, X, velocity, v_c, w_c, wheel, tau, plant, ref,
  rows, Z, out, outputs, phi, res)``: ``steps`` plant steps from step k0,
  each writing row k (the reference row ``ref[k]`` of the reference at
  t_k = k dt, the torques applied over the step), then the row at the end.
  ``tau`` (tau_L, tau_R) [N m] is held (``velocity`` 0), or is computed at
  each step by the wheel-speed loop (``velocity`` 1, the PI of
  :class:`~wmrtrack.plants.wheels.WheelLoop` tracking v_c [m/s], w_c
  [rad/s]; ``wheel`` its :data:`~wmrtrack.plants.wheels.WHEEL_FIELDS`, the
  integrals advanced); ``phi`` (phi_L, phi_R) [rad] advances by the
  trapezoidal rule on the wheel speeds; ``outputs`` 0 fills ``out`` and
  ``Z`` with NaN first (a controller that reports nothing).  ``res`` (int64)
  gets the steps done and -1 or the failed state entry (the step that failed
  not done, its row k written, no row after it);
* ``period_packed(k0, steps, dt, v_c, w_c, flags, X, wheel, tau, plant, ref,
  rows, Z, out, phi, res)``: ``period`` with its numbers as six floats,
  ``flags`` = velocity + 2 outputs, the form whose C build binds the arrays
  once (:mod:`wmrtrack.runtime.cstep`'s context and packed call).
"""

from __future__ import annotations

import sys
from types import ModuleType
from typing import Any

import numpy as np

__all__ = ["G_FIELDS", "OUT_FIELDS", "Z_FIELDS", "g_row", "module_for"]

OUT_FIELDS = (
    "tau_l",
    "tau_r",
    "u1",
    "u2",
    "s1",
    "s2",
    "v_c",
    "omega_c",
    "v_c_dot",
    "omega_c_dot",
    "e1",
    "e2",
    "e3",
    "code",
)
"""What ``update`` writes: torques [N m], u1 = tau_L + tau_R and u2 = tau_R - tau_L,
the law's s1, s2, the steering commands and their derivatives, the tracking
errors, and the steering law's status (nonzero: singular)."""

Z_FIELDS = ("z1", "z2", "t_prev", "z1_dot", "z2_dot", "started", "dt")
"""The velocity law's state row: z, the time of the previous update [s], the
held z', 1 once updated, and the step [s] the integrals are advanced by (0:
exactly linearly)."""

G_FIELDS = ("sample", "look", "next_sample", "next_goal", "t_goal", "tol", "started")
"""``update_path``'s state row ``G``: a sampled law's period [s] (0: a
continuous law), the goal checker's period of a continuous law on a path
[s] (0: none), the instants [s] of the next sample and the next look, the
time of the goal (-1 until then) [s], the tolerance [s] by which an update
counts as at its instant (half a control period), and 1 once updated."""


def g_row(sample: float, look: float, tol: float) -> np.ndarray:
    """``update_path``'s state row at the start (:data:`G_FIELDS`): a sampled law's
    period [s] (0: continuous), the goal checker's period [s] (0: none), the
    tolerance [s]; no goal yet, not started."""
    G = np.zeros(len(G_FIELDS))
    G[G_FIELDS.index("sample")] = sample
    G[G_FIELDS.index("look")] = look
    G[G_FIELDS.index("tol")] = tol
    G[G_FIELDS.index("t_goal")] = -1.0
    return G


_SOURCE = '''"""Generated by wmrtrack.runtime.compiled: the controller update on the
components of kernel module {module}."""

import sys

from wmrtrack.jit import njit
from wmrtrack.model.actuators import _sum_difference

_kernel = sys.modules["{module}"]
evaluate = _kernel.evaluate
wheel_torques = _kernel.wheel_torques
O_CODE, O_E1, O_E2, O_E3 = _kernel.O_CODE, _kernel.O_E1, _kernel.O_E2, _kernel.O_E3
O_VC, O_WC, O_VCD, O_WCD = _kernel.O_VC, _kernel.O_WC, _kernel.O_VCD, _kernel.O_WCD
O_U1, O_U2, O_S1, O_S2 = _kernel.O_U1, _kernel.O_U2, _kernel.O_S1, _kernel.O_S2
O_DZ1, O_DZ2 = _kernel.O_DZ1, _kernel.O_DZ2
O_VDOT, O_WDOT = _kernel.O_VDOT, _kernel.O_WDOT
unicycle_rates = _kernel.unicycle_rates
plant = _kernel.plant
write = _kernel.write
wrap = _kernel.wrap
sensor = _kernel.sensor
LIMIT = _kernel.LIMIT
steer_sample = _kernel.steer_sample
path_update = _kernel.path_update
view_c = _kernel.view_c
view_f = _kernel.view_f
GOAL_PARAMS, GOAL_STATE, PLANT_STREAM = _kernel.GOAL_PARAMS, _kernel.GOAL_STATE, _kernel.PLANT_STREAM
GOAL_REACHED = {goal_reached}
G_SAMPLE, G_LOOK, G_NEXT_SAMPLE, G_NEXT_GOAL, G_T_GOAL, G_TOL, G_STARTED = {g_index}
A_COEF = (0.0, 0.5, 0.5, 1.0)
NAN = float("nan")


@njit(cache=True, nogil=True, error_model="numpy")
def record(rows, k, ref, t, x, y, th, v, w, Z, out):
    since = t - Z[2]
    z1 = Z[0] + Z[3] * since
    z2 = Z[1] + Z[4] * since
    o = (out[13], x - ref[0], y - ref[1], wrap(th - ref[2]), out[6], out[7], out[8], out[9],
         out[2], out[3], out[4], out[5], Z[3], Z[4], 0.0, 0.0)
    write(rows[k], t, x, y, th, v, w, z1, z2, ref, o)


@njit(cache=True, nogil=True, error_model="numpy")
def rates(ref, t, X, steer_table, vel_table, plant_table, actuator_table, sensor_table, H, dX, tau):
    # steer_held False: the steering law evaluated (a continuous law off a path; dX unread)
    o = evaluate(ref, t, X[0], X[1], X[2], X[3], X[4], X[5], X[6], steer_table, vel_table,
                 plant_table, actuator_table, sensor_table, 0, H, 0, True, False, False, dX)
    tau[0], tau[1] = wheel_torques(o[O_U1], o[O_U2])
    dX[0], dX[1], dX[2] = unicycle_rates(X[2], X[3], X[4])
    dX[3] = o[O_VDOT]
    dX[4] = o[O_WDOT]
    dX[5] = o[O_DZ1]
    dX[6] = o[O_DZ2]
    return o[O_CODE]


@njit(cache=True, nogil=True, error_model="numpy")
def plant_rates(t, X, tau_l, tau_r, plant_table, dX):
    dX[0], dX[1], dX[2] = unicycle_rates(X[2], X[3], X[4])
    u1, u2 = _sum_difference(tau_l, tau_r)
    dX[3], dX[4] = plant(t, X[2], X[3], X[4], u1, u2, plant_table, 0)


@njit(cache=True, nogil=True, error_model="numpy")
def plant_step(k, dt, X, u1, u2, plant_table):
    # the kernel's RK4 step k (t_k = k dt) of x, y, theta, v, omega with u1, u2 held;
    # returns -1, or the index of the first state entry non-finite or beyond LIMIT
    h6 = dt / 6.0
    t0 = k * dt
    sx, sy, sth, sv, sw = X[0], X[1], X[2], X[3], X[4]
    kx = ky = kth = kv = kw = 0.0
    ax = ay = ath = av = aw = 0.0
    nx, ny, nth, nv, nw = sx, sy, sth, sv, sw
    for st in range(4):
        a = A_COEF[st] * dt
        ts = t0 + a
        if st == 0:
            x, y, th, v, w = sx, sy, sth, sv, sw
        else:
            x = sx + a * kx
            y = sy + a * ky
            th = sth + a * kth
            v = sv + a * kv
            w = sw + a * kw
        kx, ky, kth = unicycle_rates(th, v, w)
        kv, kw = plant(ts, th, v, w, u1, u2, plant_table, 0)
        if st == 0:
            ax, ay, ath, av, aw = kx, ky, kth, kv, kw
        elif st < 3:
            ax += 2.0 * kx
            ay += 2.0 * ky
            ath += 2.0 * kth
            av += 2.0 * kv
            aw += 2.0 * kw
        else:
            nx = sx + h6 * (ax + kx)
            ny = sy + h6 * (ay + ky)
            nth = sth + h6 * (ath + kth)
            nv = sv + h6 * (av + kv)
            nw = sw + h6 * (aw + kw)
    if not abs(nx) <= LIMIT:
        return 0
    if not abs(ny) <= LIMIT:
        return 1
    if not abs(nth) <= LIMIT:
        return 2
    if not abs(nv) <= LIMIT:
        return 3
    if not abs(nw) <= LIMIT:
        return 4
    X[0] = nx
    X[1] = ny
    X[2] = nth
    X[3] = nv
    X[4] = nw
    return -1


@njit(cache=True, nogil=True, error_model="numpy")
def measure(t, X, sensor_table):
    return sensor(t, X[0], X[1], X[2], X[3], X[4], sensor_table, 0)


@njit(cache=True, nogil=True, error_model="numpy")
def held_row(rows, k, dt, X, tl, tr, ref, Z, out):
    # row k at t_k = k dt with the torques (tl, tr) applied
    out[0] = tl
    out[1] = tr
    out[2] = tl + tr
    out[3] = tr - tl
    record(rows, k, ref[k], k * dt, X[0], X[1], X[2], X[3], X[4], Z, out)


@njit(cache=True, nogil=True, error_model="numpy")
def period(k0, steps, dt, X, velocity, v_c, w_c, wheel, tau, plant_table, ref, rows, Z, out,
           outputs, phi, res):
    if outputs == 0:  # a controller that reports nothing of its own
        for q in range(out.shape[0]):
            out[q] = NAN
        for q in range(Z.shape[0]):
            Z[q] = NAN
    r = wheel[0]
    L = wheel[1]
    k = k0
    res[1] = -1
    for _ in range(steps):
        if velocity != 0:  # the wheel loop's PI at t_k, its integrals by forward Euler
            e_l = ((v_c - L * w_c) - (X[3] - L * X[4])) / r
            e_r = ((v_c + L * w_c) - (X[3] + L * X[4])) / r
            tau[0] = wheel[2] * e_l + wheel[3] * wheel[4]
            tau[1] = wheel[2] * e_r + wheel[3] * wheel[5]
            wheel[4] += e_l * dt
            wheel[5] += e_r * dt
        tl = tau[0]
        tr = tau[1]
        held_row(rows, k, dt, X, tl, tr, ref, Z, out)
        before_l = (X[3] - L * X[4]) / r
        before_r = (X[3] + L * X[4]) / r
        q = plant_step(k, dt, X, tl + tr, tr - tl, plant_table)
        if q >= 0:
            res[0] = k - k0
            res[1] = q
            return
        after_l = (X[3] - L * X[4]) / r
        after_r = (X[3] + L * X[4]) / r
        phi[0] += 0.5 * dt * (before_l + after_l)
        phi[1] += 0.5 * dt * (before_r + after_r)
        k += 1
    held_row(rows, k, dt, X, tau[0], tau[1], ref, Z, out)
    res[0] = k - k0


@njit(cache=True, nogil=True, error_model="numpy")
def period_packed(k0, steps, dt, v_c, w_c, flags, X, wheel, tau, plant_table, ref, rows, Z, out, phi,
                  res):
    # period with its six numbers as floats (flags = velocity + 2 outputs), for a bound C call
    f = int(flags)
    period(int(k0), int(steps), dt, X, f % 2, v_c, w_c, wheel, tau, plant_table, ref, rows, Z, out,
           f // 2, phi, res)


@njit(inline="always", cache=True, nogil=True, error_model="numpy")  # inlined: update stays as lean
def held_update(ref, t, x, y, th, v, w, steer_table, vel_table, plant_table, actuator_table,
                sensor_table, H, Z, out, steer_held, Hs):
    if Z[5] != 0.0:
        elapsed = t - Z[2]
        dt = Z[6]
        n = round(elapsed / dt) if dt > 0.0 else -1
        if n >= 0 and abs(elapsed - n * dt) <= 1e-9 * dt:
            h6 = dt / 6.0
            for _ in range(n):  # the kernel's RK4 sum of a held rate
                for q in range(2):
                    k = Z[3 + q]
                    Z[q] = Z[q] + h6 * (((k + 2.0 * k) + 2.0 * k) + k)
        else:
            Z[0] = Z[0] + Z[3] * elapsed
            Z[1] = Z[1] + Z[4] * elapsed
    # steer_held: the steering law's commands those held in Hs (a sampled law's, or (0, 0) at a goal)
    o = evaluate(ref, t, x, y, th, v, w, Z[0], Z[1], steer_table, vel_table, plant_table,
                 actuator_table, sensor_table, 0, H, 0, True, True, steer_held, Hs)
    tl, tr = wheel_torques(o[O_U1], o[O_U2])
    out[0] = tl
    out[1] = tr
    out[2] = o[O_U1]
    out[3] = o[O_U2]
    out[4] = o[O_S1]
    out[5] = o[O_S2]
    out[6] = o[O_VC]
    out[7] = o[O_WC]
    out[8] = o[O_VCD]
    out[9] = o[O_WCD]
    out[10] = o[O_E1]
    out[11] = o[O_E2]
    out[12] = o[O_E3]
    out[13] = o[O_CODE]
    Z[2] = t
    Z[3] = o[O_DZ1]
    Z[4] = o[O_DZ2]
    Z[5] = 1.0


@njit(cache=True, nogil=True, error_model="numpy")
def update(ref, t, x, y, th, v, w, steer_table, vel_table, plant_table, actuator_table,
           sensor_table, H, Z, out):
    # a continuous law off a path: evaluated at every update (out, unread, stands for Hs)
    held_update(ref, t, x, y, th, v, w, steer_table, vel_table, plant_table, actuator_table,
                sensor_table, H, Z, out, False, out)


@njit(cache=True, nogil=True, error_model="numpy")
def next_due(due, every, t, tol):
    # the next instant after due on its grid of every [s]; from t on if a whole period was missed
    nxt = due + every
    return nxt if nxt > t + tol else t + every


@njit(cache=True, nogil=True, error_model="numpy")
def update_path(ref, t, x, y, th, v, w, steer_table, vel_table, plant_table, actuator_table,
                sensor_table, H, Z, out, paths, S, scratch, Hs, G):
    n = paths.shape[0] // 3
    path = view_c(paths, 0, n, 3)
    state = view_f(S, 0, 1, S.shape[0])
    tol = G[G_TOL]
    if G[G_STARTED] == 0.0:  # the first update: a sample, and the goal checker's first look
        G[G_NEXT_SAMPLE] = t
        G[G_NEXT_GOAL] = t
        G[G_STARTED] = 1.0
    scode = 0
    if G[G_SAMPLE] > 0.0 and t >= G[G_NEXT_SAMPLE] - tol:
        # the sampled law's period, as the kernel's: its sample here, held until the next
        mx, my, mth, mv, mw = sensor(t, x, y, th, v, w, sensor_table, 0)
        scode, svc, swc = steer_sample(path, n, mx, my, mth, mv, mw, steer_table, 0, state, 0,
                                       scratch, plant_table[0, PLANT_STREAM])
        Hs[0] = svc
        Hs[1] = swc
        if scode == GOAL_REACHED:
            if G[G_T_GOAL] < 0.0:
                G[G_T_GOAL] = t
            scode = 0
        G[G_NEXT_SAMPLE] = next_due(G[G_NEXT_SAMPLE], G[G_SAMPLE], t, tol)
    if G[G_LOOK] > 0.0 and G[G_T_GOAL] < 0.0 and t >= G[G_NEXT_GOAL] - tol:
        # a continuous law on a path: the goal checker, then (0, 0) held from the goal on
        mx, my, mth, mv, mw = sensor(t, x, y, th, v, w, sensor_table, 0)
        _k, _e, _length, _xy, reached = path_update(
            path, n, mx, my, mth, view_f(S, 0, 1, GOAL_PARAMS), 0, view_f(S, GOAL_PARAMS, 1, GOAL_STATE), 0
        )
        if reached:
            G[G_T_GOAL] = t
        G[G_NEXT_GOAL] = next_due(G[G_NEXT_GOAL], G[G_LOOK], t, tol)
    held_update(ref, t, x, y, th, v, w, steer_table, vel_table, plant_table, actuator_table,
                sensor_table, H, Z, out, G[G_SAMPLE] > 0.0 or G[G_T_GOAL] >= 0.0, Hs)
    if scode != 0:  # the sample was singular
        out[13] = scode
'''


def module_for(
    steer: Any,
    vel: Any,
    plant: Any = None,
    actuator: Any = None,
    sensor: Any = None,
    *,
    paths: bool = False,
) -> ModuleType:
    """The generated module (``update``, ``update_path``, ``rates``, ``plant_rates``,
    ``record``, ``plant_step``, ``measure``, ``period``, ``period_packed``) on the
    kernel module of these components (:func:`~wmrtrack.engine.codegen.kernel_for`'s
    arguments; ``paths`` for a robot on a path, whose ``update_path`` needs the
    kernel's path code); its functions compile on first call, then load from the
    disk cache."""
    from wmrtrack.compile.modules import load_generated
    from wmrtrack.engine.codegen import kernel_module

    name = kernel_module(steer, vel, plant, actuator, sensor, paths=paths)
    if name is None or name not in sys.modules:
        raise TypeError(
            "a Controller needs components importable by name (not defined in __main__ or in a function)"
        )
    from wmrtrack.laws.steering import GOAL_REACHED

    g_index = ", ".join(str(k) for k in range(len(G_FIELDS)))
    return load_generated(
        "controller", _SOURCE.format(module=name, goal_reached=GOAL_REACHED, g_index=g_index)
    )
