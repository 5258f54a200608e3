"""`wmrtrack compare`: spec validation, the batched runs, the three files."""

import csv
import math
import re

import numpy as np
import pytest

import wmrtrack as w
from wmrtrack.studies import compare
from wmrtrack.cli import main
from wmrtrack.engine.metrics import METRIC_NAMES, STEADY_NAMES
from wmrtrack.scenario.tables import Initial

SMALL = """
steering = ["ailon"]
velocity = ["ismc", "ctc"]

[simulation]
t_final = 4.0
dt = 0.002
t_settle = 2.0

[reference.paper]
type = "graph"

[reference.circle]          # ailon is singular where the heading reaches pi/2
type = "circle"
radius = 1.0
center = [0.0, 2.0]

[condition.nominal]

[condition.limited.actuator]
torque_limit = 8.0
"""


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small spec run once through the CLI: (folder, csv rows, spec path)."""
    root = tmp_path_factory.mktemp("compare")
    spec = root / "small.toml"
    spec.write_text(SMALL)
    out = root / "out"
    assert main(["compare", str(spec), "--out", str(out)]) == 0
    with (out / "compare.csv").open() as fh:
        rows = list(csv.DictReader(fh))  # the header first
    return out, rows, spec


def test_compare_writes_the_files_with_one_row_per_run(small):
    out, rows, _ = small
    assert sorted(p.name for p in out.iterdir()) == sorted(compare.OUTPUT_FILES)
    assert (out / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with (out / "compare.csv").open() as fh:
        header = next(csv.reader(fh))
    assert header == [*compare.KEY_COLUMNS, *METRIC_NAMES, *STEADY_NAMES, "status", "message"]
    keys = [(r["steering"], r["velocity"], r["reference"], r["condition"]) for r in rows]
    assert keys == [("ailon", v, ref, c) for v in ("ismc", "ctc") for ref in ("paper", "circle")
                    for c in ("nominal", "limited")]


def test_compare_runs_equal_single_runs(small):
    """One batched, dispatching kernel gives each run's own numbers."""
    _, rows, spec_path = small
    spec = compare.load_spec(spec_path)
    at = {(r["velocity"], r["reference"], r["condition"]): r for r in rows}
    for v, c in (("ismc", "limited"), ("ctc", "nominal")):
        single = w.simulate(spec.scenario("ailon", v, "paper", c))
        row = at[(v, "paper", c)]
        assert row["status"] == "ok"
        for m in ("ise", "itae", "rms_pos_after", "peak_torque", "effort", "chattering"):
            assert float(row[m]) == pytest.approx(single.metrics[m], rel=1e-12, abs=0), m
        assert float(row["ss_pos"]) == pytest.approx(math.hypot(single.final["e1"], single.final["e2"]),
                                                     rel=1e-12)


def test_torque_limit_condition_holds_in_the_comparison(small):
    _, rows, _ = small
    limited = [r for r in rows if r["condition"] == "limited" and r["status"] == "ok"]
    assert limited
    assert all(float(r["peak_torque"]) <= 8.0 * (1 + 1e-12) for r in limited)
    nominal = [r for r in rows if r["condition"] == "nominal" and r["reference"] == "paper"]
    assert max(float(r["peak_torque"]) for r in nominal) > 8.0


def test_failed_runs_are_rows_with_empty_metrics(small):
    _, rows, _ = small
    failed = [r for r in rows if r["status"] != "ok"]
    assert failed and all(r["reference"] == "circle" for r in failed)
    for r in failed:
        assert r["status"] in ("singular", "diverged") and " at t = " in r["message"]
        assert all(r[m] == "" for m in METRIC_NAMES)


def _cells(line):
    """The cells of a Markdown table row ("\\|" is a literal bar)."""
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip()[1:-1])]


def _md_blocks(text):
    """{(reference, condition): (header, [cells per row])} from compare.md."""
    blocks, key, header = {}, None, None
    for line in text.splitlines():
        m = re.match(r"^## `(.+)` — `(.+)`$", line)
        if m:
            key, header = (m.group(1), m.group(2)), None
            blocks[key] = (None, [])
        elif key and line.startswith("| ") and header is None:
            header = _cells(line)
            blocks[key] = (header, [])
        elif key and line.startswith("| "):
            row = _cells(line)
            assert len(row) == len(header), line
            blocks[key][1].append(row)
    return blocks


def test_markdown_marks_the_best_value_of_each_column(small):
    out, rows, _ = small
    blocks = _md_blocks((out / "compare.md").read_text())
    assert set(blocks) == {(r["reference"], r["condition"]) for r in rows}
    titles = list(compare.MD_COLUMNS.values())
    n_bold = n_best = 0
    for (ref, cond), (header, cells) in blocks.items():
        assert header[2:-1] == titles
        block = [r for r in rows if r["reference"] == ref and r["condition"] == cond]
        assert [c[:2] for c in cells] == [[r["steering"], r["velocity"]] for r in block]
        for j, metric in enumerate(compare.MD_COLUMNS):
            values = [float(r[metric]) if r[metric] else math.nan for r in block]
            ok = [x for x, r in zip(values, block) if r["status"] == "ok" and math.isfinite(x)]
            n_best += bool(ok)
            for x, r, row_cells in zip(values, block, cells):
                bold = row_cells[2 + j].startswith("**")
                n_bold += bold
                assert bold == (bool(ok) and r["status"] == "ok" and x == min(ok)), (ref, cond, metric)
    # every column of every block with a finished run has its best marked (the
    # ailon runs on the circle meet Eq 7's singularity, so those blocks have none)
    assert n_best >= len(compare.MD_COLUMNS) and n_bold >= n_best


def test_markdown_cells_keep_bars_in_messages_inside_the_cell(small):
    _, rows, spec_path = small
    rows = [dict(r) for r in rows]
    for r in rows:
        for m in compare.METRIC_COLUMNS:
            r[m] = float(r[m]) if r[m] else math.nan
    rows[0].update(status="singular", message="steering law singular (|cos theta| too small)")
    text = compare.markdown(compare.CompareResult(compare.load_spec(spec_path), rows, 0.0))
    header, cells = _md_blocks(text)[(rows[0]["reference"], rows[0]["condition"])]
    assert cells[0][-1] == r"singular: steering law singular (\|cos theta\| too small)"


def test_resolved_spec_is_written_and_reads_back(small):
    out, _, spec_path = small
    again = compare.load_spec(out / "spec.toml")
    assert again == compare.load_spec(spec_path)
    # sections the spec omits come from the default spec
    assert again.initial == Initial() and list(again.steering) == ["ailon"]


def test_best_cells_ignores_failed_runs_and_nan_and_keeps_ties():
    def row(s, ref, x, status="ok"):
        return {"steering": s, "velocity": "v", "reference": ref, "condition": "c",
                "status": status, "m": x}

    rows = [row("a", "r1", 2.0), row("b", "r1", 1.0, "singular"), row("c", "r1", 2.0),
            row("d", "r1", math.nan), row("a", "r2", 5.0), row("b", "r2", 3.0)]
    assert compare.best_cells(rows, ["m"]) == {(0, "m"), (2, "m"), (5, "m")}


def test_default_spec_is_the_issue_comparison():
    spec = compare.load_spec(None)
    assert list(spec.steering) == ["ailon", "kanayama"]
    assert list(spec.velocity) == ["ismc", "super_twisting", "ctc", "pi"]
    assert [r.type for r in spec.reference.values()] == ["graph", "circle", "figure8"]
    cond = spec.condition
    assert list(cond) == ["nominal", "M_I_+10%", "disturbance", "torque_limit"]
    assert cond["nominal"] == {}
    assert (cond["M_I_+10%"]["plant"].mass_scale, cond["M_I_+10%"]["plant"].inertia_scale) == (1.1, 1.1)
    assert cond["disturbance"]["disturbance"].type == "random"
    assert cond["torque_limit"]["actuator"].torque_limit > 0
    assert spec.n_runs == 96
    # every reference of the default spec starts where the paper's does
    for ref in spec.reference.values():
        row = ref.build().evaluate(np.zeros(1))[0]
        assert row[:2] == pytest.approx([0.0, 1.0], abs=1e-12)


@pytest.mark.parametrize("text, expected", [
    ('[velocity.fast]\ntype = "ismcc"\n', ':2: [velocity.fast] type = "ismcc": unknown type'),
    ("[velocty.ismc]\n", ":1: unknown section 'velocty' in the compare spec; did you mean 'velocity'?"),
    ("[velocity.ismc]\nk1 = -1.0\n", ':2: [velocity.ismc] k1 = -1.0: must be'),
    ("[condition.hard.actuator]\ntorque_limit = 0.0\n",
     ":2: [condition.hard.actuator] torque_limit = 0.0: must be > 0"),
    ("[condition.hard.wind]\nforce = 1.0\n", "unknown table 'wind' in [condition.hard]"),
    ('steering = ["ailon", 3]\n', ":1: steering = [\"ailon\", 3]: must be an array of type names"),
    ("[simulation]\ndt = 0.003\nt_final = 1.0\n", "[simulation] t_final = 1 is not a whole multiple of dt"),
    ("[reference]\n", ":1: [reference] names nothing"),
    ("[condition.x]\n[condition.x.sensor]\nnoise_position = 0.1\nperiod = 0.0015\n",
     "[condition.x.sensor] period = 0.0015 is not a whole multiple"),
    ("steering = [\n", "TOML syntax error"),
])
def test_bad_spec_exits_2_with_one_line(tmp_path, capsys, text, expected):
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as code:
        main(["compare", str(spec), "--out", str(out), "--quiet"])
    assert code.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert expected in err[0] and err[0].startswith(f"error: {spec}")
    assert "Traceback" not in err[0]
    assert not out.exists()


def test_an_unrelated_folder_is_not_replaced_without_force(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL)
    with pytest.raises(SystemExit) as code:
        main(["compare", str(spec), "--out", str(out), "-q"])
    assert code.value.code == 2
    assert "--force" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine"


def test_the_peers_spec_measures_every_law_on_the_path_to_its_goal(tmp_path):
    """scenarios/compare_peers.toml, trimmed to the sine path and the nominal
    robot: its path file is read beside the spec, every law stops at its
    goal, and compare.md shows the path metrics for a path reference."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "scenarios"
    text = (root / "compare_peers.toml").read_text()
    text = text.split("[reference.figure8]")[0] + "[condition.nominal]\n"  # sine, nominal
    (tmp_path / "paths").mkdir()
    (tmp_path / "paths" / "sine.csv").write_text((root / "paths" / "sine.csv").read_text())
    spec = tmp_path / "peers.toml"
    spec.write_text(text.replace("t_final = 60.0", "t_final = 45.0"))
    out = tmp_path / "out"
    assert main(["compare", str(spec), "--out", str(out), "--quiet"]) == 0
    rows = {(r["steering"], r["velocity"]): r for r in csv.DictReader((out / "compare.csv").open())}
    assert len(rows) == 10 and all(r["status"] == "ok" for r in rows.values())
    for (steering, _), r in rows.items():
        assert 34.0 < float(r["t_goal"]) < 40.0, steering  # every law reaches the goal
        assert float(r["cross_track_max"]) < (0.025 if steering == "mppi" else 0.01), steering
    rpp, smc = rows["rpp", "ismc"], rows["kanayama", "ismc"]
    assert float(rpp["peak_torque"]) < 0.5 * float(smc["peak_torque"])
    md = (out / "compare.md").read_text()
    assert "| steering | velocity | t_goal [s] | cross-track RMS [m] |" in md
    assert "RMS pos. err. after t_settle" not in md  # no time-based table on a path


def test_a_kinematic_condition_runs_each_steering_law_once_with_no_velocity_law(tmp_path):
    """A condition on the kinematic plant: one row per steering law, "-" in the
    velocity cell, its own kernel beside the Eq 3 conditions', each row the
    single run's numbers; the spec's [goal] reaches every run."""
    from pathlib import Path

    from wmrtrack import simulate
    from wmrtrack.studies.compare.spec import NO_VELOCITY, load_spec

    root = Path(__file__).resolve().parents[1] / "scenarios"
    text = (root / "compare_peers.toml").read_text().split("[reference.figure8]")[0]
    text = text.replace("t_final = 60.0", "t_final = 45.0")
    text += '[condition.nominal]\n\n[condition.kinematic.plant]\ntype = "kinematic"\n\n'
    text += "[goal]\nxy_goal_tolerance = 0.3\n"
    (tmp_path / "paths").mkdir()
    (tmp_path / "paths" / "sine.csv").write_text((root / "paths" / "sine.csv").read_text())
    spec_path = tmp_path / "peers.toml"
    spec_path.write_text(text)
    spec = load_spec(spec_path)
    assert spec.n_runs == 5 * 2 + 5
    assert spec.goal is not None and spec.goal.xy_goal_tolerance == 0.3
    out = tmp_path / "out"
    assert main(["compare", str(spec_path), "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader((out / "compare.csv").open()))
    kin = [r for r in rows if r["condition"] == "kinematic"]
    assert [r["steering"] for r in kin] == ["ailon", "kanayama", "lqr", "rpp", "mppi"]
    assert {r["velocity"] for r in kin} == {NO_VELOCITY}
    assert all(r["status"] == "ok" and r["peak_torque"] in ("", "nan") for r in kin)
    assert {r["velocity"] for r in rows if r["condition"] == "nominal"} == {"ismc", "pi"}
    for r in kin:  # each row is the single run of its scenario
        single = simulate(spec.scenario(r["steering"], NO_VELOCITY, "sine", "kinematic"))
        assert float(r["t_goal"]) == single.metrics["t_goal"]
        assert float(r["cross_track_rms"]) == single.metrics["cross_track_rms"]
    md = (out / "compare.md").read_text()
    assert "## `sine` — `kinematic`" in md and "| rpp | - |" in md
