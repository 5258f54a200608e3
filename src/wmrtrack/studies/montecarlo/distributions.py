"""Distributions of the varied keys, drawn by the inverse distribution function.

The normal CDF and its inverse are the portable math's
(:func:`wmrtrack.compile.pmath.ndtr`, :func:`~wmrtrack.compile.pmath.ndtri`), so
a seed draws the same values on every CPU.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from pydantic import Field, model_serializer, model_validator

from wmrtrack.compile import pmath
from wmrtrack.jit import njit
from wmrtrack.model.config import Config

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

_TINY = 2.0**-54  # half the spacing of numpy's uniform doubles: u + _TINY is in (0, 1)


@njit(cache=True, error_model="numpy")
def _ndtri_all(p, out):
    """out[k] = ndtri(p[k]) (1-D arrays)."""
    for k in range(p.shape[0]):
        out[k] = pmath.ndtri(p[k])


def _ndtri(p: np.ndarray) -> np.ndarray:
    flat = np.ascontiguousarray(p, dtype=np.float64).ravel()
    out = np.empty_like(flat)
    _ndtri_all(flat, out)
    return out.reshape(np.shape(p))


class Distribution(Config):
    """One distribution: exactly one of ``uniform``, ``normal`` (optionally
    ``truncate``d) or ``choice``; drawn by the inverse distribution function."""

    uniform: tuple[float, float] | None = Field(
        default=None, description="[lo, hi]: uniform on lo <= value < hi [key's unit]"
    )
    normal: tuple[float, float] | None = Field(
        default=None, description="[mean, std]: Gaussian, std >= 0 [key's unit]"
    )
    truncate: tuple[float, float] | None = Field(
        default=None,
        description="[lo, hi]: keep the normal inside lo <= value <= hi (inverse "
        "CDF on the interval, not rejection) [key's unit]",
    )
    choice: list[float] | None = Field(
        default=None, min_length=1, description="values, each drawn with equal probability [key's unit]"
    )

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("uniform", "normal", "choice") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                "give exactly one of uniform = [lo, hi], normal = [mean, std] "
                "or choice = [...]" + (f" (got {' and '.join(given)})" if given else "")
            )
        if self.uniform is not None and not self.uniform[0] <= self.uniform[1]:
            raise ValueError(f"uniform = [{self.uniform[0]:g}, {self.uniform[1]:g}]: needs lo <= hi")
        if self.truncate is not None and self.normal is None:
            raise ValueError("truncate applies to normal only")
        if self.normal is not None:
            mean, std = self.normal
            if not std >= 0:
                raise ValueError(f"normal = [{mean:g}, {std:g}]: needs std >= 0")
            if self.truncate is not None:
                lo, hi = self.truncate
                if not lo <= hi:
                    raise ValueError(f"truncate = [{lo:g}, {hi:g}]: needs lo <= hi")
                if std == 0 and not lo <= mean <= hi:
                    raise ValueError(
                        f"truncate = [{lo:g}, {hi:g}] does not hold the mean {mean:g} "
                        "of a normal with std = 0"
                    )
                if std > 0 and self._mass() <= 0:
                    raise ValueError(
                        f"truncate = [{lo:g}, {hi:g}] holds no probability of normal = [{mean:g}, {std:g}]"
                    )
        return self

    @model_serializer(mode="wrap")
    def _given_only(self, handler):
        """Dump only the keys given (TOML has no null)."""
        return {k: v for k, v in handler(self).items() if v is not None}

    def _bounds(self):
        """Standardised truncation bounds, reflected so that a < b <= 0 is never
        needed: returns (a, b, flip) with the interval in the lower tail if flip."""
        assert self.normal is not None and self.truncate is not None
        mean, std = self.normal
        a, b = (self.truncate[0] - mean) / std, (self.truncate[1] - mean) / std
        if a > 0:  # upper tail: reflect, where ndtr is accurate
            return -b, -a, True
        return a, b, False

    def _mass(self) -> float:
        a, b, _ = self._bounds()
        return float(pmath.ndtr(b) - pmath.ndtr(a))

    def support(self) -> tuple[float, float]:
        """(lo, hi) of the values drawn (infinite for an untruncated normal)."""
        if self.uniform is not None:
            return self.uniform
        if self.choice is not None:
            return min(self.choice), max(self.choice)
        assert self.normal is not None  # exactly one of the three is given (_one)
        mean, std = self.normal
        if self.truncate is not None:
            return self.truncate
        return (mean, mean) if std == 0 else (-math.inf, math.inf)

    def center(self) -> float:
        """A typical value: the middle of the support, or the mean."""
        if self.choice is not None:
            return self.choice[0]
        if self.normal is not None and self.truncate is None:
            return self.normal[0]
        lo, hi = self.support()
        if self.normal is not None:
            return min(max(self.normal[0], lo), hi)
        return 0.5 * (lo + hi)

    def ppf(self, u: ArrayLike) -> np.ndarray:
        """Values at uniform numbers ``u`` in [0, 1) (numpy's doubles, multiples of 2^-53)."""
        u = np.asarray(u, dtype=np.float64)
        if self.uniform is not None:
            lo, hi = self.uniform
            return lo + (hi - lo) * u
        if self.choice is not None:
            values = np.asarray(self.choice, dtype=np.float64)
            k = np.minimum((u * len(values)).astype(np.int64), len(values) - 1)
            return values[k]
        assert self.normal is not None  # exactly one of the three is given (_one)
        mean, std = self.normal
        p = u + _TINY  # in (0, 1)
        if std == 0:
            return np.full_like(u, mean)
        if self.truncate is None:
            return mean + std * _ndtri(p)
        a, b, flip = self._bounds()
        fa, fb = pmath.ndtr(a), pmath.ndtr(b)
        z = _ndtri(fa + p * (fb - fa))
        z = -z if flip else z
        return np.clip(mean + std * z, *self.truncate)

    def text(self) -> str:
        """The distribution as written in TOML."""
        if self.uniform is not None:
            return f"uniform = [{self.uniform[0]:g}, {self.uniform[1]:g}]"
        if self.choice is not None:
            return "choice = [" + ", ".join(f"{c:g}" for c in self.choice) + "]"
        assert self.normal is not None  # exactly one of the three is given (_one)
        out = f"normal = [{self.normal[0]:g}, {self.normal[1]:g}]"
        if self.truncate is not None:
            out += f", truncate = [{self.truncate[0]:g}, {self.truncate[1]:g}]"
        return out
