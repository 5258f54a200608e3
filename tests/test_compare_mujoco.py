"""`wmrtrack compare` with a MuJoCo plant in its conditions (``[condition.*.plant] type = "mujoco"``)."""

import math

import pytest
from cli_utils import invoke

import wmrtrack as w
from wmrtrack.errors import ScenarioError
from wmrtrack.studies import compare

pytest.importorskip("mujoco")

# the controllers' nominal model is the MuJoCo robot's (M_eff, I_eff of docs/mujoco.md),
# so "nominal" is Eq 3 with that robot and "mujoco" the same robot in MuJoCo
HEAD = """
steering = ["ailon"]
velocity = ["ismc", "ctc"]

[simulation]
t_final = 2.0
dt = 0.001
t_settle = 1.0

[robot]
mass = 9.4
inertia = 0.2503
wheel_radius = 0.1
half_axle = 0.25

[reference.paper]
type = "graph"

[condition.nominal]
"""

MUJOCO = """
[condition.mujoco.plant]
type = "mujoco"
"""


@pytest.fixture(scope="module", autouse=True)
def _in_a_scratch_folder(tmp_path_factory):
    """MuJoCo logs its warnings (the diverging run's) to MUJOCO_LOG.TXT in the current folder."""
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp_path_factory.mktemp("cwd"))
        yield


def _spec(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """The spec with and without its MuJoCo condition, each run once:
    (spec, result, progress calls, result without the MuJoCo condition)."""
    root = tmp_path_factory.mktemp("compare_mujoco")
    spec = compare.load_spec(_spec(root, HEAD + MUJOCO))
    calls = []
    result = compare.run_compare(spec, progress=lambda d, n: calls.append((d, n)))
    ideal = compare.run_compare(compare.load_spec(_spec(root, HEAD, "ideal.toml")))
    return spec, result, calls, ideal


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def test_mujoco_rows_are_the_single_runs_on_mujoco(both):
    spec, result, _, _ = both
    rows = {(r["velocity"], r["condition"]): r for r in result.rows}
    assert [(r["velocity"], r["condition"]) for r in result.rows] == [
        ("ismc", "nominal"), ("ismc", "mujoco"), ("ctc", "nominal"), ("ctc", "mujoco")]
    for v in spec.velocity:
        single = w.simulate(spec.scenario("ailon", v, "paper", "mujoco"))
        assert single.extra.get("plant")  # it ran on MuJoCo
        row = rows[(v, "mujoco")]
        assert (row["status"], row["message"]) == (single.status, single.message)
        ok = single.status == "ok"
        for m in compare.run.METRIC_NAMES:
            x = single.metrics[m]
            expected = math.nan if not ok or x is None else x
            assert _same(row[m], expected), (v, m, row[m], expected)
        e = single.final
        steady = {"ss_pos": math.sqrt(e["e1"] * e["e1"] + e["e2"] * e["e2"]), "ss_e3": abs(e["e3"]),
                  "ss_v_e": abs(e["v_e"]), "ss_omega_e": abs(e["omega_e"])}
        for m, x in steady.items():
            assert _same(row[m], x if ok else math.nan), (v, m)
    # Eq 7 + CTC's high gains take this light robot near instability in MuJoCo: whether
    # that row ends "ok" or "diverged" depends on MuJoCo's libm (a run on MuJoCo is
    # reproducible on one machine only), so only its equality with the single run is
    # checked above; the ideal rows are the engine's, the same on every CPU
    assert rows[("ismc", "mujoco")]["status"] == "ok" and rows[("ctc", "nominal")]["status"] == "ok"
    # MuJoCo's robot is close to Eq 3's but not Eq 3's: the MuJoCo rows are not the ideal ones
    assert rows[("ismc", "mujoco")]["ise"] != rows[("ismc", "nominal")]["ise"]
    assert rows[("ismc", "mujoco")]["ise"] == pytest.approx(rows[("ismc", "nominal")]["ise"], rel=1e-2)


def test_ideal_rows_are_what_they_were_without_mujoco(both):
    _, result, _, ideal = both
    nominal = [r for r in result.rows if r["condition"] == "nominal"]
    assert len(nominal) == len(ideal.rows) == 2
    for got, was in zip(nominal, ideal.rows):
        assert got.keys() == was.keys()
        for k, x in was.items():
            assert _same(got[k], x) if isinstance(x, float) else got[k] == x, k


def test_progress_counts_the_mujoco_runs(both):
    spec, _, calls, _ = both
    assert calls and calls[-1] == (spec.n_runs, spec.n_runs) == (4, 4)
    done = [d for d, _ in calls]
    assert done == sorted(done) and {n for _, n in calls} == {4}
    assert 3 in done  # the MuJoCo runs are counted one by one, after the engine's two


def test_cli_writes_mujoco_rows_and_a_spec_that_reads_back(tmp_path, both):
    spec, result, _, _ = both
    path = _spec(tmp_path, HEAD + MUJOCO)
    out = tmp_path / "out"
    run = invoke("compare", path, "--out", out, "-q")
    assert run.code == 0, run.err
    assert compare.load_spec(out / "spec.toml") == spec
    text = (out / "compare.md").read_text()
    # the CTC row's status and message as computed in this process (whether, and by
    # which check, it diverges depends on MuJoCo's round-off)
    ctc = next(r for r in result.rows if (r["velocity"], r["condition"]) == ("ctc", "mujoco"))
    assert "## `paper` — `mujoco`" in text
    if ctc["status"] != "ok":
        assert f"{ctc['status']}: {ctc['message']}" in text
    rows = (out / "compare.csv").read_text().splitlines()
    assert len(rows) == 1 + len(result.rows)
    assert rows[2].startswith("ailon,ismc,paper,mujoco,") and repr(result.rows[1]["ise"]) in rows[2]
    # the MuJoCo runs on worker processes: the same file
    elsewhere = invoke("compare", path, "--out", tmp_path / "workers", "-q", "--workers", "2")
    assert elsewhere.code == 0, elsewhere.err
    assert (tmp_path / "workers" / "compare.csv").read_text() == (out / "compare.csv").read_text()


def test_mjcf_is_relative_to_the_spec_file(tmp_path, monkeypatch):
    from wmrtrack.model.mujoco_model import mjcf_text
    from wmrtrack.model.mujoco_spec import MujocoPlant

    (tmp_path / "specs").mkdir()
    (tmp_path / "specs" / "robot.xml").write_text(mjcf_text(MujocoPlant(), 0.001))
    path = _spec(tmp_path / "specs", HEAD + '[condition.mine.plant]\ntype = "mujoco"\nmjcf = "robot.xml"\n')
    monkeypatch.chdir(tmp_path)
    spec = compare.load_spec("specs/spec.toml")
    assert spec.condition["mine"]["plant"].mjcf == str(path.parent.resolve() / "robot.xml")


@pytest.mark.parametrize("table, line, expected", [
    ('[condition.mj.plant]\ntype = "mujoco"\nchassis_mas = 3.0\n', 3,
     "unknown key 'chassis_mas' in [condition.mj.plant] (type \"mujoco\"); did you mean 'chassis_mass'?"),
    ('[condition.mj.plant]\ntype = "mujco"\n', 2,
     '[condition.mj.plant] type = "mujco": unknown type; one of "kinematic", "model", "mujoco"'),
    ('[condition.mj.plant]\ntype = "mujoco"\nfriction = nan\n', 3,
     "[condition.mj.plant] friction = nan: must be a finite number"),
    ('[condition.mj.plant]\ntype = "mujoco"\nmass_scale = 1.1\n', 3,
     ("unknown key 'mass_scale' in [condition.mj.plant] (type \"mujoco\"); it belongs in "
      '[condition.mj.plant] type "model"')),
    ('[condition.mj.plant]\ntype = "mujoco"\nmjcf = "missing.xml"\n', 3,
     "[condition.mj.plant] mjcf = '{folder}/missing.xml': no such file"),
    ('[condition.mj.plant]\ntype = "mujoco"\n[condition.mj.disturbance]\ntype = "random"\n'
     + 'force = 1.0\nfrequency = 1.0\n', 3, "[condition.mj.disturbance]: not simulated on a MuJoCo plant"),
    ('[condition.mj.plant]\ntype = "mujoco"\nmjcf = "robot.xml"\n', "dt = 0.001",
     ("[simulation] dt = 0.001 is not a whole multiple of the timestep 0.002 s of "
      "[condition.mj.plant] mjcf = '{folder}/robot.xml'")),
])
def test_bad_mujoco_condition_is_one_line_exit_2_nothing_written(tmp_path, table, line, expected):
    from wmrtrack.model.mujoco_model import mjcf_text
    from wmrtrack.model.mujoco_spec import MujocoPlant

    (tmp_path / "robot.xml").write_text(mjcf_text(MujocoPlant(), 0.002))
    path = _spec(tmp_path, HEAD + table)
    out = tmp_path / "out"
    run = invoke("compare", path, "--out", out, "-q")
    assert run.code == 2
    assert len(run.error_lines) == 1, run.err
    # the line of the key in the table, or of the line of HEAD named
    n = HEAD.count("\n") + line if isinstance(line, int) else HEAD.splitlines().index(line) + 1
    assert run.error_lines[0].startswith(f"error: {path}:{n}: " + expected.format(folder=tmp_path.resolve()))
    assert "Traceback" not in run.err
    assert not out.exists()
    with pytest.raises(ScenarioError):  # refused when the spec is read, before any run
        compare.load_spec(path)


def test_from_plant_with_an_ideal_condition_names_it(tmp_path):
    path = _spec(tmp_path, HEAD.replace("half_axle = 0.25", "half_axle = 0.25\nfrom_plant = true") + MUJOCO)
    out = tmp_path / "out"
    run = invoke("compare", path, "--out", out, "-q")
    assert run.code == 2 and len(run.error_lines) == 1, run.err
    assert "[robot] from_plant = true: needs a [condition.nominal.plant] that defines a robot" \
        in run.error_lines[0]
    assert not out.exists()
    with pytest.raises(ScenarioError):  # refused when the spec is read, before any run
        compare.load_spec(path)


def test_from_plant_when_every_condition_is_on_mujoco(tmp_path):
    robot = HEAD[HEAD.index("[robot]"):HEAD.index("[reference.paper]")]
    text = (HEAD.replace(robot, "[robot]\nfrom_plant = true\n\n")  # the default spec's M, I, r, L
            .replace('velocity = ["ismc", "ctc"]', 'velocity = ["ismc"]')
            .replace("[condition.nominal]\n", "") + MUJOCO)
    spec = compare.load_spec(_spec(tmp_path, text))
    sc = spec.scenario("ailon", "ismc", "paper", "mujoco")
    eff = sc.plant.resolve(spec.robot)
    assert (sc.robot.mass, sc.robot.wheel_radius) == (eff.mass, eff.wheel_radius) == (9.4, 0.1)
    assert (spec.robot.mass, spec.robot.wheel_radius) == (9.0, 1.0)
    (row,) = compare.run_compare(spec).rows
    single = w.simulate(sc)
    assert row["status"] == single.status == "ok"
    assert all(_same(row[m], single.metrics[m] if single.metrics[m] is not None else math.nan)
               for m in compare.run.METRIC_NAMES)


def test_a_mujoco_run_that_cannot_start_or_is_singular_is_a_row(tmp_path):
    """Heading pi/2 at the start: Eq 7 is singular there, so the gain rule of ISMC
    cannot choose gains (not run) and CTC stops at t = 0 (singular), on MuJoCo as
    on the ideal plant."""
    up = '\n[condition.up.plant]\ntype = "mujoco"\n\n[condition.up.initial]\ntheta = 1.5707963267948966\n'
    spec = compare.load_spec(_spec(tmp_path, HEAD.replace("[condition.nominal]\n", "") + up))
    rows = {r["velocity"]: r for r in compare.run_compare(spec).rows}
    with pytest.raises(ScenarioError) as err:
        w.simulate(spec.scenario("ailon", "ismc", "paper", "up"))
    assert (rows["ismc"]["status"], rows["ismc"]["message"]) == ("not run", "; ".join(err.value.problems))
    single = w.simulate(spec.scenario("ailon", "ctc", "paper", "up"))
    assert rows["ctc"]["status"] == single.status == "singular"
    assert rows["ctc"]["message"] == single.message
    assert all(math.isnan(r[m]) for r in rows.values() for m in compare.METRIC_COLUMNS)
