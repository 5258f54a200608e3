""".ci/lint, the lint and type gate .ci/run passes before the tests, and the
typing the package ships: a finding of ruff, import-linter or pyright fails the gate with a
line naming the check; py.typed is in the wheel; pyright --verifytypes knows
at least 95 % of the public symbols."""

import importlib.util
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


SAMPLE_LAYERS = """[tool.importlinter]
root_package = "sample"

[[tool.importlinter.contracts]]
id = "layers"
name = "sample's layers"
type = "layers"
layers = ["sample.mod", "sample.base"]

"""


def project(tmp_path, source, base=""):
    """A small project with the repository's lint and type configuration, its
    import contract made the sample's (``sample.mod`` above ``sample.base``),
    and the modules ``src/sample/mod.py`` and ``src/sample/base.py``."""
    (tmp_path / "src" / "sample").mkdir(parents=True)
    (tmp_path / "src" / "sample" / "__init__.py").write_text("")
    (tmp_path / "src" / "sample" / "mod.py").write_text(source)
    (tmp_path / "src" / "sample" / "base.py").write_text(base or CLEAN)
    text = (ROOT / "pyproject.toml").read_text()
    start = text.index("[tool.importlinter]")
    end = text.index("\n[", text.rindex("[[tool.importlinter.contracts]]")) + 1
    (tmp_path / "pyproject.toml").write_text(text[:start] + SAMPLE_LAYERS + text[end:])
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


UP_THE_LAYERS = CLEAN + '''

def thrice(x: float) -> float:
    """3 x."""
    from sample.mod import twice  # a lazy import up the layers

    return twice(x) + x
'''


@needs_tools
def test_an_import_up_the_layers_fails_the_gate(tmp_path):
    r = lint(project(tmp_path, CLEAN, base=UP_THE_LAYERS))
    assert r.returncode == 1, r.stdout + r.stderr
    failed = [line for line in r.stderr.splitlines() if line.startswith("error: lint failed:")]
    assert len(failed) == 1 and "import-linter" in failed[0], r.stderr
    assert "sample.base -> sample.mod" in r.stdout


def _lint_imports(src: Path) -> subprocess.CompletedProcess:
    """lint-imports with the repository's contracts on the package under ``src``."""
    code = "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"
    return subprocess.run(
        [sys.executable, "-c", code, "--no-cache", str(ROOT / "pyproject.toml")],
        capture_output=True, text=True, cwd=src.parent, env={**os.environ, "PYTHONPATH": str(src)},
        timeout=300, check=False,
    )


@pytest.mark.skipif(importlib.util.find_spec("importlinter") is None, reason="import-linter comes with pip install -e '.[test]'")
def test_the_contracts_hold_and_catch_a_lazy_import_up_the_layers(tmp_path):
    """The package as it is keeps every contract; a copy where the model
    imports the engine inside a function breaks the layers contract, and
    one where the engine imports matplotlib breaks the figures contract."""
    shutil.copytree(ROOT / "src" / "wmrtrack", tmp_path / "src" / "wmrtrack",
                    ignore=shutil.ignore_patterns("__pycache__"))
    r = _lint_imports(tmp_path / "src")
    assert r.returncode == 0 and "broken" not in r.stdout.split("Contracts:")[-1].replace("0 broken", ""), r.stdout
    robot = tmp_path / "src" / "wmrtrack" / "model" / "robot.py"
    robot.write_text(robot.read_text() + "\n\ndef _up():\n    from wmrtrack.engine import batch\n\n    return batch\n")
    r = _lint_imports(tmp_path / "src")
    assert r.returncode != 0 and "wmrtrack.model.robot -> wmrtrack.engine.batch" in r.stdout, r.stdout
    robot.write_text(robot.read_text().split("\n\ndef _up():")[0])
    run = tmp_path / "src" / "wmrtrack" / "engine" / "run.py"
    run.write_text(run.read_text() + "\n\ndef _plot():\n    import matplotlib\n\n    return matplotlib\n")
    r = _lint_imports(tmp_path / "src")
    assert r.returncode != 0 and "no figures below the report layer BROKEN" in r.stdout, r.stdout


def test_ci_runs_the_gate_before_the_tests():
    run = (ROOT / ".ci" / "run").read_text().splitlines()
    steps = [line.strip() for line in run if not line.lstrip().startswith("#")]
    assert ".ci/lint" in steps and "python -m pytest" in steps
    assert steps.index(".ci/lint") < steps.index("python -m pytest")
    assert "set -euo pipefail" in steps  # so the gate's exit status stops the run


def test_ci_runs_readmes_commands_in_a_fresh_virtual_environment():
    """.ci/run creates a venv, activates it, and runs README's test command there (split at
    ``&&`` so that the lint gate runs between install and tests), on empty caches."""
    readme = (ROOT / "README.md").read_text()
    block = readme[readme.index("Run the tests") :]
    block = block[block.index("```sh") + 5 : block.index("```", block.index("```sh") + 5)]
    install, test = (part.strip() for part in block.strip().split("&&"))
    run = (ROOT / ".ci" / "run").read_text().splitlines()
    steps = [line.strip() for line in run if line.strip() and not line.lstrip().startswith("#")]
    venv = next(i for i, s in enumerate(steps) if s.startswith("python -m venv "))
    folder = steps[venv].split()[-1].strip('"')
    activate = next(
        i for i, s in enumerate(steps) if s.startswith("source ") and f"{folder}/bin/activate" in s
    )
    assert venv < activate < steps.index(install) < steps.index(".ci/lint") < steps.index(test)
    caches = next(s for s in steps if "WMRTRACK_CACHE_DIR=" in s)
    assert steps.index(caches) < steps.index(test) and "NUMBA_CACHE_DIR=" in caches
    # nothing installs into the caller's interpreter: every pip after the venv's activation
    assert not any("pip install" in s for s in steps[:activate])


def test_the_tools_are_pinned_in_the_test_extra():
    project_table = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project_table["optional-dependencies"]
    assert any(r.startswith("ruff==") for r in extras["lint"])
    assert any(r.startswith("pyright[nodejs]==") for r in extras["lint"])
    assert any(r.startswith("import-linter==") for r in extras["lint"])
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


def verifytypes_env(folder):
    """The environment under which ``pyright --verifytypes`` sees this interpreter's packages.

    verifytypes ignores ``--pythonpath``: it asks the first ``python3`` (then ``python``) on
    PATH for its search paths.  A folder holding ``python3`` and ``python`` scripts that exec
    this interpreter is put first on PATH, so that a venv (whose interpreter is known as a venv
    only by the path it is started with), the machine's interpreter, an editable and a
    non-editable install are all seen as the tests see them."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("python3", "python"):
        script = folder / name
        script.write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n')
        script.chmod(0o755)
    return {**os.environ, "PATH": f"{folder}{os.pathsep}{os.environ.get('PATH', '')}"}


@needs_tools
def test_pyright_knows_the_types_of_95_percent_of_the_public_symbols(tmp_path):
    import wmrtrack

    installed = Path(wmrtrack.__file__).resolve().parent
    r = subprocess.run(
        [sys.executable, "-m", "pyright", "--verifytypes", "wmrtrack", "--ignoreexternal", "--outputjson"],
        capture_output=True,
        text=True,
        timeout=900,
        # outside the checkout: pyright would otherwise take ./src ahead of what is installed
        cwd=tmp_path,
        env=verifytypes_env(tmp_path / "bin"),
        check=False,
    )
    report = json.loads(r.stdout)["typeCompleteness"]
    counts = report["exportedSymbolCounts"]
    assert report.get("pyTypedPath"), f"py.typed not found by pyright: {report.get('packageRootDirectory')!r}"
    # the package pyright read is the one this interpreter imports, whatever the install mode
    assert Path(report["packageRootDirectory"]).resolve() == installed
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
