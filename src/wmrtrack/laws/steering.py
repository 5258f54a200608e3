"""Kinematic ("steering") laws: (pose, reference) -> (v_c, omega_c, v_c', omega_c').

A steering law is a :class:`SteeringLaw` config with a compiled ``kernel``

    kernel(ref, x, y, theta, v, omega, e1, e2, e3, P, i)
        -> (code, v_c, omega_c, v_c_dot, omega_c_dot)

``ref`` is one row of the engine's reference grid (``REF_COLUMNS`` then
cos(theta_d), sin(theta_d)); ``e1 = x - x_d``, ``e2 = y - y_d``,
``e3 = wrap(theta - theta_d)`` (world frame, as the paper defines them);
``P[i]`` is robot ``i``'s row of :meth:`SteeringLaw.params_row`.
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

from typing import Any, ClassVar, Literal, TypeVar

import numpy as np
from pydantic import Field, model_validator

from wmrtrack.compile import pmath
from wmrtrack.jit import njit
from wmrtrack.laws import rpp as _rpp
from wmrtrack.model.config import Config, register_type
from wmrtrack.model.layout import layout, row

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
def no_sample(path, n, x, y, th, v, w, P, i, S, j):
    """The sampler of a continuous law (never called: it has no period)."""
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
        law also reads other tables (:attr:`reads`; ``rpp``: ``[goal]``)."""
        return self.params_row()

    def state_row(self) -> np.ndarray:
        """A sampled law's state row at the start of a run (empty for a continuous law)."""
        return np.zeros(0)

    def commands(
        self, ref_row: np.ndarray, x: float, y: float, theta: float, v: float, omega: float
    ) -> tuple[float, ...]:
        """(code, v_c, omega_c, v_c', omega_c') at one state, from Python: the
        kernel's Python function, nothing compiled (the same arithmetic as the
        compiled kernel, on the same portable math, so the same numbers)."""
        from wmrtrack.model.angles import wrap

        sd, cd = pmath.sincos(float(ref_row[2]))
        ref = np.concatenate([ref_row[:7], [cd, sd]])
        e1, e2 = x - ref[0], y - ref[1]
        e3 = getattr(wrap, "py_func", wrap)(theta - ref[2])
        P = self.params_row()[None, :]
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
    s, c = pmath.sincos(th)
    # body-frame errors; (x_d - x, y_d - y) = -(e1, e2)
    xe = -(c * e1 + s * e2)
    ye = s * e1 - c * e2
    ce = c * cd + s * sd  # cos(theta_e), theta_e = theta_d - theta
    se = c * sd - s * cd  # sin(theta_e)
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


@njit(cache=True, inline="always")
def _rpp_steer(ref, x, y, th, v, w, e1, e2, e3, P, i):
    """RPP's continuous entry: never evaluated (a sampled law's commands are held)."""
    return 0, 0.0, 0.0, 0.0, 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _rpp_sampler(path, n, x, y, th, v, w, P, i, S, j):
    mode, vc, wc = _rpp.rpp_sample(path, n, x, y, th, v, w, P, i, S, j)
    return (GOAL_REACHED if mode == _rpp.GOAL else 0), vc, wc


SAMPLERS[_rpp_steer.py_func] = _rpp_sampler


def _positive(description: str, default: float) -> Any:
    return Field(default=default, gt=0, description=description)


@register
class Rpp(SteeringLaw):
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
    max_robot_pose_search_dist: float = _positive("the path handler's search window [m]", 1.5)
    prune_distance: float = _positive("the local plan's length [m]", 2.0)
    min_x_velocity_threshold: float = Field(default=1e-4, ge=0, description="|v| below: 0 [m/s]")
    min_theta_velocity_threshold: float = Field(
        default=1e-4, ge=0, description="odometry omega below this is 0 [rad/s]"
    )

    kernel: ClassVar[Any] = _rpp_steer
    params: ClassVar[Any] = _rpp.RPP
    state: ClassVar[Any] = _rpp.RPP_STATE
    reads: ClassVar[tuple[str, ...]] = ("steering", "goal")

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
        g = {} if goal is None else goal.model_dump()
        return {
            **{k: float(v) for k, v in _rpp.DEFAULTS.items()},
            **{k: float(v) for k, v in own.items()},
            **{k: float(v) for k, v in g.items()},
        }

    def scenario_row(self, scenario: Any) -> np.ndarray:
        return row(self.params, self.values(getattr(scenario, "goal", None)))

    def sample_period(self) -> float:
        return self.period

    def commands(
        self, ref_row: np.ndarray, x: float, y: float, theta: float, v: float, omega: float
    ) -> tuple[float, ...]:
        """Before its first sample RPP commands rest: (0, 0, 0, 0, 0) (the
        gain rule then takes the initial velocities as the errors)."""
        return 0, 0.0, 0.0, 0.0, 0.0

    def state_row(self) -> np.ndarray:
        return _rpp.state_row()
