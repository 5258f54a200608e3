"""A damaged cache entry is rebuilt with one warning line, never fatal: numba's
index (.nbi) and data (.nbc) files truncated or garbage, a process killed while
it writes one, a generated module and a path_*.json file damaged."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

# a compiled function cached by numba, in a module of its own (compiles in well under a second);
# GUARD decides how wmrtrack's guard gets installed, or whether it does
_MODULE = """
import numba
from wmrtrack.jit import njit


@{decorator}(cache=True)
def f(x):
    return 2.0 * x + 1.0
"""

_RUN = """
import sys
sys.path.insert(0, {folder!r})
GUARD = {guard!r}
if GUARD == "explicit":
    from wmrtrack.jit import guard_numba_cache
    guard_numba_cache()
import cached
value = cached.f(3.0)
stats = cached.f.stats
print(value, sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
"""


def _python(code, **env):
    env = {**os.environ, **env}
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300, check=False
    )


def _run(tmp_path, guard="explicit", extra=""):
    code = extra + _RUN.format(folder=str(tmp_path / "src"), guard=guard)
    return _python(code, NUMBA_CACHE_DIR=str(tmp_path / "numba"))


def _module(tmp_path, decorator="numba.njit"):
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "cached.py").write_text(_MODULE.format(decorator=decorator))


def _entry(tmp_path, suffix):
    (path,) = (tmp_path / "numba").rglob(f"cached.f-*{suffix}")
    return path


def _damage(path: Path, how: str) -> None:
    if how == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 3])
    elif how == "garbage":
        path.write_bytes(b"garbage\n" + bytes(range(256)))
    else:
        path.write_bytes(b"")


@pytest.mark.parametrize(
    ("suffix", "how"), [(".nbc", "truncated"), (".nbi", "garbage"), (".nbi", "truncated"), (".nbc", "empty")]
)
def test_a_damaged_numba_entry_is_compiled_again_with_one_warning_and_rewritten(tmp_path, suffix, how):
    _module(tmp_path)
    first = _run(tmp_path)
    assert first.returncode == 0 and first.stdout.split() == ["7.0", "0", "1"], first.stderr
    path = _entry(tmp_path, suffix)
    _damage(path, how)

    again = _run(tmp_path)
    assert again.returncode == 0, again.stderr
    assert again.stdout.split() == ["7.0", "0", "1"]  # compiled again, the same value
    lines = again.stderr.splitlines()
    assert len(lines) == 1 and "warning" in lines[0] and "damaged" in lines[0] and str(path) in lines[0], (
        lines
    )

    after = _run(tmp_path)  # the entry was rewritten: loaded from the cache, nothing said
    assert after.returncode == 0 and after.stdout.split() == ["7.0", "1", "0"], after.stderr
    assert after.stderr == ""


def test_without_the_guard_the_damaged_entry_is_fatal(tmp_path):
    """What the guard is for: numba alone ends every later run in an unpickling error."""
    _module(tmp_path)
    assert _run(tmp_path, guard="none").returncode == 0
    _damage(_entry(tmp_path, ".nbc"), "truncated")
    again = _run(tmp_path, guard="none")
    assert again.returncode != 0 and "pickle data was truncated" in again.stderr


def test_wmrtracks_own_njit_installs_the_guard(tmp_path):
    """A function compiled through wmrtrack.jit.njit needs no explicit call."""
    _module(tmp_path, decorator="njit")
    assert _run(tmp_path, guard="none").returncode == 0
    path = _entry(tmp_path, ".nbi")
    _damage(path, "garbage")
    again = _run(tmp_path, guard="none")
    assert again.returncode == 0 and again.stdout.split()[0] == "7.0", again.stderr
    assert len(again.stderr.splitlines()) == 1 and str(path) in again.stderr


_KILLED_WHILE_WRITING = """
import os, signal
from numba.core import caching

def _save_data(self, name, data):  # the first half of the file, then the process dies
    data = self._dump(data)
    with open(self._data_path(name), "wb") as f:
        f.write(data[: len(data) // 2])
    os.kill(os.getpid(), signal.SIGKILL)

caching.IndexDataCacheFile._save_data = _save_data
"""


def test_a_process_killed_while_it_writes_an_entry_leaves_nothing_fatal(tmp_path):
    _module(tmp_path)
    killed = _run(tmp_path, extra=_KILLED_WHILE_WRITING)
    assert killed.returncode == -9
    half = _entry(tmp_path, ".nbc")
    assert half.stat().st_size > 0

    again = _run(tmp_path)
    assert again.returncode == 0 and again.stdout.split() == ["7.0", "0", "1"], again.stderr
    assert len(again.stderr.splitlines()) == 1 and str(half) in again.stderr
    after = _run(tmp_path)
    assert after.returncode == 0 and after.stdout.split() == ["7.0", "1", "0"] and after.stderr == ""


_GENERATED = """
import sys
from wmrtrack.compile.modules import load_generated
module = load_generated("damagecheck", {source!r})
print(module.VALUE, module.__file__)
"""


@pytest.mark.parametrize("how", ["truncated", "garbage"])
def test_a_damaged_generated_module_is_written_again_with_one_warning(tmp_path, how):
    code = _GENERATED.format(source=f"# {tmp_path}\nVALUE = 42\n")

    def run():
        return _python(code, WMRTRACK_CACHE_DIR=str(tmp_path / "cache"))

    first = run()
    assert first.returncode == 0, first.stderr
    value, path = first.stdout.split()
    assert value == "42"
    _damage(Path(path), how)
    again = run()
    assert again.returncode == 0 and again.stdout.split() == ["42", path], again.stderr
    lines = again.stderr.splitlines()
    assert len(lines) == 1 and "damaged" in lines[0] and path in lines[0], lines
    assert run().stderr == ""


_PATH_FACT = """
from wmrtrack.reference import derivatives
key = ("damage-check", {token!r})
held = derivatives.known(key)
print(held, derivatives._file(key))
if not held:
    derivatives.remember(key)
"""


@pytest.mark.parametrize("how", ["truncated", "garbage"])
def test_a_damaged_path_file_is_computed_again_with_one_warning(tmp_path, how):
    code = _PATH_FACT.format(token=str(tmp_path))

    def run():
        return _python(code, WMRTRACK_CACHE_DIR=str(tmp_path / "cache"))

    first = run()
    assert first.returncode == 0 and first.stdout.split()[0] == "False", first.stderr
    path = Path(first.stdout.split()[1])
    assert json.loads(path.read_text())["value"] is True
    assert run().stdout.split()[0] == "True"  # remembered
    _damage(path, how)
    again = run()
    assert again.returncode == 0 and again.stdout.split()[0] == "False", again.stderr
    lines = again.stderr.splitlines()
    assert len(lines) == 1 and "damaged" in lines[0] and str(path) in lines[0], lines
    after = run()
    assert after.stdout.split()[0] == "True" and after.stderr == ""
