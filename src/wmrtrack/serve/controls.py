"""What the page lets the user change: the tables, the law pairs, the references, the
slider ranges.

Only the tables of :data:`EDITABLE` come from the page (whole tables, validated as a
scenario file's are); every other table is the served scenario's.  A slider's range
is a convenience of the page, never a rule: a number box takes any value, and the
scenario rules decide.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from wmrtrack.model.config import Config
    from wmrtrack.reference.specs import ReferenceSpec
    from wmrtrack.scenario.scenario import Scenario

EDITABLE = ("initial", "plant", "steering", "velocity")
"""Tables whose values the page sends; ``[reference]`` is chosen by name among
:func:`references`, every other table is the served scenario's."""

RANGES = {
    ("steering", "gamma"): (0.1, 5.0),
    ("steering", "a"): (0.1, 10.0),
    ("steering", "b"): (0.5, 20.0),
    ("steering", "k_x"): (0.1, 10.0),
    ("steering", "k_y"): (0.1, 20.0),
    ("steering", "k_theta"): (0.1, 20.0),
    ("steering", "k1"): (0.1, 10.0),
    ("steering", "k2"): (0.1, 20.0),
    ("steering", "k3"): (0.1, 20.0),
    ("velocity", "c1"): (0.05, 5.0),
    ("velocity", "c2"): (0.05, 5.0),
    ("velocity", "k1"): (0.05, 10.0),
    ("velocity", "k2"): (0.05, 10.0),
    ("velocity", "d1_max"): (0.0, 5.0),
    ("velocity", "d2_max"): (0.0, 5.0),
    ("velocity", "eps1"): (0.001, 1.0),
    ("velocity", "eps2"): (0.001, 2.0),
    ("velocity", "k_l"): (1.0, 200.0),
    ("velocity", "k_a"): (1.0, 200.0),
    ("velocity", "lambda1"): (0.1, 10.0),
    ("velocity", "lambda2"): (0.1, 10.0),
    ("velocity", "w1"): (0.05, 5.0),
    ("velocity", "w2"): (0.05, 5.0),
    ("velocity", "kp_v"): (0.5, 50.0),
    ("velocity", "ki_v"): (0.0, 100.0),
    ("velocity", "kp_omega"): (0.5, 50.0),
    ("velocity", "ki_omega"): (0.0, 100.0),
    ("plant", "mass_scale"): (0.5, 2.0),
    ("plant", "inertia_scale"): (0.5, 2.0),
    ("initial", "x"): (-5.0, 10.0),
    ("initial", "y"): (-5.0, 10.0),
    ("initial", "theta"): (-math.pi, math.pi),
    ("initial", "v"): (-2.0, 2.0),
    ("initial", "omega"): (-3.0, 3.0),
}
"""(table, key) -> the slider's (low, high) in the key's unit (docs/scenarios.md)."""

PLANT_KEYS = ("mass_scale", "inertia_scale")
"""The ``[plant]`` keys shown as sliders (the others are kept as the scenario has them)."""


def default_laws() -> list[tuple[str, str]]:
    """Every registered (steering, velocity) pair."""
    from wmrtrack.laws.steering import STEERING_LAWS
    from wmrtrack.laws.velocity import VELOCITY_LAWS

    return [(s, v) for s in STEERING_LAWS for v in VELOCITY_LAWS]


def parse_laws(text: str) -> list[tuple[str, str]]:
    """``"ailon+ismc,ailon+ctc"`` -> [("ailon", "ismc"), ("ailon", "ctc")]; raises
    ScenarioError naming a malformed item or an unknown law."""
    from wmrtrack.errors import ScenarioError
    from wmrtrack.laws.steering import STEERING_LAWS
    from wmrtrack.laws.velocity import VELOCITY_LAWS
    from wmrtrack.model.config import knows

    pairs = []
    for item in (p.strip() for p in text.split(",")):
        steer, plus, vel = item.partition("+")
        if not plus or not steer or not vel:
            raise ScenarioError([f"--laws {item!r}: must be STEERING+VELOCITY, e.g. ailon+ismc"])
        if not knows(STEERING_LAWS, steer):  # an unknown name loads the installed plugins first
            raise ScenarioError(
                [(f"--laws {item!r}: unknown steering law {steer!r}; one of {', '.join(STEERING_LAWS)}")]
            )
        if not knows(VELOCITY_LAWS, vel):
            raise ScenarioError(
                [(f"--laws {item!r}: unknown velocity law {vel!r}; one of {', '.join(VELOCITY_LAWS)}")]
            )
        if (steer, vel) not in pairs:
            pairs.append((steer, vel))
    return pairs


def references(base: Scenario) -> dict[str, tuple[str, ReferenceSpec]]:
    """Name -> (label, ReferenceSpec): the served scenario's reference, a line, a
    sine wave and a circle and a figure-eight through the initial position (the
    page picks one by name).  Eq 7 is singular where the path runs parallel to
    the y axis, so the circle and the figure-eight need another steering law."""
    from wmrtrack.reference.specs import CircleSpec, Figure8Spec, GraphSpec, LineSpec

    x, y = base.initial.x, base.initial.y
    return {
        "scenario": (
            f"the scenario's ({base.reference.type})",  # pyright: ignore[reportAttributeAccessIssue]  (registered references declare it)
            base.reference,
        ),
        "line": ("line, heading 0.2 rad", LineSpec(start=(0.0, 1.0), heading=0.2)),
        "sine": ("sine wave y = 1 + 2 sin(0.4 x)", GraphSpec(g="1 + 2*sin(0.4*x)")),
        "circle": (
            "circle through the start, r = 2 m (not Eq 7)",
            CircleSpec(radius=2.0, center=(x, y + 2.0)),
        ),
        "figure8": ("figure-eight around the start (not Eq 7)", Figure8Spec(center=(x, y))),
    }


def sliders(table: str, model: type[Config]) -> list[dict[str, Any]]:
    """The numeric keys of one table's model, with their slider ranges: a known
    range from :data:`RANGES`, else 0 .. 4 x the default (1 where it is 0)."""
    from wmrtrack.studies.montecarlo.spec import numeric_kind

    out: list[dict[str, Any]] = []
    for key, info in model.model_fields.items():
        if key == "type" or numeric_kind(model, key) != "float":
            continue
        if table == "plant" and key not in PLANT_KEYS:
            continue
        default = info.default if isinstance(info.default, (int, float)) else 1.0
        lo, hi = RANGES.get((table, key), (0.0, 4.0 * abs(default) or 1.0))
        out.append(
            {
                "key": key,
                "min": lo,
                "max": hi,
                "rule": "rule" in str(info.annotation),
                "help": info.description or "",
            }
        )
    return out
