"""A user's own laws and references: plugins.

A plugin is a Python module that registers components when imported (e.g.
``@wmrtrack.laws.register_velocity_law`` on a class, see docs/plugins.md).
It is found in one of three ways:

* **Entry points**: a distribution that declares
  ``[project.entry-points."wmrtrack.plugins"]`` (``mylaw = "mylaw"``) is
  loaded the first time a scenario names a type, or a table, that wmrtrack
  does not know (:func:`load_entry_points`), with no flag; ``wmrtrack
  check`` of a scenario that needs no plugin never looks for them.
* **Files and modules given**: ``--plugin PATH_OR_MODULE`` on every command
  (repeatable) and ``$WMRTRACK_PLUGINS`` (separated by ``os.pathsep``), or
  :func:`load_plugin` from Python.  A file ``dir/mylaw.py`` is imported as
  the module ``mylaw``.
* Plain ``import mylaw`` from Python before loading the scenario.

The plugins this process loaded travel with the tasks of an executor
(:func:`records`): every worker process and every Dask worker imports them
(:func:`ensure`) before its first task, a module by name, a file from its
path when the worker sees the same file, else from the source that came with
the task.  A worker that cannot import one is refused by name.

A plugin that fails to import is a :class:`PluginError`: one line naming the
plugin and the exception (exit code 2 on the command line).
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wmrtrack.errors import ScenarioError

GROUP = "wmrtrack.plugins"
"""The entry-point group of plugin distributions."""

ENV = "WMRTRACK_PLUGINS"
"""Environment variable: plugins to load, separated by ``os.pathsep``."""

HOW_TO_REGISTER = (
    f"a type of your own comes from a plugin that registers it: --plugin mylaw.py "
    f"on the command, ${ENV}, or an installed package's {GROUP!r} entry point "
    "(docs/plugins.md)"
)
"""What a message about an unknown type adds, to say how to register one."""


class PluginError(ScenarioError):
    """A plugin that cannot be found or imported (one line naming it and the exception)."""


@dataclass(frozen=True)
class Plugin:
    """One loaded plugin: ``given`` as the user wrote it, the ``module`` name it is
    imported as, and for a file its ``path`` and ``source`` (shipped to workers)."""

    given: str
    module: str
    path: str | None = None
    source: str | None = None

    def record(self) -> Record:
        """(given, module, path, source), picklable."""
        return (self.given, self.module, self.path, self.source)


Record = tuple[str, str, str | None, str | None]
"""A plugin as workers receive it: (given, module, path, source)."""

_LOADED: dict[str, Plugin] = {}
"""module name -> the plugin loaded under it, in load order."""

_ENTRY_POINTS_LOADED = False


def _one_line(err: BaseException) -> str:
    return f"{type(err).__name__}: {' '.join(str(err).split())}"


def _is_file(given: str) -> bool:
    return given.endswith(".py") or os.sep in given or (os.altsep is not None and os.altsep in given)


def _exec_file(name: str, path: Path, given: str):
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise PluginError([f"plugin {given}: not a Python file"])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # pickle and the generated kernels import it by this name
    try:
        spec.loader.exec_module(module)
    except BaseException as err:
        sys.modules.pop(name, None)
        if isinstance(err, KeyboardInterrupt):
            raise
        raise PluginError([f"plugin {given}: cannot import it ({_one_line(err)})"]) from None
    return module


def _found_elsewhere(name: str):
    """Where an importable module ``name`` is (its file, None for a built-in one), or
    False when there is none."""
    import importlib.util

    if name in sys.builtin_module_names:
        return None
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return False
    if spec is None:
        return False
    return spec.origin if spec.origin not in (None, "built-in", "frozen") else None


def load_plugin(given: str) -> Plugin:
    """Import the plugin ``given``: a ``.py`` file (imported as the module named
    after its stem) or a module name.  Loading one twice does nothing.
    Raises :class:`PluginError` (one line) when it cannot be imported."""
    import importlib

    given = str(given)
    if _is_file(given):
        path = Path(given).expanduser()
        if not path.is_file():
            raise PluginError([f"plugin {given}: no such file"])
        path = path.resolve()
        name = path.stem
        if not name.isidentifier():
            raise PluginError(
                [
                    f"plugin {given}: {name!r} is not a module name; name the file "
                    "like a Python module (letters, digits, _)"
                ]
            )
        try:
            source = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise PluginError([f"plugin {given}: cannot read it ({_one_line(err)})"]) from None
        held = sys.modules.get(name)
        where = getattr(held, "__file__", None) if held is not None else _found_elsewhere(name)
        if where is not False and (where is None or Path(where).resolve() != path):
            raise PluginError(
                [
                    f"plugin {given}: the module name {name!r} is taken by "
                    f"{where or 'a built-in module'}; rename the file"
                ]
            )
        if held is None:
            _exec_file(name, path, given)
        plugin = Plugin(given, name, str(path), source)
    else:
        if not all(part.isidentifier() for part in given.split(".")):
            raise PluginError([f"plugin {given}: neither a .py file nor a module name"])
        try:
            importlib.import_module(given)
        except KeyboardInterrupt:
            raise
        except BaseException as err:  # whatever the user's module raises
            raise PluginError([f"plugin {given}: cannot import it ({_one_line(err)})"]) from None
        plugin = Plugin(given, given)
    _LOADED.setdefault(plugin.module, plugin)
    return plugin


def load_from_environment() -> list[Plugin]:
    """Load the plugins ``$WMRTRACK_PLUGINS`` names (none when it is unset or empty)."""
    value = os.environ.get(ENV, "")
    return [load_plugin(p) for p in value.split(os.pathsep) if p.strip()]


def load_entry_points() -> bool:
    """Load every ``wmrtrack.plugins`` entry point not loaded yet (once per
    process); whether any was loaded now.  An entry point names a module (it
    registers its components when imported) or a function (called with no
    argument)."""
    global _ENTRY_POINTS_LOADED  # noqa: PLW0603  (once per process)
    if _ENTRY_POINTS_LOADED:
        return False
    _ENTRY_POINTS_LOADED = True
    from importlib.metadata import entry_points

    found = False
    for ep in sorted(entry_points(group=GROUP), key=lambda e: e.name):
        module = "".join(ep.value.split())  # "module" or "module:function"
        what = f"{ep.name} = {ep.value!r} (entry point of {ep.dist.name if ep.dist else '?'})"
        try:
            obj = ep.load()
            if callable(obj) and not isinstance(obj, type):
                obj()
        except KeyboardInterrupt:
            raise
        except BaseException as err:  # whatever the user's module raises
            raise PluginError([f"plugin {what}: cannot import it ({_one_line(err)})"]) from None
        _LOADED.setdefault(module, Plugin(what, module))
        found = True
    return found


def loaded() -> list[Plugin]:
    """The plugins this process loaded, in order."""
    return list(_LOADED.values())


def records() -> tuple[Record, ...]:
    """What workers need to import this process's plugins (picklable)."""
    return tuple(p.record() for p in _LOADED.values())


def _shipped_path(module: str, source: str) -> Path:
    """Where a worker that does not see a plugin's file keeps the source it received."""
    from wmrtrack.compile.cache import kernel_cache_dir

    digest = hashlib.sha256(source.encode()).hexdigest()[:16]
    folder = kernel_cache_dir() / "plugins" / digest
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{module}.py"
    if not path.exists() or path.read_text(encoding="utf-8") != source:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(source, encoding="utf-8")
        os.replace(tmp, path)
    return path


def ensure(recorded: tuple[Record, ...]) -> None:
    """Import, in this (worker) process, the plugins of :func:`records`; a module
    already imported is left as it is, unless it is a file whose source has
    changed since (a worker kept between runs): that one is imported again.
    Raises :class:`PluginError` naming the first plugin that cannot be imported."""
    import importlib

    for given, module, path, source in recorded:
        if module in sys.modules:
            mine = _LOADED.get(module)
            if source is None or mine is None or mine.source is None or mine.source == source:
                continue
            del sys.modules[module]  # an edited file: its new source
            del _LOADED[module]
        if source is None:  # a module (or an entry point's): by name, as installed here
            if module in _LOADED:
                continue
            name, _, function = module.partition(":")
            try:
                obj: Any = importlib.import_module(name)
                if function:
                    for part in function.split("."):
                        obj = getattr(obj, part)
                    obj()
            except KeyboardInterrupt:
                raise
            except BaseException as err:
                raise PluginError([f"plugin {given}: cannot import it ({_one_line(err)})"]) from None
            _LOADED.setdefault(module, Plugin(given, module))
            continue
        assert path is not None  # a file's record carries its path
        here = Path(path)
        try:
            same = here.is_file() and here.read_text(encoding="utf-8") == source
        except (OSError, UnicodeDecodeError):
            same = False
        _exec_file(module, here if same else _shipped_path(module, source), given)
        _LOADED.setdefault(module, Plugin(given, module, str(here), source))


def check(recorded: tuple[Record, ...]) -> str | None:
    """:func:`ensure` as a worker reports it: None, or the one-line problem."""
    try:
        ensure(recorded)
    except PluginError as err:
        return err.problems[0]
    return None


def run_task(recorded: tuple[Record, ...], fn: Callable[..., Any], payload: bytes, threads: int) -> Any:
    """A task on a worker: import the client's plugins, then ``fn(*args, threads=threads)``
    with ``args`` unpickled only then (they may hold a plugin's classes)."""
    import pickle

    try:
        ensure(recorded)
    except PluginError as err:
        raise PluginError([f"worker process {os.getpid()}: {err.problems[0]}"]) from None
    return fn(*pickle.loads(payload), threads=threads)
