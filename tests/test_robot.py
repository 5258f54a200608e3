"""The compiled robot (wmrtrack.runtime.robot.CompiledRobot): built in one
place, taken by Controller, to_nlsys, the export and the MuJoCo plant, and
pickled for worker processes."""

from __future__ import annotations

import multiprocessing
import pickle
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import wmrtrack as w
from wmrtrack.engine.batch import Batch
from wmrtrack.engine.rows import KINDS
from wmrtrack.scenario.scenario import load_scenario, parse_scenario

STATES = [(0.05 * k, 3.0 + 0.01 * k, 2.0 - 0.02 * k, 0.1 * k, 0.2, -0.1) for k in range(40)]


def _uncertain():
    """The paper's uncertain case with a control period: the true robot differs
    from the nominal one the controller is built on."""
    sc = load_scenario("scenarios/paper_uncertain.toml")
    d = sc.to_dict()
    d["simulation"] = {**d["simulation"], "control_period": 5 * sc.simulation.dt, "t_final": 4.0}
    return parse_scenario(d)


def _torques(robot: w.CompiledRobot) -> bytes:
    ctl = w.Controller(robot)
    return np.array([ctl.step(*s) for s in STATES]).tobytes()


def test_the_parts_hold_what_their_users_need():
    sc = _uncertain()
    robot = w.CompiledRobot.from_scenario(sc)
    ctl_part = w.CompiledRobot.from_scenario(sc, part="controller")
    assert robot.part == "robot" and ctl_part.part == "controller"
    assert robot.dt == sc.simulation.dt and robot.period == pytest.approx(5 * sc.simulation.dt)
    # the controller's part runs the ideal plant and the exact sensor, the robot's the scenario's
    assert ctl_part.components[KINDS.index("plant")] is None
    assert ctl_part.components[KINDS.index("sensor")] is None
    assert robot.components[KINDS.index("plant")] is not None
    # no effect in this scenario: the ideal plant and exact sensor are its own, one module for both
    assert robot.module is ctl_part.module
    # one row per table; the plant row is the true robot's, not the nominal one
    assert all(t.shape[0] == 1 and t.dtype == np.float64 for t in robot.tables)
    true_plant = Batch.from_scenario(sc).engine_tables()["plant"][:1]
    nominal = parse_scenario({k: v for k, v in sc.to_dict().items() if k != "plant"})
    assert robot.table("plant").tobytes() == true_plant.tobytes()
    assert robot.table("plant").tobytes() != w.CompiledRobot.from_scenario(nominal).table("plant").tobytes()
    with pytest.raises(ValueError, match="part = 'plant'"):
        w.CompiledRobot.from_scenario(sc, part="plant")


def test_a_controller_takes_the_controller_part_only():
    sc = _uncertain()
    with pytest.raises(ValueError, match='part "controller"'):
        w.Controller(w.CompiledRobot.from_scenario(sc))
    robot = w.CompiledRobot.from_scenario(sc, part="controller")
    assert w.Controller(robot).robot is robot
    a, b = w.Controller(robot), w.Controller.from_scenario(sc)
    assert [a.step(*s) for s in STATES] == [b.step(*s) for s in STATES]


def test_a_pickled_robot_steps_the_same_bits():
    robot = w.CompiledRobot.from_scenario(_uncertain(), part="controller")
    again = pickle.loads(pickle.dumps(robot))
    assert again.part == "controller" and again.dt == robot.dt and again.period == robot.period
    assert again.module is robot.module  # the same generated module, found by its key
    for a, b in zip(again.tables, robot.tables):
        assert a.tobytes() == b.tobytes()
    assert _torques(again) == _torques(robot)


def _in_worker(blob: bytes) -> bytes:
    return _torques(pickle.loads(blob))


def test_a_robot_pickles_into_a_fresh_process():
    robot = w.CompiledRobot.from_scenario(_uncertain(), part="controller")
    ctx = multiprocessing.get_context("spawn")  # nothing inherited: the module is loaded there
    with ProcessPoolExecutor(1, mp_context=ctx) as pool:
        there = pool.submit(_in_worker, pickle.dumps(robot)).result(timeout=300)
    assert there == _torques(robot)


def test_to_nlsys_and_the_export_take_a_robot():
    pytest.importorskip("control")
    from wmrtrack.export.c import controller_sources

    sc = load_scenario("scenarios/paper_nominal.toml")
    whole = w.CompiledRobot.from_scenario(sc)
    ctl_part = w.CompiledRobot.from_scenario(sc, part="controller")
    x0 = np.array([3.0, 2.0, 0.3, 0.1, 0.0, 0.0, 0.0])
    for part, robot in (("closed-loop", whole), ("controller", ctl_part)):
        sys_a = w.to_nlsys(robot, part)
        sys_b = w.to_nlsys(sc, part)
        x = x0 if part == "closed-loop" else x0[5:]
        u = np.zeros(sys_a.ninputs)
        if part == "controller":
            u[:5] = x0[:5]
            u[5:12] = (3.1, 2.1, 0.2, 0.5, 0.1, 0.0, 0.0)
        assert np.array_equal(sys_a.dynamics(0.3, x, u), sys_b.dynamics(0.3, x, u))
    with pytest.raises(ValueError, match="part 'controller'"):
        w.to_nlsys(whole, "controller")
    assert controller_sources(sc, robot=ctl_part)[0] == controller_sources(sc)[0]
    from wmrtrack.compile.translate import ExportError

    with pytest.raises(ExportError, match='"controller" part'):
        controller_sources(sc, robot=whole)


def test_the_sim_plant_takes_the_robot_part():
    from wmrtrack.plants.model_stepper import SimPlant

    sc = _uncertain()
    robot = w.CompiledRobot.from_scenario(sc)
    a, b = SimPlant(robot), SimPlant(sc)
    assert a.compiled is robot and a.scenario is robot.scenario
    for plant in (a, b):
        for _ in range(5):
            plant.advance(1.0, 2.0)
    assert a.X.tobytes() == b.X.tobytes() and a._rows.tobytes() == b._rows.tobytes()
    with pytest.raises(ValueError, match='"robot" part'):
        SimPlant(w.CompiledRobot.from_scenario(sc, part="controller"))
