"""Compiled functions built as C: a numba function of the translator's subset
(:mod:`wmrtrack.compile.translate`) translated to C99, built by the system
compiler into a shared library, loaded with ctypes and called like the numba
function (the C engine's kernel, :mod:`wmrtrack.engine.native`; reference
grids; the controller's step, :mod:`wmrtrack.runtime.cstep`).  With
``-ffp-contract=off`` and no fast-math flag the results are numba's bits
(tests/test_native.py).  numba stays the fallback.

Engine choice, ``$WMRTRACK_ENGINE``:

* ``auto`` (default): C where a compiler works and the components translate,
  else numba (one notice on stderr says why);
* ``c``: C, or an error naming what is missing (a :class:`~wmrtrack.errors.ScenarioError`);
* ``numba``: numba only.

The compiler is ``$CC`` (a command, split like a shell word list), else the
first of ``cc``, ``gcc``, ``clang`` on PATH, else zig's clang where the
``ziglang`` package is installed (``pip install 'wmrtrack[cc]'``); flags are
:func:`compiler_flags` (:data:`FLAGS`, at ``-O3`` for GCC), the
user's ``$CFLAGS`` is ignored (no ``-Ofast`` slips in).  A library is cached
in the kernel cache folder as ``ckernel_<digest>.so`` (a kernel),
``cfunc_<digest>.so`` (a reference grid, the stage table's columns; the
kernel library exports the latter too, as a rider, so a first run
calls the compiler twice, not three times) or ``cstep_<digest>.so`` (a
controller's step, :mod:`wmrtrack.runtime.cstep`) beside the generated
modules; grids are built at ``-O1`` (:data:`GRID_FLAGS`), the rest with
:func:`compiler_flags`.  The digest covers the module's name (itself a
digest of everything its code depends on), the compiler's identity
(``--version``), its target (``-dumpmachine``) and the flags.  A JSON file of
the same stem records them (``wmrtrack cache info``).  A library that does not
load (truncated, another architecture) is built again with one warning.
"""

from __future__ import annotations

import contextlib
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
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wmrtrack.compile.cache import writable_kernel_dir

__all__ = [
    "FLAGS",
    "GCC_FLAGS",
    "GRID_FLAGS",
    "CFunction",
    "Compiler",
    "EngineError",
    "compiler_flags",
    "engine_choice",
    "find_compiler",
    "native_function",
    "native_library",
    "no_notices",
    "notice",
]

FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fno-math-errno", "-fPIC", "-shared")
"""The compiler flags: IEEE operations as written (no contraction into fused
multiply-adds, no fast-math), for the compiler's generic target,
position-independent code of a shared library.  Not ``-march=native``: with
it gcc 12 gave other bits for some controller steps on Zen 3, even with
contraction off (docs/performance.md, "The C engine")."""

GCC_FLAGS = tuple("-O3" if flag == "-O2" else flag for flag in FLAGS)
"""The flags of a kernel or a controller step built by GCC: :data:`FLAGS` at
``-O3``, whose kernels ran 2-12 % faster than ``-O2``'s in
``benchmarks/bench_engines.py`` (gcc 12, the same bits) for about 10 % more
compile time; clang's ran slower at ``-O3`` and keep ``-O2``
(:func:`compiler_flags`)."""

GRID_FLAGS = tuple("-O1" if flag == "-O2" else flag for flag in FLAGS)
"""The flags of a reference grid's library (:func:`native_function`): called
once per table, not per robot-step, so ``-O1``, which compiles in about
two thirds of ``-O2``'s time.  No optimisation level changes a result here:
without fast-math and with contraction off, each IEEE operation is kept as
written at every level."""

ENGINES = ("auto", "c", "numba")


class EngineError(RuntimeError):
    """The C engine cannot be had for a kernel: no compiler, a construct the
    translator does not take, or a failed build (one line)."""


@dataclass(frozen=True)
class Compiler:
    """A C compiler: its command, ``--version``'s first line, ``-dumpmachine``'s
    target and its family (``gcc``, ``clang`` or ``other``, from ``--version``)."""

    command: tuple[str, ...]
    identity: str
    target: str
    family: str = "other"


def compiler_flags(compiler: Compiler) -> tuple[str, ...]:
    """The flags a kernel or a controller step is built with by ``compiler``:
    :data:`GCC_FLAGS` for GCC, else :data:`FLAGS`."""
    return GCC_FLAGS if compiler.family == "gcc" else FLAGS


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
    text = version.stdout.lower()
    family = "clang" if "clang" in text else "gcc" if "free software foundation" in text else "other"
    return Compiler(command, first, target.stdout.strip(), family)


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
    import importlib.util

    if importlib.util.find_spec("ziglang") is not None:  # the wmrtrack[cc] extra: zig's clang
        return _probe((sys.executable, "-m", "ziglang", "cc"))
    return None


def find_compiler() -> Compiler | None:
    """The C compiler the engine uses (None: none works): ``$CC``, else ``cc``,
    ``gcc`` or ``clang`` on PATH, else ``python -m ziglang cc`` where the
    ``ziglang`` package is installed (``pip install 'wmrtrack[cc]'``)."""
    return _find(os.environ.get("CC") or None, os.environ.get("PATH"))


_NOTICES: set = set()
_LOCK = threading.RLock()


def notice(text: str) -> None:
    """One line on stderr, once per process (none while :func:`no_notices` holds)."""
    if text not in _NOTICES and not _QUIET:
        _NOTICES.add(text)
        print(f"wmrtrack: notice: {text}", file=sys.stderr)


_QUIET: list = []


@contextlib.contextmanager
def no_notices() -> Iterator[None]:
    """No fallback notice while this holds: for a caller that reports the same
    cause itself (``wmrtrack export c`` names the construct it cannot translate)."""
    with _LOCK:
        _QUIET.append(True)
    try:
        yield
    finally:
        with _LOCK:
            _QUIET.pop()


PRELUDE = "#include <math.h>\n#include <stdint.h>\n\n"
FUNCTION_ENTRY = "wmrtrack_function"


def c_source(fn: Any, types: list, entry: str, riders: tuple = ()) -> str:
    """The C99 of the compiled function ``fn`` (a numba dispatcher) for the
    translator's argument ``types``, and all it calls, with the exported entry
    point ``entry``, and the entry points of ``riders`` (``(fn, types, entry)``
    each) beside it; an :class:`~wmrtrack.compile.translate.ExportError` naming
    the construct, file and line where it leaves the translator's subset."""
    from wmrtrack.compile.translate import Translator

    tr = Translator()
    f = tr.function(fn, types)
    extra = [(tr.function(rfn, rtypes), rentry) for rfn, rtypes, rentry in riders]
    entries = tr.entry(f, entry) + "".join("\n" + tr.entry(rf, rentry) for rf, rentry in extra)
    return PRELUDE + tr.helper_source() + "\n\n" + tr.source() + "\n" + entries


def _build(source: str, compiler: Compiler, lib: Path, flags: tuple[str, ...] = FLAGS) -> None:
    """Compile ``source`` into ``lib`` (written under a temporary name, then renamed)."""
    with tempfile.TemporaryDirectory(prefix="wmrtrack-cc-") as tmp:
        c_file = Path(tmp) / (lib.stem + ".c")
        c_file.write_text(source)
        out = Path(tmp) / lib.name
        run = subprocess.run(
            [*compiler.command, *flags, "-o", str(out), str(c_file), "-lm"],
            check=False,
            capture_output=True,
            text=True,
        )
        if run.returncode != 0:
            first = (run.stderr.strip().splitlines() or ["no message"])[0]
            raise EngineError(f"{compiler.command[0]} could not build {lib.name}: {first}")
        _replace(lib, out.read_bytes())
        _replace(lib.with_suffix(".c"), source.encode())  # the source beside it, to read


def _replace(path: Path, data: bytes) -> None:
    """Write ``path`` whole or not at all (a temporary file, then a rename)."""
    part = path.with_suffix(f"{path.suffix}.{os.getpid()}.{threading.get_ident()}.tmp")
    part.write_bytes(data)
    os.replace(part, path)


class CFunction:
    """A compiled function built as C, called like the numba function it was
    translated from (the same arguments: float64 and int64 arrays in C order,
    numbers); the call releases the GIL.  ``py_func`` is that function's Python
    function, ``numba_function`` the numba one, ``library`` the shared library
    and ``info`` what built it."""

    STEM = "cfunc"
    """The library's file name begins so: ``cfunc_<digest>.so``."""
    FLAGS: tuple[str, ...] | None = GRID_FLAGS
    """Its compiler flags (None: :func:`compiler_flags`)."""

    def __init__(
        self,
        library: Path,
        numba_function: Any,
        types: list,
        entry: str,
        info: dict,
        symbol: str | None = None,
    ):
        from wmrtrack.compile.translate import Arr

        self.library = library
        self.py_func = numba_function.py_func
        self.numba_function = numba_function
        self.types = types
        self.entry = entry
        self.info = info
        self.loaded = False
        """Whether the library was loaded from the cache (else built in this process)."""
        symbol = symbol or entry  # the C name (another library's rider: its own)
        try:
            dll = ctypes.CDLL(str(library))
            fn = getattr(dll, symbol)
        except (OSError, AttributeError):
            raise OSError(f"cannot load {symbol} from {library}") from None
        self._dll = dll
        fn.restype = None
        self._spec = []  # per argument: ndim (0: number) and its element or number type
        argtypes: list = []
        for t in types:
            if isinstance(t, Arr):  # an array: its data pointer, then its extents
                self._spec.append((t.ndim, np.float64 if t.elem == "double" else np.int64))
                argtypes += [ctypes.c_void_p] + [ctypes.c_int64] * t.ndim
            else:
                number = ctypes.c_double if t == "double" else ctypes.c_int64
                self._spec.append((0, number))
                argtypes.append(number)
        fn.argtypes = argtypes
        self._fn = fn

    def __call__(self, *args: Any) -> None:
        if len(args) != len(self._spec):
            raise TypeError(f"{self.py_func.__name__} takes {len(self._spec)} arguments, not {len(args)}")
        flat: list = []
        for k, (a, (ndim, kind)) in enumerate(zip(args, self._spec)):
            if ndim == 0:
                flat.append(a)
                continue
            if not (
                isinstance(a, np.ndarray) and a.ndim == ndim and a.dtype == kind and a.flags.c_contiguous
            ):
                need = f"a C-contiguous {ndim}-d {np.dtype(kind)} array"
                raise TypeError(f"{self.py_func.__name__} argument {k}: {need} is needed")
            flat.append(a.ctypes.data)
            flat += a.shape
        self._fn(*flat)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:  # rebuilt (or loaded) where unpickled
        return (native_function, (self.numba_function, self.types, self.entry))


def native_function(
    numba_fn: Any,
    types: list,
    entry: str = FUNCTION_ENTRY,
    *,
    kind: type[CFunction] | None = None,
    riders: tuple = (),
) -> Any:
    """The compiled function to call for ``numba_fn`` (a numba dispatcher of a
    module-level function) with the translator's argument ``types``: its C form
    (a :class:`CFunction`, or ``kind``), built or loaded from the cache, or
    ``numba_fn`` itself where C cannot be had: with one notice saying why
    under ``$WMRTRACK_ENGINE=auto``, a :class:`~wmrtrack.errors.ScenarioError`
    under ``c``.  ``riders``: ``(fn, types, entry)`` of package functions the
    library exports beside it (their later :func:`native_function` calls load
    them from it).  Remembered per process."""
    choice = engine_choice()
    if choice == "numba":
        return numba_fn
    key = (choice, numba_fn, tuple(types), entry)
    with _LOCK:
        hit = _FUNCTIONS.get(key)
        if hit is not None:
            return hit
        rider = _RIDING.get((_py(numba_fn), tuple(types))) if entry == FUNCTION_ENTRY else None
        if rider is not None:  # exported by a kernel library already loaded
            lib, symbol, info = rider
            with contextlib.suppress(OSError):
                made = CFunction(lib, numba_fn, types, entry, info, symbol)
                made.loaded = True
                _FUNCTIONS[key] = made
                return made
        try:
            made = _c_function(numba_fn, types, entry, kind=kind or CFunction, riders=riders)
        except EngineError as err:
            if choice == "c":
                from wmrtrack.errors import ScenarioError

                raise ScenarioError([f"WMRTRACK_ENGINE=c: {err}"]) from None
            notice(f"{err}; the numba engine is used")
            made = numba_fn
        _FUNCTIONS[key] = made
        return made


_FUNCTIONS: dict = {}
_RIDING: dict = {}
"""(Python function, types) -> (library, symbol, info) of the riders of the
libraries loaded in this process (:func:`native_function`)."""


def _py(fn: Any) -> Any:
    """The Python function of a numba dispatcher or LazyKernel (``fn`` itself otherwise)."""
    return getattr(fn, "py_func", fn)


def _c_function(
    numba_fn: Any,
    types: list,
    entry: str,
    flags: tuple[str, ...] | None = None,
    *,
    kind: type[CFunction] | None = None,
    riders: tuple = (),
) -> CFunction:
    """The :class:`CFunction` (or ``kind``) of :func:`native_function`
    (``flags``: other compiler flags than the kind's own, for benchmarks)."""
    from wmrtrack.compile.cache import package_digest

    py = numba_fn.py_func
    kind = kind or CFunction
    # a generated module's name holds the digest of all it depends on; a package
    # function depends on the package's files
    key = [py.__module__, py.__qualname__, repr(types), entry]
    if not py.__module__.startswith("wmrtrack_"):
        key.append(package_digest())
    key += [f"{_py(fn).__module__}.{_py(fn).__qualname__} {t!r} {e}" for fn, t, e in riders]

    def load(lib: Path, info: dict) -> CFunction:
        made = kind(lib, numba_fn, types, entry, info)
        for fn, t, e in riders:
            _RIDING[_py(fn), tuple(t)] = (lib, e, info)
        return made

    return native_library(
        kind.STEM,
        key,
        lambda: c_source(numba_fn, types, entry, riders),
        load,
        {"module": py.__module__, "function": py.__qualname__},
        flags or kind.FLAGS,
    )


def _info_path(lib: Path) -> Path:
    return lib.with_suffix(".json")


def _read_info(lib: Path) -> dict | None:
    try:
        info = json.loads(_info_path(lib).read_text())
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) and info.get("engine") == "c" else None


def native_library(
    stem: str, key: list[str], make_source: Any, load: Any, info: dict, flags: tuple[str, ...] | None = None
) -> Any:
    """``load(lib, info)`` of the shared library ``<stem>_<digest>.so`` in the
    kernel cache folder, built from the C99 that ``make_source()`` returns
    (called only when the library is not cached).  The digest covers ``key``
    (which must name everything the source depends on, e.g. a generated
    module's name), the compiler's identity and target and ``flags``
    (default :func:`compiler_flags`);
    ``info`` (JSON) is recorded beside the library with the compiler's.  An
    :class:`EngineError` when no compiler works, the source leaves the
    translator's subset (an :class:`~wmrtrack.compile.translate.ExportError` of
    ``make_source``) or the build fails; a cached library that ``load`` refuses
    (an OSError) is built again with one warning.  For libraries whose entry
    points are not one function's (:func:`native_function`), e.g. the
    controller's bound step (:mod:`wmrtrack.runtime.cstep`)."""
    from wmrtrack.compile.translate import ExportError

    compiler = find_compiler()
    if compiler is None:
        raise EngineError(
            "no C compiler found ($CC, cc, gcc, clang or the ziglang package; install one, "
            "e.g. Debian's gcc, or pip install 'wmrtrack[cc]')"
        )
    flags = flags or compiler_flags(compiler)
    what = [*key, *compiler.command, compiler.identity, compiler.target, *flags]
    digest = hashlib.sha256("\n".join(what).encode()).hexdigest()[:16]
    lib = writable_kernel_dir() / f"{stem}_{digest}.so"
    with _LOCK:
        if lib.exists():
            held = _read_info(lib)
            if held is not None:
                try:
                    made = load(lib, held)
                    made.loaded = True
                    return made
                except OSError:
                    pass
            print(f"wmrtrack: warning: the C library {lib} is damaged; building it again", file=sys.stderr)
        try:
            source = make_source()
        except ExportError as err:
            raise EngineError(f"C engine: {err}") from None
        _build(source, compiler, lib, flags)
        full = {
            "engine": "c",
            **info,
            "compiler": " ".join(compiler.command),
            "identity": compiler.identity,
            "target": compiler.target,
            "flags": list(flags),
        }
        _replace(_info_path(lib), (json.dumps(full, indent=1) + "\n").encode())
        return load(lib, full)
