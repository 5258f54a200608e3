"""Portable transcendental functions: the same bits on every CPU.

Every function here is written with IEEE-754 basic operations only
(``+ - * /`` and ``math.sqrt``, correctly rounded on every IEEE machine),
exact helpers (``abs``, ``min``, ``max``, ``math.floor``, ``math.ldexp``,
``math.frexp``) and comparisons.  There is no call of libm's
transcendental functions, no fused multiply-add and no fast-math flag,
so a result does not depend on the CPU, on glibc's choice of code for it,
or on the compiler, as long as the compiler keeps the order of operations
(numba without ``fastmath`` does; C with ``-ffp-contract=off`` does).

The algorithms are fdlibm's (Sun Microsystems, freely redistributable),
with the bit manipulations of fdlibm replaced by exact floating-point
equivalents: exponents through ``frexp``/``ldexp`` or comparisons, the
truncated "high words" by Veltkamp splits, integer rounding by the
``1.5 * 2**52`` trick.

The source is kept in a restricted style so that it can be translated to
C99 mechanically: plain functions of float scalars, local variables,
``if``/``else``, tuples as results, module-level float constants, no
tables, no recursion.

Accuracy is stated in each docstring: the max error in ulps (of the exact
value) over 10**6 random arguments over the stated range, against MPFR at
128 bits (``benchmarks/bench_pmath.py``); ``tests/test_pmath.py`` checks
<= 1 ulp against mpmath on 10**4 arguments per function.
Each function is ``njit(pure=True)`` (:mod:`wmrtrack.jit`): its Python and
compiled forms give the same bits (tested), so a call from Python before
anything compiled it runs as Python, and ``wmrtrack check`` needs no compiler.
``sincos`` (the laws' and the kinematics' call, four times per RK4 stage)
and its range reduction are also ``inline="always"``: numba copies them
into the caller, which spares the calls (15 ns per sincos instead of 22 ns
on slowly varying arguments, measured) and gives the same bits.  Inlining
more (sin, cos, the polynomial kernels, _rint) made a kernel's first
compile 70 % longer for 8 % more speed of the batch engine, and is not done.
Conventions follow C99 Annex F: NaN in gives NaN out, signed zeros kept
(``sin(-0.0) == -0.0``), infinities as libm returns them.
"""

from __future__ import annotations

import math

from wmrtrack.jit import njit

__all__ = [
    "acos",
    "asin",
    "atan",
    "atan2",
    "cos",
    "cosh",
    "erf",
    "erfc",
    "exp",
    "expm1",
    "hypot",
    "log",
    "log1p",
    "ndtr",
    "ndtri",
    "pow",
    "sin",
    "sincos",
    "sinh",
    "tan",
    "tanh",
]

INF = float.fromhex("inf")
NAN = float.fromhex("nan")

TOINT = float.fromhex("0x1.8p52")  # 1.5 * 2**52: (x + TOINT) - TOINT rounds x, |x| < 2**51
TWO52 = float.fromhex("0x1p52")
SPLIT = float.fromhex("0x1.0000002p27")  # 2**27 + 1, Veltkamp split
TWOM15 = float.fromhex("0x1p-15")
TWOM16 = float.fromhex("0x1p-16")
TWOM26 = float.fromhex("0x1p-26")
TWOM27 = float.fromhex("0x1p-27")
TWOM28 = float.fromhex("0x1p-28")
TWOM49 = float.fromhex("0x1p-49")
TWOM53 = float.fromhex("0x1p-53")
TWOM1022 = float.fromhex("0x1p-1022")
TWOM55 = float.fromhex("0x1p-55")
TWO64 = float.fromhex("0x1p64")
TWO66 = float.fromhex("0x1p66")
TWOM66 = float.fromhex("0x1p-66")

# pi/4, pi/2 and pi as double-doubles (hi + lo), and 1/ln2 rounded: several sections use them
PIO4 = float.fromhex("0x1.921fb54442d18p-1")
PIO4_LO = float.fromhex("0x1.1a62633145c07p-55")
PIO2 = float.fromhex("0x1.921fb54442d18p+0")
PIO2_LO = float.fromhex("0x1.1a62633145c07p-54")
PI = float.fromhex("0x1.921fb54442d18p+1")
PI_LO = float.fromhex("0x1.1a62633145c07p-53")
INVLN2 = float.fromhex("0x1.71547652b82fep+0")

# ---------------------------------------------------------------- helpers


@njit(cache=True, error_model="numpy", pure=True)
def _rint(x):
    """x rounded to the nearest integer, ties to even, as a float (exact, any x)."""
    if abs(x) < TWO52:
        if x >= 0.0:
            return (x + TWO52) - TWO52
        return (x - TWO52) + TWO52
    return x


@njit(cache=True, error_model="numpy", pure=True)
def _signbit(x):
    """Whether the sign bit of x is set (-0.0 included, NaN never)."""
    if x < 0.0:
        return True
    if x == 0.0:
        return 1.0 / x < 0.0
    return False


@njit(cache=True, error_model="numpy", pure=True)
def _split(x):
    """Veltkamp split: (hi, lo), hi with 26 significant bits, hi + lo == x exactly
    (|x| < 2**995)."""
    c = SPLIT * x
    hi = c - (c - x)
    return hi, x - hi


# ------------------------------------------------------ sin, cos, tan

PIO4_BOUND = float.fromhex("0x1.921fcp-1")  # fdlibm's |x| ~<= pi/4 (high word 0x3fe921fb)
MEDIUM = float.fromhex("0x1.921fbp+20")  # 2**20 * pi/2 (high word 0x413921fb)
TWO61 = float.fromhex("0x1p61")
TWO40 = float.fromhex("0x1p40")
TWOM40 = float.fromhex("0x1p-40")
TWO20 = float.fromhex("0x1p20")
TWOPI_D = float.fromhex("0x1.921fb54442d18p+2")  # the double nearest 2 pi
INVPIO2 = float.fromhex("0x1.45f306dc9c883p-1")
INVPIO2_LO = float.fromhex("-0x1.6b01ec5417056p-55")
PIO2_1 = float.fromhex("0x1.921fb54400000p+0")
PIO2_1T = float.fromhex("0x1.0b4611a626331p-34")
PIO2_2 = float.fromhex("0x1.0b4611a600000p-34")
PIO2_2T = float.fromhex("0x1.3198a2e037073p-69")
PIO2_3 = float.fromhex("0x1.3198a2e000000p-69")
PIO2_3T = float.fromhex("0x1.b839a252049c1p-104")

S1 = float.fromhex("-0x1.5555555555549p-3")
S2 = float.fromhex("0x1.111111110f8a6p-7")
S3 = float.fromhex("-0x1.a01a019c161d5p-13")
S4 = float.fromhex("0x1.71de357b1fe7dp-19")
S5 = float.fromhex("-0x1.ae5e68a2b9cebp-26")
S6 = float.fromhex("0x1.5d93a5acfd57cp-33")

C1 = float.fromhex("0x1.555555555554cp-5")
C2 = float.fromhex("-0x1.6c16c16c15177p-10")
C3 = float.fromhex("0x1.a01a019cb1590p-16")
C4 = float.fromhex("-0x1.27e4f809c52adp-22")
C5 = float.fromhex("0x1.1ee9ebdb4b1c4p-29")
C6 = float.fromhex("-0x1.8fae9be8838d4p-37")


@njit(cache=True, error_model="numpy", pure=True)
def _two_sum(a, b):
    """a + b = s + e exactly (Knuth's TwoSum)."""
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


@njit(cache=True, error_model="numpy", pure=True)
def _rem_pio2_big(x):
    """(n mod 4, y0, y1) for 2**20 * pi/2 <= |x|: n = rint(x * 2/pi) from a
    double-double product, cut into three 20-bit pieces whose products with
    the 33-bit parts of pi/2 are exact, summed in double-double (pi/2 to
    152 bits).  From
    2**61 on, x is first replaced by x % TWOPI_D (Python's float modulo:
    C fmod, then + TWOPI_D if negative), a remainder by the double nearest
    2 pi: deterministic and in range, not sin(x) to any accuracy."""
    if abs(x) >= TWO61:
        x = x % TWOPI_D  # fmod (exact), then + TWOPI_D if negative
        if abs(x) < PIO4_BOUND:
            return 0, x, 0.0
    # fn = fn0 + fd = rint(x * 2/pi) exactly, the product in double-double
    ph = x * INVPIO2
    xh, xl = _split(x)
    ih, il = _split(INVPIO2)
    pl = ((((xh * ih - ph) + xh * il) + xl * ih) + xl * il) + x * INVPIO2_LO
    fn0 = _rint(ph)
    fd = _rint((ph - fn0) + pl)
    fn = fn0 + fd
    f1 = _rint(fn0 * TWOM40) * TWO40  # fn = f1 + f2 + f3, each < 2**21
    f2 = _rint((fn0 - f1) * TWOM20) * TWO20
    f3 = ((fn0 - f1) - f2) + fd
    rh = x - f1 * PIO2_1  # exact (Sterbenz)
    rl = 0.0
    rh, e = _two_sum(rh, -(f2 * PIO2_1))  # every product exact, every sum TwoSum
    rl = rl + e
    rh, e = _two_sum(rh, -(f1 * PIO2_2))
    rl = rl + e
    rh, e = _two_sum(rh, -(f3 * PIO2_1))
    rl = rl + e
    rh, e = _two_sum(rh, -(f2 * PIO2_2))
    rl = rl + e
    rh, e = _two_sum(rh, -(f1 * PIO2_3))
    rl = rl + e
    rh, e = _two_sum(rh, -(f3 * PIO2_2))
    rl = rl + e
    rh, e = _two_sum(rh, -(f2 * PIO2_3))
    rl = rl + e
    rh, e = _two_sum(rh, -(f3 * PIO2_3))
    rl = rl + e
    rh, e = _two_sum(rh, -(fn * PIO2_3T))
    rl = rl + e
    y0 = rh + rl
    y1 = rl - (y0 - rh)
    q = (fn0 - 4.0 * _rint(fn0 * 0.25)) + fd
    q = q - 4.0 * _rint(q * 0.25)
    if q < 0.0:
        q = q + 4.0
    return int(q), y0, y1


@njit(cache=True, error_model="numpy", pure=True, inline="always")
def _rem_pio2(x):
    """x - n*pi/2 = y0 + y1, |y0 + y1| <~ pi/4; returns (n mod 4, y0, y1).

    Cody-Waite reduction with pi/2 in three 33-bit parts (fdlibm's medium
    case): exact to about 2**-100 relative for |x| < 2**20 * pi/2.  Beyond,
    _rem_pio2_big.  x finite."""
    ax = abs(x)
    if ax >= MEDIUM:
        return _rem_pio2_big(x)
    fn = (x * INVPIO2 + TOINT) - TOINT
    r = x - fn * PIO2_1
    w = fn * PIO2_1T  # first round, good to 85 bits
    y0 = r - w
    if abs(y0) < ax * TWOM16:  # cancellation: second round, 118 bits
        t = r
        w = fn * PIO2_2
        r = t - w
        w = fn * PIO2_2T - ((t - r) - w)
        y0 = r - w
        if abs(y0) < ax * TWOM49:  # third round, 151 bits
            t = r
            w = fn * PIO2_3
            r = t - w
            w = fn * PIO2_3T - ((t - r) - w)
            y0 = r - w
    y1 = (r - y0) - w
    # n mod 4 in [-2, 2]; |fn / 4| < 2**19, so the TOINT trick rounds it as _rint does
    q = fn - 4.0 * ((fn * 0.25 + TOINT) - TOINT)
    if q < 0.0:
        q = q + 4.0
    return int(q), y0, y1


@njit(cache=True, error_model="numpy", pure=True)
def _ksin(x, y, iy):
    """sin(x + y) on [-pi/4, pi/4]; y the tail of x, used when iy != 0 (fdlibm k_sin)."""
    z = x * x
    w = z * z
    r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6)
    v = z * x
    if iy == 0:
        return x + v * (S1 + z * r)
    return x - ((z * (0.5 * y - v * r) - y) - v * S1)


@njit(cache=True, error_model="numpy", pure=True)
def _kcos(x, y):
    """cos(x + y) on [-pi/4, pi/4], y the tail of x (fdlibm k_cos)."""
    z = x * x
    w = z * z
    r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


@njit(cache=True, error_model="numpy", pure=True)
def sin(x):
    """sin(x).  Max error 0.78 ulp for |x| <= 2**20 (10**6 arguments), 0.75 ulp
    for 2**20 < |x| < 2**61 (measured).  Beyond 2**61 the result is
    deterministic and in [-1, 1] but not sin(x) (see _rem_pio2_big).
    sin(+-inf) and sin(NaN) are NaN, sin(-0.0) is -0.0."""
    ax = abs(x)
    if ax < PIO4_BOUND:
        if ax < TWOM26:
            return x
        return _ksin(x, 0.0, 0)
    if x != x or ax == INF:
        return x - x
    n, y0, y1 = _rem_pio2(x)
    if n == 0:
        return _ksin(y0, y1, 1)
    if n == 1:
        return _kcos(y0, y1)
    if n == 2:
        return -_ksin(y0, y1, 1)
    return -_kcos(y0, y1)


@njit(cache=True, error_model="numpy", pure=True)
def cos(x):
    """cos(x).  Max error 0.77 ulp for |x| <= 2**20 (10**6 arguments), 0.72 ulp
    for 2**20 < |x| < 2**61 (measured); beyond 2**61 deterministic, in
    [-1, 1], not cos(x).  cos(+-inf) and cos(NaN) are NaN."""
    ax = abs(x)
    if ax < PIO4_BOUND:
        if ax < TWOM27:
            return 1.0
        return _kcos(x, 0.0)
    if x != x or ax == INF:
        return x - x
    n, y0, y1 = _rem_pio2(x)
    if n == 0:
        return _kcos(y0, y1)
    if n == 1:
        return -_ksin(y0, y1, 1)
    if n == 2:
        return -_kcos(y0, y1)
    return _ksin(y0, y1, 1)


@njit(cache=True, error_model="numpy", pure=True, inline="always")
def sincos(x):
    """(sin(x), cos(x)), bit for bit equal to ``(sin(x), cos(x))``, one reduction."""
    ax = abs(x)
    if ax < PIO4_BOUND:
        if ax < TWOM27:
            if ax < TWOM26:
                return x, 1.0
            return _ksin(x, 0.0, 0), 1.0
        if ax < TWOM26:
            return x, _kcos(x, 0.0)
        return _ksin(x, 0.0, 0), _kcos(x, 0.0)
    if x != x or ax == INF:
        return x - x, x - x
    n, y0, y1 = _rem_pio2(x)
    s = _ksin(y0, y1, 1)
    c = _kcos(y0, y1)
    if n == 0:
        return s, c
    if n == 1:
        return c, -s
    if n == 2:
        return -s, -c
    return -c, s


T0 = float.fromhex("0x1.5555555555563p-2")
T1 = float.fromhex("0x1.111111110fe7ap-3")
T2 = float.fromhex("0x1.ba1ba1bb341fep-5")
T3 = float.fromhex("0x1.664f48406d637p-6")
T4 = float.fromhex("0x1.226e3e96e8493p-7")
T5 = float.fromhex("0x1.d6d22c9560328p-9")
T6 = float.fromhex("0x1.7dbc8fee08315p-10")
T7 = float.fromhex("0x1.344d8f2f26501p-11")
T8 = float.fromhex("0x1.026f71a8d1068p-12")
T9 = float.fromhex("0x1.47e88a03792a6p-14")
T10 = float.fromhex("0x1.2b80f32f0a7e9p-14")
T11 = float.fromhex("-0x1.375cbdb605373p-16")
T12 = float.fromhex("0x1.b2a7074bf7ad4p-16")
TAN_BIG = float.fromhex("0x1.59428p-1")  # 0.6744 (high word 0x3FE59428)


@njit(cache=True, error_model="numpy", pure=True)
def _ktan(x, y, odd):
    """tan(x + y) if odd == 0 else -1/tan(x + y), on [-pi/4, pi/4] (fdlibm k_tan)."""
    big = abs(x) >= TAN_BIG
    neg = False
    if big:
        if x < 0.0:
            neg = True
            x = -x
            y = -y
        x = (PIO4 - x) + (PIO4_LO - y)
        y = 0.0
    z = x * x
    w = z * z
    r = T1 + w * (T3 + w * (T5 + w * (T7 + w * (T9 + w * T11))))
    v = z * (T2 + w * (T4 + w * (T6 + w * (T8 + w * (T10 + w * T12)))))
    s = z * x
    r = y + z * (s * (r + v) + y) + s * T0
    w = x + r
    if big:
        s = 1.0 - 2.0 * odd
        v = s - 2.0 * (x + (r - w * w / (w + s)))
        if neg:
            return -v
        return v
    if odd == 0:
        return w
    # -1/(x + r) accurately: w0, a0 the high halves of w and -1/w
    w0, _wl = _split(w)
    v = r - (w0 - x)  # w0 + v = r + x
    a = -1.0 / w
    a0, _al = _split(a)
    return a0 + a * (1.0 + a0 * w0 + a0 * v)


@njit(cache=True, error_model="numpy", pure=True)
def tan(x):
    """tan(x).  Max error 0.86 ulp for |x| <= 2**20 (10**6 arguments), 0.76 ulp
    for 2**20 < |x| < 2**61 (measured); beyond 2**61 deterministic, not
    tan(x).  tan(+-inf) and tan(NaN) are NaN, tan(-0.0) is -0.0."""
    ax = abs(x)
    if ax < PIO4_BOUND:
        if ax < TWOM27:
            return x
        return _ktan(x, 0.0, 0)
    if x != x or ax == INF:
        return x - x
    n, y0, y1 = _rem_pio2(x)
    if n == 1 or n == 3:
        return _ktan(y0, y1, 1)
    return _ktan(y0, y1, 0)


# ------------------------------------------------------------- atan, atan2

ATANHI0 = float.fromhex("0x1.dac670561bb4fp-2")  # atan(0.5)
ATANHI1 = PIO4  # atan(1.0)
ATANHI2 = float.fromhex("0x1.f730bd281f69bp-1")  # atan(1.5)
ATANHI3 = PIO2  # atan(inf)
ATANLO0 = float.fromhex("0x1.a2b7f222f65e2p-56")
ATANLO1 = PIO4_LO
ATANLO2 = float.fromhex("0x1.007887af0cbbdp-56")
ATANLO3 = PIO2_LO
AT0 = float.fromhex("0x1.555555555550dp-2")
AT1 = float.fromhex("-0x1.999999998ebc4p-3")
AT2 = float.fromhex("0x1.24924920083ffp-3")
AT3 = float.fromhex("-0x1.c71c6fe231671p-4")
AT4 = float.fromhex("0x1.745cdc54c206ep-4")
AT5 = float.fromhex("-0x1.3b0f2af749a6dp-4")
AT6 = float.fromhex("0x1.10d66a0d03d51p-4")
AT7 = float.fromhex("-0x1.dde2d52defd9ap-5")
AT8 = float.fromhex("0x1.97b4b24760debp-5")
AT9 = float.fromhex("-0x1.2b4442c6a6c2fp-5")
AT10 = float.fromhex("0x1.0ad3ae322da11p-6")
PI3O4 = float.fromhex("0x1.2d97c7f3321d2p+1")  # 3*pi/4 rounded


@njit(cache=True, error_model="numpy", pure=True)
def _atan_parts(x, c):
    """atan(x + d) = hi + lo (|lo| < 0.07 |hi|), for finite 0 <= x < 2**66;
    c = d / (1 + x*x) is a small correction (0.0 for atan(x) itself)."""
    if x < 0.4375:
        if x < TWOM27:
            return x, c
        z = x * x
        w = z * z
        s1 = z * (AT0 + w * (AT2 + w * (AT4 + w * (AT6 + w * (AT8 + w * AT10)))))
        s2 = w * (AT1 + w * (AT3 + w * (AT5 + w * (AT7 + w * AT9))))
        return x, -(x * (s1 + s2) - c)
    if x < 1.1875:
        if x < 0.6875:  # 7/16 <= x < 11/16
            hi = ATANHI0
            lo = ATANLO0
            t = (2.0 * x - 1.0) / (2.0 + x)
        else:  # 11/16 <= x < 19/16
            hi = ATANHI1
            lo = ATANLO1
            t = (x - 1.0) / (x + 1.0)
    else:
        if x < 2.4375:  # 19/16 <= x < 39/16
            hi = ATANHI2
            lo = ATANLO2
            t = (x - 1.5) / (1.0 + 1.5 * x)
        else:  # 39/16 <= x < 2**66
            hi = ATANHI3
            lo = ATANLO3
            t = -1.0 / x
    z = t * t
    w = z * z
    s1 = z * (AT0 + w * (AT2 + w * (AT4 + w * (AT6 + w * (AT8 + w * AT10)))))
    s2 = w * (AT1 + w * (AT3 + w * (AT5 + w * (AT7 + w * AT9))))
    return hi, -(((t * (s1 + s2) - lo) - t) - c)


@njit(cache=True, error_model="numpy", pure=True)
def atan(x):
    """atan(x), whole line.  Max error 0.78 ulp (10**6 arguments, measured).  atan(+-inf) = +-pi/2
    (rounded), atan(-0.0) = -0.0."""
    if x != x:
        return x + x
    ax = abs(x)
    if ax >= TWO66:
        z = ATANHI3
    else:
        hi, lo = _atan_parts(ax, 0.0)
        z = hi + lo
    if x < 0.0 or (x == 0.0 and 1.0 / x < 0.0):
        return -z
    return z


@njit(cache=True, error_model="numpy", pure=True)
def atan2(y, x):
    """atan2(y, x) in [-pi, pi], C99 Annex F special cases (signed zeros give
    the quadrant: atan2(+-0, -0) = +-pi, atan2(+-0, +0) = +-0, infinities).
    Max error 0.92 ulp over the whole plane (10**6 arguments, measured): the quotient y/x
    is corrected by its exact remainder before the last rounding."""
    if x != x or y != y:
        return x + y
    ny = _signbit(y)
    nx = _signbit(x)
    ax = abs(x)
    ay = abs(y)
    if ay == 0.0:
        if not nx:
            return y  # atan2(+-0, +anything) = +-0
        if ny:
            return -PI
        return PI
    if ax == 0.0:
        if ny:
            return -PIO2
        return PIO2
    if ax == INF:
        if ay == INF:
            if nx:
                z = PI3O4
            else:
                z = PIO4
        else:
            if nx:
                z = PI
            else:
                z = 0.0
        if ny:
            return -z
        return z
    if ay == INF or ay > ax * TWO64:
        if ny:
            return -PIO2
        return PIO2
    if nx and ay * TWO64 < ax:
        hi = 0.0
        lo = 0.0
    else:
        q = ay / ax
        c = 0.0
        if q < TWO66 and q > TWOM66:
            if ax < TWOM500 or ax > TWO500 or ay < TWOM500 or ay > TWO500:
                # bring both near 1 by the same power of 2 (exact: q >= 2**-66)
                _m, e = math.frexp(max(ax, ay))
                ax = math.ldexp(ax, -e)
                ay = math.ldexp(ay, -e)
            # remainder ay - q*ax exactly (Dekker product, no FMA), d = that / ax
            qh, ql = _split(q)
            xh, xl = _split(ax)
            p = q * ax
            e = ((qh * xh - p) + qh * xl + ql * xh) + ql * xl
            d = ((ay - p) - e) / ax
            c = d / (1.0 + q * q)
        if q >= TWO66:
            hi = ATANHI3
            lo = 0.0
        else:
            hi, lo = _atan_parts(q, c)
    if not nx:
        z = hi + lo
    else:
        # pi - (hi + lo) with the rounding error of PI - hi kept (TwoSum)
        s = PI - hi
        b = s - PI
        err = (PI - (s - b)) + (-hi - b)
        z = s + (err + (PI_LO - lo))
    if ny:
        return -z
    return z


# ------------------------------------------------------------ exp, expm1

O_THRESHOLD = float.fromhex("0x1.62e42fefa39efp+9")  # 709.78...
U_THRESHOLD = float.fromhex("-0x1.74910d52d3051p+9")  # -745.13...
HALF_LN2 = float.fromhex("0x1.62e42p-2")  # fdlibm's 0.5 ln2 bound (0x3fd62e42)
THREEHALF_LN2 = float.fromhex("0x1.0a2b2p+0")  # fdlibm's 1.5 ln2 bound (0x3FF0A2B2)
LN2_HI = float.fromhex("0x1.62e42fee00000p-1")
LN2_LO = float.fromhex("0x1.a39ef35793c76p-33")
P1 = float.fromhex("0x1.555555555553ep-3")
P2 = float.fromhex("-0x1.6c16c16bebd93p-9")
P3 = float.fromhex("0x1.1566aaf25de2cp-14")
P4 = float.fromhex("-0x1.bbd41c5d26bf1p-20")
P5 = float.fromhex("0x1.6376972bea4d0p-25")
TWOM500 = float.fromhex("0x1p-500")
TWO500 = float.fromhex("0x1p500")
TWO1023 = float.fromhex("0x1p1023")


@njit(cache=True, error_model="numpy", pure=True)
def exp(x):
    """exp(x), whole line.  Max error 0.87 ulp (10**6 arguments, measured;
    subnormal results, rounded once more, included).  exp(x) = inf for
    x > 709.78..., 0 below -745.13..., exp(-inf) = 0, exp(inf) = inf."""
    if x != x:
        return x + x
    if x > O_THRESHOLD:
        return INF
    if x < U_THRESHOLD:
        return 0.0
    ax = abs(x)
    if ax > HALF_LN2:
        if ax < THREEHALF_LN2:
            if x > 0.0:
                hi = x - LN2_HI
                lo = LN2_LO
                k = 1
            else:
                hi = x + LN2_HI
                lo = -LN2_LO
                k = -1
        else:
            t = (INVLN2 * x + TOINT) - TOINT
            k = int(t)
            hi = x - t * LN2_HI  # exact: LN2_HI has 32 bits
            lo = t * LN2_LO
        x = hi - lo
    elif ax < TWOM28:
        return 1.0 + x
    else:
        k = 0
        hi = 0.0
        lo = 0.0
    t = x * x
    c = x - t * (P1 + t * (P2 + t * (P3 + t * (P4 + t * P5))))
    if k == 0:
        return 1.0 - ((x * c) / (c - 2.0) - x)
    y = 1.0 - ((lo - (x * c) / (2.0 - c)) - hi)
    return math.ldexp(y, k)


Q1 = float.fromhex("-0x1.11111111110f4p-5")
Q2 = float.fromhex("0x1.a01a019fe5585p-10")
Q3 = float.fromhex("-0x1.4ce199eaadbb7p-14")
Q4 = float.fromhex("0x1.0cfca86e65239p-18")
Q5 = float.fromhex("-0x1.afdb76e09c32dp-23")
EXPM1_BIG = float.fromhex("0x1.3687ap+5")  # 56 ln2 (0x4043687A)


@njit(cache=True, error_model="numpy", pure=True)
def expm1(x):
    """exp(x) - 1, accurate near 0.  Max error 0.80 ulp (10**6 arguments, measured), whole line.
    expm1(-inf) = -1, expm1(inf) = inf, expm1(-0.0) = -0.0."""
    if x != x:
        return x + x
    ax = abs(x)
    if ax >= EXPM1_BIG:
        if x < 0.0:
            return -1.0
        if x > O_THRESHOLD:
            return INF
    if ax > HALF_LN2:
        if ax < THREEHALF_LN2:
            if x > 0.0:
                hi = x - LN2_HI
                lo = LN2_LO
                k = 1
            else:
                hi = x + LN2_HI
                lo = -LN2_LO
                k = -1
        else:
            t = (INVLN2 * x + TOINT) - TOINT
            k = int(t)
            hi = x - t * LN2_HI
            lo = t * LN2_LO
        x = hi - lo
        c = (hi - x) - lo
    elif ax < TWOM55:
        return x
    else:
        k = 0
        c = 0.0
    hfx = 0.5 * x
    hxs = x * hfx
    r1 = 1.0 + hxs * (Q1 + hxs * (Q2 + hxs * (Q3 + hxs * (Q4 + hxs * Q5))))
    t = 3.0 - r1 * hfx
    e = hxs * ((r1 - t) / (6.0 - x * t))
    if k == 0:
        return x - (x * e - hxs)
    e = x * (e - c) - c
    e = e - hxs
    if k == -1:
        return 0.5 * (x - e) - 0.5
    if k == 1:
        if x < -0.25:
            return -2.0 * (e - (x + 0.5))
        return 1.0 + 2.0 * (x - e)
    if k < 0 or k > 56:
        y = x - e + 1.0
        if k == 1024:
            y = y * 2.0 * TWO1023
        else:
            y = math.ldexp(y, k)
        return y - 1.0
    twopk = math.ldexp(1.0, k)
    u = math.ldexp(1.0, -k)
    if k < 20:
        return (x - e + (1.0 - u)) * twopk
    return (x - (e + u) + 1.0) * twopk


# 1/n!: the series of exp (n = 3 ... 13) and of sinh (odd n, 3 ... 15)
EXPC3 = float.fromhex("0x1.5555555555555p-3")  # 1/3!
EXPC4 = float.fromhex("0x1.5555555555555p-5")
EXPC5 = float.fromhex("0x1.1111111111111p-7")
EXPC6 = float.fromhex("0x1.6c16c16c16c17p-10")
EXPC7 = float.fromhex("0x1.a01a01a01a01ap-13")
EXPC8 = float.fromhex("0x1.a01a01a01a01ap-16")
EXPC9 = float.fromhex("0x1.71de3a556c734p-19")
EXPC10 = float.fromhex("0x1.27e4fb7789f5cp-22")
EXPC11 = float.fromhex("0x1.ae64567f544e4p-26")
EXPC12 = float.fromhex("0x1.1eed8eff8d898p-29")
EXPC13 = float.fromhex("0x1.6124613a86d09p-33")  # 1/13!
EXPC15 = float.fromhex("0x1.ae7f3e733b81fp-41")  # 1/15!


@njit(cache=True, error_model="numpy", pure=True)
def _exp_dd(xh, xl):
    """exp(xh + xl) = (hi + lo) * 2**k, hi + lo in [0.7, 1.42], relative error
    about 2**-60 (|xh| < 746, |xl| <= ulp(xh)).  Returns (hi, lo, k).

    r = xh + xl - k ln2 as rh + rl; exp(r) = 1 + r + r^2/2 + r^3 Q(r), the
    first three terms in double-double, Q Taylor's to 1/13!."""
    t = (INVLN2 * xh + TOINT) - TOINT
    k = int(t)
    hi = xh - t * LN2_HI  # exact
    lo = t * LN2_LO - xl
    rh = hi - lo
    rl = (hi - rh) - lo
    q = EXPC3 + rh * (
        EXPC4
        + rh
        * (
            EXPC5
            + rh
            * (
                EXPC6
                + rh
                * (
                    EXPC7
                    + rh
                    * (EXPC8 + rh * (EXPC9 + rh * (EXPC10 + rh * (EXPC11 + rh * (EXPC12 + rh * EXPC13)))))
                )
            )
        )
    )
    sh = rh * rh
    rhh, rhl = _split(rh)
    sl = ((rhh * rhh - sh) + 2.0 * rhh * rhl) + rhl * rhl
    p = sh * rh * q
    # 1 + rh (TwoSum), then + sh/2 (TwoSum)
    a = 1.0 + rh
    bb = a - 1.0
    al = (1.0 - (a - bb)) + (rh - bb)
    h2 = 0.5 * sh
    b = a + h2
    bb = b - a
    bl = (a - (b - bb)) + (h2 - bb)
    tail = ((al + bl) + (rl + rh * rl + 0.5 * sl)) + p
    hi = b + tail
    lo = tail - (hi - b)
    return hi, lo, k


# ------------------------------------------------------------------- log

SQRT1_2 = float.fromhex("0x1.6a09e667f3bcdp-1")
LG1 = float.fromhex("0x1.5555555555593p-1")
LG2 = float.fromhex("0x1.999999997fa04p-2")
LG3 = float.fromhex("0x1.2492494229359p-2")
LG4 = float.fromhex("0x1.c71c51d8e78afp-3")
LG5 = float.fromhex("0x1.7466496cb03dep-3")
LG6 = float.fromhex("0x1.39a09d078c69fp-3")
LG7 = float.fromhex("0x1.2f112df3e5244p-3")
TWOM20 = float.fromhex("0x1p-20")
THIRD = float.fromhex("0x1.5555555555555p-2")  # 0.33333333333333333


@njit(cache=True, error_model="numpy", pure=True)
def log(x):
    """Natural logarithm.  Max error 0.81 ulp (10**6 arguments, measured), whole line (subnormals
    included).  log(+-0) = -inf, log(x < 0) = NaN, log(inf) = inf."""
    if x != x:
        return x + x
    if x <= 0.0:
        if x == 0.0:
            return -INF
        return NAN
    if x == INF:
        return x
    m, e = math.frexp(x)  # x = m * 2**e, 0.5 <= m < 1
    if m < SQRT1_2:
        m = m + m
        e = e - 1
    f = m - 1.0  # exact, -0.293 <= f < 0.415
    dk = float(e)
    if abs(f) < TWOM20:
        if f == 0.0:
            if e == 0:
                return 0.0
            return dk * LN2_HI + dk * LN2_LO
        r = f * f * (0.5 - THIRD * f)
        if e == 0:
            return f - r
        return dk * LN2_HI - ((r - dk * LN2_LO) - f)
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (LG2 + w * (LG4 + w * LG6))
    t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)))
    r = t2 + t1
    hfsq = 0.5 * f * f
    if e == 0:
        return f - (hfsq - s * (hfsq + r))
    return dk * LN2_HI - ((hfsq - (s * (hfsq + r) + dk * LN2_LO)) - f)


# ------------------------------------------------------------------- tanh

# tanh(x) = x + x*u*P(u), u = x*x, |x| < 0.55 (Chebyshev fit, rel. error 5e-18)
TANH_POLY = float.fromhex("0x1.199999999999ap-1")  # 0.55
TH0 = float.fromhex("-0x1.5555555555555p-2")
TH1 = float.fromhex("0x1.1111111111032p-3")
TH2 = float.fromhex("-0x1.ba1ba1b9fec84p-5")
TH3 = float.fromhex("0x1.664f487713373p-6")
TH4 = float.fromhex("-0x1.226e32f00cf0cp-7")
TH5 = float.fromhex("0x1.d6d339333f329p-9")
TH6 = float.fromhex("-0x1.7d97cfd138c28p-10")
TH7 = float.fromhex("0x1.34c5a8a996cd4p-11")
TH8 = float.fromhex("-0x1.ec1091436eb2ap-13")
TH9 = float.fromhex("0x1.64fd88e9900a5p-14")
TH10 = float.fromhex("-0x1.59a834187ce22p-16")


@njit(cache=True, error_model="numpy", pure=True)
def tanh(x):
    """tanh(x), whole line.  Max error 0.77 ulp (10**6 arguments, measured).  tanh(+-inf) = +-1,
    exactly +-1 for |x| >= 22, tanh(-0.0) = -0.0.

    |x| < 0.55: odd polynomial; above: t/(t + 2), t = expm1(2|x|), the
    division carried out with its remainder so that only expm1's error
    (damped by 2/(t + 2)) and one rounding remain."""
    if x != x:
        return x + x
    ax = abs(x)
    if ax >= 22.0:
        z = 1.0
    elif ax < TANH_POLY:
        if ax < TWOM55:
            return x
        u = ax * ax
        w = u * u
        pe = TH0 + w * (TH2 + w * (TH4 + w * (TH6 + w * (TH8 + w * TH10))))
        po = TH1 + w * (TH3 + w * (TH5 + w * (TH7 + w * TH9)))
        r = u * (pe + u * po)
        z = ax + ax * r
    else:
        t = expm1(2.0 * ax)
        # t / (t + 2): dh + dl = t + 2 exactly (t > 2 here), q0 = t / dh, remainder t - q0*(dh + dl)
        dh = t + 2.0
        dl = 2.0 - (dh - t)  # exact (Fast2Sum), t >= 2
        q0 = t / dh
        qh, ql = _split(q0)
        hh, hl = _split(dh)
        p = q0 * dh
        e = ((qh * hh - p) + qh * hl + ql * hh) + ql * hl
        rem = ((t - p) - e) - q0 * dl
        z = q0 + rem / dh
    if x < 0.0:
        return -z
    return z


# ------------------------------------------------------------ asin, acos

PS0 = float.fromhex("0x1.5555555555555p-3")
PS1 = float.fromhex("-0x1.4d61203eb6f7dp-2")
PS2 = float.fromhex("0x1.9c1550e884455p-3")
PS3 = float.fromhex("-0x1.48228b5688f3bp-5")
PS4 = float.fromhex("0x1.9efe07501b288p-11")
PS5 = float.fromhex("0x1.23de10dfdf709p-15")
QS1 = float.fromhex("-0x1.33a271c8a2d4bp+1")
QS2 = float.fromhex("0x1.02ae59c598ac8p+1")
QS3 = float.fromhex("-0x1.6066c1b8d0159p-1")
QS4 = float.fromhex("0x1.3b8c5b12e9282p-4")
ASIN_NEAR1 = float.fromhex("0x1.f3333p-1")  # 0.975 (high word 0x3FEF3333)
TWOM57 = float.fromhex("0x1p-57")


@njit(cache=True, error_model="numpy", pure=True)
def _asin_r(t):
    """(asin(sqrt(t))/sqrt(t) - 1) style rational of fdlibm: p/q."""
    p = t * (PS0 + t * (PS1 + t * (PS2 + t * (PS3 + t * (PS4 + t * PS5)))))
    q = 1.0 + t * (QS1 + t * (QS2 + t * (QS3 + t * QS4)))
    return p / q


@njit(cache=True, error_model="numpy", pure=True)
def asin(x):
    """asin(x) on [-1, 1] (NaN outside).  Max error 0.85 ulp (10**6 arguments, measured).
    asin(-0.0) = -0.0."""
    ax = abs(x)
    if ax >= 1.0:
        if ax == 1.0:
            return x * PIO2 + x * PIO2_LO
        return NAN  # |x| > 1 or NaN
    if ax < 0.5:
        if ax < TWOM27:
            return x
        return x + x * _asin_r(x * x)
    w = 1.0 - ax
    t = w * 0.5
    r = _asin_r(t)
    s = math.sqrt(t)
    if ax >= ASIN_NEAR1:
        t = PIO2 - (2.0 * (s + s * r) - PIO2_LO)
    else:
        w, _wl = _split(s)  # w*w exact
        c = (t - w * w) / (s + w)
        p = 2.0 * s * r - (PIO2_LO - 2.0 * c)
        q = PIO4 - 2.0 * w
        t = PIO4 - (p - q)
    if x < 0.0:
        return -t
    return t


@njit(cache=True, error_model="numpy", pure=True)
def acos(x):
    """acos(x) on [-1, 1] (NaN outside), in [0, pi].  Max error 0.89 ulp (10**6
    arguments, measured)."""
    ax = abs(x)
    if ax >= 1.0:
        if x == 1.0:
            return 0.0
        if x == -1.0:
            return PI + 2.0 * PIO2_LO
        return NAN
    if ax < 0.5:
        if ax <= TWOM57:
            return PIO2 + PIO2_LO
        r = _asin_r(x * x)
        return PIO2 - (x - (PIO2_LO - x * r))
    if x < 0.0:
        z = (1.0 + x) * 0.5
        s = math.sqrt(z)
        r = _asin_r(z)
        w = r * s - PIO2_LO
        return PI - 2.0 * (s + w)
    z = (1.0 - x) * 0.5
    s = math.sqrt(z)
    df, _dl = _split(s)
    c = (z - df * df) / (s + df)
    r = _asin_r(z)
    w = r * s + c
    return 2.0 * (df + w)


# ------------------------------------------------------------------ log1p


@njit(cache=True, error_model="numpy", pure=True)
def log1p(x):
    """log(1 + x), accurate near 0.  Max error 0.78 ulp (10**6 arguments, measured), x > -1;
    log1p(-1) = -inf, NaN below, log1p(-0.0) = -0.0."""
    if x != x:
        return x + x
    if x <= -1.0:
        if x == -1.0:
            return -INF
        return NAN
    if x == INF:
        return x
    ax = abs(x)
    if ax < TWOM53:
        return x  # also keeps -0.0
    u = 1.0 + x
    m, e = math.frexp(u)
    if m < SQRT1_2:
        m = m + m
        e = e - 1
    # correction c ~ log(1 + x) - log(u) for the rounding of u
    if e == 0:
        f = x
        c = 0.0
    else:
        f = m - 1.0
        if e < 54:
            if e >= 2:
                c = 1.0 - (u - x)
            else:
                c = x - (u - 1.0)
            c = c / u
        else:
            c = 0.0
    hfsq = 0.5 * f * f
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (LG2 + w * (LG4 + w * LG6))
    t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)))
    r = t2 + t1
    dk = float(e)
    return s * (hfsq + r) + (dk * LN2_LO + c) - hfsq + f + dk * LN2_HI


# ------------------------------------------------------------ sinh, cosh

SINH_OVF = float.fromhex("0x1.633ce8fb9f87dp+9")  # fdlibm's overflow threshold 710.47...
LOG_MAX = float.fromhex("0x1.62e42p+9")  # high word 0x40862E42


@njit(cache=True, error_model="numpy", pure=True)
def _exp_pair(ax):
    """exp(ax) and exp(-ax) as double-doubles (eh, el, rh, rl), 0 <= ax <= 22."""
    hi, lo, k = _exp_dd(ax, 0.0)
    eh = math.ldexp(hi, k)
    el = math.ldexp(lo, k)
    # 1/(eh + el): q + q*(1 - q*eh - q*el), 1 - q*eh exact (Dekker)
    q = 1.0 / eh
    qh, ql = _split(q)
    hh, hl = _split(eh)
    rho = (((1.0 - qh * hh) - qh * hl) - ql * hh) - ql * hl
    return eh, el, q, q * (rho - q * el)


@njit(cache=True, error_model="numpy", pure=True)
def sinh(x):
    """sinh(x), whole line.  Max error 0.56 ulp (10**6 arguments, measured).  sinh(+-inf) = +-inf,
    sinh(-0.0) = -0.0, inf beyond 710.47...

    |x| < 0.5: Taylor polynomial; up to 22: (e - 1/e)/2 with e = exp(|x|)
    in double-double; beyond: exp(|x|)/2 from the double-double exp."""
    if x != x:
        return x + x
    ax = abs(x)
    if ax < 0.5:
        if ax < TWOM28:
            return x
        u = x * x
        r = u * (EXPC3 + u * (EXPC5 + u * (EXPC7 + u * (EXPC9 + u * (EXPC11 + u * (EXPC13 + u * EXPC15))))))
        return x + x * r
    if ax < 22.0:
        eh, el, rh, rl = _exp_pair(ax)
        dh = eh - rh  # TwoSum
        bb = dh - eh
        dl = (eh - (dh - bb)) + (-rh - bb)
        z = 0.5 * (dh + (dl + (el - rl)))
    elif ax <= SINH_OVF:
        hi, lo, k = _exp_dd(ax, 0.0)
        z = math.ldexp(hi + lo, k - 1)
    else:
        z = INF
    if x < 0.0:
        return -z
    return z


@njit(cache=True, error_model="numpy", pure=True)
def cosh(x):
    """cosh(x), whole line.  Max error 0.55 ulp (10**6 arguments, measured).  cosh(+-inf) = inf,
    inf beyond 710.47..."""
    if x != x:
        return x + x
    ax = abs(x)
    if ax < 22.0:
        if ax < TWOM28:
            return 1.0
        eh, el, rh, rl = _exp_pair(ax)
        dh = eh + rh  # TwoSum
        bb = dh - eh
        dl = (eh - (dh - bb)) + (rh - bb)
        return 0.5 * (dh + (dl + (el + rl)))
    if ax <= SINH_OVF:
        hi, lo, k = _exp_dd(ax, 0.0)
        return math.ldexp(hi + lo, k - 1)
    return INF


# ------------------------------------------------------------------ hypot

TWO700 = float.fromhex("0x1p700")
TWOM700 = float.fromhex("0x1p-700")
TWO510 = float.fromhex("0x1p510")
TWOM450 = float.fromhex("0x1p-450")


@njit(cache=True, error_model="numpy", pure=True)
def _sq(x):
    """x*x = hi + lo (lo the rounding error, exact for |x| in [2**-450, 2**510])."""
    xh, xl = _split(x)
    hi = x * x
    lo = xh * xh - hi + 2.0 * xh * xl + xl * xl
    return hi, lo


@njit(cache=True, error_model="numpy", pure=True)
def hypot(x, y):
    """sqrt(x*x + y*y) without overflow or underflow.  Max error 0.98 ulp
    (10**6 arguments, measured), whole plane.  hypot(+-inf, NaN) = inf (C99)."""
    ax = abs(x)
    ay = abs(y)
    if ax == INF or ay == INF:
        return INF
    if ax != ax or ay != ay:
        return ax + ay
    if ax < ay:
        t = ax
        ax = ay
        ay = t
    if ay == 0.0:
        return ax
    if ax > ay * TWO64:
        return ax + ay
    z = 1.0
    if ax > TWO510:
        z = TWO700
        ax = ax * TWOM700
        ay = ay * TWOM700
    elif ay < TWOM450:
        z = TWOM700
        ax = ax * TWO700
        ay = ay * TWO700
    hx, lx = _sq(ax)
    hy, ly = _sq(ay)
    return z * math.sqrt(ly + lx + hy + hx)


# ------------------------------------------------------------ erf, erfc

ERF_TINY = float.fromhex("0x1p-1015")
ERX = float.fromhex("0x1.b0ac160000000p-1")
EFX = float.fromhex("0x1.06eba8214db69p-3")
EFX8 = float.fromhex("0x1.06eba8214db69p+0")
PP0 = float.fromhex("0x1.06eba8214db68p-3")
PP1 = float.fromhex("-0x1.4cd7d691cb913p-2")
PP2 = float.fromhex("-0x1.d2a51dbd7194fp-6")
PP3 = float.fromhex("-0x1.7a291236668e4p-8")
PP4 = float.fromhex("-0x1.8ead6120016acp-16")
QQ1 = float.fromhex("0x1.97779cddadc09p-2")
QQ2 = float.fromhex("0x1.0a54c5536cebap-4")
QQ3 = float.fromhex("0x1.4d022c4d36b0fp-8")
QQ4 = float.fromhex("0x1.15dc9221c1a10p-13")
QQ5 = float.fromhex("-0x1.09c4342a26120p-18")
PA0 = float.fromhex("-0x1.359b8bef77538p-9")
PA1 = float.fromhex("0x1.a8d00ad92b34dp-2")
PA2 = float.fromhex("-0x1.7d240fbb8c3f1p-2")
PA3 = float.fromhex("0x1.45fca805120e4p-2")
PA4 = float.fromhex("-0x1.c63983d3e28ecp-4")
PA5 = float.fromhex("0x1.22a36599795ebp-5")
PA6 = float.fromhex("-0x1.1bf380a96073fp-9")
QA1 = float.fromhex("0x1.b3e6618eee323p-4")
QA2 = float.fromhex("0x1.14af092eb6f33p-1")
QA3 = float.fromhex("0x1.2635cd99fe9a7p-4")
QA4 = float.fromhex("0x1.02660e763351fp-3")
QA5 = float.fromhex("0x1.bedc26b51dd1cp-7")
QA6 = float.fromhex("0x1.88b545735151dp-7")
RA0 = float.fromhex("-0x1.43412600d6435p-7")
RA1 = float.fromhex("-0x1.63416e4ba7360p-1")
RA2 = float.fromhex("-0x1.51e0441b0e726p+3")
RA3 = float.fromhex("-0x1.f300ae4cba38dp+5")
RA4 = float.fromhex("-0x1.44cb184282266p+7")
RA5 = float.fromhex("-0x1.7135cebccabb2p+7")
RA6 = float.fromhex("-0x1.4526557e4d2f2p+6")
RA7 = float.fromhex("-0x1.3a0efc69ac25cp+3")
SA1 = float.fromhex("0x1.3a6b9bd707687p+4")
SA2 = float.fromhex("0x1.1350c526ae721p+7")
SA3 = float.fromhex("0x1.b290dd58a1a71p+8")
SA4 = float.fromhex("0x1.42b1921ec2868p+9")
SA5 = float.fromhex("0x1.ad02157700314p+8")
SA6 = float.fromhex("0x1.b28a3ee48ae2cp+6")
SA7 = float.fromhex("0x1.a47ef8e484a93p+2")
SA8 = float.fromhex("-0x1.eeff2ee749a62p-5")
RB0 = float.fromhex("-0x1.4341239e86f4ap-7")
RB1 = float.fromhex("-0x1.993ba70c285dep-1")
RB2 = float.fromhex("-0x1.1c209555f995ap+4")
RB3 = float.fromhex("-0x1.4145d43c5ed98p+7")
RB4 = float.fromhex("-0x1.3ec881375f228p+9")
RB5 = float.fromhex("-0x1.004616a2e5992p+10")
RB6 = float.fromhex("-0x1.e384e9bdc383fp+8")
SB1 = float.fromhex("0x1.e568b261d5190p+4")
SB2 = float.fromhex("0x1.45cae221b9f0ap+8")
SB3 = float.fromhex("0x1.802eb189d5118p+10")
SB4 = float.fromhex("0x1.8ffb7688c246ap+11")
SB5 = float.fromhex("0x1.3f219cedf3be6p+11")
SB6 = float.fromhex("0x1.da874e79fe763p+8")
SB7 = float.fromhex("-0x1.670e242712d62p+4")
TWOM56 = float.fromhex("0x1p-56")
ERF_B1 = float.fromhex("0x1.bp-1")  # 0.84375
ERF_B3 = float.fromhex("0x1.6db6ep+1")  # 1/0.35 (high word 0x4006DB6E)
ERFC_B3 = float.fromhex("0x1.6db6dp+1")  # 1/0.35 (high word 0x4006DB6D)


@njit(cache=True, error_model="numpy", pure=True)
def _erf_small(x):
    """y with erf(x) = x + x*y, |x| < 0.84375 (fdlibm)."""
    z = x * x
    r = PP0 + z * (PP1 + z * (PP2 + z * (PP3 + z * PP4)))
    s = 1.0 + z * (QQ1 + z * (QQ2 + z * (QQ3 + z * (QQ4 + z * QQ5))))
    return r / s


@njit(cache=True, error_model="numpy", pure=True)
def _erf_mid(ax):
    """P/Q with erf(ax) = ERX + P/Q, 0.84375 <= ax < 1.25 (fdlibm)."""
    s = ax - 1.0
    p = PA0 + s * (PA1 + s * (PA2 + s * (PA3 + s * (PA4 + s * (PA5 + s * PA6)))))
    q = 1.0 + s * (QA1 + s * (QA2 + s * (QA3 + s * (QA4 + s * (QA5 + s * QA6)))))
    return p / q


@njit(cache=True, error_model="numpy", pure=True)
def _erf_mid_dd(ax):
    """P/Q of _erf_mid as h + l: the last two Horner steps of P, the last of Q
    and the quotient in double-double (erfc cancels against them)."""
    s = ax - 1.0
    sh, sl = _split(s)
    # P = PA0 + s*(PA1 + s*p2)
    p2 = PA2 + s * (PA3 + s * (PA4 + s * (PA5 + s * PA6)))
    m = s * p2  # m + me = s*p2
    _mh, _ml = _split(m)
    p2h, p2l = _split(p2)
    me = (((sh * p2h - m) + sh * p2l) + sl * p2h) + sl * p2l
    a = PA1 + m  # a + al = PA1 + s*p2
    bb = a - PA1
    al = ((PA1 - (a - bb)) + (m - bb)) + me
    m = s * a  # s*(a + al)
    ah, at = _split(a)
    me = ((((sh * ah - m) + sh * at) + sl * ah) + sl * at) + s * al
    ph = PA0 + m
    bb = ph - PA0
    pl = ((PA0 - (ph - bb)) + (m - bb)) + me
    # Q = 1 + s*q1
    q1 = QA1 + s * (QA2 + s * (QA3 + s * (QA4 + s * (QA5 + s * QA6))))
    m = s * q1
    q1h, q1l = _split(q1)
    me = (((sh * q1h - m) + sh * q1l) + sl * q1h) + sl * q1l
    qh = 1.0 + m
    bb = qh - 1.0
    ql = ((1.0 - (qh - bb)) + (m - bb)) + me
    # (ph + pl) / (qh + ql)
    h = ph / qh
    hh, hl = _split(h)
    qqh, qql = _split(qh)
    rem = (((((ph - hh * qqh) - hh * qql) - hl * qqh) - hl * qql) + pl) - h * ql
    return h, rem / qh


@njit(cache=True, error_model="numpy", pure=True)
def _dd_step(ph, pl, sh, sl, c):
    """(ph + pl) * (sh + sl) + c as a double-double (one Horner step)."""
    m, me = _dd_mul(ph, pl, sh)
    me = me + ph * sl
    h = c + m  # TwoSum
    bb = h - c
    e = (c - (h - bb)) + (m - bb)
    return h, e + me


@njit(cache=True, error_model="numpy", pure=True)
def _erfc_ra_dd(ax, lo):
    """R/S of fdlibm's erfc on [1.25, 1/0.35) as h + l: s = 1/x**2 and both
    Horner schemes in double-double (R/S reaches 0.2 there, and a double's
    rounding of it would cost up to a full ulp of erfc); at ax + lo."""
    xs = ax * ax
    xh, xl = _split(ax)
    xsl = ((((xh * xh - xs) + xh * xl) + xl * xh) + xl * xl) + 2.0 * ax * lo  # (ax + lo)**2
    sh = 1.0 / xs
    qh, ql = _split(sh)
    yh, yl = _split(xs)
    rem = ((((1.0 - qh * yh) - qh * yl) - ql * yh) - ql * yl) - sh * xsl
    sl = rem * sh
    rh, rl = _dd_step(RA7, 0.0, sh, sl, RA6)
    rh, rl = _dd_step(rh, rl, sh, sl, RA5)
    rh, rl = _dd_step(rh, rl, sh, sl, RA4)
    rh, rl = _dd_step(rh, rl, sh, sl, RA3)
    rh, rl = _dd_step(rh, rl, sh, sl, RA2)
    rh, rl = _dd_step(rh, rl, sh, sl, RA1)
    rh, rl = _dd_step(rh, rl, sh, sl, RA0)
    th, tl = _dd_step(SA8, 0.0, sh, sl, SA7)
    th, tl = _dd_step(th, tl, sh, sl, SA6)
    th, tl = _dd_step(th, tl, sh, sl, SA5)
    th, tl = _dd_step(th, tl, sh, sl, SA4)
    th, tl = _dd_step(th, tl, sh, sl, SA3)
    th, tl = _dd_step(th, tl, sh, sl, SA2)
    th, tl = _dd_step(th, tl, sh, sl, SA1)
    th, tl = _dd_step(th, tl, sh, sl, 1.0)
    q = rh / th
    qh, ql = _split(q)
    yh, yl = _split(th)
    rem = (((((rh - qh * yh) - qh * yl) - ql * yh) - ql * yl) + rl) - q * tl
    return q, rem / th


@njit(cache=True, error_model="numpy", pure=True)
def _erfc_big(ax, lo):
    """erfc(ax + lo) for 1.25 <= ax < 28, lo a tail (|lo| <= ulp(ax)): fdlibm's
    exp(-x*x - 0.5625 + R/S)/x with the exponent and the exponential in
    double-double (one exp instead of fdlibm's two)."""
    if ax < ERFC_B3:
        rq, rql = _erfc_ra_dd(ax, lo)
    else:
        s = 1.0 / (ax * ax)
        r = RB0 + s * (RB1 + s * (RB2 + s * (RB3 + s * (RB4 + s * (RB5 + s * RB6)))))
        q = 1.0 + s * (SB1 + s * (SB2 + s * (SB3 + s * (SB4 + s * (SB5 + s * (SB6 + s * SB7))))))
        rq = r / q
        rql = 0.0
    # A = -(ax + lo)**2 - 0.5625 + r/q as ah + al, then exp(A)/(ax + lo)
    sh = ax * ax
    xh, xl = _split(ax)
    sl = ((xh * xh - sh) + 2.0 * xh * xl) + xl * xl
    a = -sh - 0.5625  # TwoSum
    bb = a + sh
    al = (-sh - (a - bb)) + (-0.5625 - bb)
    al = (((al - sl) - 2.0 * ax * lo) + rql) + rq
    ah = a + al
    al = al - (ah - a)
    hi, elo, k = _exp_dd(ah, al)
    # (hi + elo) / (ax + lo), the quotient corrected by its exact remainder
    q0 = hi / ax
    qh, ql = _split(q0)
    rem = ((((hi - qh * xh) - qh * xl) - ql * xh) - ql * xl) - q0 * lo + elo
    return math.ldexp(q0 + rem / ax, k)


@njit(cache=True, error_model="numpy", pure=True)
def erf(x):
    """Error function.  Max error 0.89 ulp (10**6 arguments, measured).
    erf(+-inf) = +-1, erf(-0.0) = -0.0."""
    if x != x:
        return x + x
    ax = abs(x)
    if ax < ERF_B1:
        if ax < TWOM28:
            if ax < ERF_TINY:
                return 0.125 * (8.0 * x + EFX8 * x)
            return x + EFX * x
        return x + x * _erf_small(x)
    if ax < 1.25:
        if x >= 0.0:
            return ERX + _erf_mid(ax)
        return -ERX - _erf_mid(ax)
    if ax >= 6.0:
        if x >= 0.0:
            return 1.0
        return -1.0
    r = _erfc_big(ax, 0.0)
    if x >= 0.0:
        return 1.0 - r
    return r - 1.0


# erf(x) = (2/sqrt(pi)) x (1 - u/3 + u^2 T(u)), u = x*x: Maclaurin series to u^16
ERFK_H = float.fromhex("0x1.20dd750429b6dp+0")
ERFK_L = float.fromhex("0x1.1ae3a914fed80p-56")
ERFT1_H = float.fromhex("-0x1.5555555555555p-2")
ERFT1_L = float.fromhex("-0x1.5555555555555p-56")
ERFT2 = float.fromhex("0x1.999999999999ap-4")
ERFT3 = float.fromhex("-0x1.8618618618618p-6")
ERFT4 = float.fromhex("0x1.2f684bda12f68p-8")
ERFT5 = float.fromhex("-0x1.8d3018d3018d3p-11")
ERFT6 = float.fromhex("0x1.c01c01c01c01cp-14")
ERFT7 = float.fromhex("-0x1.bbd779334ef0bp-17")
ERFT8 = float.fromhex("0x1.87a00187a0018p-20")
ERFT9 = float.fromhex("-0x1.3777c55568ccdp-23")
ERFT10 = float.fromhex("0x1.c2e3054870b38p-27")
ERFT11 = float.fromhex("-0x1.2b67310aa9f3ap-30")
ERFT12 = float.fromhex("0x1.6f448e13e85e1p-34")
ERFT13 = float.fromhex("-0x1.a289ee7e40f74p-38")
ERFT14 = float.fromhex("0x1.bd577e658d020p-42")
ERFT15 = float.fromhex("-0x1.bc6250fb14231p-46")
ERFT16 = float.fromhex("0x1.a173a167fba4dp-50")


@njit(cache=True, error_model="numpy", pure=True)
def _dd_mul(ah, al, b):
    """(ah + al) * b as a double-double (Dekker's product, no FMA)."""
    p = ah * b
    xh, xl = _split(ah)
    yh, yl = _split(b)
    e = (((xh * yh - p) + xh * yl) + xl * yh) + xl * yl
    return p, e + al * b


@njit(cache=True, error_model="numpy", pure=True)
def _erf_series_dd(x):
    """erf(x) = h + l for 0.5 <= x < 0.84375, relative error about 2**-60
    (where fdlibm's rational is too coarse for erfc's cancellation)."""
    u = x * x
    xh, xl = _split(x)
    ul = (((xh * xh - u) + xh * xl) + xl * xh) + xl * xl
    t = ERFT2 + u * (
        ERFT3
        + u
        * (
            ERFT4
            + u
            * (
                ERFT5
                + u
                * (
                    ERFT6
                    + u
                    * (
                        ERFT7
                        + u
                        * (
                            ERFT8
                            + u
                            * (
                                ERFT9
                                + u
                                * (
                                    ERFT10
                                    + u
                                    * (
                                        ERFT11
                                        + u
                                        * (ERFT12 + u * (ERFT13 + u * (ERFT14 + u * (ERFT15 + u * (ERFT16)))))
                                    )
                                )
                            )
                        )
                    )
                )
            )
        )
    )
    # w = -1/3 + u*t
    m = u * t
    wh = ERFT1_H + m
    bb = wh - ERFT1_H
    wl = ((ERFT1_H - (wh - bb)) + (m - bb)) + ERFT1_L
    # S = 1 + u*w
    mh, ml = _dd_mul(wh, wl, u)
    ml = ml + ul * wh
    sh = 1.0 + mh
    bb = sh - 1.0
    sl = ((1.0 - (sh - bb)) + (mh - bb)) + ml
    # erf = K * x * S
    ph, pl = _dd_mul(sh, sl, x)
    eh, el = _dd_mul(ph, pl, ERFK_H)
    return eh, el + ph * ERFK_L


@njit(cache=True, error_model="numpy", pure=True)
def _erfc_dd(x, lo):
    """erfc(x + lo) = h + l for |x| < 1.25 (x not NaN), lo a small tail of x.

    Where erfc cancels (0.25 <= x < 1.25) the last operations are exact
    (Dekker product, TwoSum), so h + l carries fdlibm's approximation
    error only (about 2**-57 relative)."""
    ax = abs(x)
    if lo != 0.0:
        lo = lo * (1.0 + EFX) * exp(-x * x)  # erf(x + lo) = erf(x) + lo (first order)
    if ax < ERF_B1:
        if ax < TWOM56:
            return 1.0, -(x + lo)
        if x >= 0.5:
            eh, el = _erf_series_dd(x)
            h = 1.0 - eh  # exact (Sterbenz)
            return h, -(el + lo)
        y = _erf_small(x)
        if x < 0.25:
            return 1.0 - (x + (x * y + lo)), 0.0
        # 0.5 + ((0.5 - x) - x*y), with 0.5 - x exact and x*y = b + be exactly
        b = x * y
        xh, xl = _split(x)
        yh, yl = _split(y)
        be = (((xh * yh - b) + xh * yl) + xl * yh) + xl * yl
        c = 0.5 - x
        d = c - b  # TwoSum
        bb = d - c
        dl = (c - (d - bb)) + (-b - bb)
        e = 0.5 + d  # TwoSum
        bb = e - 0.5
        el = (0.5 - (e - bb)) + (d - bb)
        return e, el + (dl - (be + lo))
    if x >= 0.0:
        h, l = _erf_mid_dd(ax)
        c = 1.0 - ERX  # exact
        d = c - h  # TwoSum
        bb = d - c
        dl = (c - (d - bb)) + (-h - bb)
        return d, dl - (l + lo)
    return 1.0 + (ERX + (_erf_mid(ax) - lo)), 0.0


@njit(cache=True, error_model="numpy", pure=True)
def _erfc2(x, lo):
    """erfc(x + lo), lo a small tail of x (0.0 for erfc(x) itself)."""
    if x != x:
        return x + x
    ax = abs(x)
    if ax < 1.25:
        h, l = _erfc_dd(x, lo)
        return h + l
    if ax < 28.0:
        if x < 0.0:
            if ax >= 6.0:
                return 2.0
            return 2.0 - _erfc_big(ax, -lo)
        return _erfc_big(ax, lo)
    if x > 0.0:
        return 0.0
    return 2.0


@njit(cache=True, error_model="numpy", pure=True)
def erfc(x):
    """Complementary error function 1 - erf(x), accurate for large x (down to
    subnormal results).  Max error 0.87 ulp (10**6 arguments, measured)."""
    return _erfc2(x, 0.0)


# ------------------------------------------------------------------- pow

DP_H1 = float.fromhex("0x1.2b80340000000p-1")  # log2(1.5) high
DP_L1 = float.fromhex("0x1.cfdeb43cfd006p-27")  # log2(1.5) tail
L1 = float.fromhex("0x1.3333333333303p-1")
L2 = float.fromhex("0x1.b6db6db6fabffp-2")
L3 = float.fromhex("0x1.55555518f264dp-2")
L4 = float.fromhex("0x1.17460a91d4101p-2")
L5 = float.fromhex("0x1.d864a93c9db65p-3")
L6 = float.fromhex("0x1.a7e284a454eefp-3")
POW_LG2 = float.fromhex("0x1.62e42fefa39efp-1")
POW_LG2_H = float.fromhex("0x1.62e4300000000p-1")
POW_LG2_L = float.fromhex("-0x1.05c610ca86c39p-29")
OVT = float.fromhex("0x1.71547652b82fep-54")  # -(1024 - log2(ovfl + 0.5 ulp)), 8.0085662595372944372e-17
CP = float.fromhex("0x1.ec709dc3a03fdp-1")  # 2/(3 ln2)
CP_H = float.fromhex("0x1.ec709e0000000p-1")
CP_L = float.fromhex("-0x1.e2fe0145b01f5p-28")
IVLN2_H = float.fromhex("0x1.7154760000000p+0")
IVLN2_L = float.fromhex("0x1.4ae0bf85ddf44p-26")
TWO31 = float.fromhex("0x1p31")
TWO53 = float.fromhex("0x1p53")
POW_NEAR1_LO = float.fromhex("0x1.fffffp-1")  # 1 - 2**-21 (high word 0x3fefffff)
POW_NEAR1_HI = float.fromhex("0x1.00001p+0")  # 1 + 2**-20 (high word 0x3ff00001)
SQRT3O2_B = float.fromhex("0x1.3988fp+0")  # ~sqrt(3/2) (fdlibm: high word 0x3988F)
SQRT3_B = float.fromhex("0x1.bb67ap+0")  # ~sqrt(3) (fdlibm: high word 0xBB67A)


@njit(cache=True, error_model="numpy", pure=True)
def _yisint(y):
    """0: y not an integer, 1: odd integer, 2: even integer (y finite, nonzero)."""
    ay = abs(y)
    if ay >= TWO53:
        return 2
    if ay < 1.0:
        return 0
    if _rint(y) != y:
        return 0
    if 2.0 * _rint(0.5 * y) != y:
        return 1
    return 2


@njit(cache=True, error_model="numpy", pure=True)
def pow(x, y):
    """x**y, C99 Annex F special cases: pow(x, +-0) = 1 and pow(1, y) = 1
    even for NaN, pow(-1, +-inf) = 1, (x < 0)**non-integer = NaN, signed
    zeros and infinities by the parity of y.  Max error 0.88 ulp (10**6 arguments, measured)
    over the positive quadrant with finite results and over negative x with
    integer y.

    fdlibm's e_pow: log2(x) in extra precision (t1 + t2), y*log2(x) as
    p_h + p_l, 2**(p_h + p_l); the truncated high words of fdlibm are
    Veltkamp splits here (products of them stay exact)."""
    if y == 0.0:
        return 1.0
    if x == 1.0:
        return 1.0
    if x != x or y != y:
        return x + y
    ax = abs(x)
    ay = abs(y)
    yisint = 0
    if x < 0.0 or (x == 0.0 and 1.0 / x < 0.0):
        if ay != INF:
            yisint = _yisint(y)
    if ay == INF:
        if ax == 1.0:
            return 1.0
        if ax > 1.0:
            if y > 0.0:
                return INF
            return 0.0
        if y < 0.0:
            return INF
        return 0.0
    if y == 1.0:
        return x
    if y == -1.0:
        return 1.0 / x
    if y == 2.0:
        return x * x
    if y == 0.5 and (x > 0.0 or (x == 0.0 and 1.0 / x > 0.0)):
        return math.sqrt(x)
    neg = x < 0.0 or (x == 0.0 and 1.0 / x < 0.0)
    if ax == INF or ax == 0.0 or ax == 1.0:
        z = ax
        if y < 0.0:
            z = 1.0 / z
        if neg:
            if ax == 1.0 and yisint == 0:
                return NAN  # (-1)**non-integer
            if yisint == 1:
                z = -z
        return z
    if neg and yisint == 0:
        return NAN  # (x < 0)**non-integer
    s = 1.0
    if neg and yisint == 1:
        s = -1.0
    if ay > TWO31:
        if ay > TWO64:
            if ax < 1.0:
                if y < 0.0:
                    return INF
                return 0.0
            if y > 0.0:
                return INF
            return 0.0
        if ax < POW_NEAR1_LO:
            if y < 0.0:
                return s * INF
            return s * 0.0
        if ax >= POW_NEAR1_HI:
            if y > 0.0:
                return s * INF
            return s * 0.0
        # |1 - x| <= 2**-20: log2(x) from x - x^2/2 + x^3/3 - x^4/4
        t = ax - 1.0
        w = (t * t) * (0.5 - t * (THIRD - t * 0.25))
        th, tl = _split(t)
        u = IVLN2_H * th  # exact (24 x 26 bits)
        v = (IVLN2_H * tl + t * IVLN2_L) - w * INVLN2
        t1, _t1l = _split(u + v)
        t2 = v - (t1 - u)
    else:
        m, n = math.frexp(ax)  # ax = m * 2**n, 0.5 <= m < 1
        axn = m + m  # [1, 2)
        n = n - 1
        if axn < SQRT3O2_B:
            bp = 1.0
            dp_h = 0.0
            dp_l = 0.0
        elif axn < SQRT3_B:
            bp = 1.5
            dp_h = DP_H1
            dp_l = DP_L1
        else:
            bp = 1.0
            dp_h = 0.0
            dp_l = 0.0
            n = n + 1
            axn = 0.5 * axn
        # ss = s_h + s_l = (axn - bp) / (axn + bp)
        u = axn - bp
        v = 1.0 / (axn + bp)
        ss = u * v
        s_h, _sl0 = _split(ss)
        t_h, _tl0 = _split(axn + bp)
        t_l = axn - (t_h - bp)
        s_l = v * ((u - s_h * t_h) - s_h * t_l)
        # log(axn)
        s2 = ss * ss
        r = s2 * s2 * (L1 + s2 * (L2 + s2 * (L3 + s2 * (L4 + s2 * (L5 + s2 * L6)))))
        r = r + s_l * (s_h + ss)
        s2 = s_h * s_h
        t_h, _tl0 = _split(3.0 + s2 + r)
        t_l = r - ((t_h - 3.0) - s2)
        # u + v = ss * (1 + ...)
        u = s_h * t_h
        v = s_l * t_h + t_l * ss
        # 2/(3 log2) * (ss + ...)
        p_h, _pl0 = _split(u + v)
        p_l = v - (p_h - u)
        z_h = CP_H * p_h
        z_l = CP_L * p_h + p_l * CP + dp_l
        # log2(ax) = n + dp_h + z_h + z_l = t1 + t2
        t = float(n)
        t1, _t1l = _split(((z_h + z_l) + dp_h) + t)
        t2 = z_l - (((t1 - t) - dp_h) - z_h)
    # (y1 + y2) * (t1 + t2)
    y1, y2 = _split(y)
    p_l = y2 * t1 + y * t2
    p_h = y1 * t1
    z = p_l + p_h
    if z >= 1024.0:
        if z > 1024.0 or p_l + OVT > z - p_h:
            return s * INF
    elif z <= -1075.0:
        if z < -1075.0 or p_l <= z - p_h:
            return s * 0.0
    # 2**(p_h + p_l)
    tn = (z + TOINT) - TOINT
    n = int(tn)
    p_h = p_h - tn
    t, _tl0 = _split(p_l + p_h)
    u = t * POW_LG2_H
    v = (p_l - (t - p_h)) * POW_LG2 + t * POW_LG2_L
    z = u + v
    w = v - (z - u)
    t = z * z
    t1 = z - t * (P1 + t * (P2 + t * (P3 + t * (P4 + t * P5))))
    r = (z * t1) / (t1 - 2.0) - (w + z * w)
    z = 1.0 - (r - z)
    return s * math.ldexp(z, n)


# ------------------------------------------------------------ ndtr, ndtri

SQRT1_2_LO = float.fromhex("-0x1.bdd3413b26456p-55")
S2PI = float.fromhex("0x1.40d931ff62706p+1")  # sqrt(2 pi)
S2PI_LO = float.fromhex("-0x1.a6a0d6f814637p-53")
INV_S2PI = float.fromhex("0x1.9884533d43651p-2")  # 1/sqrt(2 pi)
EXPM2 = float.fromhex("0x1.152aaa3bf81ccp-3")  # exp(-2), 0.13533528323661269189
# cephes ndtri (Moshier): rational approximations
NDP0_0 = float.fromhex("-0x1.dfb4f0e5e142dp+5")
NDP0_1 = float.fromhex("0x1.880119ea1edd9p+6")
NDP0_2 = float.fromhex("-0x1.c56908806dbbap+5")
NDP0_3 = float.fromhex("0x1.bdcce3bd7c1fdp+3")
NDP0_4 = float.fromhex("-0x1.3d39f8ef6ca7ep+0")
NDQ0_0 = float.fromhex("0x1.f4595d22074f9p+0")
NDQ0_1 = float.fromhex("0x1.2b4828417e5b6p+2")
NDQ0_2 = float.fromhex("0x1.5970e350b81d4p+6")
NDQ0_3 = float.fromhex("-0x1.c2ece56c2365fp+7")
NDQ0_4 = float.fromhex("0x1.90853a8e9cbffp+7")
NDQ0_5 = float.fromhex("-0x1.48261e78db7d9p+6")
NDQ0_6 = float.fromhex("0x1.fcfadc1047563p+3")
NDQ0_7 = float.fromhex("-0x1.2eedcfabfcdd5p+0")
NDP1_0 = float.fromhex("0x1.038c79a3c8edbp+2")
NDP1_1 = float.fromhex("0x1.f866d92d57982p+4")
NDP1_2 = float.fromhex("0x1.c94d742a67fbfp+5")
NDP1_3 = float.fromhex("0x1.60a4e10ee1ba9p+5")
NDP1_4 = float.fromhex("0x1.d5eb293ff463ep+3")
NDP1_5 = float.fromhex("0x1.17e397a6cbfa1p+1")
NDP1_6 = float.fromhex("-0x1.1f3e9448d9677p-3")
NDP1_7 = float.fromhex("-0x1.1f115ee6341c7p-5")
NDP1_8 = float.fromhex("-0x1.c18de6ccbe78fp-11")
NDQ1_0 = float.fromhex("0x1.f8f5aa13bd41bp+3")
NDQ1_1 = float.fromhex("0x1.6b20489ee296fp+5")
NDQ1_2 = float.fromhex("0x1.4a89a228c461cp+5")
NDQ1_3 = float.fromhex("0x1.e15c79d87d845p+3")
NDQ1_4 = float.fromhex("0x1.40985a83cba20p+1")
NDQ1_5 = float.fromhex("-0x1.2330ccddb0232p-3")
NDQ1_6 = float.fromhex("-0x1.37f4e456db31dp-5")
NDQ1_7 = float.fromhex("-0x1.e94bf797d061ep-11")
NDP2_0 = float.fromhex("0x1.9e6e8e793d574p+1")
NDP2_1 = float.fromhex("0x1.ba931c327780bp+2")
NDP2_2 = float.fromhex("0x1.f82aef32bb0acp+1")
NDP2_3 = float.fromhex("0x1.5541c18e79a0cp+0")
NDP2_4 = float.fromhex("0x1.9ca45f35e2651p-3")
NDP2_5 = float.fromhex("0x1.956509069354dp-7")
NDP2_6 = float.fromhex("0x1.3c3b2e8ce1812p-12")
NDP2_7 = float.fromhex("0x1.64c294c0c2234p-19")
NDP2_8 = float.fromhex("0x1.accac30588ff9p-28")
NDQ2_0 = float.fromhex("0x1.818da568be828p+2")
NDQ2_1 = float.fromhex("0x1.d704daad23816p+1")
NDQ2_2 = float.fromhex("0x1.608472aaf6200p+0")
NDQ2_3 = float.fromhex("0x1.bada75fd63c9bp-3")
NDQ2_4 = float.fromhex("0x1.b7c27adb6c78bp-7")
NDQ2_5 = float.fromhex("0x1.57f2b65ff2903p-12")
NDQ2_6 = float.fromhex("0x1.8438cf3f6ccf7p-19")
NDQ2_7 = float.fromhex("0x1.d29e5b8766b3dp-28")


@njit(cache=True, error_model="numpy", pure=True)
def ndtr(x):
    """Standard normal CDF, Phi(x) = erfc(-x/sqrt(2))/2, accurate in both tails
    (relative error, down to subnormal results near x = -38.5).  Max error
    0.89 ulp (10**6 arguments, measured).  ndtr(-inf) = 0, ndtr(inf) = 1."""
    if x != x:
        return x + x
    if x > 10.0:
        return 1.0
    if x < -40.0:
        return 0.0
    # t = -x/sqrt(2) as th + tl
    th = x * SQRT1_2
    xh, xl = _split(x)
    ch, cl = _split(SQRT1_2)
    e = ((xh * ch - th) + xh * cl + xl * ch) + xl * cl
    tl = e + x * SQRT1_2_LO
    return 0.5 * _erfc2(-th, -tl)


@njit(cache=True, error_model="numpy", pure=True)
def _ndtri0(p):
    """cephes' ndtri for 0 < p < 1: the central part (exp(-2) < p < 1 - exp(-2))
    assembled in double-double, within 1 ulp; the tails about 1e-6 relative."""
    code = True
    y = p
    if y > 1.0 - EXPM2:
        y = 1.0 - y
        code = False
    if y > EXPM2:
        y = y - 0.5
        y2 = y * y
        num = (((NDP0_0 * y2 + NDP0_1) * y2 + NDP0_2) * y2 + NDP0_3) * y2 + NDP0_4
        den = (
            ((((((y2 + NDQ0_0) * y2 + NDQ0_1) * y2 + NDQ0_2) * y2 + NDQ0_3) * y2 + NDQ0_4) * y2 + NDQ0_5) * y2
            + NDQ0_6
        ) * y2 + NDQ0_7
        # (y + y*c) * sqrt(2 pi), the product y * S2PI in double-double
        c = y2 * num / den
        ph = y * S2PI
        yh, yl = _split(y)
        sh, sl = _split(S2PI)
        pl = (((yh * sh - ph) + yh * sl) + yl * sh) + yl * sl + y * S2PI_LO
        return ph + (pl + ph * c)
    x = math.sqrt(-2.0 * log(y))
    x0 = x - log(x) / x
    z = 1.0 / x
    if x < 8.0:
        num = (
            ((((((NDP1_0 * z + NDP1_1) * z + NDP1_2) * z + NDP1_3) * z + NDP1_4) * z + NDP1_5) * z + NDP1_6)
            * z
            + NDP1_7
        ) * z + NDP1_8
        den = (
            ((((((z + NDQ1_0) * z + NDQ1_1) * z + NDQ1_2) * z + NDQ1_3) * z + NDQ1_4) * z + NDQ1_5) * z
            + NDQ1_6
        ) * z + NDQ1_7
    else:
        num = (
            ((((((NDP2_0 * z + NDP2_1) * z + NDP2_2) * z + NDP2_3) * z + NDP2_4) * z + NDP2_5) * z + NDP2_6)
            * z
            + NDP2_7
        ) * z + NDP2_8
        den = (
            ((((((z + NDQ2_0) * z + NDQ2_1) * z + NDQ2_2) * z + NDQ2_3) * z + NDQ2_4) * z + NDQ2_5) * z
            + NDQ2_6
        ) * z + NDQ2_7
    x = x0 - z * num / den
    if code:
        return -x
    return x


@njit(cache=True, error_model="numpy", pure=True)
def ndtri(p):
    """Inverse of ndtr: x with ndtr(x) = p, for 0 < p < 1; ndtri(0) = -inf,
    ndtri(1) = inf, NaN outside [0, 1].  cephes' approximation refined by
    one Newton step on ndtr for p < 0.25 or p > 0.75 (its residual in
    double-double where that is needed for 1 ulp).  Max error 0.79 ulp
    (10**6 arguments, measured) for p >= 2**-1022; subnormal p gets
    cephes' value alone (about 1e-11 relative near p = 1e-316)."""
    if p != p:
        return p + p
    if p <= 0.0:
        if p == 0.0:
            return -INF
        return NAN
    if p >= 1.0:
        if p == 1.0:
            return INF
        return NAN
    x = _ndtri0(p)
    q = p
    if p > 0.5:
        q = 1.0 - p  # exact
    if q > 0.25 or q < TWOM1022:
        return x  # cephes' central part, within 1 ulp
        # (subnormal p: cephes alone, a few ulp)
    # Newton step on ndtr(-|x|) = q; the residual in double-double where
    # erfc's argument t = |x|/sqrt(2) is below 1.25
    ax = abs(x)
    th = ax * SQRT1_2
    xh, xl = _split(ax)
    ch, cl = _split(SQRT1_2)
    tl = (((xh * ch - th) + xh * cl) + xl * ch) + xl * cl + ax * SQRT1_2_LO
    if th < 1.25:
        h, l = _erfc_dd(th, tl)
        r = (0.5 * h - q) + 0.5 * l
    else:
        r = 0.5 * _erfc2(th, tl) - q
    if p > 0.5:
        r = -r  # ndtr(x) - p = q - ndtr(-x)
    d = INV_S2PI * exp(-0.5 * x * x)
    return x - r / d


MATH = "portable"
"""Which functions these names hold: ``"portable"``.  Part of every generated
module's cache key, so that a process that put other functions under these
names (``benchmarks/libm_math.py`` puts libm's, for side-by-side benchmarks)
compiles modules of its own."""
