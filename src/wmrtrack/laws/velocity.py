"""Velocity (dynamic) laws: (v, omega, commands, own state) -> (u1, u2).

A velocity law is a :class:`VelocityLaw` config with a compiled ``kernel``

    kernel(ref, v_c, omega_c, v_c_dot, omega_c_dot, v, omega, z1, z2, P, i)
        -> (u1, u2, s1, s2, z1_dot, z2_dot)

``u1 = tau_L + tau_R`` and ``u2 = tau_R - tau_L`` [N m] (see ``model.kinematics``);
``s1, s2`` are the law's sliding (or error) variables, reported for plots;
``z1, z2`` are the law's own states (the integrals of Eq 11 for ISMC),
explicit and integrated by the engine with the robot.  ``P[i]`` is robot
``i``'s row of :meth:`VelocityLaw.params_row`, built with the controller's
*nominal* robot (``[robot]``), which may differ from the simulated plant.

New laws subclass :class:`VelocityLaw` and register with :func:`register`.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal, TypeVar

import numpy as np
from pydantic import Field, field_validator

from wmrtrack.compile import pmath
from wmrtrack.jit import njit
from wmrtrack.laws.switching import SWITCH_CODES, switch
from wmrtrack.model.config import Config, register_type
from wmrtrack.model.layout import layout, row
from wmrtrack.model.robot import Robot

VELOCITY_LAWS: dict[str, type[VelocityLaw]] = {}


_L = TypeVar("_L", bound="VelocityLaw")


def register(cls: type[_L]) -> type[_L]:
    """Class decorator: make a velocity law available by its ``type`` name (a name
    taken by another class is refused)."""
    return register_type(VELOCITY_LAWS, cls, "velocity law")


class VelocityLaw(Config):
    """Base of velocity-law configurations."""

    kernel: ClassVar[Any] = None
    """The compiled law (a numba function, or :func:`wmrtrack.jit.njit`'s)."""
    params: ClassVar[Any] = None
    """The :func:`~wmrtrack.model.layout.layout` of ``kernel``'s parameter row."""

    @property
    def uses_rule(self) -> bool:
        """Whether a gain is still to be chosen from the initial errors (:meth:`resolve`)."""
        return False

    def resolve(self, v_e0: float, omega_e0: float) -> VelocityLaw:
        """Fix any gain chosen by a rule from the initial velocity errors."""
        return self

    def values(self, robot: Robot) -> dict[str, float]:
        """The value of each column of :attr:`params`, designed for nominal ``robot``."""
        raise NotImplementedError

    def params_row(self, robot: Robot) -> np.ndarray:
        """Per-robot parameter row for ``kernel``, designed for nominal ``robot``."""
        return row(self.params, self.values(robot))

    def gains(self) -> dict[str, float]:
        """The law's gains, as reported in ``metrics.json``."""
        raise NotImplementedError


def switching_gain_rule(e0: float, c: float, d_max: float = 0.0) -> float:
    """Eq 21-22: k = |d_max| + |e(0)| sin(pi/2 - atan c) = |d_max| + |e(0)| cos(atan c).

    ``e0`` is the initial velocity error (v_e(0) or omega_e(0)), ``c`` the
    slope of the integral sliding surface (Eq 11).
    """
    return abs(d_max) + abs(e0) * pmath.cos(pmath.atan(c))


ISMC_PARAMS = layout("ISMCParams", "c1 c2 k1 k2 eps1 eps2 alpha beta omega_d_dot switching")
"""alpha, beta of the nominal robot; omega_d_dot 1 or 0 (weight of the third
path derivative in omega_c'); switching a :data:`SWITCH_CODES` value."""


@njit(cache=True, inline="always")
def _ismc(ref, vc, wc, vc_dot, wc_dot, v, w, z1, z2, P, i):
    c1 = P[i, ISMC_PARAMS.c1]
    c2 = P[i, ISMC_PARAMS.c2]
    k1 = P[i, ISMC_PARAMS.k1]
    k2 = P[i, ISMC_PARAMS.k2]
    eps1 = P[i, ISMC_PARAMS.eps1]
    eps2 = P[i, ISMC_PARAMS.eps2]
    alpha = P[i, ISMC_PARAMS.alpha]
    beta = P[i, ISMC_PARAMS.beta]
    wdd_weight = P[i, ISMC_PARAMS.omega_d_dot]
    mode = P[i, ISMC_PARAMS.switching]
    ve = v - vc  # Eq 10
    we = w - wc
    s1 = ve + c1 * z1  # Eq 11, z = integral of the velocity error
    s2 = we + c2 * z2
    wc_dot_used = wc_dot - (1.0 - wdd_weight) * ref[6]
    # reciprocals written out: the engine computes them once per robot, and so
    # every caller of the kernel gets the same numbers
    u1 = (vc_dot - c1 * ve - k1 * switch(s1, eps1, mode)) * (1.0 / alpha)  # Eq 17-18
    u2 = (wc_dot_used - c2 * we - k2 * switch(s2, eps2, mode)) * (1.0 / beta)
    return u1, u2, s1, s2, ve, we


Gain = float | Literal["rule"]


@register
class ISMC(VelocityLaw):
    """Integral sliding-mode velocity law, Eq 11-18, gains by Eq 21-22.

    s_i = e_i + c_i * integral(e_i) with e = (v - v_c, omega - omega_c);
    u1 = (v_c' - c1 v_e - k1 sw(s1/eps1)) / alpha,
    u2 = (omega_c' - c2 omega_e - k2 sw(s2/eps2)) / beta,
    sw = sat (Eq 18, default), sign (Eq 16) or tanh.
    """

    type: Literal["ismc"] = "ismc"
    c1: float = Field(default=0.5, gt=0, description="slope of s1 [1/s]")
    c2: float = Field(default=1.0, gt=0, description="slope of s2 [1/s]")
    k1: Gain = Field(default="rule", description='switching gain on s1 [m/s^2], or "rule" (Eq 21-22)')
    k2: Gain = Field(default="rule", description='switching gain on s2 [rad/s^2], or "rule" (Eq 21-22)')
    d1_max: float = Field(
        default=0.0, ge=0, description="bound on the disturbance of v' used by the rule [m/s^2]"
    )
    d2_max: float = Field(
        default=0.0, ge=0, description="bound on the disturbance of omega' used by the rule [rad/s^2]"
    )
    eps1: float = Field(default=0.01, gt=0, description="boundary layer of s1 (Eq 18) [m/s]")
    eps2: float = Field(default=0.05, gt=0, description="boundary layer of s2 (Eq 18) [rad/s]")
    switching: Literal["sat", "sign", "tanh"] = Field(default="sat", description="switching function")
    omega_d_dot: bool = Field(
        default=True,
        description="feed omega_d' (third path derivative) forward in omega_c'; "
        "false reproduces Table 1's nominal row (NOTES)",
    )

    kernel: ClassVar[Any] = _ismc

    @field_validator("k1", "k2")
    @classmethod
    def _gain_not_negative(cls, value):
        # 0 is what the rule gives with no initial error and no disturbance bound
        # (a sampled law that starts at rest): no switching term, and a run's
        # scenario.toml that says so must load again
        if value != "rule" and not value >= 0:
            raise ValueError('must be >= 0 or "rule"')
        return value

    @property
    def uses_rule(self) -> bool:
        return self.k1 == "rule" or self.k2 == "rule"

    def resolve(self, v_e0: float, omega_e0: float) -> VelocityLaw:
        k1 = switching_gain_rule(v_e0, self.c1, self.d1_max) if self.k1 == "rule" else self.k1
        k2 = switching_gain_rule(omega_e0, self.c2, self.d2_max) if self.k2 == "rule" else self.k2
        return self.model_copy(update={"k1": float(k1), "k2": float(k2)})

    def _numeric(self, name):
        value = getattr(self, name)
        if value == "rule":
            raise ValueError(f'{name} is still "rule": call resolve() first')
        return float(value)

    params: ClassVar[Any] = ISMC_PARAMS

    def values(self, robot: Robot) -> dict[str, float]:
        return {
            "c1": self.c1,
            "c2": self.c2,
            "k1": self._numeric("k1"),
            "k2": self._numeric("k2"),
            "eps1": self.eps1,
            "eps2": self.eps2,
            "alpha": robot.alpha,
            "beta": robot.beta,
            "omega_d_dot": 1.0 if self.omega_d_dot else 0.0,
            "switching": SWITCH_CODES[self.switching],
        }

    def gains(self) -> dict[str, float]:
        return {
            "k1": self._numeric("k1"),
            "k2": self._numeric("k2"),
            "c1": self.c1,
            "c2": self.c2,
            "eps1": self.eps1,
            "eps2": self.eps2,
        }


CTC_PARAMS = layout("CTCParams", "kl_m ka_i alpha beta w_der w_cmd")
"""k_l/M, k_a/I, alpha, beta of the nominal robot; the weights of the derivative
feed-forward (v_c', omega_c') and of the command itself (Eq 23 as printed)."""


@njit(cache=True, inline="always")
def _ctc(ref, vc, wc, vc_dot, wc_dot, v, w, z1, z2, P, i):
    kl_m = P[i, CTC_PARAMS.kl_m]
    ka_i = P[i, CTC_PARAMS.ka_i]
    alpha = P[i, CTC_PARAMS.alpha]
    beta = P[i, CTC_PARAMS.beta]
    w_der = P[i, CTC_PARAMS.w_der]
    w_cmd = P[i, CTC_PARAMS.w_cmd]
    ve = v - vc
    we = w - wc
    acc_v = w_der * vc_dot + w_cmd * vc - kl_m * ve  # Eq 23 (NOTES item 5)
    acc_w = w_der * wc_dot + w_cmd * wc - ka_i * we
    return acc_v * (1.0 / alpha), acc_w * (1.0 / beta), ve, we, 0.0, 0.0


_CTC_FEEDFORWARD = {"derivative": (1.0, 0.0), "as_printed": (0.0, 1.0), "none": (0.0, 0.0)}


@register
class CTC(VelocityLaw):
    """Computed-torque velocity law, Eq 23 with NOTES item 5:

    alpha u1 = v_c' + (k_l/M)(v_c - v),  beta u2 = omega_c' + (k_a/I)(omega_c - omega),

    with the controller's nominal M, I, alpha, beta.  ``feedforward``:
    "derivative" (v_c', omega_c', default), "as_printed" (v_c, omega_c in
    their place, Eq 23 as the paper prints it) or "none".
    """

    type: Literal["ctc"] = "ctc"
    k_l: float = Field(default=45.0, gt=0, description="linear gain [kg/s]; the error pole is k_l/M")
    k_a: float = Field(default=25.0, gt=0, description="angular gain [kg m^2/s]; the error pole is k_a/I")
    feedforward: Literal["derivative", "as_printed", "none"] = Field(
        default="derivative", description="what Eq 23 feeds forward"
    )

    kernel: ClassVar[Any] = _ctc

    params: ClassVar[Any] = CTC_PARAMS

    def values(self, robot: Robot) -> dict[str, float]:
        wd, wc = _CTC_FEEDFORWARD[self.feedforward]
        return {
            "kl_m": self.k_l / robot.mass,
            "ka_i": self.k_a / robot.inertia,
            "alpha": robot.alpha,
            "beta": robot.beta,
            "w_der": wd,
            "w_cmd": wc,
        }

    def gains(self) -> dict[str, float]:
        return {"k_l": self.k_l, "k_a": self.k_a}


ST_PARAMS = layout("SuperTwistingParams", "c1 c2 lambda1 lambda2 w1 w2 alpha beta")


@njit(cache=True, inline="always")
def _super_twisting(ref, vc, wc, vc_dot, wc_dot, v, w, z1, z2, P, i):
    c1 = P[i, ST_PARAMS.c1]
    c2 = P[i, ST_PARAMS.c2]
    lam1 = P[i, ST_PARAMS.lambda1]
    lam2 = P[i, ST_PARAMS.lambda2]
    w1 = P[i, ST_PARAMS.w1]
    w2 = P[i, ST_PARAMS.w2]
    alpha = P[i, ST_PARAMS.alpha]
    beta = P[i, ST_PARAMS.beta]
    s1 = v - vc  # the sliding variables are the velocity errors (Eq 10)
    s2 = w - wc
    g1 = switch(s1, 1.0, 0.0)  # sign(s)
    g2 = switch(s2, 1.0, 0.0)
    u1 = (vc_dot - c1 * s1 - lam1 * math.sqrt(abs(s1)) * g1 + z1) * (1.0 / alpha)
    u2 = (wc_dot - c2 * s2 - lam2 * math.sqrt(abs(s2)) * g2 + z2) * (1.0 / beta)
    return u1, u2, s1, s2, -w1 * g1, -w2 * g2


@register
class SuperTwisting(VelocityLaw):
    """Super-twisting (second-order sliding mode, Levant 1993) velocity law,
    with a linear term, on the velocity errors s = (v - v_c, omega - omega_c):

    u1 = (v_c' - c1 s1 - lambda1 |s1|^(1/2) sign(s1) + nu1) / alpha,  nu1' = -W1 sign(s1),

    and likewise u2 with beta; nu1, nu2 are the law's states z1, z2.  The
    control is continuous (the sign enters only through the integral nu).
    In closed loop with the nominal robot s' = -c s - lambda |s|^(1/2) sign(s)
    + nu + d; for c = 0, s and s' reach zero in finite time if |d'| <= L < W
    and lambda is large enough (e.g. lambda = 1.5 sqrt(L), W = 1.1 L).  The
    sliding variable is v_e itself, not Eq 11's integral surface: nu takes
    the law's two states.  Defaults keep lambda^2 >= 8 W, which avoids
    step-scale chattering (docs/controllers.md).
    """

    type: Literal["super_twisting"] = "super_twisting"
    c1: float = Field(default=0.5, ge=0, description="linear gain on s1 [1/s]")
    c2: float = Field(default=1.0, ge=0, description="linear gain on s2 [1/s]")
    lambda1: float = Field(default=2.0, gt=0, description="gain on |s1|^(1/2) [m^(1/2)/s^(3/2)]")
    lambda2: float = Field(default=2.0, gt=0, description="gain on |s2|^(1/2) [rad^(1/2)/s^(3/2)]")
    w1: float = Field(default=0.5, gt=0, description="W1, rate of nu1 [m/s^3]")
    w2: float = Field(default=0.5, gt=0, description="W2, rate of nu2 [rad/s^3]")

    kernel: ClassVar[Any] = _super_twisting

    params: ClassVar[Any] = ST_PARAMS

    def values(self, robot: Robot) -> dict[str, float]:
        return {
            "c1": self.c1,
            "c2": self.c2,
            "lambda1": self.lambda1,
            "lambda2": self.lambda2,
            "w1": self.w1,
            "w2": self.w2,
            "alpha": robot.alpha,
            "beta": robot.beta,
        }

    def gains(self) -> dict[str, float]:
        return {
            "c1": self.c1,
            "c2": self.c2,
            "lambda1": self.lambda1,
            "lambda2": self.lambda2,
            "w1": self.w1,
            "w2": self.w2,
        }


PI_PARAMS = layout("PIParams", "kp_v ki_v kp_omega ki_omega alpha beta feedforward")


@njit(cache=True, inline="always")
def _pi(ref, vc, wc, vc_dot, wc_dot, v, w, z1, z2, P, i):
    kp1 = P[i, PI_PARAMS.kp_v]
    ki1 = P[i, PI_PARAMS.ki_v]
    kp2 = P[i, PI_PARAMS.kp_omega]
    ki2 = P[i, PI_PARAMS.ki_omega]
    alpha = P[i, PI_PARAMS.alpha]
    beta = P[i, PI_PARAMS.beta]
    ff = P[i, PI_PARAMS.feedforward]
    ve = v - vc
    we = w - wc
    u1 = (ff * vc_dot - kp1 * ve - ki1 * z1) * (1.0 / alpha)
    u2 = (ff * wc_dot - kp2 * we - ki2 * z2) * (1.0 / beta)
    return u1, u2, ve, we, ve, we


@register
class PI(VelocityLaw):
    """Plain PI velocity loop, the baseline:

    u1 = (ff v_c' - Kp_v v_e - Ki_v integral(v_e)) / alpha,
    u2 = (ff omega_c' - Kp_omega omega_e - Ki_omega integral(omega_e)) / beta,

    with v_e = v - v_c, omega_e = omega - omega_c (Eq 10), the integrals
    the law's states z1, z2, ff = 1 with ``feedforward`` (else 0).  With the
    nominal robot each error obeys e'' + Kp e' + Ki e = (ff - 1) (command)'';
    the defaults put both poles at -5 1/s.
    """

    type: Literal["pi"] = "pi"
    kp_v: float = Field(default=10.0, gt=0, description="Kp_v [1/s]")
    ki_v: float = Field(default=25.0, ge=0, description="Ki_v [1/s^2]")
    kp_omega: float = Field(default=10.0, gt=0, description="Kp_omega [1/s]")
    ki_omega: float = Field(default=25.0, ge=0, description="Ki_omega [1/s^2]")
    feedforward: bool = Field(default=False, description="add v_c', omega_c' (model-based feed-forward)")

    kernel: ClassVar[Any] = _pi

    params: ClassVar[Any] = PI_PARAMS

    def values(self, robot: Robot) -> dict[str, float]:
        return {
            "kp_v": self.kp_v,
            "ki_v": self.ki_v,
            "kp_omega": self.kp_omega,
            "ki_omega": self.ki_omega,
            "alpha": robot.alpha,
            "beta": robot.beta,
            "feedforward": 1.0 if self.feedforward else 0.0,
        }

    def gains(self) -> dict[str, float]:
        return {"kp_v": self.kp_v, "ki_v": self.ki_v, "kp_omega": self.kp_omega, "ki_omega": self.ki_omega}
