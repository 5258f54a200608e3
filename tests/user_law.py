"""A velocity law defined outside wmrtrack, as a user would write one in
their own module: a config class, a layout, a compiled kernel, one
registration.  Tests import it by name so its kernel is cached like the
package's own."""

from typing import ClassVar, Literal

from numba import njit
from pydantic import Field

from wmrtrack.engine.layout import layout
from wmrtrack.laws import VelocityLaw, register_velocity_law

DAMPED = layout("DampedParams", "gain alpha beta")


@njit(cache=True, inline="always")
def damped_kernel(ref, vc, wc, vc_dot, wc_dot, v, w, z1, z2, P, i):
    """u = (command rate - gain * error) / input gain: a proportional loop
    with feed-forward; no states of its own."""
    g = P[i, DAMPED.gain]
    ve = v - vc
    we = w - wc
    return ((vc_dot - g * ve) / P[i, DAMPED.alpha], (wc_dot - g * we) / P[i, DAMPED.beta],
            ve, we, 0.0, 0.0)


@register_velocity_law
class Damped(VelocityLaw):
    """u1 = (v_c' - gain v_e) / alpha, u2 = (omega_c' - gain omega_e) / beta."""

    type: Literal["damped"] = "damped"
    gain: float = Field(4.0, gt=0, description="gain on the velocity errors [1/s]")

    kernel: ClassVar = damped_kernel
    params: ClassVar = DAMPED

    def values(self, robot):
        return {"gain": self.gain, "alpha": robot.alpha, "beta": robot.beta}

    def gains(self):
        return {"gain": self.gain}
