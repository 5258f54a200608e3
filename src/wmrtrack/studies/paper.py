"""The paper's experiments (Table 1, Figures 5-7) and its published numbers.

Cases, all 30 s at dt = 1 ms from q(0) = (3, 2, 0), v(0) = 0, omega(0) = -1:

* ``nominal``: plant = model, ISMC with gains by the rule (Eq 21-22),
  eps = (0.01, 0.05), the full Eq 15 (omega_d' fed forward);
* ``nominal_as_published``: the same without omega_d' in omega_c', which is
  what Table 1's nominal row shows (paper NOTES);
* ``uncertain``: plant M and I +10 %, k = (1.949, 2.848), eps = (0.1, 0.5);
* ``ctc``: computed torque (Eq 23 with the v_c', omega_c' feed-forward) on
  the uncertain plant, k_l = 45 kg/s, k_a = 25 kg m^2/s (error poles
  k_l/M = k_a/I = 5 1/s; the paper does not give its gains);
* ``ctc_as_published``: Eq 23 as printed (v_c, omega_c in place of their
  derivatives), same gains.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from wmrtrack.laws.velocity import CTC, ISMC
from wmrtrack.scenario.scenario import Scenario
from wmrtrack.scenario.tables import PlantSpec
from wmrtrack.studies.single import simulate_together

if TYPE_CHECKING:
    from wmrtrack.laws.steering import Ailon
    from wmrtrack.report.result import Result

STEADY_KEYS = ("e1", "e2", "e3", "v_e", "omega_e")
PAPER: dict[str, dict[str, Any]] = {
    "initial_robot": {"x": 3.0, "y": 2.0, "theta": 0.0, "v": 0.0, "omega": -1.0},
    "initial_reference": {"x": 0.0, "y": 1.0, "theta": 0.785, "v": 1.414, "omega": 0.0},
    "steering": {"gamma": 1.0, "a": 2.0, "b": 6.0},
    "nominal": {
        "gains": {"k1": 1.79, "k2": 2.63, "c1": 0.5, "c2": 1.0, "eps1": 0.01, "eps2": 0.05},
        "steady_state": {
            "e1": -3.135e-6,
            "e2": -0.000188,
            "e3": 0.000147,
            "v_e": -1.47e-6,
            "omega_e": -0.00122,
        },
    },
    "uncertain": {
        "gains": {"k1": 1.949, "k2": 2.848, "eps1": 0.1, "eps2": 0.5},
        "steady_state": {
            "e1": -2.122e-5,
            "e2": -0.000184,
            "e3": -0.000141,
            "v_e": -0.0002352,
            "omega_e": -0.00118,
        },
    },
    "comparison": {"ctc": {"v_e": 0.3175, "omega_e": 0.1623}, "smc": {"v_e": -0.000218, "omega_e": -0.00112}},
}
"""The paper's published numbers (Table 1, the uncertainty paragraph, the
comparative study)."""

CTC_GAINS: dict[str, Any] = {"k_l": 45.0, "k_a": 25.0}


def cases() -> dict[str, Scenario]:
    """The paper's scenarios, by name."""
    nominal = Scenario()
    plus10 = PlantSpec(mass_scale=1.1, inertia_scale=1.1)
    uncertain_law = ISMC(k1=1.949, k2=2.848, eps1=0.1, eps2=0.5)
    return {
        "nominal": nominal,
        "nominal_as_published": nominal.replace(velocity=ISMC(omega_d_dot=False)),
        "uncertain": nominal.replace(plant=plus10, velocity=uncertain_law),
        "ctc": nominal.replace(plant=plus10, velocity=CTC(**CTC_GAINS)),
        "ctc_as_published": nominal.replace(
            plant=plus10, velocity=CTC(**CTC_GAINS, feedforward="as_printed")
        ),
    }


@dataclass
class Report:
    """What :func:`reproduce` returns."""

    results: dict[str, Result]
    summary: dict[str, dict[str, Any]]
    table_markdown: str


def _summary(results: Mapping[str, Result]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for name, r in results.items():
        gains = {k: r.gains[k] for k in (("k_l", "k_a") if "k_l" in r.gains else ("k1", "k2"))}
        out[name] = {"gains": gains, "steady_state": {k: r.final[k] for k in STEADY_KEYS}, "status": r.status}
    return out


def _fmt(x) -> str:
    if x is None:
        return "—"
    if isinstance(x, str):
        return x
    if x == 0:
        return "0"
    if abs(x) >= 0.01 and abs(x) < 1000:
        return f"{x:.4g}"
    return f"{x:.3e}"


def _table(rows, header) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(c) for c in row) + " |" for row in rows]
    return lines


def table_markdown(results: Mapping[str, Result], reference_row0: Sequence[float]) -> str:
    """Table 1 and the uncertainty and comparison paragraphs, paper beside ours."""
    s = _summary(results)
    P = PAPER
    nom = results["nominal"]
    lines = [
        "# Table 1, reproduced",
        "",
        "Paper values beside wmrtrack's. Steady states are read at t = 30 s. "
        "'full Eq 15' feeds the third path derivative (omega_d') forward; "
        "'as published' leaves it out, which is what the paper's nominal row shows.",
        "",
        "## Initial states",
        "",
    ]
    ours_ref = dict(zip(("x", "y", "theta", "v", "omega"), reference_row0[:5]))
    rows = []
    for key in ("x", "y", "theta", "v", "omega"):
        rows.append(
            [
                key,
                P["initial_robot"][key],
                nom.scenario.initial.state()[("x", "y", "theta", "v", "omega").index(key)],
                P["initial_reference"][key],
                ours_ref[key],
            ]
        )
    lines += _table(rows, ["state", "robot (paper)", "robot (ours)", "reference (paper)", "reference (ours)"])
    lines += ["", "## Controller parameters (nominal)", ""]
    st = cast("Ailon", nom.scenario.steering)  # the paper's steering law, Eq 7 (cases())
    rows = [
        ["gamma", P["steering"]["gamma"], st.gamma],
        ["a", P["steering"]["a"], st.a],
        ["b", P["steering"]["b"], st.b],
    ]
    rows += [[k, P["nominal"]["gains"][k], nom.gains[k]] for k in ("k1", "k2", "c1", "c2", "eps1", "eps2")]
    lines += _table(rows, ["parameter", "paper", "ours"])
    lines += [
        "",
        "k1, k2 from the switching-gain rule (Eq 21-22) with d_max = 0.",
        "",
        "## Steady-state errors, nominal (Table 1)",
        "",
    ]
    rows = [
        [
            k,
            P["nominal"]["steady_state"][k],
            s["nominal_as_published"]["steady_state"][k],
            s["nominal"]["steady_state"][k],
        ]
        for k in STEADY_KEYS
    ]
    lines += _table(rows, ["error", "paper", "ours, as published (no omega_d')", "ours, full Eq 15"])
    lines += ["", "## Steady-state errors, M and I +10 % (k = 1.949, 2.848; eps = 0.1, 0.5)", ""]
    rows = [[k, P["uncertain"]["steady_state"][k], s["uncertain"]["steady_state"][k]] for k in STEADY_KEYS]
    lines += _table(rows, ["error", "paper", "ours"])
    kl, ka = results["ctc"].gains["k_l"], results["ctc"].gains["k_a"]
    lines += [
        "",
        f"## SMC against computed torque, M and I +10 % (CTC k_l = {kl:g}, k_a = {ka:g}; "
        "the paper does not give its CTC gains)",
        "",
    ]
    rows = []
    for k in ("v_e", "omega_e"):
        rows.append(
            [
                f"CTC {k}",
                P["comparison"]["ctc"][k],
                s["ctc_as_published"]["steady_state"][k],
                s["ctc"]["steady_state"][k],
            ]
        )
        rows.append(
            [
                f"SMC {k}",
                P["comparison"]["smc"][k],
                s["uncertain"]["steady_state"][k],
                s["uncertain"]["steady_state"][k],
            ]
        )
    lines += _table(rows, ["error", "paper", "ours, Eq 23 as printed", "ours, Eq 23 with v_c', omega_c'"])
    return "\n".join(lines) + "\n"


def reproduce(folder: str | Path) -> Report:
    """Run every case and write figures, ``table1.md`` and ``paper_results.json``.

    The five cases run as one batch (:func:`~wmrtrack.studies.single.simulate_together`):
    one kernel, dispatching ISMC and CTC robot by robot, so a cold cache
    compiles one kernel and a warm one loads one."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    results = simulate_together(cases())
    ref0 = [results["nominal"][c][0] for c in ("x_d", "y_d", "theta_d", "v_d", "omega_d")]
    summary = _summary(results)
    md = table_markdown(results, ref0)
    (folder / "table1.md").write_text(md)
    from wmrtrack.provenance import environment

    written = {**summary, "environment": environment()}
    (folder / "paper_results.json").write_text(json.dumps(written, indent=2) + "\n")
    from wmrtrack.report.plots import paper_figures

    paper_figures(results, folder)
    return Report(results, summary, md)
