"""Kinematic ("steering") laws: (pose, reference) -> (v_c, omega_c, v_c', omega_c').

A steering law is a :class:`SteeringLaw` config with a compiled ``kernel``

    kernel(ref, x, y, theta, v, omega, e1, e2, e3, P, i)
        -> (code, v_c, omega_c, v_c_dot, omega_c_dot)

``ref`` is one row of the engine's reference grid (``REF_COLUMNS`` then
cos(theta_d), sin(theta_d)); ``e1 = x - x_d``, ``e2 = y - y_d``,
``e3 = wrap(theta - theta_d)`` (world frame, as the paper defines them);
``P[i]`` is robot ``i``'s row of :meth:`SteeringLaw.params_row`.
``code`` is 0, or :data:`SINGULAR` where the law is undefined at this pose.

New laws subclass :class:`SteeringLaw` and register with :func:`register`.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from numba import njit
from pydantic import Field

from .models import Config

__all__ = ["SteeringLaw", "Ailon", "STEERING_LAWS", "register", "SINGULAR", "COS_MIN"]

SINGULAR = 1
COS_MIN = 1e-6
"""|cos(theta)| below which Eq 7's v_c = (...)/cos(theta) is reported singular."""

STEERING_LAWS: dict[str, type["SteeringLaw"]] = {}


def register(cls):
    """Class decorator: make a steering law available by its ``type`` name."""
    STEERING_LAWS[cls.model_fields["type"].default] = cls
    return cls


class SteeringLaw(Config):
    """Base of steering-law configurations."""

    kernel: ClassVar = None

    def params_row(self) -> np.ndarray:
        """Per-robot parameter row handed to ``kernel``."""
        raise NotImplementedError

    def commands(self, ref_row, x, y, theta, v, omega):
        """(code, v_c, omega_c, v_c', omega_c') at one state, from Python."""
        from ._numeric import wrap

        ref = np.concatenate([ref_row[:7], [math.cos(ref_row[2]), math.sin(ref_row[2])]])
        e1, e2 = x - ref[0], y - ref[1]
        e3 = wrap(theta - ref[2])
        P = self.params_row()[None, :]
        return type(self).kernel(ref, x, y, theta, v, omega, e1, e2, e3, P, 0)


@njit(cache=True, inline="always")
def _ailon(ref, x, y, th, v, w, e1, e2, e3, P, i):
    gamma = P[i, 0]
    a = P[i, 1]
    b = P[i, 2]
    vd = ref[3]
    wd = ref[4]
    vd_dot = ref[5]
    wd_dot = ref[6]
    cd = ref[7]
    sd = ref[8]
    c = math.cos(th)
    s = math.sin(th)
    if abs(c) < COS_MIN:
        return SINGULAR, 0.0, 0.0, 0.0, 0.0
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

    Singular at cos(theta) = 0, reported with code SINGULAR.
    """

    type: Literal["ailon"] = "ailon"
    gamma: float = Field(1.0, gt=0, description="gain on e1 [1/s]")
    a: float = Field(2.0, gt=0, description="gain on e2 [1/(m s)]")
    b: float = Field(6.0, gt=0, description="gain on e3 [1/s]")

    kernel: ClassVar = _ailon

    def params_row(self) -> np.ndarray:
        return np.array([self.gamma, self.a, self.b], dtype=np.float64)
