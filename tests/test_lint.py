""".ci/lint, the lint and type gate .ci/run passes before the tests, and the
typing the package ships: a finding of ruff or pyright fails the gate with a
line naming the check; py.typed is in the wheel; pyright --verifytypes knows
at least 95 % of the public symbols."""

import json
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = ROOT / ".ci" / "lint"

CLEAN = '''"""A module with nothing to find."""


def twice(x: float) -> float:
    """2 x."""
    return 2.0 * x
'''


def have(module):
    r = subprocess.run([sys.executable, "-m", module, "--version"], capture_output=True, check=False)
    return r.returncode == 0


needs_tools = pytest.mark.skipif(
    not (have("ruff") and have("pyright")), reason="ruff and pyright come with pip install -e '.[test]'"
)


def project(tmp_path, source):
    """A small project with the repository's lint and type configuration and
    one module ``src/sample/mod.py``."""
    (tmp_path / "src" / "sample").mkdir(parents=True)
    (tmp_path / "src" / "sample" / "__init__.py").write_text("")
    (tmp_path / "src" / "sample" / "mod.py").write_text(source)
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def lint(folder):
    env = {**os.environ, "PYTHON": sys.executable}
    return subprocess.run(
        ["bash", str(LINT), str(folder)], capture_output=True, text=True, env=env, timeout=600, check=False
    )


@needs_tools
def test_a_clean_project_passes(tmp_path):
    r = lint(project(tmp_path, CLEAN))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "lint: all checks passed" in r.stdout


@needs_tools
@pytest.mark.parametrize(
    ("source", "check"),
    [
        (CLEAN.replace('."""\n', '."""\n\nimport os\n', 1), "ruff check"),  # an unused import
        (CLEAN.replace("return 2.0 * x", "return 2.0*x"), "ruff format"),
        (CLEAN.replace("return 2.0 * x", 'return 2.0 * x + "1"'), "pyright"),  # float + str
    ],
    ids=["lint-rule", "format", "type"],
)
def test_a_finding_fails_with_a_line_naming_its_check(tmp_path, source, check):
    r = lint(project(tmp_path, source))
    assert r.returncode == 1, r.stdout + r.stderr
    failed = [line for line in r.stderr.splitlines() if line.startswith("error: lint failed:")]
    assert len(failed) == 1 and check in failed[0], r.stderr


def test_ci_runs_the_gate_before_the_tests():
    run = (ROOT / ".ci" / "run").read_text().splitlines()
    steps = [line.strip() for line in run if not line.lstrip().startswith("#")]
    assert ".ci/lint" in steps and "python -m pytest" in steps
    assert steps.index(".ci/lint") < steps.index("python -m pytest")
    assert "set -euo pipefail" in steps  # so the gate's exit status stops the run


def test_the_tools_are_pinned_in_the_test_extra():
    project_table = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project_table["optional-dependencies"]
    assert any(r.startswith("ruff==") for r in extras["lint"])
    assert any(r.startswith("pyright[nodejs]==") for r in extras["lint"])
    assert any("lint" in r for r in extras["test"] if r.startswith("wmrtrack["))


def test_the_wheel_ships_py_typed(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    (wheel,) = tmp_path.glob("wmrtrack-*.whl")
    assert "wmrtrack/py.typed" in zipfile.ZipFile(wheel).namelist()


@needs_tools
def test_pyright_knows_the_types_of_95_percent_of_the_public_symbols():
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pyright",
            "--pythonpath",
            sys.executable,
            "--verifytypes",
            "wmrtrack",
            "--ignoreexternal",
            "--outputjson",
        ],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,
        check=False,
    )
    report = json.loads(r.stdout)["typeCompleteness"]
    counts = report["exportedSymbolCounts"]
    assert report["pyTypedPath"], "py.typed not found by pyright"
    assert report["completenessScore"] >= 0.95, counts
    for name in (
        "wmrtrack.Controller",
        "wmrtrack.Result",
        "wmrtrack.simulate",
        "wmrtrack.engine.batch.Batch",
        "wmrtrack.laws.register_velocity_law",
        "wmrtrack.laws.register_steering_law",
    ):
        symbol = next(s for s in report["symbols"] if s["name"] == name)
        assert symbol["isTypeKnown"], (name, symbol["diagnostics"])
