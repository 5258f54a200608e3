"""Output folders written whole or not at all.

:func:`output_dir` yields a temporary folder beside the target; when the
block ends normally it is renamed into place, otherwise (error, Ctrl-C,
SIGTERM turned into an exception by the CLI) it is removed, and an earlier
result at the target is left untouched.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

from .errors import ScenarioError

__all__ = ["output_dir", "check_target"]


def check_target(target, force: bool = False) -> Path:
    """Refuse a target that is a file, or a non-empty folder without ``force``."""
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise ScenarioError([f"--out {target}: exists and is not a folder"])
    if target.is_dir() and any(target.iterdir()) and not force:
        raise ScenarioError([f"--out {target}: folder exists and is not empty (use --force to replace it)"])
    return target


@contextlib.contextmanager
def output_dir(target, force: bool = False):
    """Context manager yielding a temporary folder that becomes ``target``."""
    target = check_target(target, force)
    parent = target.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if target.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=parent))
        os.replace(target, old / "previous")
    try:
        os.replace(tmp, target)
    except BaseException:
        if old is not None:
            os.replace(old / "previous", target)
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
