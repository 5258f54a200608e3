"""compare.png: a heat map per key metric."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from wmrtrack.studies.compare.run import CompareResult

FIGURE_METRICS = {
    "rms_pos_after": "RMS position error after t_settle [m]",
    "rms_torque": "RMS wheel torque [N m]",
    "chattering": "chattering index: total variation of τ_L, τ_R per second [N m/s]",
}


def figure(result: CompareResult, path: str | Path) -> Path:
    """compare.png: a heat map per key metric (rows: steering/velocity pairs;
    columns: reference x condition; log colour scale; failed runs hatched)."""
    import matplotlib.patches
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    spec, rows = result.spec, result.rows
    velocities = list(dict.fromkeys(v for c in spec.condition for v in spec.velocities(c)))
    pairs = [(s, v) for s in spec.steering for v in velocities]
    cols = [(r, c) for r in spec.reference for c in spec.condition]
    at = {(r["steering"], r["velocity"], r["reference"], r["condition"]): r for r in rows}
    n_m = len(FIGURE_METRICS)
    # fixed margins [inch] (one draw, no tight_layout): labels left, titles and ticks between
    cell_h, gap, top, bottom, left = 0.42, 1.3, 0.95, 0.75, 2.0
    width = max(7.0, 0.95 * len(cols) + 3.0)
    height = top + bottom + n_m * cell_h * len(pairs) + (n_m - 1) * gap
    fig, axes = plt.subplots(
        n_m,
        1,
        figsize=(width, height),
        squeeze=False,
        gridspec_kw={
            "left": left / width,
            "right": 1 - 0.75 / width,
            "top": 1 - top / height,
            "bottom": bottom / height,
            "hspace": gap / (cell_h * len(pairs)),
        },
    )
    for ax, (metric, title) in zip(axes[:, 0], FIGURE_METRICS.items()):
        M = np.full((len(pairs), len(cols)), np.nan)
        for i, (s, v) in enumerate(pairs):
            for j, (r, c) in enumerate(cols):
                row = at.get((s, v, r, c))
                if row is not None and row["status"] == "ok":
                    M[i, j] = row[metric]
        good = M[np.isfinite(M) & (M > 0)]
        norm = LogNorm(vmin=good.min(), vmax=max(good.max(), good.min() * 1.01)) if good.size else None
        ax.set_facecolor("0.85")
        im = ax.imshow(
            np.where(M > 0, M, np.nan), aspect="auto", cmap="viridis_r", norm=norm, interpolation="nearest"
        )
        for i in range(len(pairs)):
            for j in range(len(cols)):
                x = M[i, j]
                if np.isfinite(x):
                    light = norm is not None and x > 0 and norm(x) > 0.6
                    ax.text(
                        j,
                        i,
                        f"{x:.2g}",
                        ha="center",
                        va="center",
                        fontsize=7,
                        color="black" if not light else "white",
                    )
                else:
                    ax.add_patch(
                        matplotlib.patches.Rectangle(
                            (j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///", edgecolor="0.6", lw=0
                        )
                    )
                    ax.text(j, i, "fail", ha="center", va="center", fontsize=6, color="0.35")
        ax.set_yticks(range(len(pairs)), [f"{s} / {v}" for s, v in pairs], fontsize=8)
        ax.set_xticks(range(len(cols)), [c for _, c in cols], fontsize=7, rotation=30, ha="right")
        for j in range(len(spec.condition), len(cols), len(spec.condition)):
            ax.axvline(j - 0.5, color="white", lw=3)
        for k, ref in enumerate(spec.reference):
            mid = k * len(spec.condition) + (len(spec.condition) - 1) / 2
            ax.text(mid, -0.6, ref, ha="center", va="bottom", fontsize=9, fontweight="bold")
        ax.set_title(title, fontsize=10, pad=20)
        if norm is not None:
            fig.colorbar(im, ax=ax, fraction=0.03, pad=0.01)
    fig.suptitle(
        "wmrtrack compare: steering / velocity law × reference × condition "
        "(lower is better; hatched = failed run)",
        fontsize=11,
    )
    from wmrtrack.report.plots import save_png

    return save_png(fig, Path(path), dpi=110)  # with the environment as PNG metadata
