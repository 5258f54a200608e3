"""Generated Python modules, imported from the kernel cache folder under a
name that is a digest of everything their compiled code depends on."""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import sys
import threading
from types import ModuleType

import numpy as np

from wmrtrack.compile.cache import package_digest, writable_kernel_dir

__all__ = ["load_generated"]

_LOADING = threading.RLock()
"""Held while a generated module is written and executed: a thread asking for it
meanwhile waits, instead of finding it half made in ``sys.modules``."""


@functools.cache
def _versions() -> str:
    """The versions a generated module's compiled code depends on, read from
    the installed distributions: numba is not imported for this (the C engine
    compiles generated modules without it)."""
    from importlib.metadata import version

    from wmrtrack.compile.pmath import MATH

    return (
        f"numba {version('numba')}, llvmlite {version('llvmlite')}, numpy {np.__version__}, "
        f"python {sys.version} {sys.implementation.cache_tag}, math {MATH}"
    )


def load_generated(stem: str, source: str, salt: str = "") -> ModuleType:
    """Import generated Python ``source`` as the module file
    ``<stem>_<digest>.py`` in the kernel cache folder, the digest covering
    ``source``, ``salt`` (e.g. digests of the files it imports), every source
    file of the wmrtrack package and the numba, llvmlite, NumPy and Python
    versions, so that numba's disk cache of its functions is reused between
    processes and never outlives an edit.  Where the cache folder is not
    writable, one fallback folder is used
    (:func:`wmrtrack.compile.cache.writable_kernel_dir`).  Imported once per process.
    """
    text = f"{source}\n{salt}\n{package_digest()}\n{_versions()}"
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    name = f"wmrtrack_{stem}_{digest}"
    with _LOADING:
        return _load(name, f"{stem}_{digest}.py", source)


def _load(name: str, file: str, source: str) -> ModuleType:
    """The module ``name`` of :func:`load_generated`, from ``file`` in the kernel
    cache folder (written if it does not hold ``source``); under ``_LOADING``."""
    if name in sys.modules:
        return sys.modules[name]
    folder = writable_kernel_dir()
    path = folder / file
    held = path.read_bytes() if path.exists() else None
    if held != source.encode():
        if held is not None:  # its name holds the digest of its source: damaged, or not ours
            print(
                f"wmrtrack: warning: the generated module {path} is damaged; writing it again",
                file=sys.stderr,
            )
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_bytes(source.encode())
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None  # a .py file of a folder that exists
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # numba's cache re-imports it by name
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module
