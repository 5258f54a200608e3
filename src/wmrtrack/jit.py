"""``njit``, made on first use: the package's compiled functions without importing numba.

``@njit(cache=True, inline="always")`` from here is ``numba.njit`` with the
same options, except that numba is imported, and the numba dispatcher
made, only when something compiles: the first call from Python, or numba
compiling a function that calls this one (the engine's generated kernel
module imports its components by name).  Until then the object keeps the
plain Python function, :attr:`LazyKernel.py_func`, which Python code may
call directly (``wmrtrack check`` evaluates the steering law at the initial
pose that way, without compiling anything).

numba sees a :class:`LazyKernel` as the dispatcher it stands for: it types
it through ``_numba_type_`` and inlines it through ``targetoptions`` and
``py_func``, the attributes by which it recognises its own dispatchers.
The object is never replaced by the dispatcher, so a component keeps one
identity (the kernel cache and the batches compare components).

A law of your own may use this ``njit`` or numba's own: both work as
components.

``njit(pure=True)`` marks a function whose Python and compiled forms give
the same bits (the portable math, :mod:`wmrtrack.compile.pmath`, which uses
IEEE operations only, and tests that): called from Python before anything
has compiled it, it runs as Python, so a few calls from Python code (a gain
rule, ``wmrtrack check``) need no compiler.
"""

from __future__ import annotations

import functools
import importlib
import sys
import threading
from collections.abc import Callable
from typing import Any, overload

__all__ = ["LazyIntrinsic", "LazyKernel", "dispatcher_of", "guard_numba_cache", "intrinsic", "njit"]

_LOCK = threading.Lock()
_INTRINSIC_LOCK = threading.Lock()  # its own: an intrinsic is made while numba types a caller
_GUARD_LOCK = threading.Lock()
_GUARDED: set[str] = set()
"""The numba cache files found damaged in this process (each said once)."""


class LazyKernel:
    """A function compiled by numba on first use (``numba.njit(**options)``)."""

    def __init__(self, target: Callable | str, options: dict[str, Any], pure: bool = False):
        self._target: Any = target  # the name, until py_func has imported the function
        self.__name__: str
        if isinstance(target, str):  # "module:name", imported on first use
            self.__module__, _, self.__qualname__ = target.partition(":")
            self.__name__ = self.__qualname__
        else:
            functools.update_wrapper(self, target)
        self.options: dict[str, Any] = dict(options)
        self.pure: bool = pure
        self._dispatcher: Any = None

    @property
    def py_func(self) -> Callable:
        """The Python function (for a ``"module:name"`` target, that function of
        that module, or the Python function of the dispatcher found there)."""
        if isinstance(self._target, str):
            module, _, name = self._target.partition(":")
            fn = _by_name(module, name)
            self._target = getattr(fn, "py_func", fn)
        return self._target

    @property
    def dispatcher(self) -> Any:
        """The numba dispatcher (numba imported and the dispatcher made on first access)."""
        if self._dispatcher is None:
            with _LOCK:  # one dispatcher, whichever thread asks first
                if self._dispatcher is None:
                    import numba

                    guard_numba_cache()
                    self._dispatcher = numba.njit(**self.options)(self.py_func)
        return self._dispatcher

    @property
    def compiled(self) -> bool:
        """Whether the numba dispatcher has been made (not whether it has compiled)."""
        return self._dispatcher is not None

    # what numba reads of a dispatcher it meets as a global, a free variable or an argument
    @property
    def _numba_type_(self) -> Any:
        return self.dispatcher._numba_type_

    @property
    def targetoptions(self) -> dict[str, Any]:
        return self.dispatcher.targetoptions

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if self.pure and self._dispatcher is None:
            return self.py_func(*args, **kwargs)
        return self.dispatcher(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:  # the rest of the dispatcher's interface
        if name.startswith("__") or name in ("options", "pure", "_target", "_dispatcher"):
            raise AttributeError(name)
        return getattr(self.dispatcher, name)

    def __reduce__(
        self,
    ) -> tuple[Callable[[str, str], Any], tuple[str, str]]:  # pickled by name, like a function
        return _by_name, (self.__module__, self.__qualname__)

    def __repr__(self) -> str:
        state = "compiled" if self.compiled else "not compiled yet"
        return f"<LazyKernel {self.__module__}.{self.__qualname__} ({state})>"


def dispatcher_of(fn: Any) -> Any:
    """numba's dispatcher of a :class:`LazyKernel` (made now), for a caller that
    calls it often from Python; any other callable as it is."""
    return fn.dispatcher if isinstance(fn, LazyKernel) else fn


def _by_name(module: str, qualname: str) -> Any:
    obj: Any = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


@overload
def njit(
    fn: None = None, *, pure: bool = False, **options: Any
) -> Callable[[Callable | str], LazyKernel]: ...
@overload
def njit(fn: Callable | str, *, pure: bool = False, **options: Any) -> LazyKernel: ...
def njit(fn: Callable | str | None = None, *, pure: bool = False, **options: Any) -> Any:
    """``numba.njit`` with ``options``, made on first use: ``@njit``,
    ``@njit(cache=True, inline="always")`` or ``njit(**options)(fn)``.
    ``pure``: called from Python before it is compiled, run the Python
    function (see the module's docstring).

    ``fn`` may also be ``"module:name"``: that function (or the Python
    function of that dispatcher), its module imported only when this one is
    compiled or its :attr:`~LazyKernel.py_func` is read; a module that
    imports numba itself is then not imported before numba is needed."""
    if fn is None:
        return lambda f: njit(f, pure=pure, **options)
    if callable(fn) or (isinstance(fn, str) and ":" in fn):
        return LazyKernel(fn, options, pure)
    raise TypeError(
        'njit: a function or "module:name"; give the options by keyword (signatures are not supported)'
    )


class LazyIntrinsic:
    """A numba intrinsic made on first use: ``factory(*args)`` of a module
    that imports numba (``"module:factory"``), made when numba types a
    function that calls it.  ``c_form``, ``(factory, *args)``, is the C form
    :mod:`wmrtrack.compile.translate` writes instead."""

    def __init__(self, factory: str, *args: Any):
        self.factory = factory
        self.args = args
        self.c_form = (factory.partition(":")[2], *args)
        self._intrinsic: Any = None

    @property
    def intrinsic(self) -> Any:
        """numba's intrinsic (numba imported, the factory called, on first access)."""
        if self._intrinsic is None:
            with _INTRINSIC_LOCK:
                if self._intrinsic is None:
                    module, _, name = self.factory.partition(":")
                    self._intrinsic = _by_name(module, name)(*self.args)
        return self._intrinsic

    @property
    def _numba_type_(self) -> Any:  # numba types a global through it, as the intrinsic's own
        from numba.core.registry import cpu_target

        intrinsic = self.intrinsic
        context: Any = cpu_target.typing_context
        context.refresh()  # takes in the intrinsic's registration
        return context.resolve_value_type(intrinsic)

    def __call__(self, *args: Any) -> Any:
        raise NotImplementedError(f"{self!r} is called from compiled code only")

    def __repr__(self) -> str:
        return f"<LazyIntrinsic {self.factory}{self.args}>"


def intrinsic(factory: str, *args: Any) -> LazyIntrinsic:
    """The numba intrinsic ``factory(*args)`` (``"module:factory"``), made on
    first use: see :class:`LazyIntrinsic`."""
    return LazyIntrinsic(factory, *args)


def _damaged(path: str, exc: BaseException) -> None:
    with _GUARD_LOCK:
        if path in _GUARDED:
            return
        _GUARDED.add(path)
    print(
        f"wmrtrack: warning: the numba cache file {path} is damaged ({type(exc).__name__}: {exc}); "
        "compiling again and rewriting it",
        file=sys.stderr,
    )


def guard_numba_cache() -> None:
    """Make numba's disk cache take a damaged entry for a missing one.

    A truncated or garbage index (``.nbi``) or data file (``.nbc``), which numba
    would let end every later run in an unpickling error, is reported in one
    warning line on stderr; the function is compiled again and numba's own save
    rewrites the entry (an index read as empty is written anew; a data file is
    written over).  Errors of the file system itself (a permission refused) are
    numba's as before.  Installed once per process, before anything numba caches
    is loaded: by :class:`LazyKernel` and by each module that compiles with numba
    directly."""
    from numba.core import caching

    with _GUARD_LOCK:
        cls: Any = caching.IndexDataCacheFile
        if getattr(cls, "_wmrtrack_guarded", False):
            return
        load_index, load_data = cls._load_index, cls._load_data

        def _load_index(self: Any) -> dict:
            try:
                return load_index(self)
            except OSError:
                raise
            except Exception as exc:
                _damaged(self._index_path, exc)
                return {}

        def _load_data(self: Any, name: str) -> Any:
            try:
                return load_data(self, name)
            except OSError:
                raise
            except Exception as exc:
                _damaged(self._data_path(name), exc)
                return None

        cls._load_index, cls._load_data = _load_index, _load_data
        cls._wmrtrack_guarded = True
