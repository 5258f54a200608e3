"""libm's functions under the portable math's names, for benchmarks only.

``WMRTRACK_MATH=libm`` in the environment makes :mod:`wmrtrack.model.pmath`
export these instead of its own (``benchmarks/bench_portable.py`` measures
the portable math against libm side by side).  Results then depend on the
CPU again; nothing else uses this module.  Run it with a numba cache folder
of its own (``NUMBA_CACHE_DIR``): numba keys a cached function by its file,
not by which function a name it calls stood for.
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
"""What ``WMRTRACK_MATH=libm`` replaces (``ndtri`` stays the portable one)."""
