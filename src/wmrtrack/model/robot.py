"""Robot parameters (M, I, r, L, f_f, tau_f) and the derived alpha, beta (Eq 3, Eq 13)."""

from __future__ import annotations

from pydantic import Field

from wmrtrack.model.config import Config


class Robot(Config):
    """Physical parameters of a differential-drive robot.

    ``alpha`` and ``beta`` (the input gains of Eq 13) are derived, never stored.
    """

    mass: float = Field(default=9.0, gt=0, description="M, total mass [kg]")
    inertia: float = Field(
        default=5.0, gt=0, description="I, moment of inertia about the vertical axis [kg m^2]"
    )
    wheel_radius: float = Field(default=1.0, gt=0, description="r, wheel radius [m]")
    half_axle: float = Field(default=0.5, gt=0, description="L, half the axle length (axle 2L) [m]")
    friction_force: float = Field(default=0.0, description="f_f of Eq 3, a constant force on the body [N]")
    friction_torque: float = Field(
        default=0.0, description="tau_f of Eq 3, a constant torque on the body [N m]"
    )
    from_plant: bool | None = Field(
        default=None,
        description="true: M, I, r, L are the simulated robot's "
        '(a [plant] type = "mujoco", wheel spin inertia included)',
    )

    @property
    def alpha(self) -> float:
        """alpha = 1/(M r): v' per unit of u1 [1/(kg m)]."""
        return 1.0 / (self.mass * self.wheel_radius)

    @property
    def beta(self) -> float:
        """beta = L/(I r): omega' per unit of u2 [1/(kg m^2)]."""
        return self.half_axle / (self.inertia * self.wheel_radius)

    def plant_values(self) -> dict[str, float]:
        """The :data:`PLANT_FIELDS` columns of the engine's plant table."""
        return {f: getattr(self, f) for f in PLANT_FIELDS}


PLANT_FIELDS = ("mass", "inertia", "wheel_radius", "half_axle", "friction_force", "friction_torque")
