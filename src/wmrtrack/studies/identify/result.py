"""The identified plant: :class:`Identification` (estimates, covariance,
intervals, predictions, the Eq 21-22 gains and :meth:`~Identification.to_scenario`)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from wmrtrack.scenario.scenario import Scenario
from wmrtrack.studies.identify.fit import EquationFit
from wmrtrack.studies.identify.spec import IdentifySpec

if TYPE_CHECKING:
    from wmrtrack.model.robot import Robot
    from wmrtrack.scenario.effects import FrictionSpec

UNITS = {
    "mass": "kg",
    "inertia": "kg m^2",
    "friction_force": "N",
    "friction_torque": "N m",
    "coulomb_force": "N",
    "coulomb_torque": "N m",
    "viscous_force": "N s/m",
    "viscous_torque": "N m s/rad",
}
"""Unit of each identified parameter (the scenario keys' units)."""


@dataclass(frozen=True)
class Motion:
    """The samples the fit used: times ``t`` [s], v [m/s], omega [rad/s] (measured
    or derived from poses), and the running torque integrals of u1/r and
    L u2/r [N s] at ``t``; samples from ``split`` on are held out."""

    t: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    force_integral: np.ndarray
    torque_integral: np.ndarray
    split: int
    velocities: str


@dataclass(frozen=True)
class Identification:
    """The plant of Eq 3 identified from a log.

    ``v_fit`` and ``omega_fit`` are the two equations' fits
    (:class:`~wmrtrack.studies.identify.fit.EquationFit`); ``wheel_radius``
    and ``half_axle`` [m] were taken as known; ``base`` is the scenario the
    identified tables replace in :meth:`to_scenario`.
    """

    v_fit: EquationFit
    omega_fit: EquationFit
    wheel_radius: float
    half_axle: float
    spec: IdentifySpec
    source: str
    base: Scenario
    motion: Motion
    hold: str
    notes: tuple[str, ...] = field(default=())

    # -- the numbers ---------------------------------------------------------

    @property
    def names(self) -> tuple[str, ...]:
        """The identified parameters, v equation first (scenario key names)."""
        return self.v_fit.names + self.omega_fit.names

    @property
    def estimates(self) -> dict[str, float]:
        """Estimate of each parameter (SI units, :data:`UNITS`)."""
        values = np.concatenate((self.v_fit.estimates, self.omega_fit.estimates))
        return {n: float(x) for n, x in zip(self.names, values)}

    @property
    def covariance(self) -> np.ndarray:
        """Covariance of :attr:`estimates` in :attr:`names` order (first order; the
        two equations are fitted apart, so it is block-diagonal)."""
        p, q = len(self.v_fit.names), len(self.omega_fit.names)
        out = np.zeros((p + q, p + q))
        out[:p, :p] = self.v_fit.covariance
        out[p:, p:] = self.omega_fit.covariance
        return out

    @property
    def intervals(self) -> dict[str, tuple[float, float]]:
        """``confidence`` interval (lo, hi) of each parameter (module ``fit``)."""
        rows = np.concatenate((self.v_fit.intervals, self.omega_fit.intervals))
        return {n: (float(lo), float(hi)) for n, (lo, hi) in zip(self.names, rows)}

    def value(self, name: str) -> float:
        """The estimate of ``name``, 0 for a term not fitted."""
        return self.estimates.get(name, 0.0)

    # -- predictions ------------------------------------------------------------

    def predict(
        self, params: dict[str, float] | None = None, horizon: float = 1.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, v, omega) predicted on the held-out samples by Eq 3 with
        ``params`` (default: the estimates; keys not given are 0, except mass
        and inertia, which are required) driven by the logged torques, from
        the measured v and omega at the start of every ``horizon`` seconds.

        The torque enters through its exact integral over each sample step;
        the friction terms are evaluated at the step's start (explicit Euler).
        """
        p = dict(self.estimates if params is None else params)
        m = self.motion
        s = m.split
        t = m.t[s:]
        if len(t) < 2:  # nothing held out (holdout = 0)
            return t, m.v[s:], m.omega[s:]
        out = []
        for speed, gain, names in (
            (m.v[s:], m.force_integral[s:], ("mass", "friction_force", "coulomb_force", "viscous_force")),
            (
                m.omega[s:],
                m.torque_integral[s:],
                ("inertia", "friction_torque", "coulomb_torque", "viscous_torque"),
            ),
        ):
            inv = 1.0 / p[names[0]]
            f, c, b = (p.get(n, 0.0) for n in names[1:])
            pred = np.empty_like(speed)
            anchor = t[0]
            pred[0] = speed[0]
            dg = np.diff(gain)
            h = np.diff(t)
            if c == 0.0 and b == 0.0:
                steps = (dg + f * h) * inv
                for a, z in _segments(t, horizon):
                    pred[a] = speed[a]
                    pred[a + 1 : z] = speed[a] + np.cumsum(steps[a : z - 1])
            else:
                x = speed[0]
                for k in range(len(t) - 1):
                    if t[k] - anchor >= horizon - 1e-12:
                        anchor = t[k]
                        x = speed[k]
                        pred[k] = x
                    sg = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
                    x = x + (dg[k] + (f - c * sg - b * x) * h[k]) * inv
                    pred[k + 1] = x
            out.append(pred)
        return t, out[0], out[1]

    def prediction_rms(
        self, params: dict[str, float] | None = None, horizon: float = 1.0
    ) -> tuple[float, float]:
        """RMS of measured minus :meth:`predict`\\ ed v [m/s] and omega [rad/s] on the held-out part."""
        _, v, w = self.predict(params, horizon)
        s = self.motion.split
        if len(v) < 2:
            return math.nan, math.nan
        dv = self.motion.v[s:] - v
        dw = self.motion.omega[s:] - w
        return float(np.sqrt(np.mean(dv * dv))), float(np.sqrt(np.mean(dw * dw)))

    # -- design quantities ---------------------------------------------------------

    def disturbance_bounds(self) -> tuple[float, float]:
        """(d1_max [m/s^2], d2_max [rad/s^2]) for the gain rule (Eq 21-22), the
        controller designed for the estimates and the plant anywhere in the intervals.

        d1_max = delta_M max|u1|/(r M) + (max|f_f| + c_f + b_f max|v|)/M_lo, with
        delta_M = max(M/M_lo - 1, 1 - M/M_hi) the relative error of alpha = 1/(M r)
        (Eq 13) over the interval, max|u1| the largest torque sum of the log, and
        each friction term at the end of its interval farthest from 0 (Coulomb
        and viscous at least 0); d2_max the same for omega with I, L u2/r and tau.
        """
        out = []
        iv = self.intervals
        m = self.motion
        for names, speed, gain in (
            (("mass", "friction_force", "coulomb_force", "viscous_force"), m.v, m.force_integral),
            (("inertia", "friction_torque", "coulomb_torque", "viscous_torque"), m.omega, m.torque_integral),
        ):
            est = self.value(names[0])
            lo, hi = iv[names[0]]
            delta = max(est / lo - 1.0, 1.0 - est / hi)
            accel = float(np.max(np.abs(np.diff(gain) / np.diff(m.t)))) / est  # max |u1|/(r M)
            f = max((abs(x) for x in iv.get(names[1], (0.0, 0.0))), default=0.0)
            c = max(0.0, iv.get(names[2], (0.0, 0.0))[1])
            b = max(0.0, iv.get(names[3], (0.0, 0.0))[1])
            out.append(delta * accel + (f + c + b * float(np.max(np.abs(speed)))) / lo)
        return out[0], out[1]

    def gains(self) -> dict[str, float]:
        """The switching gains of Eq 21-22 (``laws.velocity.switching_gain_rule``)
        for the identified nominal robot with :meth:`disturbance_bounds`, from
        the initial velocity errors of :attr:`base`'s ``[initial]`` state; ``base``'s
        ``[velocity]`` slopes c1, c2 when it is ISMC, else the paper's."""
        from wmrtrack.laws.velocity import ISMC
        from wmrtrack.reference.table import reference_table
        from wmrtrack.scenario.gains import resolve_velocity

        d1, d2 = self.disturbance_bounds()
        law = self.base.velocity if isinstance(self.base.velocity, ISMC) else ISMC()
        law = law.model_copy(update={"k1": "rule", "k2": "rule", "d1_max": d1, "d2_max": d2})
        sc = self.base.replace(velocity=law, robot=self.robot())
        table = reference_table(sc.reference.build(), 1, sc.simulation.dt, portable=False)
        resolved = resolve_velocity(sc, table[0])
        assert isinstance(resolved, ISMC)
        return {
            "k1": float(resolved.k1),
            "k2": float(resolved.k2),
            "c1": law.c1,
            "c2": law.c2,
            "d1_max": d1,
            "d2_max": d2,
        }

    # -- scenarios ----------------------------------------------------------------

    def robot(self) -> Robot:
        """The identified :class:`~wmrtrack.model.robot.Robot` (constant friction
        f_f, tau_f included; Coulomb and viscous terms are in :meth:`friction`)."""
        from wmrtrack.model.robot import Robot

        return Robot(
            mass=self.value("mass"),
            inertia=self.value("inertia"),
            wheel_radius=self.wheel_radius,
            half_axle=self.half_axle,
            friction_force=self.value("friction_force"),
            friction_torque=self.value("friction_torque"),
        )

    def friction(self) -> FrictionSpec | None:
        """The ``[friction]`` table of the estimates (None when no Coulomb or
        viscous term was fitted); a negative estimate is written as 0, the
        bound of the schema (see :attr:`notes`)."""
        from wmrtrack.scenario.effects import FrictionSpec

        keys = ("coulomb_force", "viscous_force", "coulomb_torque", "viscous_torque")
        if not any(k in self.names for k in keys):
            return None
        return FrictionSpec(**{k: max(0.0, self.value(k)) for k in keys if k in self.names})

    def vary(self) -> dict[str, dict[str, list[float]]]:
        """The ``[montecarlo.vary]`` box: each parameter uniform on its interval
        (Coulomb and viscous terms cut at 0)."""
        out: dict[str, dict[str, list[float]]] = {}
        for name, (lo, hi) in self.intervals.items():
            if name in ("mass", "inertia", "friction_force", "friction_torque"):
                out[f"plant.{name}"] = {"uniform": [lo, hi]}
            else:
                low = max(lo, 0.0)
                out[f"friction.{name}"] = {"uniform": [low, max(hi, low + 1e-12 * max(1.0, low))]}
        return out

    def montecarlo(self, samples: int | None = None, seed: int | None = None) -> dict[str, Any]:
        """The ``[montecarlo]`` table of :meth:`to_scenario`: :attr:`base`'s, its
        ``vary`` keys for the identified parameters (and the plant's mass and
        inertia scales) replaced by :meth:`vary`'s box; ``samples`` and ``seed``
        given, else :attr:`base`'s, else 1000 and 0."""
        mc = dict(self.base.extras.get("montecarlo") or {})
        ours = self.vary()
        drop = {"plant.mass_scale", "plant.inertia_scale", *ours}
        vary = {k: v for k, v in dict(mc.get("vary") or {}).items() if k not in drop}
        rest = {k: v for k, v in mc.items() if k not in ("samples", "seed", "vary")}
        return {
            "samples": samples if samples is not None else mc.get("samples", 1000),
            "seed": seed if seed is not None else mc.get("seed", 0),
            **rest,
            "vary": {**vary, **ours},
        }

    def to_scenario(self, samples: int | None = None, seed: int | None = None) -> Scenario:
        """:attr:`base` with the identified ``[robot]`` (the controller's nominal
        model), a ``[plant]`` of Eq 3 with the same values, the ``[friction]`` of
        the estimates, the switching gains of :meth:`gains` when the law is ISMC,
        and the ``[montecarlo]`` of :meth:`montecarlo`: runnable with
        ``wmrtrack run``, ``montecarlo`` and (with a ``[tune]`` table) ``tune``."""
        from wmrtrack.laws.velocity import ISMC
        from wmrtrack.scenario.tables import PlantSpec

        robot = self.robot()
        extras = dict(self.base.extras)
        extras.pop("identify", None)
        extras["montecarlo"] = self.montecarlo(samples, seed)
        changes: dict[str, Any] = {}
        if isinstance(self.base.velocity, ISMC):
            g = self.gains()
            changes["velocity"] = self.base.velocity.model_copy(
                update={k: g[k] for k in ("k1", "k2", "d1_max", "d2_max")}
            )
        return self.base.replace(
            robot=robot,
            plant=PlantSpec(
                mass=robot.mass,
                inertia=robot.inertia,
                wheel_radius=robot.wheel_radius,
                half_axle=robot.half_axle,
                friction_force=robot.friction_force,
                friction_torque=robot.friction_torque,
            ),
            friction=self.friction(),
            extras=extras,
            **changes,
        )

    def to_toml(self, samples: int | None = None, seed: int | None = None) -> str:
        """:meth:`to_scenario` as TOML (identified.toml), its ``[plant]`` with the values only."""
        import tomli_w

        sc = self.to_scenario(samples, seed)
        data = sc.to_dict()
        data["plant"] = self.robot().plant_values()
        head = (
            f"# The plant of Eq 3 identified from {self.source} by `wmrtrack identify`:\n"
            "# [robot] and [plant] hold the estimates, [montecarlo.vary] their "
            f"{100 * self.spec.confidence:g} % intervals.\n"
        )
        return head + tomli_w.dumps(data)

    def summary(self) -> dict[str, Any]:
        """Everything summary.json holds (JSON-ready)."""

        def fit_of(f: EquationFit) -> dict[str, Any]:
            return {
                "parameters": list(f.names),
                "windows": f.windows,
                "dof": f.dof,
                "condition_number": f.condition,
                "residual_rms": f.residual_rms,
                "theta": f.theta.tolist(),
                "theta_covariance": f.theta_covariance.tolist(),
            }

        rms_v, rms_w = self.prediction_rms()
        nominal = {"mass": self.base.robot.mass, "inertia": self.base.robot.inertia}
        nv, nw = self.prediction_rms(nominal)
        return {
            "source": self.source,
            "confidence": self.spec.confidence,
            "window": self.spec.window,
            "holdout": self.spec.holdout,
            "hold": self.hold,
            "velocities": self.motion.velocities,
            "wheel_radius": self.wheel_radius,
            "half_axle": self.half_axle,
            "estimates": self.estimates,
            "intervals": {k: list(v) for k, v in self.intervals.items()},
            "units": {n: UNITS[n] for n in self.names},
            "covariance": self.covariance.tolist(),
            "equations": {"v": fit_of(self.v_fit), "omega": fit_of(self.omega_fit)},
            "prediction_rms": {"v": rms_v, "omega": rms_w, "horizon": 1.0},
            "prediction_rms_scenario_robot": {"v": nv, "omega": nw, **nominal},
            "gains": _finite_or_none(self.gains()),
            "notes": list(self.notes),
        }


def _segments(t: np.ndarray, horizon: float) -> Iterator[tuple[int, int]]:
    """(start, end) index pairs of consecutive spans of ``horizon`` seconds."""
    n = len(t)
    a = 0
    while a < n:
        z = int(np.searchsorted(t, t[a] + horizon - 1e-12, side="left"))
        z = min(max(z, a + 1), n)
        yield a, z
        a = z


def _finite_or_none(d: dict[str, float]) -> dict[str, float | None]:
    return {k: (v if math.isfinite(v) else None) for k, v in d.items()}
