"""libm's functions under the portable math's names, for side-by-side benchmarks.

:func:`install` puts them into :mod:`wmrtrack.compile.pmath` in place of its
own, in this process only, and sets ``pmath.MATH`` to ``"libm"`` (part of
every generated module's cache key).  ``bench_portable.py`` measures the
portable math against libm this way.  Results then depend on the CPU again;
the package never imports this module.  Call :func:`install` before any
other wmrtrack module is imported (they bind pmath's names when imported),
with a numba cache folder of its own (``NUMBA_CACHE_DIR``) and a
``WMRTRACK_CACHE_DIR`` of its own: numba keys a cached function by its
file, not by which function a name it calls stood for.
"""

import math

from wmrtrack.jit import njit

_OPTIONS = {"cache": True, "error_model": "numpy"}


@njit(**_OPTIONS)
def sin(x):
    return math.sin(x)


@njit(**_OPTIONS)
def cos(x):
    return math.cos(x)


@njit(**_OPTIONS)
def sincos(x):
    return math.sin(x), math.cos(x)


@njit(**_OPTIONS)
def tan(x):
    return math.tan(x)


@njit(**_OPTIONS)
def atan(x):
    return math.atan(x)


@njit(**_OPTIONS)
def atan2(y, x):
    return math.atan2(y, x)


@njit(**_OPTIONS)
def asin(x):
    return math.asin(x)


@njit(**_OPTIONS)
def acos(x):
    return math.acos(x)


@njit(**_OPTIONS)
def exp(x):
    return math.exp(x)


@njit(**_OPTIONS)
def expm1(x):
    return math.expm1(x)


@njit(**_OPTIONS)
def log(x):
    return math.log(x)


@njit(**_OPTIONS)
def log1p(x):
    return math.log1p(x)


@njit(**_OPTIONS)
def pow(x, y):  # the portable math's name
    return math.pow(x, y)


@njit(**_OPTIONS)
def sinh(x):
    return math.sinh(x)


@njit(**_OPTIONS)
def cosh(x):
    return math.cosh(x)


@njit(**_OPTIONS)
def tanh(x):
    return math.tanh(x)


@njit(**_OPTIONS)
def hypot(x, y):
    return math.hypot(x, y)


@njit(**_OPTIONS)
def erf(x):
    return math.erf(x)


@njit(**_OPTIONS)
def erfc(x):
    return math.erfc(x)


@njit(**_OPTIONS)
def ndtr(x):
    return 0.5 * math.erfc(-x * 0.7071067811865476)


NAMES = (
    "sin",
    "cos",
    "sincos",
    "tan",
    "atan",
    "atan2",
    "asin",
    "acos",
    "exp",
    "expm1",
    "log",
    "log1p",
    "pow",
    "sinh",
    "cosh",
    "tanh",
    "hypot",
    "erf",
    "erfc",
    "ndtr",
)
"""What :func:`install` replaces (``ndtri`` stays the portable one)."""

_LOADED_BEFORE = frozenset(
    {
        "wmrtrack",
        "wmrtrack.errors",
        "wmrtrack.provenance",
        "wmrtrack.jit",
        "wmrtrack.compile",
        "wmrtrack.compile.pmath",
    }
)
"""The wmrtrack modules that importing pmath loads: none of them binds pmath's names."""


def install() -> None:
    """Put libm's functions under pmath's names in this process; ``pmath.MATH`` becomes ``"libm"``.

    Raises RuntimeError when another wmrtrack module is loaded already: it
    may hold the portable functions under names of its own."""
    import sys

    early = sorted(m for m in sys.modules if m.split(".")[0] == "wmrtrack" and m not in _LOADED_BEFORE)
    if early:
        raise RuntimeError(
            f"libm_math.install() must come before wmrtrack's other modules are imported ({early[0]} is)"
        )
    from wmrtrack.compile import pmath

    vars(pmath).update({name: globals()[name] for name in NAMES})
    pmath.MATH = "libm"
