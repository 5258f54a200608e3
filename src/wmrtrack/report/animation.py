"""animation.gif of one run: the robot (body, wheels, heading) driving its
path, its trail, and the reference pose as a ghost.

Drawn with matplotlib (the static parts once, the moving parts blitted on
top per frame) and written by Pillow, so no ffmpeg is needed.  The frame
rate is fixed and the simulated time per frame chosen so that the GIF has at
most ``max_frames`` frames: real time when the run is short enough,
otherwise a stated speed-up ("4x real time").
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np

if TYPE_CHECKING:
    from PIL.Image import Image as PILImage


# wmrtrack.report.result.Result: that module imports this one
Result: TypeAlias = Any


NICE_SPEEDUPS = (1, 2, 2.5, 4, 5, 8, 10)
"""Speed-ups offered, times powers of ten."""

END_HOLD_MS = 1500
"""How long the last frame stays up before the GIF loops [ms]."""


def frame_plan(t_final: float, fps: float = 20.0, max_frames: int = 150) -> tuple[np.ndarray, float]:
    """(frame times [s], speed-up): frames every speed-up/fps seconds of
    simulated time, the last at t_final, at most ``max_frames`` of them."""
    if max_frames < 2:
        raise ValueError("max_frames must be at least 2")
    need = t_final * fps / (max_frames - 2)
    speedup = 1.0
    if need > 1:
        decade = 10.0 ** math.floor(math.log10(need))
        speedup = next((k * decade for k in NICE_SPEEDUPS if k * decade >= need * (1 - 1e-12)), 10 * decade)
    step = speedup / fps
    times = np.arange(math.floor(t_final / step + 1e-9) + 1) * step
    if t_final - times[-1] > 1e-9 * max(1.0, t_final):
        times = np.append(times, t_final)
    return times, speedup


def _ghost_style() -> dict[str, dict[str, Any]]:
    from wmrtrack.report.plots import ROBOT_STYLE

    grey: dict[str, Any] = {"fc": "0.75", "ec": "0.45", "lw": 0.8}
    return {
        name: ({**grey, "fc": "0.5", "ec": "none"} if name == "heading" else grey) for name in ROBOT_STYLE
    }


def animate(
    result: Result,
    path: str | PathLike[str],
    fps: float = 20.0,
    max_frames: int = 150,
    dpi: int = 80,
    size: tuple[float, float] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write ``result`` as an animated GIF at ``path``; returns the path.

    ``fps`` frames per second of the GIF, at most ``max_frames`` frames,
    ``dpi`` x ``size`` [inch] pixels (``size`` defaults to 6.4 inch wide, as
    high as the path's shape needs); ``progress(done, total)`` is called
    after each frame.
    """
    from PIL import Image

    from wmrtrack.report import plots

    plt = plots.plt

    path = Path(path)
    r = result
    t = np.asarray(r.t)
    times, speedup = frame_plan(float(t[-1]), fps, max_frames)
    idx = np.clip(np.searchsorted(t, times - 1e-12), 0, len(t) - 1)

    env = plots.Envelopes(r.data)  # the trail and the reference path: their envelopes
    lo, hi = env.lo, env.hi
    xs = np.array([min(lo["x"], lo["x_d"]), max(hi["x"], hi["x_d"])])
    ys = np.array([min(lo["y"], lo["y_d"]), max(hi["y"], hi["y_d"])])
    extent = float(max(np.ptp(xs), np.ptp(ys), 1e-9))
    body, zoom = plots.drawn_size(r, extent, min_fraction=0.025, max_fraction=0.06)
    pad = 0.05 * extent + 1.2 * body
    if size is None:
        shape = (np.ptp(ys) + 2 * pad) / (np.ptp(xs) + 2 * pad)
        size = (6.4, float(np.clip(5.6 * shape + 1.0, 3.2, 6.4)))
    fig, ax = plt.subplots(figsize=size, dpi=dpi, layout="constrained")
    ax.set_xlim(xs.min() - pad, xs.max() + pad)
    ax.set_ylim(ys.min() - pad, ys.max() + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.plot(*env.path("x_d", "y_d"), color="0.55", lw=1.0, ls="--", label="reference path")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    sc = r.scenario
    laws = f"{getattr(sc.steering, 'type', '?')} + {getattr(sc.velocity, 'type', '?')}"
    pace = "real time" if speedup == 1 else f"{speedup:g}x real time"
    drawn = "" if zoom == 1 else f", robot drawn at {zoom:.2g}x"
    ax.set_title(f"{laws} on {getattr(sc.reference, 'type', 'reference')} ({pace}{drawn})", fontsize=10)

    (trail,) = ax.plot([], [], color="tab:blue", lw=1.6, label="robot trail")
    (link,) = ax.plot([], [], color="0.35", lw=0.8, ls=":")
    ghost = plots.draw_robot(
        ax, r["x_d"][0], r["y_d"][0], r["theta_d"][0], body, alpha=0.45, style=_ghost_style(), zorder=3
    )
    (point,) = ax.plot([], [], "o", ms=5, mfc="white", mec="0.2", zorder=3.5, label="reference point (ghost)")
    robot = plots.draw_robot(ax, r["x"][0], r["y"][0], r["theta"][0], body, zorder=4)
    clock = ax.text(
        0.02,
        0.97,
        "",
        transform=ax.transAxes,
        va="top",
        fontsize=9,
        family="monospace",
        bbox={"fc": "white", "ec": "0.7", "alpha": 0.85},
    )
    ax.legend(loc="lower right", fontsize=7, framealpha=0.85)
    moving = [trail, link, *ghost, point, *robot, clock]
    for a in moving:
        a.set_animated(True)

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas
    assert isinstance(canvas, FigureCanvasAgg)  # report.plots draws with Agg: it blits and gives RGBA
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    frames: list[PILImage] = []
    palette: PILImage | None = None
    if env.short:
        kept = np.arange(len(t))
    else:
        ix, iy = env.index("x"), env.index("y")
        assert ix is not None and iy is not None  # None only when short
        kept = np.union1d(ix, iy)
    for n, j in enumerate(idx):
        upto = np.append(kept[: np.searchsorted(kept, j, side="right")], j)
        trail.set_data(r["x"][upto], r["y"][upto])
        link.set_data([r["x"][j], r["x_d"][j]], [r["y"][j], r["y_d"][j]])
        point.set_data([r["x_d"][j]], [r["y_d"][j]])
        plots.place_robot(ax, ghost, float(r["x_d"][j]), float(r["y_d"][j]), float(r["theta_d"][j]))
        plots.place_robot(ax, robot, float(r["x"][j]), float(r["y"][j]), float(r["theta"][j]))
        err = math.hypot(r["e1"][j], r["e2"][j])
        clock.set_text(f"t = {t[j]:6.2f} s   |e| = {err:.2g} m")
        canvas.restore_region(background)
        for a in moving:
            ax.draw_artist(a)
        w, h = canvas.get_width_height()
        img = Image.frombuffer("RGBA", (w, h), bytes(canvas.buffer_rgba()), "raw", "RGBA", 0, 1)
        img = img.convert("RGB")
        if palette is None:
            palette = img.quantize(colors=128)
            frames.append(palette)
        else:
            frames.append(img.quantize(palette=palette))
        if progress is not None:
            progress(n + 1, len(idx))
    plt.close(fig)
    durations = [round(1000 / fps)] * len(frames)
    durations[-1] = END_HOLD_MS
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    try:  # an earlier file is replaced whole
        frames[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=frames[1:],
            duration=durations,
            loop=0,
            comment=f"wmrtrack: {pace}, {len(frames)} frames at {fps:g} fps".encode(),
        )
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
