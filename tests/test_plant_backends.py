"""Plant backends (:mod:`wmrtrack.plants.registry`): the one place a ``[plant]``
type is decided.  A backend registered here changes what simulate, simulate_many,
load_result and to_nlsys do, and no module outside the registry tests a plant
type by its name."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Literal

import pytest

from wmrtrack.model.config import Config
from wmrtrack.plants import registry
from wmrtrack.scenario.scenario import parse_scenario
from wmrtrack.scenario.tables import PLANTS, PlantSpec

SRC = Path(__file__).resolve().parents[1] / "src" / "wmrtrack"

SHORT = {"simulation": {"t_final": 0.2, "dt": 0.01}}


class TwinPlant(Config):
    """A plugin's [plant] table: the Eq 3 plant run by a backend of its own."""

    type: Literal["twin"] = "twin"


class TwinBackend(registry.PlantBackend):
    """Steps outside the engine: the Eq 3 plant's run, marked, each call counted."""

    name = "twin"
    label = "the twin"
    compiled = False
    effects = ()

    def __init__(self):
        self.calls = []

    def simulate(self, scenario, reference=None):
        self.calls.append(scenario)
        result = registry.backend_for(None).simulate(scenario.replace(plant=PlantSpec()), reference)
        result.extra["plant"] = "twin"
        return result


@pytest.fixture
def twin(monkeypatch):
    monkeypatch.setitem(PLANTS, "twin", TwinPlant)
    backend = TwinBackend()
    monkeypatch.setitem(registry.PLANT_BACKENDS, "twin", backend)
    return backend


def _scenario(plant=None):
    data = dict(SHORT)
    if plant is not None:
        data["plant"] = plant
    return parse_scenario(data)


def test_the_registry_maps_each_plant_type_to_its_backend():
    assert set(PLANTS) <= set(registry.PLANT_BACKENDS)  # every [plant] type has a backend
    model, mujoco = registry.PLANT_BACKENDS["model"], registry.PLANT_BACKENDS["mujoco"]
    assert registry.backend_for(None) is model and registry.backend_for(PlantSpec()) is model
    assert registry.backend_of(_scenario()) is model
    assert model.compiled and not mujoco.compiled
    assert mujoco.effects == ("actuator",) and model.effects is None
    from wmrtrack.report.result import Result
    from wmrtrack.plants.model_stepper import SimPlant

    assert model.result_kind() is Result
    plant = model.stepper(_scenario(), wheel_bandwidth=30.0)
    assert isinstance(plant, SimPlant) and plant.wheels.bandwidth == 30.0


def test_a_registered_backend_decides_what_simulate_runs(twin):
    from wmrtrack.studies.single import simulate, simulate_many

    sc, plain = _scenario({"type": "twin"}), _scenario()
    assert registry.backend_of(sc) is twin
    got = simulate(sc)
    assert twin.calls == [sc] and got.extra.pop("plant") == "twin"
    want = simulate(plain)
    assert len(twin.calls) == 1 and "plant" not in want.extra
    assert got == want and len(got) == 21  # the Eq 3 run, bit for bit, by the twin's backend
    both = simulate_many({"twin": sc, "plain": plain})
    assert len(twin.calls) == 2 and both["twin"].extra.pop("plant") == "twin"
    assert both["twin"] == want and both["plain"] == want and "plant" not in both["plain"].extra


def test_a_backend_stepped_outside_exports_no_plant_equations(twin):
    pytest.importorskip("control")
    from wmrtrack.interop.control import to_nlsys

    sc = _scenario({"type": "twin"})
    with pytest.raises(ValueError, match=r'type = "twin" is simulated by the twin, not by equations'):
        to_nlsys(sc, part="plant")


def test_an_unregistered_plant_type_is_one_line_after_the_plugins(monkeypatch):
    from wmrtrack import plugins
    from wmrtrack.errors import ScenarioError

    loaded = []
    monkeypatch.setattr(plugins, "load_entry_points", lambda: loaded.append(1) or False)
    with pytest.raises(ScenarioError, match=r"\[plant\] type = 'nowhere': no plant backend") as err:
        registry.backend_for(TwinPlant.model_construct(type="nowhere"))
    assert loaded == [1] and "\n" not in str(err.value)


def test_a_backend_name_taken_by_another_class_is_refused(monkeypatch):
    monkeypatch.setitem(registry.PLANT_BACKENDS, "twin", TwinBackend())
    with pytest.raises(ValueError, match="plant backend 'twin' is taken by"):
        registry.register_backend(type("Other", (TwinBackend,), {})())
    again = TwinBackend()
    assert registry.register_backend(again) is again and registry.PLANT_BACKENDS["twin"] is again


def test_the_old_homes_still_import():
    from wmrtrack.plants.model_stepper import SimPlant
    from wmrtrack.plants.mujoco_stepper import MujocoSimPlant
    from wmrtrack.plants.stepper import PeriodRows
    from wmrtrack.plants.wheels import WheelLoop
    from wmrtrack.ros2 import interface, mujoco_plant, plant

    assert plant.SimPlant is SimPlant and plant.PeriodRows is PeriodRows
    assert mujoco_plant.MujocoSimPlant is MujocoSimPlant and interface.WheelLoop is WheelLoop


# modules that may name a plant type: the registry, the [plant] tables and the
# command line's map of optional extras (the extra "mujoco", not a plant type)
NAMED_HERE = {"plants/registry.py", "model/mujoco_spec.py", "scenario/tables.py", "commandline.py"}


def _type_tests(path: Path) -> list[str]:
    """Where ``path`` names a plant type as a string, or compares a ``type``
    attribute (``x.type``, ``getattr(x, "type")``) with a string."""
    names = set(registry.PLANT_BACKENDS) - {"model"}  # "model" is a common word
    where = path.relative_to(SRC) if path.is_relative_to(SRC) else path.name
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Constant) and node.value in names:
            found.append(f"{where}:{node.lineno}: {node.value!r}")
        if isinstance(node, ast.Compare):
            sides = [node.left, *node.comparators]
            typed = any(
                (isinstance(s, ast.Attribute) and s.attr == "type")
                or (
                    isinstance(s, ast.Call)
                    and getattr(s.func, "id", None) == "getattr"
                    and len(s.args) > 1
                    and isinstance(s.args[1], ast.Constant)
                    and s.args[1].value == "type"
                )
                for s in sides
            )
            named = any(isinstance(s, ast.Constant) and isinstance(s.value, str) for s in sides)
            if typed and named:
                found.append(f"{where}:{node.lineno}: {ast.unparse(node)}")
    return found


def test_no_plant_type_is_tested_by_name_outside_the_registry():
    found = []
    for path in sorted(SRC.rglob("*.py")):
        if path.relative_to(SRC).as_posix() not in NAMED_HERE:
            found += _type_tests(path)
    allowed = [f for f in found if f.startswith("scenario/effects.py:")]  # a disturbance's type
    assert found == allowed, "\n".join(f for f in found if f not in allowed)


def test_the_type_test_finds_one(tmp_path):
    bad = tmp_path / "probe.py"
    bad.write_text('def f(sc):\n    return getattr(sc.plant, "type", None) == "mujoco"\n', encoding="utf-8")
    assert len(_type_tests(bad)) == 2  # the name, and the comparison
    bad.write_text("def f(sc):\n    return sc.plant.type != 'model'\n", encoding="utf-8")
    assert len(_type_tests(bad)) == 1
