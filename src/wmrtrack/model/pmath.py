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

Accuracy (max error in ulps against mpmath, measured, see
``benchmarks/bench_pmath.py``) is stated in each docstring.
Conventions follow C99 Annex F: NaN in gives NaN out, signed zeros kept
(``sin(-0.0) == -0.0``), infinities as libm returns them.
"""

from __future__ import annotations

import math

from wmrtrack.jit import njit

__all__ = [
    "sin", "cos", "sincos", "tan", "atan", "atan2", "asin", "acos",
    "exp", "expm1", "log", "log1p", "pow", "sinh", "cosh", "tanh", "hypot",
    "erf", "erfc", "ndtr", "ndtri",
]

INF = float.fromhex("inf")
NAN = float.fromhex("nan")

TOINT = float.fromhex("0x1.8p52")        # 1.5 * 2**52: (x + TOINT) - TOINT rounds x, |x| < 2**51
TWO52 = float.fromhex("0x1p52")
SPLIT = float.fromhex("0x1.0000002p27")  # 2**27 + 1, Veltkamp split
TWOM15 = float.fromhex("0x1p-15")
TWOM16 = float.fromhex("0x1p-16")
TWOM26 = float.fromhex("0x1p-26")
TWOM27 = float.fromhex("0x1p-27")
TWOM28 = float.fromhex("0x1p-28")
TWOM49 = float.fromhex("0x1p-49")
TWOM55 = float.fromhex("0x1p-55")
TWO64 = float.fromhex("0x1p64")
TWO66 = float.fromhex("0x1p66")

# ---------------------------------------------------------------- helpers


@njit(cache=True, error_model="numpy")
def _rint(x):
    """x rounded to the nearest integer, ties to even, as a float (exact, any x)."""
    if abs(x) < TWO52:
        if x >= 0.0:
            return (x + TWO52) - TWO52
        return (x - TWO52) + TWO52
    return x


@njit(cache=True, error_model="numpy")
def _signbit(x):
    """Whether the sign bit of x is set (-0.0 included, NaN never)."""
    if x < 0.0:
        return True
    if x == 0.0:
        return 1.0 / x < 0.0
    return False


@njit(cache=True, error_model="numpy")
def _split(x):
    """Veltkamp split: (hi, lo), hi with 26 significant bits, hi + lo == x exactly
    (|x| < 2**995)."""
    c = SPLIT * x
    hi = c - (c - x)
    return hi, x - hi


# ------------------------------------------------------ sin, cos, tan

PIO4_BOUND = float.fromhex("0x1.921fcp-1")   # fdlibm's |x| ~<= pi/4 (high word 0x3fe921fb)
MEDIUM = float.fromhex("0x1.921fbp+20")     # 2**20 * pi/2 (high word 0x413921fb)
INVPIO2 = float.fromhex("0x1.45f306dc9c883p-1")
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


@njit(cache=True, error_model="numpy")
def _rem_pio2(x):
    """x - n*pi/2 = y0 + y1, |y0 + y1| <~ pi/4; returns (n mod 4, y0, y1).

    Cody-Waite reduction with pi/2 in three 33-bit parts (fdlibm's medium
    case): exact to about 2**-100 relative for |x| < 2**20 * pi/2.  Beyond,
    n*PIO2_1 is no longer exact and the remainder loses accuracy (still the
    same bits everywhere).  x finite."""
    ax = abs(x)
    if ax < MEDIUM:
        fn = (x * INVPIO2 + TOINT) - TOINT
    else:
        fn = _rint(x * INVPIO2)
    r = x - fn * PIO2_1
    w = fn * PIO2_1T                       # first round, good to 85 bits
    y0 = r - w
    if abs(y0) < ax * TWOM16:              # cancellation: second round, 118 bits
        t = r
        w = fn * PIO2_2
        r = t - w
        w = fn * PIO2_2T - ((t - r) - w)
        y0 = r - w
        if abs(y0) < ax * TWOM49:          # third round, 151 bits
            t = r
            w = fn * PIO2_3
            r = t - w
            w = fn * PIO2_3T - ((t - r) - w)
            y0 = r - w
    y1 = (r - y0) - w
    q = fn - 4.0 * _rint(fn * 0.25)         # n mod 4 in [-2, 2]
    if q < 0.0:
        q = q + 4.0
    return int(q), y0, y1


@njit(cache=True, error_model="numpy")
def _ksin(x, y, iy):
    """sin(x + y) on [-pi/4, pi/4]; y the tail of x, used when iy != 0 (fdlibm k_sin)."""
    z = x * x
    w = z * z
    r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6)
    v = z * x
    if iy == 0:
        return x + v * (S1 + z * r)
    return x - ((z * (0.5 * y - v * r) - y) - v * S1)


@njit(cache=True, error_model="numpy")
def _kcos(x, y):
    """cos(x + y) on [-pi/4, pi/4], y the tail of x (fdlibm k_cos)."""
    z = x * x
    w = z * z
    r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


@njit(cache=True, error_model="numpy")
def sin(x):
    """sin(x).  Max error 0.9 ulp for |x| <= 2**20 (measured, see module doc).

    Beyond 2**20 the Cody-Waite reduction loses accuracy gradually: the
    result stays deterministic but is not within 1 ulp.  sin(+-inf) and
    sin(NaN) are NaN, sin(-0.0) is -0.0."""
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


@njit(cache=True, error_model="numpy")
def cos(x):
    """cos(x).  Max error 0.9 ulp for |x| <= 2**20 (measured, see module doc).

    Beyond 2**20 the reduction loses accuracy gradually (deterministic).
    cos(+-inf) and cos(NaN) are NaN."""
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


@njit(cache=True, error_model="numpy")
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
PIO4 = float.fromhex("0x1.921fb54442d18p-1")
PIO4LO = float.fromhex("0x1.1a62633145c07p-55")
TAN_BIG = float.fromhex("0x1.59428p-1")    # 0.6744 (high word 0x3FE59428)


@njit(cache=True, error_model="numpy")
def _ktan(x, y, odd):
    """tan(x + y) if odd == 0 else -1/tan(x + y), on [-pi/4, pi/4] (fdlibm k_tan)."""
    big = abs(x) >= TAN_BIG
    neg = False
    if big:
        if x < 0.0:
            neg = True
            x = -x
            y = -y
        x = (PIO4 - x) + (PIO4LO - y)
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
    w0, wl = _split(w)
    v = r - (w0 - x)                       # w0 + v = r + x
    a = -1.0 / w
    a0, al = _split(a)
    return a0 + a * (1.0 + a0 * w0 + a0 * v)


@njit(cache=True, error_model="numpy")
def tan(x):
    """tan(x).  Max error 0.9 ulp for |x| <= 2**20 (measured, see module doc).

    Beyond 2**20 the reduction loses accuracy gradually (deterministic).
    tan(+-inf) and tan(NaN) are NaN, tan(-0.0) is -0.0."""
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

ATANHI0 = float.fromhex("0x1.dac670561bb4fp-2")     # atan(0.5)
ATANHI1 = float.fromhex("0x1.921fb54442d18p-1")     # atan(1.0)
ATANHI2 = float.fromhex("0x1.f730bd281f69bp-1")     # atan(1.5)
ATANHI3 = float.fromhex("0x1.921fb54442d18p+0")     # atan(inf)
ATANLO0 = float.fromhex("0x1.a2b7f222f65e2p-56")
ATANLO1 = float.fromhex("0x1.1a62633145c07p-55")
ATANLO2 = float.fromhex("0x1.007887af0cbbdp-56")
ATANLO3 = float.fromhex("0x1.1a62633145c07p-54")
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
PI = float.fromhex("0x1.921fb54442d18p+1")
PI_LO = float.fromhex("0x1.1a62633145c07p-53")
PIO2 = float.fromhex("0x1.921fb54442d18p+0")
PI3O4 = float.fromhex("0x1.2d97c7f3321d2p+1")      # 3*pi/4 rounded


@njit(cache=True, error_model="numpy")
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
        if x < 0.6875:                      # 7/16 <= x < 11/16
            hi = ATANHI0
            lo = ATANLO0
            t = (2.0 * x - 1.0) / (2.0 + x)
        else:                               # 11/16 <= x < 19/16
            hi = ATANHI1
            lo = ATANLO1
            t = (x - 1.0) / (x + 1.0)
    else:
        if x < 2.4375:                      # 19/16 <= x < 39/16
            hi = ATANHI2
            lo = ATANLO2
            t = (x - 1.5) / (1.0 + 1.5 * x)
        else:                               # 39/16 <= x < 2**66
            hi = ATANHI3
            lo = ATANLO3
            t = -1.0 / x
    z = t * t
    w = z * z
    s1 = z * (AT0 + w * (AT2 + w * (AT4 + w * (AT6 + w * (AT8 + w * AT10)))))
    s2 = w * (AT1 + w * (AT3 + w * (AT5 + w * (AT7 + w * AT9))))
    return hi, -(((t * (s1 + s2) - lo) - t) - c)


@njit(cache=True, error_model="numpy")
def atan(x):
    """atan(x), whole line.  Max error 0.6 ulp (measured).  atan(+-inf) = +-pi/2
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


@njit(cache=True, error_model="numpy")
def atan2(y, x):
    """atan2(y, x) in [-pi, pi], C99 Annex F special cases (signed zeros give
    the quadrant: atan2(+-0, -0) = +-pi, atan2(+-0, +0) = +-0, infinities).
    Max error 0.9 ulp over the whole plane (measured): the quotient y/x
    is corrected by its exact remainder before the last rounding."""
    if x != x or y != y:
        return x + y
    ny = _signbit(y)
    nx = _signbit(x)
    ax = abs(x)
    ay = abs(y)
    if ay == 0.0:
        if not nx:
            return y                        # atan2(+-0, +anything) = +-0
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
        if q < TWO66 and ax > TWOM500 and ax < TWO500 and ay > TWOM500 and ay < TWO500:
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

O_THRESHOLD = float.fromhex("0x1.62e42fefa39efp+9")    # 709.78...
U_THRESHOLD = float.fromhex("-0x1.74910d52d3051p+9")   # -745.13...
HALF_LN2 = float.fromhex("0x1.62e42p-2")               # fdlibm's 0.5 ln2 bound (0x3fd62e42)
THREEHALF_LN2 = float.fromhex("0x1.0a2b2p+0")          # fdlibm's 1.5 ln2 bound (0x3FF0A2B2)
LN2_HI = float.fromhex("0x1.62e42fee00000p-1")
LN2_LO = float.fromhex("0x1.a39ef35793c76p-33")
INVLN2 = float.fromhex("0x1.71547652b82fep+0")
P1 = float.fromhex("0x1.555555555553ep-3")
P2 = float.fromhex("-0x1.6c16c16bebd93p-9")
P3 = float.fromhex("0x1.1566aaf25de2cp-14")
P4 = float.fromhex("-0x1.bbd41c5d26bf1p-20")
P5 = float.fromhex("0x1.6376972bea4d0p-25")
TWOM500 = float.fromhex("0x1p-500")
TWO500 = float.fromhex("0x1p500")
TWO1023 = float.fromhex("0x1p1023")


@njit(cache=True, error_model="numpy")
def exp(x):
    """exp(x), whole line.  Max error 0.8 ulp (measured; results in the
    subnormal range are rounded once more).  exp(x) = inf for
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
            hi = x - t * LN2_HI              # exact: LN2_HI has 32 bits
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
EXPM1_BIG = float.fromhex("0x1.3687ap+5")             # 56 ln2 (0x4043687A)


@njit(cache=True, error_model="numpy")
def expm1(x):
    """exp(x) - 1, accurate near 0.  Max error 0.9 ulp (measured), whole line.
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


@njit(cache=True, error_model="numpy")
def log(x):
    """Natural logarithm.  Max error 0.9 ulp (measured), whole line (subnormals
    included).  log(+-0) = -inf, log(x < 0) = NaN, log(inf) = inf."""
    if x != x:
        return x + x
    if x <= 0.0:
        if x == 0.0:
            return -INF
        return NAN
    if x == INF:
        return x
    m, e = math.frexp(x)                    # x = m * 2**e, 0.5 <= m < 1
    if m < SQRT1_2:
        m = m + m
        e = e - 1
    f = m - 1.0                             # exact, -0.293 <= f < 0.415
    dk = float(e)
    if abs(f) < TWOM20:
        if f == 0.0:
            if e == 0:
                return 0.0
            return dk * LN2_HI + dk * LN2_LO
        r = f * f * (0.5 - 0.33333333333333333 * f)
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


@njit(cache=True, error_model="numpy")
def tanh(x):
    """tanh(x), whole line.  Max error 0.7 ulp (measured).  tanh(+-inf) = +-1,
    exactly +-1 for |x| >= 22, tanh(-0.0) = -0.0.

    |x| < 0.55: odd polynomial; above: t/(t + 2), t = expm1(2|x|), the
    division carried out with its remainder so that only expm1's error
    (damped by 2/(t + 2)) and one rounding remain."""
    if x != x:
        return x + x
    ax = abs(x)
    if ax >= 22.0:
        z = 1.0
    elif ax < 0.55:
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
        dl = 2.0 - (dh - t)                 # exact (Fast2Sum), t >= 2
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
