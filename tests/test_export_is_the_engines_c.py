"""``wmrtrack export c`` writes the engine's own C: every function of the
exported ``wmrtrack_controller.c`` is, byte for byte, the function of the same
name in the library ``Controller.step`` runs on the C engine
(:mod:`wmrtrack.runtime.cstep`), so the export and the engine cannot drift.

Both are the one translation (:mod:`wmrtrack.compile.translate`) of the same
Python: the controller module's ``update`` (``update_path`` on a path), the
components, the reference's at-function and the portable math.  The export
adds only its tables (constants) and its API around them."""

from __future__ import annotations

import re

import pytest
from nav2_rpp import sine_points

from wmrtrack.compile import native
from wmrtrack.export.c import controller_sources
from wmrtrack.runtime import Controller
from wmrtrack.scenario.scenario import load_scenario, parse_scenario

pytestmark = pytest.mark.skipif(native.find_compiler() is None, reason="no C compiler on PATH")

_FUNCTION = re.compile(r"^static [^\n;]*?\b(wmr_\w+)\([^;{]*\)\n\{\n.*?^\}\n", re.M | re.S)


def functions(c_text: str) -> dict[str, str]:
    """Each function defined in ``c_text`` (name -> its whole text)."""
    return {m.group(1): m.group(0) for m in _FUNCTION.finditer(c_text)}


def test_functions_reads_each_definition_whole():
    text = "static double wmr_a(double x)\n{\n    return x;\n}\n\nstatic int wmr_b(void);\n"
    assert functions(text) == {"wmr_a": "static double wmr_a(double x)\n{\n    return x;\n}\n"}


def _path(steering: dict) -> object:
    return parse_scenario(
        {
            "reference": {
                "type": "path",
                "points": [list(map(float, p)) for p in sine_points()],
                "speed": 0.5,
            },
            "initial": {"on_path": True},
            "steering": steering,
            "velocity": {"type": "ismc"},
            "simulation": {"t_final": 40.0, "control_period": 0.01},
        }
    )


CASES = {
    "paper": lambda: load_scenario("scenarios/paper_nominal.toml"),
    "ctc": lambda: load_scenario("scenarios/paper_ctc.toml"),
    "waypoints_kanayama_super_twisting": lambda: parse_scenario(
        {
            "reference": {"type": "waypoints", "points": [[0, 0], [2, 1], [4, 0], [6, 2]], "speed": 1.5},
            "steering": {"type": "kanayama"},
            "velocity": {"type": "super_twisting"},
        }
    ),
    "lqr": lambda: parse_scenario({"steering": {"type": "lqr"}, "velocity": {"type": "ismc"}}),
    "rpp_on_a_path": lambda: _path({"type": "rpp", "period": 0.05}),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_every_exported_function_is_the_engines(case, monkeypatch):
    monkeypatch.setenv("WMRTRACK_ENGINE", "c")
    sc = CASES[case]()
    controller = Controller.from_scenario(sc)
    assert controller.engine == "c"
    engine = functions(controller._cstep.library.with_suffix(".c").read_text())
    sources, _ = controller_sources(sc)
    exported = functions(sources["wmrtrack_controller.c"])
    update = "wmr_controller_update_path" if controller.on_path else "wmr_controller_update"
    assert update in exported and len(exported) >= 10, sorted(exported)
    assert sorted(set(exported) - set(engine)) == []  # nothing the engine does not run
    differ = [name for name in exported if exported[name] != engine[name]]
    assert differ == []
