"""The on-disk cache of generated kernels: where it is, what it holds, clearing it.

Generated kernel modules (:mod:`wmrtrack.engine.codegen`) are written to
:func:`kernel_cache_dir`: ``$WMRTRACK_CACHE_DIR/kernels``, else
``$XDG_CACHE_HOME/wmrtrack/kernels``, else ``~/.cache/wmrtrack/kernels``.
numba keeps their machine code beside them (``kernels/__pycache__``) or,
when ``$NUMBA_CACHE_DIR`` is set, in a folder of it named after the
kernels folder.

Where the cache folder cannot be written, :func:`writable_kernel_dir` says
so once on stderr and uses one fallback folder,
``<tempdir>/wmrtrack-<uid>/kernels``, reused by every later call and process.
"""

from __future__ import annotations

import errno
import functools
import hashlib
import os
import shutil
import stat
import sys
import tempfile
from pathlib import Path
from typing import Any

PACKAGE_DIR = Path(os.path.abspath(__file__)).parents[1]
"""The folder of the installed ``wmrtrack`` package."""

_RESOLVED: dict = {}


@functools.cache
def package_digest() -> str:
    """A digest of every ``*.py`` of the installed wmrtrack package (read once per process)."""
    h = hashlib.sha256()
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        h.update(path.relative_to(PACKAGE_DIR).as_posix().encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def kernel_cache_dir() -> Path:
    """Where generated kernels live: ``$WMRTRACK_CACHE_DIR/kernels``, else
    ``$XDG_CACHE_HOME/wmrtrack/kernels``, else ``~/.cache/wmrtrack/kernels``."""
    root = os.environ.get("WMRTRACK_CACHE_DIR")
    if not root:
        root = os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "wmrtrack")
    return Path(root) / "kernels"


def fallback_kernel_dir() -> Path:
    """The one folder used when :func:`kernel_cache_dir` cannot be written."""
    uid = os.getuid() if hasattr(os, "getuid") else os.environ.get("USERNAME", "user")
    return Path(tempfile.gettempdir()) / f"wmrtrack-{uid}" / "kernels"


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except OSError:
        return False


def _private(folder: Path) -> bool:
    """Whether ``folder`` (and its parent, in the shared temporary folder) is
    ours alone: code imported from it must not be writable by others."""
    try:
        folder.parent.mkdir(mode=0o700, exist_ok=True)
        folder.mkdir(mode=0o700, exist_ok=True)
        for f in (folder.parent, folder):
            st = os.lstat(f)
            if not stat.S_ISDIR(st.st_mode):
                return False
            if hasattr(os, "getuid") and (
                st.st_uid != os.getuid() or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
            ):
                return False
    except OSError:
        return False
    return _writable(folder)


def writable_kernel_dir() -> Path:
    """:func:`kernel_cache_dir`, created, or the fallback folder where it cannot
    be written (said once per folder and process, one line on stderr)."""
    folder = kernel_cache_dir()
    key = str(folder)
    if key in _RESOLVED:
        return _RESOLVED[key]
    used = folder
    if not _writable(folder):
        used = fallback_kernel_dir()
        if not _private(used):
            used = Path(tempfile.mkdtemp(prefix="wmrtrack-kernels-"))
        print(
            f"wmrtrack: the kernel cache folder {folder} cannot be written; using {used} instead",
            file=sys.stderr,
        )
    _RESOLVED[key] = used
    return used


def _numba_cache_root() -> Path | None:
    """``$NUMBA_CACHE_DIR`` as numba sees it (None when unset)."""
    try:
        from numba.core import config

        root = getattr(config, "CACHE_DIR", None)  # set by numba from $NUMBA_CACHE_DIR
    except ImportError:  # pragma: no cover
        root = os.environ.get("NUMBA_CACHE_DIR", "")
    return Path(root) if root else None


def numba_entry(folder: Path, real: bool = False) -> Path | None:
    """The folder of ``$NUMBA_CACHE_DIR`` where numba caches functions of the
    source files in ``folder`` (numba's ``UserProvidedCacheLocator``:
    ``<folder name>_<sha1 of the absolute folder path>``; with ``real``, of
    the path with symbolic links resolved); None when unset."""
    root = _numba_cache_root()
    if root is None:
        return None
    path = os.path.realpath(folder) if real else os.path.abspath(folder)
    return root / "_".join([os.path.split(path)[-1], hashlib.sha1(path.encode()).hexdigest()])


def _numba_entries(folder: Path) -> list[Path]:
    return sorted({e for e in (numba_entry(folder), numba_entry(folder, real=True)) if e})


def numba_cache_dir(folder: Path | None = None) -> Path:
    """Where numba caches the machine code of the kernels in ``folder``
    (default :func:`kernel_cache_dir`)."""
    folder = kernel_cache_dir() if folder is None else folder
    return numba_entry(folder) or folder / "__pycache__"


def _package_dirs() -> list[Path]:
    return sorted({p.parent for p in PACKAGE_DIR.rglob("*.py")} | {PACKAGE_DIR})


def _size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) if path.is_dir() else 0


def _kernel_dirs() -> list[Path]:
    folders = [kernel_cache_dir()]
    used = _RESOLVED.get(str(folders[0]))
    fallback = fallback_kernel_dir()
    for f in (used, fallback):
        if f is not None and f not in folders and f.is_dir():
            folders.append(f)
    return folders


def info() -> dict[str, Any]:
    """The kernel cache: ``folder``, ``kernels`` (generated kernel modules),
    ``engines`` (:func:`kernel_engines`), ``generated`` (every generated
    module), ``bytes`` (with numba's cache files), ``numba_cache`` (where numba keeps their machine code) and
    ``writable``."""
    folder = kernel_cache_dir()
    numba = numba_cache_dir(folder)
    modules = sorted(folder.glob("*.py")) if folder.is_dir() else []
    size = _size(folder)
    if numba_entry(folder) is not None:
        size += _size(numba)
    writable = os.access(folder, os.W_OK) if folder.exists() else True
    return {
        "folder": folder,
        "kernels": sum(m.name.startswith("kernel_") for m in modules),
        "engines": kernel_engines(folder, numba),
        "generated": len(modules),
        "bytes": size,
        "numba_cache": numba,
        "writable": writable,
    }


def kernel_engines(folder: Path, numba: Path) -> dict[str, list[str]]:
    """Each generated kernel module of ``folder`` (its file name) -> the engines
    holding it compiled: ``numba`` where numba's cache (``numba``) has an entry
    for it, ``c: <compiler>, <target>, <flags>`` for each shared library of the C
    engine (:mod:`wmrtrack.compile.native`) built from it."""
    import json

    out: dict[str, list[str]] = {}
    if not folder.is_dir():
        return out
    for module in sorted(folder.glob("kernel_*.py")):
        out[module.name] = ["numba"] if numba.is_dir() and any(numba.glob(f"{module.stem}.*.nbi")) else []
    for entry in sorted(folder.glob("ckernel_*.json")):
        try:
            built = json.loads(entry.read_text())
            name = str(built["module"]).removeprefix("wmrtrack_") + ".py"
            what = f"c: {built['identity']}, {built['target']}, {' '.join(built['flags'])}"
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if entry.with_suffix(".so").exists():
            out.setdefault(name, []).append(what)
    return out


def _remove(path: Path) -> tuple[int, int]:
    """Remove a file or folder; (files, bytes) removed."""
    if path.is_symlink() or path.is_file():
        size = path.lstat().st_size
        path.unlink()
        return 1, size
    if not path.is_dir():
        return 0, 0
    files = [f for f in path.rglob("*") if f.is_file()]
    size = sum(f.stat().st_size for f in files)
    shutil.rmtree(path, onerror=_written_meanwhile)
    return len(files), size


def _written_meanwhile(function, path, exc_info) -> None:
    """rmtree's error handler: a file another process removed or added while the
    folder was being removed (a compile writing its cache) is left to it; any
    other error is raised."""
    err = exc_info[1]
    if isinstance(err, OSError) and err.errno in (errno.ENOENT, errno.ENOTEMPTY):
        return
    raise err


def clear() -> tuple[int, int]:
    """Remove the generated kernels and their numba cache files (the cache
    folder, and the fallback folder if used, are left empty), and, when
    ``$NUMBA_CACHE_DIR`` is set, numba's entries for the source folders of
    the wmrtrack package and for the kernel folders (nothing else of it).
    Returns (files, bytes) removed."""
    files = size = 0
    for folder in _kernel_dirs():
        if folder.is_dir():
            for child in folder.iterdir():
                n, b = _remove(child)
                files, size = files + n, size + b
        for entry in _numba_entries(folder):
            n, b = _remove(entry)
            files, size = files + n, size + b
    for folder in _package_dirs():
        for entry in _numba_entries(folder):
            n, b = _remove(entry)
            files, size = files + n, size + b
    return files, size
