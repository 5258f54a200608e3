"""Decimated envelopes: what a figure draws of a long time series.

A series of n samples is cut into bins of ``ceil(n / bins)`` consecutive
samples (the last bin may be shorter); each bin is drawn as its minimum and
its maximum, in the order they occur, so every peak, dip and one-sample
spike stays visible and a line of ``2 bins + 2`` points looks, at
:data:`BINS` bins per axes (more than the axes' pixel columns), like the
whole series.  A series of at most ``2 bins`` samples is drawn exactly.
The points kept are samples of the series (their times and values are the
data's), and the first and last samples are always among them.

:class:`Envelopes` computes the bins of every channel of a run in one pass
over its rows, chunk by chunk (the engine's trace is row-major: a column
read alone would touch every row's memory), with the magnitudes |y| for the
log panels and the floors of the log axes.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np
from numpy.typing import ArrayLike

BINS = 1000
"""Bins per line: more than the pixel columns of any axes of the run figures
(8 inch x 110 dpi = 880 px for the widest)."""

CHUNK_ROWS = 1 << 15
"""Rows of the time series reduced at a time (bounded scratch memory)."""


def _width(n: int, bins: int) -> int:
    return -(-n // bins)  # ceil


def envelope(t: ArrayLike, y: ArrayLike, bins: int = BINS) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) cut to each bin's minimum and maximum, in time order (see the module)."""
    t, y = np.asarray(t), np.asarray(y)
    idx = envelope_index(y, bins)
    return (t, y) if idx is None else (t[idx], y[idx])


def envelope_index(y: ArrayLike, bins: int = BINS) -> np.ndarray | None:
    """Indices of the samples the envelope of ``y`` keeps (sorted), or None
    when ``y`` is short enough to be drawn whole."""
    y = np.asarray(y)
    n = len(y)
    if n <= 2 * bins:
        return None
    w = _width(n, bins)
    m = (n // w) * w
    block = y[:m].reshape(-1, w)
    start = np.arange(0, m, w)
    parts = [start + block.argmin(axis=1), start + block.argmax(axis=1)]
    if m < n:
        tail = y[m:]
        parts += [np.array([m + tail.argmin(), m + tail.argmax()])]
    return np.unique(np.concatenate([[0, n - 1], *parts]))


MAGNITUDES = ("e1", "e2", "e3", "v_e", "omega_e", "s1", "s2")
"""Channels whose magnitude |y| the figures draw on log axes: their
envelopes of |y| (and the log floors) are computed in the same pass."""


class Envelopes:
    """The envelopes of every channel of ``data`` (name -> 1-D array, one
    length), of the magnitudes of ``magnitudes``, and their extremes, from one
    pass over the samples.

    ``env["x"]`` is the (t, x) envelope; ``env.magnitude("e1")`` the
    envelope of |e1|; ``env.path("x", "y")`` the samples that keep the
    extremes of both (a path in the plane); ``env.lo["x"]``,
    ``env.hi["x"]`` the exact minimum and maximum (NaN ignored);
    ``env.late_min_abs[c]`` and ``env.late_min_pos[c]`` the smallest |c| and
    the smallest positive |c| over the second half of the samples (inf if
    none), for ``c`` in ``magnitudes``.
    """

    def __init__(
        self,
        data: Mapping[str, np.ndarray],
        bins: int = BINS,
        magnitudes: Iterable[str] = MAGNITUDES,
        time: str = "t",
    ):
        self.names: list[str] = list(data)
        self.data: Mapping[str, np.ndarray] = data
        self.time: np.ndarray = np.asarray(data[time])
        self.n: int = len(self.time)
        n = self.n
        self.bins: int = bins
        self.short: bool = n <= 2 * bins
        self.mags: list[str] = [c for c in magnitudes if c in data]
        k, km = len(self.names), len(self.mags)
        mq = [self.names.index(c) for c in self.mags]
        w = 1 if self.short else _width(n, bins)
        self.width: int = w
        nb = -(-n // w)
        self._lo = np.empty((k, nb), np.int64)
        self._hi = np.empty((k, nb), np.int64)
        self._alo = np.empty((km, nb), np.int64)
        lo = np.full(k, np.inf)
        hi = np.full(k, -np.inf)
        late_abs = np.full(km, np.inf)
        late_pos = np.full(km, np.inf)
        half = n // 2
        rows = max(w, (CHUNK_ROWS // w) * w)
        base = _block(data)
        for r0 in range(0, n, rows):
            r1 = min(r0 + rows, n)
            if base is not None:  # channels x rows, each channel's samples contiguous
                chunk = np.ascontiguousarray(base[r0:r1].T)
            else:
                chunk = np.stack([np.asarray(data[c][r0:r1], dtype=float) for c in self.names])
            mag = np.abs(chunk[mq])
            b0 = r0 // w
            full = (r1 - r0) // w * w
            first = b0 + full // w
            starts = r0 + np.arange(0, full, w)
            for src, out in ((chunk, (self._lo, self._hi)), (mag, (self._alo,))):
                view = src[:, :full].reshape(len(src), full // w, w)
                rest = src[:, full:]
                for arr, pick in zip(out, ("argmin", "argmax")):
                    if full:
                        arr[:, b0:first] = starts + getattr(view, pick)(axis=2)
                    if rest.shape[1]:  # the last, shorter bin
                        arr[:, first] = r0 + full + getattr(rest, pick)(axis=1)
            first += 1 if full < r1 - r0 else 0
            bins_here = slice(b0, first)
            with np.errstate(invalid="ignore"):
                vlo = _values(chunk, self._lo[:, bins_here] - r0)
                vhi = _values(chunk, self._hi[:, bins_here] - r0)
                if np.isnan(vlo).any() or np.isnan(vhi).any():  # argmin stops at a NaN
                    vlo, vhi = np.nanmin(chunk, axis=1)[:, None], np.nanmax(chunk, axis=1)[:, None]
                lo = np.fmin(lo, vlo.min(axis=1, initial=np.inf))
                hi = np.fmax(hi, vhi.max(axis=1, initial=-np.inf))
                if r1 > half and km:
                    late = mag[:, max(half - r0, 0) :]
                    late_abs = np.fmin(late_abs, np.nanmin(late, axis=1, initial=np.inf))
                    late_pos = np.fmin(
                        late_pos, np.nanmin(np.where(late > 0, late, np.inf), axis=1, initial=np.inf)
                    )
        self.lo: dict[str, float] = dict(zip(self.names, lo.tolist()))
        self.hi: dict[str, float] = dict(zip(self.names, hi.tolist()))
        self.late_min_abs: dict[str, float] = dict(zip(self.mags, late_abs.tolist()))
        self.late_min_pos: dict[str, float] = dict(zip(self.mags, late_pos.tolist()))

    def index(self, name: str, magnitude: bool = False) -> np.ndarray | None:
        """Sorted sample indices kept for ``name`` (or |name|); None when short."""
        if self.short:
            return None
        q = self.names.index(name)
        parts = [self._lo[q], self._hi[q]]
        if magnitude:  # the largest |y| of a bin is its largest or its smallest y
            if name not in self.mags:
                return envelope_index(np.abs(self.data[name]), self.bins)
            parts = [self._alo[self.mags.index(name)], *parts]
        return np.unique(np.concatenate([[0, self.n - 1], *parts]))

    def __getitem__(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        y = np.asarray(self.data[name])
        idx = self.index(name)
        return (self.time, y) if idx is None else (self.time[idx], y[idx])

    def magnitude(self, name: str, floor: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The envelope of max(|name|, floor) (a log axis cannot show 0)."""
        y = np.asarray(self.data[name])
        idx = self.index(name, magnitude=True)
        t, y = (self.time, y) if idx is None else (self.time[idx], y[idx])
        return t, np.maximum(np.abs(y), floor)

    def path(self, xname: str, yname: str) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of the samples kept by the envelopes of both, in time order."""
        x, y = np.asarray(self.data[xname]), np.asarray(self.data[yname])
        if self.short:
            return x, y
        ix, iy = self.index(xname), self.index(yname)
        assert ix is not None and iy is not None  # None only when short
        idx = np.union1d(ix, iy)
        return x[idx], y[idx]

    def nearest(self, times: ArrayLike) -> np.ndarray:
        """Index of the sample nearest to each of ``times`` (t is increasing)."""
        t = self.time
        times = np.asarray(times, dtype=float)
        j = np.clip(np.searchsorted(t, times), 1, max(self.n - 1, 1))
        left = np.abs(times - t[j - 1]) <= np.abs(t[np.minimum(j, self.n - 1)] - times)
        return np.where(left, j - 1, j).clip(0, self.n - 1)


def _values(chunk: np.ndarray, idx: np.ndarray) -> np.ndarray:
    return np.take_along_axis(chunk, idx, axis=1)


def _block(data: Mapping[str, np.ndarray]) -> np.ndarray | None:
    """A 2-D (samples, channels) view of ``data`` when its arrays are the columns
    of one row-major block (a run of the engine), else None."""
    from wmrtrack.report.timeseries import column_block

    return column_block(data)
