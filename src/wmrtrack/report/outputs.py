"""Output folders written whole or not at all.

:func:`output_dir` yields a temporary folder ``.NAME.partial-XXXX`` beside
the target; when the block ends normally it is renamed into place,
otherwise (an error, Ctrl-C, SIGTERM turned into an exception by the CLI)
it is removed, and an earlier result at the target is left untouched.  The
steps that must not be cut in the middle (creating and removing the
temporary folder, swapping it with an earlier result) run with SIGINT and
SIGTERM held back until they are done.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterable, Iterator
from os import PathLike
from pathlib import Path
from types import FrameType

from wmrtrack.errors import ScenarioError

_SIGNALS = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None)) if s)


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """Hold SIGINT and SIGTERM until the block ends, then deliver the first one.

    A no-op outside the main thread (where Python runs signal handlers).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        pending.append(signum)

    previous = {s: signal.signal(s, hold) for s in _SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if pending:
            signal.raise_signal(pending[0])


def _protected(target: Path, protect: Iterable[str | PathLike[str]]) -> str | None:
    """Why ``target`` must not be replaced, or None."""
    t = target.resolve()
    cwd = Path.cwd().resolve()
    if t == cwd or t in cwd.parents:
        return "it is the current folder or contains it"
    if t == Path.home().resolve() or t == Path(t.anchor):
        return "it is the home or root folder"
    if (t / ".git").exists():
        return "it holds a git repository"
    for given in protect:
        p = Path(given).resolve()
        if p == t or t in p.parents:
            return f"it contains {p.name}, an input of this run"
    return None


def check_target(
    target: str | PathLike[str], force: bool = False, protect: Iterable[str | PathLike[str]] = ()
) -> Path:
    """Refuse a target that is a file, or a non-empty folder without ``force``.

    Even with ``force``, a folder that holds one of the ``protect`` paths (the
    scenario file), the current folder, the home folder or a git repository is
    refused.  Raises :class:`~wmrtrack.errors.ScenarioError`.
    """
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise ScenarioError([f"--out {target}: exists and is not a folder"])
    if target.is_dir():
        if any(target.iterdir()) and not force:
            raise ScenarioError(
                [f"--out {target}: folder exists and is not empty (use --force to replace it)"]
            )
        why = _protected(target, protect)
        if why:
            raise ScenarioError([f"--out {target}: refusing to replace it ({why})"])
    return target


def _remove_parents(created: list[Path]) -> None:
    for folder in created:  # parents this call made, innermost first
        try:
            folder.rmdir()
        except OSError:
            break


def _remove(tmp: Path, created: list[Path]) -> None:
    shutil.rmtree(tmp, ignore_errors=True)
    _remove_parents(created)


@contextlib.contextmanager
def output_dir(
    target: str | PathLike[str], force: bool = False, protect: Iterable[str | PathLike[str]] = ()
) -> Iterator[Path]:
    """Context manager yielding a temporary folder that becomes ``target``.

    ``force`` replaces an earlier non-empty ``target``, only once the new
    folder is complete; see :func:`check_target` for what is refused.
    Parent folders created for the target are removed again if the block fails.
    """
    target = check_target(target, force, protect)
    parent = target.absolute().parent
    with deferred_signals():
        created = [p for p in (parent, *parent.parents) if not p.exists()]
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ScenarioError([f"--out {target}: cannot create {parent}: {err.strerror or err}"]) from None
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=parent))
            umask = os.umask(0)
            os.umask(umask)
            tmp.chmod(0o777 & ~umask)  # mkdtemp makes it private; the result should not be
        except OSError as err:
            _remove_parents(created)
            raise ScenarioError(
                [f"--out {target}: cannot write in {parent}: {err.strerror or err}"]
            ) from None
    try:
        yield tmp
    except BaseException:
        with deferred_signals():
            _remove(tmp, created)
        raise
    with deferred_signals():
        old = None
        try:
            if target.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=parent))
                os.replace(target, old / "previous")
            os.replace(tmp, target)
        except BaseException:
            if old is not None and (old / "previous").exists() and not target.exists():
                os.replace(old / "previous", target)
            _remove(tmp, [])
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
