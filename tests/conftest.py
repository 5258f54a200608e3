"""Shared fixtures: the paper's runs are computed once per test session.

The suite compiles its kernels into a cache of its own, one folder per test
session (``$WMRTRACK_CACHE_DIR`` and ``$NUMBA_CACHE_DIR``, each unless the
caller sets it), never into the user's: set here, before wmrtrack or numba
is imported.

Hypothesis profiles, for the property tests that leave the number of
examples to the profile (``tests/test_expression_fuzz.py``): ``short``, the
default, keeps ``python -m pytest`` quick; ``fuzz2000`` runs 2,000 examples
(``--hypothesis-profile=fuzz2000``).  Tests that set ``max_examples``
themselves keep it under either.
"""

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import settings

SHORT_EXAMPLES = 100
EXAMPLE_DEADLINE_MS = 5000
settings.register_profile("short", max_examples=SHORT_EXAMPLES, deadline=EXAMPLE_DEADLINE_MS)
settings.register_profile("fuzz2000", max_examples=2000, deadline=EXAMPLE_DEADLINE_MS)
settings.load_profile("short")  # --hypothesis-profile, read after this file, overrides it

_SESSION_CACHE = None
if not os.environ.get("WMRTRACK_CACHE_DIR") or not os.environ.get("NUMBA_CACHE_DIR"):
    _SESSION_CACHE = Path(tempfile.mkdtemp(prefix="wmrtrack-tests-"))
    if not os.environ.get("WMRTRACK_CACHE_DIR"):
        os.environ["WMRTRACK_CACHE_DIR"] = str(_SESSION_CACHE / "wmrtrack")
    if not os.environ.get("NUMBA_CACHE_DIR"):
        os.environ["NUMBA_CACHE_DIR"] = str(_SESSION_CACHE / "numba")
    if "numba" in sys.modules:  # numba reads its configuration when imported
        from numba.core import config

        config.reload_config()


def pytest_configure(config):
    """With several workers (pytest-xdist), compile the kernels most tests
    share once, before the workers start, into the session's cache, so that
    they load them instead of compiling them side by side."""
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    from wmrtrack.studies import paper
    from wmrtrack.studies.single import simulate_many

    def short(sc):
        return sc.replace(simulation=sc.simulation.model_copy(update={"t_final": sc.simulation.dt}))

    # Eq 7 + ISMC here while a second process compiles Eq 7 + CTC (simulate_many)
    simulate_many({name: short(sc) for name, sc in paper.cases().items()})


def pytest_unconfigure(config):
    if _SESSION_CACHE is not None:
        shutil.rmtree(_SESSION_CACHE, ignore_errors=True)


@pytest.fixture(autouse=True, scope="module")
def package_registries_only():
    """Every test module starts and ends with the package's own laws,
    references and effects: a law a module registers (tests/user_law.py, a
    law written by a test) is gone when the module ends, whichever worker
    runs which module next (the generated docs list what is registered)."""
    from wmrtrack.laws import STEERING_LAWS, VELOCITY_LAWS
    from wmrtrack.reference.specs import REFERENCES
    from wmrtrack.scenario.effects import EFFECT_TABLES

    registries = (STEERING_LAWS, VELOCITY_LAWS, REFERENCES, EFFECT_TABLES)
    saved = [dict(r) for r in registries]
    yield
    for registry, before in zip(registries, saved):
        registry.clear()
        registry.update(before)


@pytest.fixture(scope="session")
def paper_runs():
    """Results of every case of wmrtrack.paper.cases(), by name."""
    from wmrtrack import simulate
    from wmrtrack.studies import paper

    return {name: simulate(sc) for name, sc in paper.cases().items()}


@pytest.fixture
def run_python():
    """``run(code, cache, pythonpath=None, stdin=None)``: run Python ``code`` in
    a new process whose kernel cache is the folder ``cache`` (``cache/wmrtrack``
    and ``cache/numba``), with ``pythonpath`` first on its path; returns the
    JSON its last line of output prints.  A failure shows its stderr."""

    def run(code, cache, pythonpath=None, stdin=None):
        cache = Path(cache)
        env = dict(os.environ, WMRTRACK_CACHE_DIR=str(cache / "wmrtrack"),
                   NUMBA_CACHE_DIR=str(cache / "numba"))
        if pythonpath is not None:
            env["PYTHONPATH"] = os.pathsep.join([str(pythonpath), env.get("PYTHONPATH", "")])
        proc = subprocess.run([sys.executable, "-c", code], env=env, input=stdin,
                              capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, proc.stderr[-4000:]
        return json.loads(proc.stdout.strip().splitlines()[-1])

    return run
