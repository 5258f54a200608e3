"""A velocity law defined outside the package (tests/user_law.py) and
registered through the public registration runs through `wmrtrack run`,
`wmrtrack compare` and `wmrtrack montecarlo` with no edit to wmrtrack."""

import csv
import json

import numpy as np
import pytest
from cli_utils import invoke

from wmrtrack.laws import VELOCITY_LAWS, VelocityLaw, register_velocity_law
from wmrtrack.studies.paper import cases
from wmrtrack.studies.single import simulate

@pytest.fixture(autouse=True, scope="module")
def damped_law():
    """The law registered for this module's tests only (other tests see the
    package's laws alone)."""
    import user_law

    register_velocity_law(user_law.Damped)
    yield user_law
    VELOCITY_LAWS.pop("damped", None)


SCENARIO = """\
[velocity]
type = "damped"
gain = {gain}

[simulation]
t_final = 3.0
"""


def _expected(gain):
    """The same closed loop by hand: a run of the paper's nominal case with
    the law's parameters, so the CLI numbers can be checked against it."""
    sc = cases()["nominal"].replace(velocity=VELOCITY_LAWS["damped"](gain=gain))
    return simulate(sc.replace(simulation=sc.simulation.model_copy(update={"t_final": 3.0})))


def test_run_uses_the_registered_law(tmp_path):
    path = tmp_path / "damped.toml"
    path.write_text(SCENARIO.format(gain=4.0))
    r = invoke("run", path, "--out", tmp_path / "out", "--no-figures", "-q")
    assert r.code == 0, r.err
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["gains"] == {"gain": 4.0}
    ref = _expected(4.0)
    assert metrics["final"]["omega_e"] == ref.final["omega_e"]
    # a different gain gives a different run: the law's parameter reaches the kernel
    assert _expected(8.0).final["v_e"] != ref.final["v_e"]


def test_compare_runs_the_registered_law_beside_the_package_laws(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text('velocity = ["ismc", "damped"]\nsteering = ["ailon"]\n'
                    'reference = ["graph"]\n[simulation]\nt_final = 3.0\n'
                    '[condition.nominal]\n')
    r = invoke("compare", spec, "--out", tmp_path / "cmp", "-q")
    assert r.code == 0, r.err
    rows = list(csv.DictReader((tmp_path / "cmp" / "compare.csv").open()))
    damped = [row for row in rows if row["velocity"] == "damped"]
    assert len(damped) == 1 and damped[0]["status"] == "ok"
    ref = _expected(4.0)
    assert float(damped[0]["iae"]) == ref.metrics["iae"]


def test_montecarlo_varies_the_registered_law_parameter(tmp_path):
    path = tmp_path / "mc.toml"
    path.write_text(SCENARIO.format(gain=4.0) + '\n[montecarlo]\nsamples = 6\nseed = 3\n\n'
                    '[montecarlo.vary]\n"velocity.gain" = { uniform = [2.0, 8.0] }\n')
    r = invoke("montecarlo", path, "--out", tmp_path / "mc", "-q")
    assert r.code == 0, r.err
    rows = list(csv.DictReader((tmp_path / "mc" / "samples.csv").open()))
    assert [row["status"] for row in rows] == ["ok"] * 6
    gains = np.array([float(row["velocity.gain"]) for row in rows])
    assert ((2.0 <= gains) & (gains < 8.0)).all() and np.ptp(gains) > 0
    # each sample equals a single run with its drawn gain
    for row in rows[:2]:
        assert float(row["omega_e"]) == _expected(float(row["velocity.gain"])).final["omega_e"]


def test_a_type_name_taken_by_another_law_is_refused():
    class Clash(VelocityLaw):
        type: str = "ismc"

    with pytest.raises(ValueError, match="ismc"):
        register_velocity_law(Clash)
    assert VELOCITY_LAWS["ismc"].__name__ == "ISMC"
