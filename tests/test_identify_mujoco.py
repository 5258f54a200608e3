"""`wmrtrack identify` on an independent robot: MuJoCo computes its mass and inertia from the MJCF."""

import pytest

pytest.importorskip("mujoco")

import wmrtrack
from wmrtrack.model.mujoco_model import effective_robot
from wmrtrack.studies.identify import identify
from wmrtrack.studies.identify.design import design_scenario


@pytest.fixture(scope="module")
def mujoco_run():
    """The excitation design on scenarios/mujoco_paper.toml's robot."""
    sc = design_scenario(wmrtrack.load_scenario("scenarios/mujoco_paper.toml"))
    assert sc.plant.type == "mujoco"
    run = wmrtrack.simulate(sc)
    assert run.ok, run.message
    return run


def test_identified_mass_and_inertia_match_the_effective_robot_within_3_percent(mujoco_run):
    truth = effective_robot(mujoco_run.scenario.plant)  # M + 2 J_w / r^2, I + 2 J_w L^2 / r^2
    ident = identify(mujoco_run)
    assert ident.hold == "zoh"
    assert ident.value("mass") == pytest.approx(truth.mass, rel=0.03)
    assert ident.value("inertia") == pytest.approx(truth.inertia, rel=0.03)


def test_identified_plant_predicts_the_held_out_log_better_than_a_misspecified_one(mujoco_run):
    """Mis-specified [robot]: M x 0.7, I x 1.4 of the effective robot."""
    truth = effective_robot(mujoco_run.scenario.plant)
    ident = identify(mujoco_run)
    rms_v, rms_w = ident.prediction_rms()
    bad_v, bad_w = ident.prediction_rms({"mass": 0.7 * truth.mass, "inertia": 1.4 * truth.inertia})
    assert rms_v <= 0.5 * bad_v
    assert rms_w <= 0.5 * bad_w
