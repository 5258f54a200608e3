"""Kinematic ("steering") laws: (pose, reference) -> (v_c, omega_c, v_c', omega_c').

A steering law is a :class:`SteeringLaw` config with a compiled ``kernel``

    kernel(ref, x, y, theta, v, omega, e1, e2, e3, P, i)
        -> (code, v_c, omega_c, v_c_dot, omega_c_dot)

``ref`` is one row of the engine's reference grid (``REF_COLUMNS`` then
cos(theta_d), sin(theta_d)); ``e1 = x - x_d``, ``e2 = y - y_d``,
``e3 = wrap(theta - theta_d)`` (world frame, as the paper defines them);
``P[i]`` is robot ``i``'s row of :meth:`SteeringLaw.params_row` (or, for a law
whose row depends on the run's reference, of :meth:`SteeringLaw.scenario_row`).
``code`` is 0, or :data:`UNDEFINED` where the law is undefined at this pose
(the engine then stops that robot with status ``SINGULAR``).

A *sampled* law (``rpp``) is evaluated once per ``[steering] period``
instead, by its ``sampler``

    sampler(path, n, x, y, theta, v, omega, P, i, S, j) -> (code, v_c, omega_c)

on the first ``n`` vertices of its path (an (n, 3) array: x, y, yaw), with
its state row ``S[j]`` (of its ``state`` layout; advanced at samples only);
its commands are held between samples, with zero rates.  ``code`` is 0,
:data:`UNDEFINED`, or :data:`GOAL_REACHED` (the command is then (0, 0)).

New laws subclass :class:`SteeringLaw` and register with :func:`register`.
"""

from __future__ import annotations

import functools
import math
from typing import Annotated, Any, ClassVar, Literal, TypeVar, cast

import numpy as np
from pydantic import Field, model_validator

from wmrtrack.compile import pmath
from wmrtrack.jit import njit
from wmrtrack.laws import mppi as _mppi
from wmrtrack.laws import rpp as _rpp
from wmrtrack.model.config import Config, register_type
from wmrtrack.model.layout import PARAM_SLOTS, layout, names, row

UNDEFINED = 1
"""The code a steering kernel returns where it is undefined (the engine then
stops the robot with status :data:`wmrtrack.engine.channels.SINGULAR`)."""

GOAL_REACHED = 2
"""The code a sampled law's sample returns at its goal (the engine's
``channels.GOAL_REACHED``): the command is (0, 0) from then on."""

COS_MIN = 1e-6
"""|cos(theta)| below which Eq 7's v_c = (...)/cos(theta) is reported singular.
A robot whose torques are limited can pass a heading of pi/2 with |cos(theta)|
of 1e-4 .. 1e-3 at the step times and recover; without limits, the huge v_c
there usually makes the run diverge before this bound is met."""

STEERING_LAWS: dict[str, type[SteeringLaw]] = {}


_L = TypeVar("_L", bound="SteeringLaw")


def register(cls: type[_L]) -> type[_L]:
    """Class decorator: make a steering law available by its ``type`` name (a name
    taken by another class is refused)."""
    return register_type(STEERING_LAWS, cls, "steering law")


@njit(cache=True, inline="always")
def no_sample(path, n, x, y, th, v, w, P, i, S, j, buf, stream):
    """The sampler of a continuous law (never called: it has no period).  A
    sampler's arguments: the path's first ``n`` vertices, the measured pose
    and speeds, its parameter row ``P[i]``, its state row ``S[j]``, the
    thread's working memory ``buf`` and the robot's random stream."""
    return 0, 0.0, 0.0


SAMPLERS: dict[Any, Any] = {}
"""A sampled law's steering kernel (its Python function) -> its sampler."""


def sampler_of(kernel: Any) -> Any:
    """The sampler the engine compiles beside the steering ``kernel``
    (:func:`no_sample` for a continuous law)."""
    return SAMPLERS.get(getattr(kernel, "py_func", kernel), no_sample)


class SteeringLaw(Config):
    """Base of steering-law configurations."""

    kernel: ClassVar[Any] = None
    """The compiled law (a numba function, or :func:`wmrtrack.jit.njit`'s)."""
    state: ClassVar[Any] = None
    """A sampled law's state layout (None: a continuous law)."""
    params: ClassVar[Any] = None
    """The :func:`~wmrtrack.model.layout.layout` of ``kernel``'s parameter row."""

    def values(self) -> dict[str, float]:
        """The value of each column of :attr:`params`."""
        raise NotImplementedError

    def params_row(self) -> np.ndarray:
        """Per-robot parameter row handed to ``kernel``."""
        return row(self.params, self.values())

    def sample_period(self) -> float:
        """A sampled law's period [s]; 0.0 for a continuous law."""
        return 0.0

    reads: ClassVar[tuple[str, ...]] = ("steering",)
    """The scenario tables :meth:`scenario_row` depends on."""

    def scenario_row(self, scenario: Any) -> np.ndarray:
        """The row for a run of ``scenario``: :meth:`params_row`, unless the
        law also reads other tables (:attr:`reads`; ``lqr``: its reference, ``rpp``: ``[goal]``)."""
        return self.params_row()

    def state_row(self) -> np.ndarray:
        """A sampled law's state row at the start of a run (empty for a continuous law)."""
        return np.zeros(0)

    def scratch_size(self, path_rows: int) -> int:
        """The float64 elements of working memory a sampled law needs per thread
        on a path of ``path_rows`` vertices (0: none)."""
        return 0

    def commands(
        self,
        ref_row: np.ndarray,
        x: float,
        y: float,
        theta: float,
        v: float,
        omega: float,
        params: np.ndarray | None = None,
    ) -> tuple[float, ...]:
        """(code, v_c, omega_c, v_c', omega_c') at one state, from Python: the
        kernel's Python function, nothing compiled (the same arithmetic as the
        compiled kernel, on the same portable math, so the same numbers).
        ``params``: the row to use (default :meth:`params_row`; a run's is
        :meth:`scenario_row`)."""
        from wmrtrack.model.angles import wrap

        sd, cd = pmath.sincos(float(ref_row[2]))
        ref = np.concatenate([ref_row[:7], [cd, sd]])
        e1, e2 = x - ref[0], y - ref[1]
        e3 = getattr(wrap, "py_func", wrap)(theta - ref[2])
        P = (self.params_row() if params is None else np.asarray(params, dtype=np.float64))[None, :]
        kernel = type(self).kernel
        return getattr(kernel, "py_func", kernel)(ref, x, y, theta, v, omega, e1, e2, e3, P, 0)


AILON = layout("AilonParams", "gamma a b")


@njit(cache=True, inline="always")
def _ailon(ref, x, y, th, v, w, e1, e2, e3, P, i):
    gamma = P[i, AILON.gamma]
    a = P[i, AILON.a]
    b = P[i, AILON.b]
    vd = ref[3]
    wd = ref[4]
    vd_dot = ref[5]
    wd_dot = ref[6]
    cd = ref[7]
    sd = ref[8]
    s, c = pmath.sincos(th)
    if abs(c) < COS_MIN:
        return UNDEFINED, 0.0, 0.0, 0.0, 0.0
    num = vd * cd - gamma * e1  # Eq 7 numerator
    vc = num / c
    wc = wd - a * e2 - b * e3
    e1_dot = v * c - vd * cd  # Eq 6
    e2_dot = v * s - vd * sd
    e3_dot = w - wd
    num_dot = vd_dot * cd - vd * sd * wd - gamma * e1_dot
    vc_dot = (num_dot * c + num * s * w) / (c * c)  # NOTES item 4
    wc_dot = wd_dot - a * e2_dot - b * e3_dot
    return 0, vc, wc, vc_dot, wc_dot


@register
class Ailon(SteeringLaw):
    """Eq 7 (Ailon et al. 2005, as used by Zohar et al. 2011):

    v_c = (v_d cos(theta_d) - gamma e1) / cos(theta),
    omega_c = omega_d - a e2 - b e3.

    Singular at cos(theta) = 0, reported with code UNDEFINED.
    """

    type: Literal["ailon"] = "ailon"
    gamma: float = Field(default=1.0, gt=0, description="gain on e1 [1/s]")
    a: float = Field(default=2.0, gt=0, description="gain on e2 [1/(m s)]")
    b: float = Field(default=6.0, gt=0, description="gain on e3 [1/s]")

    kernel: ClassVar[Any] = _ailon
    params: ClassVar[Any] = AILON

    def values(self) -> dict[str, float]:
        return {"gamma": self.gamma, "a": self.a, "b": self.b}


@njit(cache=True, inline="always")
def body_errors(th, e1, e2, cd, sd):
    """(x_e, y_e, cos theta_e, sin theta_e): Kanayama's
    body-frame errors of the robot at heading ``th`` [rad] with the world-frame
    errors (e1, e2) = (x - x_d, y - y_d) [m] and (cd, sd) = (cos, sin)(theta_d):
    x_e = cos(theta)(x_d - x) + sin(theta)(y_d - y), y_e = -sin(theta)(x_d - x)
    + cos(theta)(y_d - y), theta_e = theta_d - theta."""
    s, c = pmath.sincos(th)
    xe = -(c * e1 + s * e2)  # (x_d - x, y_d - y) = -(e1, e2)
    ye = s * e1 - c * e2
    ce = c * cd + s * sd  # cos(theta_e)
    se = c * sd - s * cd  # sin(theta_e)
    return xe, ye, ce, se


KANAYAMA = layout("KanayamaParams", "k_x k_y k_theta")


@njit(cache=True, inline="always")
def _kanayama(ref, x, y, th, v, w, e1, e2, e3, P, i):
    kx = P[i, KANAYAMA.k_x]
    ky = P[i, KANAYAMA.k_y]
    kth = P[i, KANAYAMA.k_theta]
    vd = ref[3]
    wd = ref[4]
    vd_dot = ref[5]
    wd_dot = ref[6]
    cd = ref[7]
    sd = ref[8]
    xe, ye, ce, se = body_errors(th, e1, e2, cd, sd)
    q = ky * ye + kth * se
    vc = vd * ce + kx * xe
    wc = wd + vd * q
    # error rates along the unicycle (Eq 2) with the robot's v, omega
    xe_dot = w * ye - v + vd * ce
    ye_dot = -w * xe + vd * se
    the_dot = wd - w
    vc_dot = vd_dot * ce - vd * se * the_dot + kx * xe_dot
    wc_dot = wd_dot + vd_dot * q + vd * (ky * ye_dot + kth * ce * the_dot)
    return 0, vc, wc, vc_dot, wc_dot


@register
class Kanayama(SteeringLaw):
    """Kanayama et al. (1990) tracking law, on the body-frame errors

    x_e = cos(theta)(x_d - x) + sin(theta)(y_d - y),
    y_e = -sin(theta)(x_d - x) + cos(theta)(y_d - y),  theta_e = theta_d - theta:

    v_c = v_d cos(theta_e) + K_x x_e,
    omega_c = omega_d + v_d (K_y y_e + K_theta sin(theta_e)).

    v_c', omega_c' by the chain rule from x_e' = omega y_e - v + v_d cos(theta_e),
    y_e' = -omega x_e + v_d sin(theta_e), theta_e' = omega_d - omega.
    Never singular.  Linearised about zero error at constant v_d, y_e obeys
    y_e'' + v_d K_theta y_e' + v_d^2 K_y y_e = 0: critically damped for
    K_y = K_theta^2 / 4 (the defaults).
    """

    type: Literal["kanayama"] = "kanayama"
    k_x: float = Field(default=2.0, gt=0, description="K_x, gain on x_e [1/s]")
    k_y: float = Field(default=4.0, gt=0, description="K_y, gain on y_e [1/m^2]")
    k_theta: float = Field(default=4.0, gt=0, description="K_theta, gain on sin(theta_e) [1/m]")

    kernel: ClassVar[Any] = _kanayama
    params: ClassVar[Any] = KANAYAMA

    def values(self) -> dict[str, float]:
        return {"k_x": self.k_x, "k_y": self.k_y, "k_theta": self.k_theta}


@register
class FierroLewis(SteeringLaw):
    """Kinematic part of Fierro and Lewis's (1997) backstepping: the auxiliary
    velocity, in their notation (e1, e2, e3) = (x_e, y_e, theta_e),

    v_c = v_r cos(e3) + k1 e1,  omega_c = omega_r + k2 v_r e2 + k3 v_r sin(e3).

    This is Kanayama's law with (k1, k2, k3) = (K_x, K_y, K_theta), so it runs
    the same kernel; Fierro and Lewis's own contribution, backstepping it into
    the dynamics, is the velocity law's job here (``ctc`` is its analogue).
    """

    type: Literal["fierro_lewis"] = "fierro_lewis"
    k1: float = Field(default=2.0, gt=0, description="gain on e1 [1/s]")
    k2: float = Field(default=4.0, gt=0, description="gain on e2 [1/m^2]")
    k3: float = Field(default=4.0, gt=0, description="gain on sin(e3) [1/m]")

    kernel: ClassVar[Any] = _kanayama
    params: ClassVar[Any] = KANAYAMA

    def values(self) -> dict[str, float]:
        return {"k_x": self.k1, "k_y": self.k2, "k_theta": self.k3}


# --- LQR ----------------------------------------------------------------------

LQR_NODES = (PARAM_SLOTS - 6) // 6
"""Most nodes of the LQR gain schedule: six gains each, after six header columns."""

LQR_PARAMS = layout(
    "LqrParams",
    ["n_v", "n_omega", "v_lo", "v_step", "omega_lo", "omega_step"]
    + [f"k{n:03d}" for n in range(6 * LQR_NODES)],
)
"""The header of the (v_d, omega_d) grid, then the gains of node (a, b) (v_d
index a, omega_d index b) at columns ``k000 + 6 (a n_omega + b)`` ..., in the
order K11 K12 K13 K21 K22 K23."""

LQR_K0 = int(LQR_PARAMS.k000)

LQR_V_FLOOR = 1e-3
"""|v_d| [m/s] below which a node's Riccati equation is solved at this speed:
at v_d = omega_d = 0 the lateral error y_e is not controllable."""

LQR_SPLIT = (4, 5)
"""Nodes along v_d and omega_d when both vary over the run (one varying: all
:data:`LQR_NODES` along it; neither: one node)."""


@njit(cache=True, inline="always")
def _cr_axis(x, lo, step, n):
    """Where ``x`` falls on a grid of ``n`` nodes ``lo + j step``: (j, the
    Catmull-Rom weights of nodes j-1, j, j+1, j+2, their derivatives in x).

    Nodes beyond the grid are the linear extrapolation of the last two (their
    weights folded into those), so a 2-node grid interpolates linearly; x is
    clamped to the grid (the derivatives are then 0); n = 1 gives node 0."""
    if n < 2:
        return 0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    top = n - 1
    s = (x - lo) / step
    scale = 1.0 / step
    if s < 0.0:
        s = 0.0
        scale = 0.0
    elif s > top:
        s = float(top)
        scale = 0.0
    j = int(s)  # s >= 0: truncation is the floor
    if j > n - 2:
        j = n - 2
    t = s - j
    t2 = t * t
    t3 = t2 * t
    wm = 0.5 * (2.0 * t2 - t3 - t)
    w0 = 0.5 * (3.0 * t3 - 5.0 * t2 + 2.0)
    w1 = 0.5 * (4.0 * t2 - 3.0 * t3 + t)
    w2 = 0.5 * (t3 - t2)
    dm = 0.5 * (4.0 * t - 3.0 * t2 - 1.0)
    d0 = 0.5 * (9.0 * t2 - 10.0 * t)
    d1 = 0.5 * (8.0 * t - 9.0 * t2 + 1.0)
    d2 = 0.5 * (3.0 * t2 - 2.0 * t)
    if j == 0:  # node -1 = 2 node 0 - node 1
        w0 = w0 + 2.0 * wm
        w1 = w1 - wm
        wm = 0.0
        d0 = d0 + 2.0 * dm
        d1 = d1 - dm
        dm = 0.0
    if j == n - 2:  # node n = 2 node n-1 - node n-2
        w1 = w1 + 2.0 * w2
        w0 = w0 - w2
        w2 = 0.0
        d1 = d1 + 2.0 * d2
        d0 = d0 - d2
        d2 = 0.0
    return j, wm, w0, w1, w2, dm * scale, d0 * scale, d1 * scale, d2 * scale


@njit(cache=True, inline="always")
def _cr_row(P, i, col, jw, nw, wm, w0, w1, w2, dm, d0, d1, d2):
    """One v_d node's gain (its column at omega_d node 0 is ``col``),
    interpolated along omega_d, and its omega_d derivative."""
    km = P[i, col + 6 * max(jw - 1, 0)]
    k0 = P[i, col + 6 * jw]
    k1 = P[i, col + 6 * min(jw + 1, nw - 1)]
    k2 = P[i, col + 6 * min(jw + 2, nw - 1)]
    return wm * km + w0 * k0 + w1 * k1 + w2 * k2, dm * km + d0 * k0 + d1 * k1 + d2 * k2


@njit(cache=True, inline="always")
def _cr_gain(P, i, k, nv, nw, av, aw):
    """Gain ``k`` (0 .. 5: K11 K12 K13 K21 K22 K23) of the schedule, bicubic
    (Catmull-Rom) with the weights ``av``, ``aw`` (:func:`_cr_axis` of v_d and
    omega_d), and its derivatives in v_d and omega_d.

    The four v_d nodes j-1 .. j+2 (clamped to the grid) are one loop, so that
    numba inlines :func:`_cr_row` once (its compile time grows with each
    inlined copy); the sums keep the order of the four terms."""
    jv, vm, v0, v1, v2, dvm, dv0, dv1, dv2 = av
    jw, wm, w0, w1, w2, dwm, dw0, dw1, dw2 = aw
    base = LQR_K0 + k
    g = g_v = g_w = 0.0
    for q in range(4):
        r, s = _cr_row(
            P, i, base + 6 * nw * min(max(jv - 1 + q, 0), nv - 1), jw, nw, wm, w0, w1, w2, dwm, dw0, dw1, dw2
        )
        if q == 0:
            g, g_v, g_w = vm * r, dvm * r, vm * s
        elif q == 1:
            g, g_v, g_w = g + v0 * r, g_v + dv0 * r, g_w + v0 * s
        elif q == 2:
            g, g_v, g_w = g + v1 * r, g_v + dv1 * r, g_w + v1 * s
        else:
            g, g_v, g_w = g + v2 * r, g_v + dv2 * r, g_w + v2 * s
    return g, g_v, g_w


@njit(cache=True, inline="always")
def _lqr_gain(P, i, k, vd, wd):
    """Gain ``k`` of the schedule at (v_d, omega_d) and its derivatives in v_d
    and omega_d, as the kernel interpolates it."""
    nv = int(P[i, LQR_PARAMS.n_v])
    nw = int(P[i, LQR_PARAMS.n_omega])
    av = _cr_axis(vd, P[i, LQR_PARAMS.v_lo], P[i, LQR_PARAMS.v_step], nv)
    aw = _cr_axis(wd, P[i, LQR_PARAMS.omega_lo], P[i, LQR_PARAMS.omega_step], nw)
    return _cr_gain(P, i, k, nv, nw, av, aw)


@njit(cache=True, inline="always")
def _lqr(ref, x, y, th, v, w, e1, e2, e3, P, i):
    vd = ref[3]
    wd = ref[4]
    vd_dot = ref[5]
    wd_dot = ref[6]
    cd = ref[7]
    sd = ref[8]
    xe, ye, ce, se = body_errors(th, e1, e2, cd, sd)
    if P[i, LQR_PARAMS.n_v] == 1.0 and P[i, LQR_PARAMS.n_omega] == 1.0:  # one constant gain
        a1, a2, a3 = P[i, LQR_K0], P[i, LQR_K0 + 1], P[i, LQR_K0 + 2]
        b1, b2, b3 = P[i, LQR_K0 + 3], P[i, LQR_K0 + 4], P[i, LQR_K0 + 5]
        a1v = a1w = a2v = a2w = a3v = a3w = b1v = b1w = b2v = b2w = b3v = b3w = 0.0
    else:
        nv = int(P[i, LQR_PARAMS.n_v])
        nw = int(P[i, LQR_PARAMS.n_omega])
        av = _cr_axis(vd, P[i, LQR_PARAMS.v_lo], P[i, LQR_PARAMS.v_step], nv)
        aw = _cr_axis(wd, P[i, LQR_PARAMS.omega_lo], P[i, LQR_PARAMS.omega_step], nw)
        a1 = a2 = a3 = b1 = b2 = b3 = 0.0
        a1v = a1w = a2v = a2w = a3v = a3w = b1v = b1w = b2v = b2w = b3v = b3w = 0.0
        for k in range(6):  # one loop, so that numba inlines _cr_gain once
            g, g_v, g_w = _cr_gain(P, i, k, nv, nw, av, aw)
            if k == 0:
                a1, a1v, a1w = g, g_v, g_w
            elif k == 1:
                a2, a2v, a2w = g, g_v, g_w
            elif k == 2:
                a3, a3v, a3w = g, g_v, g_w
            elif k == 3:
                b1, b1v, b1w = g, g_v, g_w
            elif k == 4:
                b2, b2v, b2w = g, g_v, g_w
            else:
                b3, b3v, b3w = g, g_v, g_w
    fv = a1 * xe + a2 * ye + a3 * se  # -u1 = K_1 (x_e, y_e, sin theta_e)
    fw = b1 * xe + b2 * ye + b3 * se  # -u2
    vc = vd * ce + fv
    wc = wd + fw
    # error rates along the unicycle (Eq 2) with the robot's v, omega
    xe_dot = w * ye - v + vd * ce
    ye_dot = -w * xe + vd * se
    the_dot = wd - w
    se_dot = ce * the_dot
    # dK/dt = dK/dv_d v_d' + dK/domega_d omega_d' (the chain rule through the schedule)
    fv_dot = (
        (a1v * vd_dot + a1w * wd_dot) * xe
        + (a2v * vd_dot + a2w * wd_dot) * ye
        + (a3v * vd_dot + a3w * wd_dot) * se
        + (a1 * xe_dot + a2 * ye_dot + a3 * se_dot)
    )
    fw_dot = (
        (b1v * vd_dot + b1w * wd_dot) * xe
        + (b2v * vd_dot + b2w * wd_dot) * ye
        + (b3v * vd_dot + b3w * wd_dot) * se
        + (b1 * xe_dot + b2 * ye_dot + b3 * se_dot)
    )
    vc_dot = vd_dot * ce - vd * se * the_dot + fv_dot
    wc_dot = wd_dot + fw_dot
    return 0, vc, wc, vc_dot, wc_dot


def lqr_matrices(v_d: float, omega_d: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the body-frame error dynamics linearised at zero error, for
    the state (x_e, y_e, theta_e) and the input (u1, u2) = (v_d cos(theta_e)
    - v, omega_d - omega) (:class:`LQR`)."""
    A = np.array([[0.0, omega_d, 0.0], [-omega_d, 0.0, v_d], [0.0, 0.0, 0.0]])
    B = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    return A, B


def care_solution(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The stabilising solution P of the CARE A'P + PA - P B R^-1 B' P + Q = 0:
    from the stable invariant subspace [U1; U2] of the Hamiltonian
    [[A, -B R^-1 B'], [-Q, -A']] (scipy's Schur form, stable eigenvalues first),
    P = U2 U1^-1, symmetrised.  About 70x faster than ``solve_continuous_are``
    for these 3 x 3 problems, with a residual of a few ulps of Q."""
    from scipy.linalg import schur

    n = A.shape[0]
    G = B @ np.linalg.solve(R, B.T)
    H = np.block([[A, -G], [-Q, -A.T]])
    _, Z, stable = cast("tuple[Any, np.ndarray, int]", schur(H, sort="lhp"))  # sorted: three values
    if stable != n:
        raise ValueError(
            f"the CARE has no stabilising solution ({stable} of {2 * n} Hamiltonian eigenvalues stable)"
        )
    P = np.linalg.solve(Z[:n, :n].T, Z[n:, :n].T).T
    return 0.5 * (P + P.T)


@functools.lru_cache(maxsize=64)
def _care(weights: tuple[float, ...], v_d: float, omega_d: float) -> tuple[np.ndarray, np.ndarray]:
    q_x, q_y, q_theta, r_v, r_omega = weights
    v = math.copysign(max(abs(v_d), LQR_V_FLOOR), v_d)
    A, B = lqr_matrices(v, omega_d)
    R = np.diag([r_v, r_omega])
    P = care_solution(A, B, np.diag([q_x, q_y, q_theta]), R)
    K = np.linalg.solve(R, B.T @ P)
    K.flags.writeable = P.flags.writeable = False
    return K, P


def _axis(lo: float, hi: float, n: int) -> tuple[int, float, float]:
    """(nodes, first node, step) of a schedule axis spanning [lo, hi]: one node
    (at the middle) where the span is within rounding of the values."""
    if hi - lo <= 1e-9 * max(1.0, abs(lo), abs(hi)):
        return 1, lo + 0.5 * (hi - lo), 0.0
    return n, lo, (hi - lo) / (n - 1)


@register
class LQR(SteeringLaw):
    """LQR on Kanayama's body-frame errors, linearised at the reference's
    (v_d, omega_d), with the frozen-time CARE gain scheduled over (v_d, omega_d).

    The state is e = (x_e, y_e, theta_e) (see :class:`Kanayama`), the inputs
    u1 = v_d cos(theta_e) - v and u2 = omega_d - omega.  Exactly, x_e' = omega y_e + u1,
    y_e' = -omega x_e + v_d sin(theta_e), theta_e' = u2; linearised at zero
    error, omega = omega_d and sin(theta_e) = theta_e:

        e' = A e + B u,  A = [[0, omega_d, 0], [-omega_d, 0, v_d], [0, 0, 0]],
                         B = [[1, 0], [0, 0], [0, 1]].

    The gain K = R^-1 B' P (2 x 3) minimises the integral of e'Qe + u'Ru with
    Q = diag(q_x, q_y, q_theta), R = diag(r_v, r_omega); P solves the
    frozen-time CARE A'P + PA - P B R^-1 B' P + Q = 0 (:func:`care_solution`,
    at setup).  The law is u = -K e with sin(theta_e)
    for theta_e (the same to first order, and smooth through theta_e = pi):

        v_c = v_d cos(theta_e) + K_1 (x_e, y_e, sin(theta_e)),
        omega_c = omega_d + K_2 (x_e, y_e, sin(theta_e)),

    so v_c = v_d, omega_c = omega_d at zero error.

    Gains come from a schedule over (v_d, omega_d): a grid spanning the values
    the reference takes on the run's RK4 stage grid (:data:`LQR_SPLIT` nodes
    where both vary, :data:`LQR_NODES` along the one that varies, one node, a
    constant gain, where both are constant, as on a circle or a line), the
    CARE solved at each node (about 1 ms each), kept in the parameter row
    (:data:`LQR_PARAMS`, 126 columns), interpolated bicubically (Catmull-Rom,
    C1, so v_c' and omega_c' are continuous) and held at the grid's edge
    beyond it.  A node with |v_d| < :data:`LQR_V_FLOOR` is solved at
    that speed (at v_d = omega_d = 0, y_e is not controllable).  v_c',
    omega_c' are analytic in the errors (their rates along Eq 2, as
    Kanayama's), with dK/dt = dK/dv_d v_d' + dK/domega_d omega_d' by the
    chain rule through the schedule.  Never singular.
    """

    type: Literal["lqr"] = "lqr"
    q_x: float = Field(default=10.0, gt=0, description="Q weight on x_e [1/m^2]")
    q_y: float = Field(default=10.0, gt=0, description="Q weight on y_e [1/m^2]")
    q_theta: float = Field(default=1.0, gt=0, description="Q weight on theta_e [1/rad^2]")
    r_v: float = Field(default=1.0, gt=0, description="R weight on u1 = v_d cos(theta_e) - v [s^2/m^2]")
    r_omega: float = Field(default=1.0, gt=0, description="R weight on u2 = omega_d - omega [s^2/rad^2]")

    kernel: ClassVar[Any] = _lqr
    params: ClassVar[Any] = LQR_PARAMS
    reads: ClassVar[tuple[str, ...]] = ("steering", "reference", "simulation")

    @property
    def weights(self) -> tuple[float, float, float, float, float]:
        """(q_x, q_y, q_theta, r_v, r_omega)."""
        return (self.q_x, self.q_y, self.q_theta, self.r_v, self.r_omega)

    def care(self, v_d: float, omega_d: float) -> tuple[np.ndarray, np.ndarray]:
        """(K, P) at (v_d [m/s], omega_d [rad/s]): the CARE's solution P (3 x 3)
        and the gain K = R^-1 B' P (2 x 3); read-only arrays."""
        return _care(self.weights, float(v_d), float(omega_d))

    def schedule_row(self, v_range: tuple[float, float], omega_range: tuple[float, float]) -> np.ndarray:
        """The parameter row of the schedule spanning ``v_range`` [m/s] and
        ``omega_range`` [rad/s] (each (lowest, highest))."""
        (v_lo, v_hi), (w_lo, w_hi) = map(float, v_range), map(float, omega_range)
        one_v = _axis(v_lo, v_hi, 2)[0] == 1
        one_w = _axis(w_lo, w_hi, 2)[0] == 1
        if one_v or one_w:
            n_v, n_w = (1 if one_v else LQR_NODES), (1 if one_w else LQR_NODES)
        else:
            n_v, n_w = LQR_SPLIT
        n_v, v0, dv = _axis(v_lo, v_hi, n_v)
        n_w, w0, dw = _axis(w_lo, w_hi, n_w)
        out = np.zeros(len(LQR_PARAMS))
        out[:LQR_K0] = (n_v, n_w, v0, dv, w0, dw)
        for a in range(n_v):
            for b in range(n_w):
                K, _ = self.care(v0 + a * dv, w0 + b * dw)
                col = LQR_K0 + 6 * (a * n_w + b)
                out[col : col + 6] = K.ravel()
        return out

    def scenario_row(self, scenario: Any) -> np.ndarray:
        """The schedule spanning the v_d and omega_d of ``scenario``'s reference
        on its run's stage grid."""
        from wmrtrack.reference.table import spec_table

        sim = scenario.simulation
        table = spec_table(scenario.reference, sim.n_steps, sim.dt)
        return self.schedule_row(
            (table[:, 3].min(), table[:, 3].max()), (table[:, 4].min(), table[:, 4].max())
        )

    def params_row(self) -> np.ndarray:
        raise TypeError("the lqr law's row depends on the reference: use scenario_row or schedule_row")

    def commands(
        self,
        ref_row: np.ndarray,
        x: float,
        y: float,
        theta: float,
        v: float,
        omega: float,
        params: np.ndarray | None = None,
    ) -> tuple[float, ...]:
        """As :meth:`SteeringLaw.commands`; without ``params``, with the gain
        of the CARE at ``ref_row``'s own (v_d, omega_d)."""
        if params is None:
            vd, wd = float(ref_row[3]), float(ref_row[4])
            params = self.schedule_row((vd, vd), (wd, wd))
        return super().commands(ref_row, x, y, theta, v, omega, params)


@njit(cache=True, inline="always")
def _rpp_steer(ref, x, y, th, v, w, e1, e2, e3, P, i):
    """RPP's continuous entry: never evaluated (a sampled law's commands are held)."""
    return 0, 0.0, 0.0, 0.0, 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _rpp_sampler(path, n, x, y, th, v, w, P, i, S, j, buf, stream):
    mode, vc, wc = _rpp.rpp_sample(path, n, x, y, th, v, w, P, i, S, j)
    return (GOAL_REACHED if mode == _rpp.GOAL else 0), vc, wc


SAMPLERS[_rpp_steer.py_func] = _rpp_sampler


def _positive(description: str, default: float) -> Any:
    return Field(default=default, gt=0, description=description)


# the controller server's path handling (laws.path_follow), as every path follower takes it
_SearchDist = Annotated[float, Field(gt=0, description="the path handler's search window [m]")]
_PruneDistance = Annotated[float, Field(gt=0, description="the local plan's length [m]")]
_SpeedThreshold = Annotated[float, Field(ge=0, description="|v| below: 0 [m/s]")]
_TurnThreshold = Annotated[float, Field(ge=0, description="odometry omega below this is 0 [rad/s]")]


class _PathFollower(SteeringLaw):
    """What Nav2's path followers (``rpp``, ``mppi``) share: a sampled law on a
    path reference's vertices, whose row also takes ``[goal]``'s keys."""

    reads: ClassVar[tuple[str, ...]] = ("steering", "goal")

    def values(self, goal: Any = None) -> dict[str, float]:
        """The row's values, ``goal`` a ``[goal]`` (default: Nav2's)."""
        raise NotImplementedError

    @staticmethod
    def goal_keys(goal: Any) -> dict[str, Any]:
        """``[goal]``'s keys the row takes (all but its ``period``); none without one."""
        return {} if goal is None else {k: v for k, v in goal.model_dump().items() if k != "period"}

    def scenario_row(self, scenario: Any) -> np.ndarray:
        return row(self.params, self.values(getattr(scenario, "goal", None)))


@register
class Rpp(_PathFollower):
    """Regulated Pure Pursuit: Nav2's RegulatedPurePursuitController for a
    diff-drive robot without its costmap heuristics (navigation2 a3a97043ee93;
    :mod:`wmrtrack.laws.rpp`), on a ``[reference] type = "path"``'s vertices,
    sampled every ``period`` with the controller server's path handling and
    ``[goal]``'s goal checker.  Parameter names and defaults are Nav2's.  On
    a torque-level plant its (v_c, omega_c) go to the velocity law held
    between samples, with zero derivatives (no feed-forward)."""

    type: Literal["rpp"] = "rpp"
    period: float = _positive("the control period: Nav2's 1 / controller_frequency [s]", 0.05)
    max_linear_vel: float = _positive("desired_linear_vel, the cruise speed [m/s]", 0.5)
    min_linear_vel: float = Field(default=-0.5, le=0, description="the window's lowest speed [m/s]")
    max_angular_vel: float = _positive("the dynamic window's highest turn rate [rad/s]", 2.5)
    min_angular_vel: float = Field(default=-2.5, le=0, description="the window's lowest turn rate [rad/s]")
    max_linear_accel: float = _positive("the dynamic window's acceleration [m/s^2]", 2.5)
    max_linear_decel: float = Field(default=-2.5, lt=0, description="the window's deceleration [m/s^2]")
    max_angular_accel: float = _positive(
        "rotate-to-heading's and the window's angular acceleration [rad/s^2]", 3.2
    )
    max_angular_decel: float = Field(default=-3.2, lt=0, description="angular deceleration [rad/s^2]")
    lookahead_dist: float = _positive("the fixed lookahead [m]", 0.6)
    min_lookahead_dist: float = _positive("the velocity-scaled lookahead's floor [m]", 0.3)
    max_lookahead_dist: float = _positive("the velocity-scaled lookahead's ceiling [m]", 0.9)
    lookahead_time: float = _positive("the velocity-scaled lookahead: |v| times this [s]", 1.5)
    use_velocity_scaled_lookahead_dist: bool = Field(default=False, description="lookahead |v| t")
    lookahead_rule: Literal["arc", "euclidean"] = Field(
        default="arc",
        description='the carrot: "arc" length along the path from the nearest vertex (a3a97043ee93), '
        '"euclidean" the first vertex at straight-line distance >= L (Jazzy, Kilted)',
    )
    use_fixed_curvature_lookahead: bool = Field(default=False, description="curvature from a second carrot")
    curvature_lookahead_dist: float = _positive("the second carrot's distance [m]", 0.6)
    interpolate_curvature_after_goal: bool = Field(
        default=False, description="the second carrot beyond the goal on the last segment's line"
    )
    rotate_to_heading_angular_vel: float = _positive("rotate-to-heading's turn rate [rad/s]", 1.8)
    rotate_to_heading_min_angle: float = _positive("rotate to the path beyond this bearing [rad]", 0.785)
    use_rotate_to_heading: bool = Field(default=True, description="rotate in place (path, goal)")
    approach_velocity_scaling_dist: float = Field(
        default=0.6, ge=0, description="slow down when the local plan is shorter [m]"
    )
    min_approach_linear_velocity: float = Field(default=0.05, ge=0, description="the approach's floor [m/s]")
    use_regulated_linear_velocity_scaling: bool = Field(default=True, description="slow down in tight turns")
    regulated_linear_scaling_min_radius: float = _positive("slow down below this turn radius [m]", 0.9)
    regulated_linear_scaling_min_speed: float = Field(
        default=0.25, ge=0, description="the curvature regulation's floor [m/s]"
    )
    allow_reversing: bool = Field(default=False, description="drive backwards to a carrot behind")
    use_dynamic_window: bool = Field(default=False, description="Dynamic Window Pure Pursuit")
    max_robot_pose_search_dist: _SearchDist = 1.5  # the controller server's path handling
    prune_distance: _PruneDistance = 2.0
    min_x_velocity_threshold: _SpeedThreshold = 1e-4
    min_theta_velocity_threshold: _TurnThreshold = 1e-4

    kernel: ClassVar[Any] = _rpp_steer
    params: ClassVar[Any] = _rpp.RPP
    state: ClassVar[Any] = _rpp.RPP_STATE

    @model_validator(mode="after")
    def _lookahead_order(self) -> Rpp:
        if self.min_lookahead_dist > self.max_lookahead_dist:
            raise ValueError(
                f"min_lookahead_dist = {self.min_lookahead_dist:g} m exceeds max_lookahead_dist = "
                f"{self.max_lookahead_dist:g} m"
            )
        return self

    def values(self, goal: Any = None) -> dict[str, float]:
        """The :data:`~wmrtrack.laws.rpp.RPP` row's values, ``goal`` a ``[goal]`` (default: Nav2's)."""
        own = {n: getattr(self, n) for n in type(self).model_fields if n != "type"}
        own["lookahead_rule"] = _rpp.RULES[self.lookahead_rule]
        g = self.goal_keys(goal)
        return {
            **{k: float(v) for k, v in _rpp.DEFAULTS.items()},
            **{k: float(v) for k, v in own.items()},
            **{k: float(v) for k, v in g.items()},
        }

    def sample_period(self) -> float:
        return self.period

    def commands(
        self,
        ref_row: np.ndarray,
        x: float,
        y: float,
        theta: float,
        v: float,
        omega: float,
        params: np.ndarray | None = None,
    ) -> tuple[float, ...]:
        """Before its first sample RPP commands rest: (0, 0, 0, 0, 0) (the
        gain rule then takes the initial velocities as the errors)."""
        return 0, 0.0, 0.0, 0.0, 0.0

    def state_row(self) -> np.ndarray:
        return _rpp.state_row()


@njit(cache=True, inline="always")
def _mppi_steer(ref, x, y, th, v, w, e1, e2, e3, P, i):
    """MPPI's continuous entry: never evaluated (a sampled law's commands are held)."""
    return 0, 0.0, 0.0, 0.0, 0.0


_MPPI_SEED = int(_mppi.MPPI.seed)  # the column of MPPI's root seed


@njit(cache=True, inline="always", error_model="numpy")
def _mppi_sampler(path, n, x, y, th, v, w, P, i, S, j, buf, stream):
    mode, vc, wc = _mppi.mppi_sample(path, n, x, y, th, v, w, P, i, S, j, buf, P[i, _MPPI_SEED], stream)
    if mode == _mppi.GOAL:
        return GOAL_REACHED, vc, wc
    return (0 if mode == _mppi.TRACK else UNDEFINED), vc, wc


SAMPLERS[_mppi_steer.py_func] = _mppi_sampler


def _weight(description: str, default: float) -> Any:
    return Field(default=default, ge=0, description=description)


@register
class Mppi(_PathFollower):
    """MPPI: Nav2's MPPIController with the DiffDrive motion model
    (navigation2 a3a97043ee93; :mod:`wmrtrack.laws.mppi`) and the
    costmap-free critics of nav2_params.yaml, on a ``[reference] type =
    "path"``'s vertices, sampled every ``model_dt`` with the controller
    server's path handling and ``[goal]``'s goal checker.  Parameter names
    and defaults are Nav2's (nav2_params.yaml where it sets one), critic
    parameters flat as ``<critic>_<name>``.  Its noise is keyed on
    (``seed``, the robot's random stream, the cycle).  On a torque-level
    plant its held (v_c, omega_c) go to the velocity law with zero
    derivatives (no feed-forward)."""

    type: Literal["mppi"] = "mppi"
    period: float | None = Field(
        default=None, gt=0, description="the control period [s]; must equal model_dt (default: model_dt)"
    )
    seed: int = Field(default=0, ge=0, description="the root seed of the sampled noise")
    time_steps: int = Field(
        default=56, ge=1, le=57, description="the rollouts' steps (sets the state row: at most 57)"
    )
    model_dt: float = _positive("the rollouts' step [s]", 0.05)
    batch_size: int = Field(default=2000, ge=2, description="the sampled control sequences per cycle")
    vx_std: float = _positive("the noise's standard deviation on v [m/s]", 0.2)
    wz_std: float = _positive("the noise's standard deviation on omega [rad/s]", 0.4)
    temperature: float = _positive("the softmax's temperature", 0.3)
    gamma: float = Field(default=0.015, ge=0, description="the control cost's weight")
    vx_max: float = _positive("the highest speed [m/s]", 0.5)
    vx_min: float = Field(default=-0.35, le=0, description="the lowest speed [m/s]")
    wz_max: float = _positive("the highest turn rate [rad/s]", 1.9)
    ax_max: float = _positive("the highest acceleration [m/s^2]", 3.0)
    ax_min: float = Field(default=-3.0, le=0, description="the highest deceleration [m/s^2]")
    az_max: float = _positive("the highest angular acceleration [rad/s^2]", 3.5)
    regenerate_noises: bool = Field(default=True, description="new noise every cycle")
    sgf_order: Literal[1, 2] = Field(default=2, description="the Savitzky-Golay filter's order")
    constraint_cost_weight: float = _weight("ConstraintCritic's weight", 4.0)
    goal_cost_weight: float = _weight("GoalCritic's weight", 5.0)
    goal_threshold_to_consider: float = _weight("GoalCritic acts within this of the goal [m]", 1.4)
    goal_angle_cost_weight: float = _weight("GoalAngleCritic's weight", 3.0)
    goal_angle_threshold_to_consider: float = _weight("GoalAngleCritic acts within this [m]", 0.5)
    prefer_forward_cost_weight: float = _weight("PreferForwardCritic's weight", 5.0)
    prefer_forward_threshold_to_consider: float = _weight("PreferForwardCritic stops within this [m]", 0.5)
    path_align_cost_weight: float = _weight("PathAlignCritic's weight", 14.0)
    path_align_offset_from_furthest: int = Field(
        default=20, ge=0, description="PathAlignCritic acts from this many vertices reached"
    )
    path_align_trajectory_point_step: int = Field(
        default=4, ge=1, description="PathAlignCritic scores every this many rollout points"
    )
    path_align_threshold_to_consider: float = _weight("PathAlignCritic stops within this [m]", 0.5)
    path_follow_cost_weight: float = _weight("PathFollowCritic's weight", 5.0)
    path_follow_offset_from_furthest: int = Field(
        default=5, ge=0, description="PathFollowCritic's target: this many vertices past the furthest"
    )
    path_follow_threshold_to_consider: float = _weight("PathFollowCritic stops within this [m]", 1.4)
    path_angle_cost_weight: float = _weight("PathAngleCritic's weight", 2.0)
    path_angle_offset_from_furthest: int = Field(
        default=4, ge=0, description="PathAngleCritic's target: this many vertices past the furthest"
    )
    path_angle_threshold_to_consider: float = _weight("PathAngleCritic stops within this [m]", 0.5)
    path_angle_max_angle_to_furthest: float = _weight("PathAngleCritic acts beyond this bearing [rad]", 1.0)
    max_robot_pose_search_dist: _SearchDist = 1.5  # the controller server's path handling
    prune_distance: _PruneDistance = 2.0
    min_x_velocity_threshold: _SpeedThreshold = 1e-4
    min_theta_velocity_threshold: _TurnThreshold = 1e-4

    kernel: ClassVar[Any] = _mppi_steer
    params: ClassVar[Any] = _mppi.MPPI
    state: ClassVar[Any] = _mppi.MPPI_STATE

    @model_validator(mode="after")
    def _the_row(self) -> Mppi:
        self.values()  # mppi.params_row's rules across keys (period = model_dt, vx_min <= vx_max)
        return self

    def values(self, goal: Any = None) -> dict[str, float]:
        """The :data:`~wmrtrack.laws.mppi.MPPI` row's values, ``goal`` a ``[goal]`` (default: Nav2's)."""
        own = {n: getattr(self, n) for n in type(self).model_fields if n not in ("type", "period")}
        if self.period is not None:
            own["period"] = self.period
        g = self.goal_keys(goal)
        merged = {k: float(v) for k, v in {**own, **g}.items()}
        return dict(zip(names(self.params), _mppi.params_row(**merged).tolist()))

    def sample_period(self) -> float:
        return self.model_dt if self.period is None else self.period

    def commands(
        self,
        ref_row: np.ndarray,
        x: float,
        y: float,
        theta: float,
        v: float,
        omega: float,
        params: np.ndarray | None = None,
    ) -> tuple[float, ...]:
        """The reference's own (v_d, omega_d) with zero derivatives: a cycle of
        batch_size x time_steps rollouts is not run from Python (the gain rule
        and the start-pose check take these)."""
        return 0, float(ref_row[3]), float(ref_row[4]), 0.0, 0.0

    def state_row(self) -> np.ndarray:
        return _mppi.state_row(self.time_steps)

    def scratch_size(self, path_rows: int) -> int:
        return _mppi.scratch_size(self.params_row()[None, :], 0, path_rows)
