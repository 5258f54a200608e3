"""Bad scenarios: each gets one clear line naming the place, exit code 2, no
traceback and no output folder (the corpus in tests/corpus/), and the
validation works the same for tables added later."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import pytest
from pydantic import Field

from cli_utils import invoke, run_subprocess
from wmrtrack import ScenarioError, load_scenario, parse_scenario
from wmrtrack.model.config import Config
from wmrtrack.scenario import scenario as scenario_module
from wmrtrack.scenario.scenario import register_study_table
from wmrtrack.scenario.check import check_scenario

CORPUS = Path(__file__).with_name("corpus")


def _index() -> dict[str, str]:
    out = {}
    for line in (CORPUS / "expected.tsv").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, fragment = line.split("\t", 1)
            out[name] = fragment
    return out


EXPECTED = _index()


def test_corpus_is_complete_and_large():
    files = {p.name for p in CORPUS.glob("*.toml")}
    assert files == set(EXPECTED), "every corpus file needs an expected fragment and vice versa"
    assert len(files) >= 30


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_corpus_file_run_exits_2_with_its_message(name, tmp_path, monkeypatch):
    monkeypatch.chdir(CORPUS)  # messages name the file as given
    out = tmp_path / "out"
    res = invoke("run", name, "--out", out)
    assert res.code == 2, res.err
    assert EXPECTED[name] in res.err, res.err
    assert "Traceback" not in res.err
    assert all(line.startswith("error: ") for line in res.error_lines), res.err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no .partial- folder either
    assert not (CORPUS / "PWNED").exists()


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_corpus_file_check_exits_2_with_one_line_per_problem(name, monkeypatch):
    monkeypatch.chdir(CORPUS)
    res = invoke("check", name)
    assert res.code == 2
    assert EXPECTED[name] in res.err
    assert "Traceback" not in res.err
    assert len(res.error_lines) == 1, res.err  # every corpus file has exactly one problem
    assert res.error_lines[0].startswith(f"error: {name}")


@pytest.mark.parametrize("name", ["unknown_key_robot.toml", "syntax_unclosed_header.toml",
                                  "g_python_code.toml"])
def test_corpus_through_the_real_script(name, tmp_path):
    res = run_subprocess("run", CORPUS / name, "--out", tmp_path / "out", cwd=tmp_path)
    assert res.code == 2
    assert EXPECTED[name] in res.err
    assert "Traceback" not in res.err
    assert list(tmp_path.iterdir()) == []
    assert not (tmp_path / "PWNED").exists()


def test_all_problems_of_a_file_in_one_pass_sorted_by_line(tmp_path):
    sc = tmp_path / "many.toml"
    sc.write_text(
        "t_final = 3.0\n"              # 1
        "[robot]\n"                    # 2
        "mas = 9.0\n"                  # 3
        "inertia = -1\n"               # 4
        "[simulation]\n"               # 5
        "dt = 0.003\n"                 # 6
        "control_period = 0.0045\n"    # 7
        "[velocity]\n"                 # 8
        "eps1 = nan\n"                 # 9
        "[steer]\n"                    # 10
    )
    with pytest.raises(ScenarioError) as info:
        load_scenario(sc)
    lines = info.value.problems
    assert [line.split(":")[1] for line in lines] == ["1", "3", "4", "7", "9", "10"]
    assert info.value.source == str(sc)
    assert str(info.value) == "\n".join(lines)
    res = invoke("check", sc)
    assert res.code == 2 and len(res.error_lines) == 6


def test_scenario_error_is_a_value_error_and_dicts_get_no_file_prefix():
    with pytest.raises(ValueError) as info:
        parse_scenario({"robot": {"mass": -1.0}})
    assert isinstance(info.value, ScenarioError)
    assert info.value.problems == ["[robot] mass = -1.0: must be > 0"]


def test_pydantic_wording_is_replaced():
    with pytest.raises(ScenarioError) as info:
        parse_scenario({"robot": {"mass": -1.0, "inertia": "x"}, "velocity": {"k1": "auto"},
                        "simulation": {"record_every": 2.5}})
    text = str(info.value)
    for raw in ("Input should", "greater than", "valid number", "literal[", "float_parsing"):
        assert raw not in text
    assert "[velocity] k1 = \"auto\": must be a number or \"rule\", not a string" in text


def test_check_reports_problems_only_seen_on_the_evaluated_reference(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text('[reference]\ng = "1/(x - 2)"\n')
    scenario = load_scenario(sc)  # parses fine
    with pytest.raises(ScenarioError, match=r"s\.toml:1: \[reference\] is not finite"):
        check_scenario(scenario, str(sc))
    res = invoke("check", sc)
    assert res.code == 2 and "Traceback" not in res.err and "RuntimeWarning" not in res.err


def test_check_several_files(tmp_path):
    good, bad = tmp_path / "good.toml", tmp_path / "bad.toml"
    good.write_text("[simulation]\nt_final = 2.0\n")
    bad.write_text("[robot]\nmass = 0\n")
    res = invoke("check", good, bad, tmp_path / "missing.toml")
    assert res.code == 2
    assert f"{good}: ok" in res.out
    assert f"{bad}:2: [robot] mass = 0: must be > 0" in res.err
    assert f"{tmp_path / 'missing.toml'}: no such file" in res.err
    assert invoke("check", good).code == 0


# --- tables added later: the same messages without code in scenario.py ---------

class _Dist(Config):
    """A distribution."""

    uniform: tuple[float, float] | None = Field(None, description="bounds [1]")
    seed: int = Field(0, ge=0, description="seed")


class _Study(Config):
    """A nested table as a Monte Carlo table might have."""

    samples: int = Field(100, ge=1, description="number of samples")
    vary: dict[str, _Dist] = Field(default_factory=dict, description="what varies")
    inner: _Dist = Field(default_factory=_Dist, description="one nested table")


class _Gust(Config):
    type: Literal["gust"] = "gust"
    strength: float = Field(1.0, gt=0, description="[N]")


class _Ramp(Config):
    type: Literal["ramp"] = "ramp"
    slope: float = Field(1.0, description="[N/s]")


STUDY_MODELS = {"study": _Study, "wind": {"gust": _Gust, "ramp": _Ramp}}


@pytest.fixture
def extra_tables(monkeypatch):
    """Study tables [study] and [wind], declared as a study module declares its own."""
    monkeypatch.setattr(scenario_module, "STUDY_TABLES", set(scenario_module.STUDY_TABLES))
    for name in STUDY_MODELS:
        register_study_table(name)
    assert set(STUDY_MODELS) <= scenario_module.STUDY_TABLES


def _study_problems(sc, name):
    """What a study does with its table: parse the raw ``sc.extras[name]`` with
    its model (or its registry keyed by ``type``): (object, problems)."""
    return scenario_module._validate_table(name, STUDY_MODELS[name], sc.extras[name])


def _study(sc, name):
    """The parsed study table, or a ScenarioError with one line per problem."""
    obj, problems = _study_problems(sc, name)
    if problems:
        raise ScenarioError([p.text for p in problems])
    return obj


def _problems(data) -> list[str]:
    sc = parse_scenario(data)  # a study table is kept as given ...
    assert set(sc.extras) == set(data)
    with pytest.raises(ScenarioError) as info:  # ... and its study refuses it
        for name in sc.extras:
            _study(sc, name)
    return info.value.problems


def test_a_study_table_is_unknown_until_declared():
    data = {"study": {"samples": 5}}
    with pytest.raises(ScenarioError, match=r"unknown table \[study\]"):
        parse_scenario(data)


def test_extra_tables_stay_raw_in_extras_and_validate_in_their_study(extra_tables):
    data = {"study": {"samples": 5, "vary": {"plant.mass": {"uniform": [1, 2]}}},
            "wind": {"type": "ramp", "slope": 2.0}}
    sc = parse_scenario(data)
    assert sc.extras == data
    assert sc.to_dict()["study"] == data["study"] and sc.to_dict()["wind"] == data["wind"]
    assert _study(sc, "study").vary["plant.mass"].uniform == (1.0, 2.0)
    wind = _study(sc, "wind")
    assert isinstance(wind, _Ramp) and wind.slope == 2.0


def test_a_study_table_must_be_a_table(extra_tables):
    with pytest.raises(ScenarioError) as info:
        parse_scenario({"study": 5})
    assert info.value.problems == ["study = 5: must be a table [study], not an integer"]


@pytest.mark.parametrize("data,line", [
    ({"study": {"sample": 5}}, "unknown key 'sample' in [study]; did you mean 'samples'?"),
    ({"study": {"inner": {"sed": 1}}}, "unknown key 'sed' in [study.inner]; did you mean 'seed'?"),
    ({"study": {"vary": {"initial.x": {"unifrm": [0, 1]}}}},
     "unknown key 'unifrm' in [study.vary.\"initial.x\"]; did you mean 'uniform'?"),
    ({"study": {"vary": {"initial.x": {"uniform": [0]}}}},
     '[study.vary."initial.x"] uniform = [0]: must have 2 items'),
    ({"study": {"vary": {"x": {"seed": -1}}}}, "[study.vary.x] seed = -1: must be >= 0"),
    ({"study": {"vary": {"x": {"seed": True}}}},
     "[study.vary.x] seed = true: must be a whole number, not a boolean"),
    ({"study": {"samples": "5"}}, '[study] samples = "5": must be a whole number, not a string'),
    ({"wind": {"slope": 1.0}}, '[wind] type: is required; one of "gust", "ramp"'),
    ({"wind": {"type": "gst"}}, 'did you mean "gust"?'),
    ({"wind": {"type": "gust", "slope": 1.0}},
     "unknown key 'slope' in [wind] (type \"gust\"); it belongs in [wind] type \"ramp\""),
    ({"wind": {"type": "gust", "strength": 0}}, "[wind] strength = 0: must be > 0"),
])
def test_extra_tables_get_the_same_messages(extra_tables, data, line):
    problems = _problems(data)
    assert len(problems) == 1 and line in problems[0], problems


def test_extra_table_lines_are_located_in_the_file(extra_tables, tmp_path):
    from wmrtrack.scenario.toml_lines import key_lines, locate

    sc = tmp_path / "s.toml"
    sc.write_text('[study]\nsamples = 3\n\n[study.vary."plant.mass"]\nuniform = [1.0]\n')
    _, problems = _study_problems(load_scenario(sc), "study")
    lines = key_lines(sc.read_text())
    assert [f"{sc}:{locate(lines, p.loc)}: {p.text}" for p in problems] == [
        f'{sc}:5: [study.vary."plant.mass"] uniform = [1.0]: must have 2 items']
