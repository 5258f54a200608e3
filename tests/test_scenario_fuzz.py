"""Property: a valid scenario mutated at random (keys dropped, renamed, moved,
values retyped or perturbed) either validates or raises ScenarioError whose
lines each name a table, never any other exception; from a dict and from the
same TOML text alike."""

from __future__ import annotations

import copy
import math
import tempfile
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wmrtrack import Scenario, ScenarioError, load_scenario, parse_scenario
from wmrtrack.scenario.check import check_scenario
from wmrtrack.laws.velocity import CTC

BASES = [
    Scenario().to_dict(),
    Scenario(velocity=CTC()).to_dict(),
    {**Scenario().to_dict(), "friction": {"coulomb_force": 0.1}, "actuator": {"torque_limit": 50.0}},
]

ODD_VALUES = st.one_of(
    st.text(max_size=12), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 0.0, -1.0, 1e-300, 1e308, -1e308, "rule", "graph", "ismc", "sat", "x",
                     "sin(x)", "x^2", "1/x", "t", "9**9**9**9", "", [], {}, [1.0, 2.0], [[0, 0]],
                     {"mass": 1.0}]),
    st.lists(st.floats(-10, 10), max_size=3),
).map(copy.deepcopy)  # sampled dicts and lists are shared objects: a mutation must not reach them

KEY_TEXT = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_.0123456789 -", min_size=1, max_size=10)


def _paths(data, prefix=()):
    for k, v in data.items():
        yield (*prefix, k)
        if isinstance(v, dict):
            yield from _paths(v, (*prefix, k))


def _parent(data, path):
    node = data
    for k in path[:-1]:
        node = node[k]
    return node


@st.composite
def mutated(draw):
    data = _copy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 4))):
        paths = list(_paths(data))
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = _parent(data, path)
        key = path[-1]
        action = draw(st.sampled_from(["drop", "rename", "typo", "retype", "perturb", "move"]))
        if action == "drop":
            del parent[key]
        elif action == "rename":
            parent[draw(KEY_TEXT)] = parent.pop(key)
        elif action == "typo" and len(key) > 1:
            i = draw(st.integers(0, len(key) - 1))
            parent[key[:i] + key[i + 1:]] = parent.pop(key)
        elif action == "retype":
            parent[key] = draw(ODD_VALUES)
        elif action == "perturb" and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            factor = draw(st.sampled_from([-1.0, 0.0, 0.5, 1.5, 1e6, 1e-6]))
            value = parent[key] * factor + draw(st.sampled_from([0.0, 0.0013, -3.0]))
            parent[key] = int(value) if isinstance(parent[key], int) else value
        elif action == "move" and len(path) == 2:
            tables = [t for t, v in data.items() if isinstance(v, dict)]
            target = draw(st.sampled_from(tables))
            data[target][key] = parent.pop(key)
    return data


def _copy(data):
    return {k: _copy(v) if isinstance(v, dict) else v for k, v in data.items()}


def _outcome(fn):
    try:
        return fn(), None
    except ScenarioError as err:
        return None, err


def _assert_good_error(err):
    assert err.problems, "a ScenarioError must carry at least one problem"
    for line in err.problems:
        assert line.strip() and "\n" not in line
        assert "[" in line, line  # every problem names its table
        assert "Input should" not in line and "validation error" not in line, line


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_dict_validates_or_raises_scenario_error(data):
    sc, err = _outcome(lambda: parse_scenario(data))
    if err is not None:
        _assert_good_error(err)
    else:
        assert isinstance(sc, Scenario)
        dumped = sc.to_dict()
        # every value the mutant gives is the parsed scenario's value at that key
        for path in _paths(data):
            given_value = _parent(data, path)[path[-1]]
            if isinstance(given_value, dict):
                continue
            assert _same_value(_parent(dumped, path).get(path[-1]), given_value), (path, given_value)
        # and the resolved scenario round-trips through to_dict unchanged
        assert parse_scenario(dumped).to_dict() == dumped


def _same_value(parsed, given):
    if isinstance(given, (list, tuple)):
        return (isinstance(parsed, (list, tuple)) and len(parsed) == len(given)
                and all(_same_value(p, g) for p, g in zip(parsed, given)))
    if isinstance(given, float) and math.isnan(given):
        return isinstance(parsed, float) and math.isnan(parsed)
    return parsed == given and isinstance(parsed, bool) == isinstance(given, bool)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_toml_file_behaves_like_the_dict(data):
    try:
        text = tomli_w.dumps(data)
    except (TypeError, ValueError):  # not expressible in TOML (e.g. mixed arrays)
        return
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "s.toml"
        path.write_text(text)
        from_dict = _outcome(lambda: parse_scenario(data))
        from_file = _outcome(lambda: load_scenario(path))
    assert (from_dict[1] is None) == (from_file[1] is None)
    if from_file[1] is not None:
        _assert_good_error(from_file[1])
        assert all(line.startswith(f"{path}:") for line in from_file[1].problems)
        # the same problems, the file's with file:line in front
        assert sorted(p.split(": ", 1)[1] for p in from_file[1].problems) == sorted(
            from_dict[1].problems)


def _short(data):
    data = _copy(data)
    data["simulation"] = {"t_final": 1.0, "dt": 0.01}
    return data


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_valid_mutants_pass_or_fail_the_deep_check_cleanly(data):
    sc, err = _outcome(lambda: parse_scenario(_short(data)))
    if sc is None:
        return
    _, err = _outcome(lambda: check_scenario(sc))
    if err is not None:
        _assert_good_error(err)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_values_refused_in_every_numeric_key(value):
    base = Scenario().to_dict()
    for table, keys in base.items():
        for key, v in keys.items():
            if isinstance(v, float):
                with pytest.raises(ScenarioError, match=rf"\[{table}\] {key} = .*finite"):
                    parse_scenario({table: {key: value}})
