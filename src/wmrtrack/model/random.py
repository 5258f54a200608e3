"""Counter-based random numbers: a draw is a hash of (seed, stream, sample, channel)."""

import math

import numpy as np

from wmrtrack.compile import pmath
from wmrtrack.jit import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2^-53

_SAMPLE_EPS = 1e-9
"""Slack in the sample index, so that t = k * period lands in sample k despite rounding."""


@njit(cache=True)
def splitmix64(z):
    """The splitmix64 finaliser of a uint64 (Steele, Lea and Flood 2014)."""
    z = z + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def hash64(seed, stream, n, channel):
    """The 64-bit word of (seed, stream, sample n, channel): splitmix64 chained
    over the four (every counter-based draw of the package starts here)."""
    z = splitmix64(np.uint64(seed))
    z = splitmix64(z ^ np.uint64(stream))
    z = splitmix64(z ^ np.uint64(n))
    return splitmix64(z ^ np.uint64(channel))


@njit(cache=True)
def uniform(seed, stream, n, channel):
    """A uniform draw in (0, 1] from (seed, stream, sample n >= 0, channel)."""
    return ((hash64(seed, stream, n, channel) >> np.uint64(11)) + np.uint64(1)) * _TO_UNIT


@njit(cache=True)
def gauss(seed, stream, n, channel):
    """A standard normal draw (Box-Muller on the uniforms of channels 2c, 2c+1)."""
    u1 = uniform(seed, stream, n, 2 * channel)
    u2 = uniform(seed, stream, n, 2 * channel + 1)
    return math.sqrt(-2.0 * pmath.log(u1)) * pmath.cos(2.0 * math.pi * u2)


@njit(cache=True)
def sample_index(t, period):
    """floor(t / period), the sample that time t [s] falls in (t >= 0)."""
    return np.int64(math.floor(t / period + _SAMPLE_EPS))
