"""The C engine: a combination's generated kernel module, translated to C99 and
built by the system compiler into a shared library loaded with ctypes.

The kernel template (:mod:`wmrtrack.engine.kernel`) is written in the subset
that :mod:`wmrtrack.export.translate` reads, so the C is the same computation,
operation for operation, as the machine code numba makes of it: with
``-ffp-contract=off`` and no fast-math flag the results are the same bits
(tests/test_native.py).  numba stays the fallback.

Engine choice, ``$WMRTRACK_ENGINE``:

* ``auto`` (default): C where a compiler works and the components translate,
  else numba (one notice on stderr says why);
* ``c``: C, or an error naming what is missing (a :class:`~wmrtrack.errors.ScenarioError`);
* ``numba``: numba only.

The compiler is ``$CC`` (a command, split like a shell word list), else the
first of ``cc``, ``gcc``, ``clang`` on PATH; flags are :data:`FLAGS`, the
user's ``$CFLAGS`` is ignored (no ``-Ofast`` slips in).  A library is cached
in the kernel cache folder as ``ckernel_<digest>.so`` beside the generated
module it was translated from; the digest covers that module's name (itself a
digest of everything the kernel depends on), the compiler's identity
(``--version``), its target (``-dumpmachine``) and the flags.  A JSON file of
the same stem records them (``wmrtrack cache info``).  A library that does not
load (truncated, another architecture) is built again with one warning.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wmrtrack.engine.cache import writable_kernel_dir

__all__ = ["FLAGS", "CKernel", "Compiler", "EngineError", "engine_choice", "find_compiler", "native_kernel"]

FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fno-math-errno", "-fPIC", "-shared")
"""The compiler flags: IEEE operations as written (no contraction into fused
multiply-adds, no fast-math), position-independent code of a shared library."""

ENGINES = ("auto", "c", "numba")


class EngineError(RuntimeError):
    """The C engine cannot be had for a kernel: no compiler, a construct the
    translator does not take, or a failed build (one line)."""


@dataclass(frozen=True)
class Compiler:
    """A C compiler: its command, ``--version``'s first line and ``-dumpmachine``'s target."""

    command: tuple[str, ...]
    identity: str
    target: str


def engine_choice() -> str:
    """``$WMRTRACK_ENGINE`` (``auto`` when unset); a ScenarioError naming the value if unknown."""
    value = os.environ.get("WMRTRACK_ENGINE", "auto").strip().lower() or "auto"
    if value not in ENGINES:
        from wmrtrack.errors import ScenarioError

        raise ScenarioError([f"WMRTRACK_ENGINE={value!r}: expected one of {', '.join(ENGINES)}"])
    return value


def _probe(command: tuple[str, ...]) -> Compiler | None:
    try:
        opts: dict = {"capture_output": True, "text": True, "timeout": 30}
        version = subprocess.run([*command, "--version"], check=False, **opts)
        target = subprocess.run([*command, "-dumpmachine"], check=False, **opts)
    except (OSError, subprocess.SubprocessError):
        return None
    if version.returncode != 0 or target.returncode != 0:
        return None
    first = (version.stdout.strip().splitlines() or ["?"])[0]
    return Compiler(command, first, target.stdout.strip())


@functools.cache
def _find(cc: str | None, path: str | None) -> Compiler | None:
    if cc:
        words = tuple(shlex.split(cc))
        return _probe(words) if words else None
    for name in ("cc", "gcc", "clang"):
        found = shutil.which(name, path=path)
        if found:
            compiler = _probe((found,))
            if compiler is not None:
                return compiler
    return None


def find_compiler() -> Compiler | None:
    """The C compiler the engine uses (None: none works): ``$CC``, else ``cc``,
    ``gcc`` or ``clang`` on PATH."""
    return _find(os.environ.get("CC") or None, os.environ.get("PATH"))


_NOTICES: set = set()
_LOCK = threading.RLock()


def _notice(text: str) -> None:
    """One line on stderr, once per process."""
    if text not in _NOTICES:
        _NOTICES.add(text)
        print(f"wmrtrack: notice: {text}", file=sys.stderr)


# the kernel's arguments (engine/kernel.py), in order: the translator's types
def _kernel_types() -> list:
    from wmrtrack.export.translate import F, I, arr

    A1, A2, A3, N1 = arr(1), arr(2), arr(3), arr(1, I)
    return [A2, F, I, I, A2, A2, A2, A2, A2, A2, N1, I, I, F, F, A2, A2, A3, A3, A2, N1, A1, N1]


PRELUDE = "#include <math.h>\n#include <stdint.h>\n\n"


def kernel_c_source(kernel: Any) -> str:
    """The C99 of a generated module's ``kernel`` (a numba dispatcher) and all
    it calls, with the exported entry point ``wmrtrack_kernel``; an
    :class:`~wmrtrack.export.translate.ExportError` naming the construct, file
    and line where the components leave the translator's subset."""
    from wmrtrack.export.translate import Translator

    tr = Translator()
    f = tr.function(kernel, _kernel_types())
    return PRELUDE + tr.helper_source() + "\n\n" + tr.source() + "\n" + tr.entry(f, "wmrtrack_kernel")


def _digest(module: str, compiler: Compiler) -> str:
    text = "\n".join([module, *compiler.command, compiler.identity, compiler.target, *FLAGS])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _build(source: str, compiler: Compiler, lib: Path) -> None:
    """Compile ``source`` into ``lib`` (written under a temporary name, then renamed)."""
    with tempfile.TemporaryDirectory(prefix="wmrtrack-cc-") as tmp:
        c_file = Path(tmp) / (lib.stem + ".c")
        c_file.write_text(source)
        out = Path(tmp) / lib.name
        run = subprocess.run(
            [*compiler.command, *FLAGS, "-o", str(out), str(c_file), "-lm"],
            check=False,
            capture_output=True,
            text=True,
        )
        if run.returncode != 0:
            first = (run.stderr.strip().splitlines() or ["no message"])[0]
            raise EngineError(f"{compiler.command[0]} could not build the C kernel: {first}")
        part = lib.with_suffix(f".{os.getpid()}.{threading.get_ident()}.tmp")
        shutil.copyfile(out, part)
        os.replace(part, lib)
        c_copy = lib.with_suffix(".c")  # the source beside it, to read
        part = c_copy.with_suffix(f".{os.getpid()}.{threading.get_ident()}.tmp")
        part.write_text(source)
        os.replace(part, c_copy)


def _load(lib: Path) -> ctypes.CDLL | None:
    try:
        return ctypes.CDLL(str(lib))
    except OSError:
        return None


class CKernel:
    """The C kernel of one combination, called like the numba kernel it was
    translated from (the same arguments: float64 and int64 arrays in C order,
    numbers); the call releases the GIL.  ``py_func`` is that kernel's Python
    function (its module is the generated module), ``library`` the shared library."""

    def __init__(self, library: Path, numba_kernel: Any, info: dict):
        self.library = library
        self.py_func = numba_kernel.py_func
        self.numba_kernel = numba_kernel
        self.info = info
        dll = _load(library)
        if dll is None:
            raise OSError(f"cannot load {library}")
        self._dll = dll
        fn = dll.wmrtrack_kernel
        fn.restype = None
        self._spec = []  # per argument: ndim (0: number) and the ctypes type of a number
        argtypes = []
        from wmrtrack.export.translate import Arr

        for t in _kernel_types():
            if isinstance(t, Arr):  # an array: its data pointer, then its extents
                self._spec.append((t.ndim, np.float64 if t.elem == "double" else np.int64))
                argtypes += [ctypes.c_void_p] + [ctypes.c_int64] * t.ndim
            else:
                self._spec.append((0, ctypes.c_double if t == "double" else ctypes.c_int64))
                argtypes.append(ctypes.c_double if t == "double" else ctypes.c_int64)
        fn.argtypes = argtypes
        self._fn = fn

    def __call__(self, *args: Any) -> None:
        if len(args) != len(self._spec):
            raise TypeError(f"the kernel takes {len(self._spec)} arguments, not {len(args)}")
        flat: list = []
        for k, (a, (ndim, kind)) in enumerate(zip(args, self._spec)):
            if ndim == 0:
                flat.append(a)
                continue
            if not (
                isinstance(a, np.ndarray) and a.ndim == ndim and a.dtype == kind and a.flags.c_contiguous
            ):
                need = f"a C-contiguous {ndim}-d {np.dtype(kind)} array"
                raise TypeError(f"kernel argument {k}: {need} is needed")
            flat.append(a.ctypes.data)
            flat += a.shape
        self._fn(*flat)

    def __reduce__(self):
        return (_rebuild, (self.numba_kernel,))


def _rebuild(numba_kernel: Any) -> Any:
    return native_kernel(numba_kernel)


def _info_path(lib: Path) -> Path:
    return lib.with_suffix(".json")


def native_kernel(numba_kernel: Any) -> Any:
    """The kernel to run for a generated module's numba ``kernel``, by
    ``$WMRTRACK_ENGINE``: a :class:`CKernel` (built, or loaded from the cache),
    or ``numba_kernel`` itself where C cannot be had (with one notice saying why,
    under ``auto``; a :class:`~wmrtrack.errors.ScenarioError` under ``c``)."""
    choice = engine_choice()
    if choice == "numba":
        return numba_kernel
    try:
        return _c_kernel(numba_kernel)
    except EngineError as err:
        if choice == "c":
            from wmrtrack.errors import ScenarioError

            raise ScenarioError([f"WMRTRACK_ENGINE=c: {err}"]) from None
        _notice(f"{err}; the numba engine is used")
        return numba_kernel


def _c_kernel(numba_kernel: Any) -> CKernel:
    from wmrtrack.export.translate import ExportError

    module = numba_kernel.py_func.__module__
    compiler = find_compiler()
    if compiler is None:
        raise EngineError(
            "no C compiler found ($CC, cc, gcc or clang; install one, e.g. Debian's gcc, "
            "or pip install 'wmrtrack[cc]' and set CC='python -m ziglang cc')"
        )
    with _LOCK:
        folder = writable_kernel_dir()
        lib = folder / f"ckernel_{_digest(module, compiler)}.so"
        if lib.exists():
            info = _read_info(lib)
            if info is not None:
                try:
                    return CKernel(lib, numba_kernel, info)
                except OSError:
                    pass
            print(f"wmrtrack: warning: the C kernel {lib} is damaged; building it again", file=sys.stderr)
        try:
            source = kernel_c_source(numba_kernel)
        except ExportError as err:
            raise EngineError(f"C engine: {err}") from None
        _build(source, compiler, lib)
        info = {
            "engine": "c",
            "module": module,
            "compiler": " ".join(compiler.command),
            "identity": compiler.identity,
            "target": compiler.target,
            "flags": list(FLAGS),
        }
        part = _info_path(lib).with_suffix(f".{os.getpid()}.tmp")
        part.write_text(json.dumps(info, indent=1) + "\n")
        os.replace(part, _info_path(lib))
        return CKernel(lib, numba_kernel, info)


def _read_info(lib: Path) -> dict | None:
    try:
        info = json.loads(_info_path(lib).read_text())
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) and info.get("engine") == "c" else None
