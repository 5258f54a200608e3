"""The excitation scenario of ``wmrtrack identify --design``.

Identification needs what the logged torques can show: accelerations (for
M), turns that speed up and slow down (for I), both signs of v and omega
(Coulomb against a constant force), and a spread of speeds (viscous).  A
plant-side disturbance would not show in the logged torques, and the
integral sliding mode rejects matched disturbances by design, so the
excitation goes through the reference the controller tracks:

* x_d(t) = v0 (t + 0.4/w1 sin(w1 t) + 0.2/w2 sin(w2 t)): the forward speed
  sweeps between 0.4 v0 and 1.6 v0 (two incommensurate tones);
* y_d(t) = a / (2 pi f(t)) sin(phi(t)), a linear chirp with f(t) = f0 + k t
  from :data:`F0` to :data:`F1` Hz over the run: the yaw rate omega_d sweeps
  in frequency and changes sign every half period;
* the robot starts 3 v0 / gamma ahead of the reference, at rest: the steering
  law first drives it backwards (v < 0), then forwards, so v takes both signs.

The heading of the reference stays within about 40 degrees of the x axis,
away from the 1/cos(theta) singularity of Eq 7.
"""

from __future__ import annotations

import math
from pathlib import Path

from wmrtrack.scenario.scenario import Scenario, parse_scenario
from wmrtrack.scenario.tables import PlantSpec

V0 = 0.8
"""Mean forward speed of the design [m/s]."""
F0, F1 = 0.05, 0.3
"""Start and end frequency of the lateral chirp [Hz]."""
W1, W2 = 0.6, 1.7
"""Angular frequencies of the forward-speed tones [rad/s]."""
T_FINAL = 60.0
"""Length of the design run [s] (the base's, if longer)."""


def reference_expressions(t_final: float, v0: float = V0) -> tuple[str, str]:
    """(x_d(t), y_d(t)) expression strings of the design (module docstring)."""
    k = (F1 - F0) / t_final
    a = 0.3 * v0
    x = f"{v0!r}*(t + {0.4 / W1!r}*sin({W1!r}*t) + {0.2 / W2!r}*sin({W2!r}*t))"
    y = f"{a!r}/(2*pi*({F0!r} + {k!r}*t))*sin(2*pi*({F0!r}*t + {0.5 * k!r}*t**2))"
    return x, y


def design_scenario(base: Scenario, friction: tuple[str, ...] | None = None) -> Scenario:
    """``base`` with the design's reference, initial state, a run of at least
    :data:`T_FINAL` s and an ``[identify]`` table asking for ``friction``
    (default: ``base``'s ``[identify]`` friction)."""
    sim = base.simulation
    t_final = max(T_FINAL, sim.t_final)
    x, y = reference_expressions(t_final)
    gamma = float(getattr(base.steering, "gamma", 1.0))
    lead = 3.0 * V0 / gamma
    heading = math.atan2(0.3 * V0, 1.6 * V0)  # theta_d(0): x' = 1.6 v0, y' = a at t = 0
    data = _plain(base)
    data["reference"] = {"type": "parametric", "x": x, "y": y}
    data["initial"] = {
        "x": lead * math.cos(heading),
        "y": lead * math.sin(heading),
        "theta": heading,
        "v": 0.0,
        "omega": 0.0,
    }
    steps = round(t_final / sim.dt)
    data["simulation"] = {
        **data["simulation"],
        "t_final": steps * sim.dt,
        "record_every": 1,
        "t_settle": min(sim.t_settle, 0.5 * t_final),
    }
    ident = dict(base.extras.get("identify") or {})
    if friction is not None:
        ident["friction"] = list(friction)
    data["identify"] = ident
    for table in ("montecarlo", "sweep", "tune"):
        data.pop(table, None)
    return parse_scenario(data)


def write_design(scenario: Scenario, folder: Path, base: Path) -> None:
    """design.toml and a README.md saying how to run and identify it."""
    import tomli_w

    folder = Path(folder)
    head = (
        f"# Excitation scenario for `wmrtrack identify`, built on {base}:\n"
        "# a reference whose forward speed and yaw rate sweep, started ahead of the robot.\n"
        "#   wmrtrack run design.toml --out run && wmrtrack identify run --out identified\n"
    )
    (folder / "design.toml").write_text(head + tomli_w.dumps(_plain(scenario)), encoding="utf-8")
    (folder / "README.md").write_text(
        "# Excitation scenario\n\n"
        f"`design.toml` is `{base}` with the reference, the initial state and the run length "
        "of `wmrtrack identify --design` (docs/identify.md): x_d's speed sweeps between "
        f"{0.4 * V0:g} and {1.6 * V0:g} m/s, y_d is a chirp from {F0:g} to {F1:g} Hz, and the robot "
        "starts ahead of the reference so that it first backs up.\n\n"
        "Run it in simulation (`wmrtrack run design.toml --out run`), on MuJoCo "
        '(`[plant] type = "mujoco"`) or over ROS 2 (recording the bag contract of docs/identify.md), '
        "then `wmrtrack identify run --out identified`.\n",
        encoding="utf-8",
    )


def _plain(scenario: Scenario) -> dict:
    """The scenario as TOML data, a plain ``[plant]`` with the keys it sets only."""
    data = scenario.to_dict()
    plant = scenario.plant
    if isinstance(plant, PlantSpec):  # the Eq 3 plant's table (its type is never written)
        data["plant"] = plant.model_dump(exclude_unset=True, exclude_none=True, exclude={"type"})
    if scenario.robot.from_plant:
        data["robot"] = {"from_plant": True}
    return data
