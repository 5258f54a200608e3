"""sweep.png: the chosen metric over the swept keys.

One key: the statistic against the key (with the p5-p95 band when points
have Monte Carlo samples).  Two keys of a grid: a heat map, cells with
failed samples marked with their count.  Three or more grid keys: one heat
map of the first two per value of the third (the median over further keys).
Random and Latin-hypercube designs: one scatter panel per key, coloured by
the metric when there are two keys or more.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np

# wmrtrack.studies.sweep.run.SweepResult: that module imports this one
SweepResult: TypeAlias = Any


MAX_PANELS = 12


def _values(result: SweepResult, column: str) -> np.ndarray:
    return np.array([np.nan if r[column] is None else r[column] for r in result.points], dtype=float)


def _log(x) -> bool:
    x = x[np.isfinite(x)]
    return x.size > 1 and x.min() > 0 and x.max() / x.min() > 8


def sweep_figure(result: SweepResult, path: str | Path) -> Path:
    """Draw sweep.png into ``path`` (written whole), with the versions in its metadata."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, Normalize

    from wmrtrack.provenance import one_line
    from wmrtrack.studies.sweep.store import write_atomic

    pl = result.plan
    keys, X = pl.keys, pl.values
    spec = pl.spec
    column = result.metric_column
    y = _values(result, column)
    failed = np.array([r["failed"] for r in result.points])
    label = f"{spec.metric} ({spec.statistic})" if max(pl.samples) > 1 else spec.metric
    grid = spec.design == "grid"
    if len(keys) == 1:
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        order = np.argsort(X[:, 0])
        ax.plot(X[order, 0], y[order], "o-" if grid else "o", color="C0", label=label)
        if max(pl.samples) > 1:
            lo, hi = _values(result, f"{spec.metric}_p5"), _values(result, f"{spec.metric}_p95")
            ax.fill_between(X[order, 0], lo[order], hi[order], color="C0", alpha=0.2, label="p5-p95")
        bad = failed > 0
        if bad.any():
            ax.plot(X[bad, 0], y[bad], "x", color="C3", label="points with failed samples")
        ax.set_xlabel(keys[0])
        ax.set_ylabel(label)
        if _log(X[:, 0]):
            ax.set_xscale("log")
        if _log(y):
            ax.set_yscale("log")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    elif grid:
        levels = [list(dict.fromkeys(spec.grid[k])) for k in keys]
        shape = tuple(len(v) for v in levels)
        Y = y.reshape(shape)
        F = failed.reshape(shape)
        if len(keys) > 3:  # the median over the keys beyond the third
            Y = np.nanmedian(Y.reshape((*shape[:3], -1)), axis=3)
            F = F.reshape((*shape[:3], -1)).sum(axis=3)
        if len(keys) == 2:
            Y, F = Y[:, :, None], F[:, :, None]
        panels = min(Y.shape[2], MAX_PANELS)
        cols = min(panels, 4)
        rows = math.ceil(panels / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols + 1.2, 3.6 * rows), squeeze=False)
        finite = Y[np.isfinite(Y)]
        norm = (
            LogNorm(finite.min(), finite.max())
            if _log(finite)
            else Normalize(finite.min(), finite.max())
            if finite.size
            else None
        )
        im = None
        for j in range(rows * cols):
            ax = axes.flat[j]
            if j >= panels:
                ax.axis("off")
                continue
            im = ax.imshow(Y[:, :, j].T, origin="lower", aspect="auto", cmap="viridis", norm=norm)
            ax.set_xticks(range(shape[0]), [f"{v:.3g}" for v in levels[0]], rotation=45, fontsize=7)
            ax.set_yticks(range(shape[1]), [f"{v:.3g}" for v in levels[1]], fontsize=7)
            ax.set_xlabel(keys[0])  # pyright: ignore[reportGeneralTypeIssues]  (a grid of 2 keys or more here)
            ax.set_ylabel(keys[1])  # pyright: ignore[reportGeneralTypeIssues]
            small = shape[0] * shape[1] <= 64  # room to print each cell's value
            for a in range(shape[0]):
                for b in range(shape[1]):
                    v, f = Y[a, b, j], F[a, b, j]
                    text = ("n/a" if not np.isfinite(v) else f"{v:.2g}" if small else "") + (
                        f"\n{f} failed" if f else ""
                    )
                    if text:
                        ax.text(
                            a,
                            b,
                            text,
                            ha="center",
                            va="center",
                            fontsize=7,
                            color="w" if f or not np.isfinite(v) or norm is None or norm(v) < 0.6 else "k",
                        )
            if len(keys) > 2:
                more = " (median over the others)" if len(keys) > 3 else ""
                ax.set_title(f"{keys[2]} = {levels[2][j]:.3g}{more}", fontsize=9)
        assert im is not None  # at least one panel
        fig.colorbar(im, ax=axes, label=label, shrink=0.9)
    else:
        panels = min(len(keys), MAX_PANELS)
        fig, axes = plt.subplots(1, panels, figsize=(4.0 * panels + 1.2, 3.8), squeeze=False)
        for q in range(panels):
            ax = axes.flat[q]
            other = X[:, 1 if q == 0 else 0]
            sc = ax.scatter(X[:, q], y, c=other, cmap="viridis", s=14)
            if (failed > 0).any():
                ax.scatter(X[failed > 0, q], y[failed > 0], marker="x", color="C3", s=20)
            ax.set_xlabel(keys[q])
            ax.set_ylabel(label)
            if _log(y):
                ax.set_yscale("log")
            fig.colorbar(sc, ax=ax, label=keys[1 if q == 0 else 0])
            ax.grid(alpha=0.3)
    n = len(result.points)
    fig.suptitle(f"sweep: {n} points, {spec.design}; {label}", fontsize=10)
    buf = io.BytesIO()
    fig.savefig(buf, dpi=110, bbox_inches="tight", metadata={"Software": None, "Description": one_line()})
    plt.close(fig)
    return write_atomic(Path(path), buf.getvalue())
