"""Figures: a run's own figures and the paper's Figures 5-7.

matplotlib is imported here only, so the core and the CLI start fast.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Mapping
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias, overload

import matplotlib

matplotlib.use("Agg")  # before pyplot: no GUI backend is looked for

import matplotlib.pyplot as plt
import numpy as np

from wmrtrack.report.envelope import Envelopes, envelope  # noqa: F401  (envelope: re-exported)

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch, Polygon


ROBOT: dict[str, Any] = {"color": "tab:blue", "lw": 1.6, "label": "robot"}
REF: dict[str, Any] = {"color": "k", "lw": 1.0, "ls": "--", "label": "reference"}

# wmrtrack.report.result.Result: that module imports this one
Result: TypeAlias = Any


DPI = 110
"""Resolution of the PNG figures [dots per inch]."""


def png_metadata() -> dict[str, str]:
    """PNG text chunks of every figure: the environment that drew it
    (:func:`wmrtrack.provenance.one_line`) as its Description."""
    from wmrtrack.provenance import one_line

    return {"Software": f"wmrtrack (matplotlib {matplotlib.__version__})", "Description": one_line()}


def save_png(fig: Figure, path: str | PathLike[str], dpi: float = DPI, **options: Any) -> Path:
    """Write ``fig`` to ``path`` as PNG with :func:`png_metadata` (written to a
    temporary name and renamed, so an earlier file is replaced whole); closes it."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    try:
        fig.savefig(tmp, dpi=dpi, format="png", metadata=png_metadata(), **options)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
        plt.close(fig)
    return path


def _save(fig: Figure, folder: str | PathLike[str], name: str) -> Path:
    return save_png(fig, Path(folder) / name)


def path_axes(
    ax: Axes, results: Mapping[str, Result], envelopes: Mapping[str, Envelopes] | None = None
) -> None:
    """XY plane: the reference and each result's path, start and end marked
    (``envelopes``: an :class:`Envelopes` per label, made if not given)."""
    env = envelopes or {label: Envelopes(r.data) for label, r in results.items()}
    first = next(iter(results.values()))
    ax.plot(*env[next(iter(results))].path("x_d", "y_d"), **REF)
    for (label, r), color in zip(results.items(), plt.rcParams["axes.prop_cycle"].by_key()["color"]):
        ax.plot(*env[label].path("x", "y"), color=color, lw=1.5, label=label)
        ax.plot(r["x"][0], r["y"][0], "o", color=color, ms=6)
        ax.plot(r["x"][-1], r["y"][-1], "s", color=color, ms=6)
    ax.plot(first["x_d"][0], first["y_d"][0], "ko", mfc="none", ms=7, label="start (reference)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)


LABELS = {
    "x": ("$x$", "m"),
    "y": ("$y$", "m"),
    "theta": (r"$\theta$", "rad"),
    "v": ("$v$", "m/s"),
    "omega": (r"$\omega$", "rad/s"),
    "x_d": ("$x_d$", "m"),
    "y_d": ("$y_d$", "m"),
    "theta_d": (r"$\theta_d$", "rad"),
    "v_d": ("$v_d$", "m/s"),
    "omega_d": (r"$\omega_d$", "rad/s"),
    "v_c": ("$v_c$", "m/s"),
    "omega_c": (r"$\omega_c$", "rad/s"),
    "e1": ("$e_1$", "m"),
    "e2": ("$e_2$", "m"),
    "e3": ("$e_3$", "rad"),
    "v_e": ("$v - v_c$", "m/s"),
    "omega_e": (r"$\omega - \omega_c$", "rad/s"),
    "tau_l": (r"$\tau_L$", "N m"),
    "tau_r": (r"$\tau_R$", "N m"),
    "u1": (r"$u_1 = \tau_L + \tau_R$", "N m"),
    "u2": (r"$u_2 = \tau_R - \tau_L$", "N m"),
    "s1": ("$s_1$", "m/s"),
    "s2": ("$s_2$", "rad/s"),
}
"""Plot label and unit of each channel."""

ERRORS = ("e1", "e2", "e3", "v_e", "omega_e")


def _label(name: str, unit: bool = True) -> str:
    text, u = LABELS.get(name, (name, ""))
    return f"{text} [{u}]" if unit and u else text


def robot_polygons(size: float) -> dict[str, np.ndarray]:
    """Outline of a differential-drive robot in its own frame (x forward),
    scaled so that the wheels sit at y = +/- ``size`` (the half axle L)."""
    s = float(size)

    def rect(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]) * s

    return {
        "body": rect(-1.0, 1.0, -0.72, 0.72),
        "wheel_left": rect(-0.62, 0.62, 0.78, 1.10),
        "wheel_right": rect(-0.62, 0.62, -1.10, -0.78),
        "heading": np.array([[0.15, 0.42], [0.95, 0.0], [0.15, -0.42]]) * s,
    }


ROBOT_STYLE: dict[str, dict[str, Any]] = {
    "body": {"fc": "#9ecae1", "ec": "#08519c", "lw": 0.9},
    "wheel_left": {"fc": "#252525", "ec": "#252525", "lw": 0.5},
    "wheel_right": {"fc": "#252525", "ec": "#252525", "lw": 0.5},
    "heading": {"fc": "#08519c", "ec": "none"},
}


def draw_robot(
    ax: Axes,
    x: float,
    y: float,
    theta: float,
    size: float,
    alpha: float = 1.0,
    style: Mapping[str, Mapping[str, Any]] | None = None,
    zorder: float = 4.0,
) -> list[Polygon]:
    """Add the robot at pose (x, y, theta) to ``ax``; returns its patches.

    Move them later with :func:`place_robot`.
    """
    from matplotlib.patches import Polygon

    style = style or ROBOT_STYLE
    patches: list[Polygon] = []
    for name, pts in robot_polygons(size).items():
        patch = Polygon(pts, closed=True, alpha=alpha, zorder=zorder, **style[name])
        ax.add_patch(patch)
        patches.append(patch)
    place_robot(ax, patches, x, y, theta)
    return patches


def place_robot(ax: Axes, patches: Iterable[Patch], x: float, y: float, theta: float) -> None:
    """Move patches made by :func:`draw_robot` to pose (x, y, theta)."""
    from matplotlib.transforms import Affine2D

    tf = Affine2D().rotate(float(theta)).translate(float(x), float(y)) + ax.transData
    for patch in patches:
        patch.set_transform(tf)


def drawn_size(
    result: Result, extent: float, min_fraction: float = 0.015, max_fraction: float = 0.04
) -> tuple[float, float]:
    """(size, scale): the half axle drawn, the plant's own L when that is
    between ``min_fraction`` and ``max_fraction`` of the plot's extent."""
    L = float(result.scenario.plant.resolve(result.scenario.robot).half_axle)
    size = float(np.clip(L, min_fraction * extent, max_fraction * extent))
    return size, size / L


def outline_times(t_final: float, n: int = 7) -> np.ndarray:
    """Times at which path.png draws the robot: denser early, where the transient is."""
    return t_final * np.linspace(0.0, 1.0, n) ** 1.6


def _envelopes(result: Result, env: Envelopes | None) -> Envelopes:
    return env if env is not None else Envelopes(result.data)


def path_figure(result: Result, env: Envelopes | None = None) -> Figure:
    """path.png: reference and robot in the plane, start and end marked, the
    robot's outline at a few times with the reference point it should be at."""
    env = _envelopes(result, env)
    fig, ax = plt.subplots(figsize=(8, 6), layout="constrained")
    r = result
    ax.plot(*env.path("x_d", "y_d"), color="k", lw=1.0, ls="--", label="reference", zorder=2)
    ax.plot(*env.path("x", "y"), color="tab:blue", lw=1.6, label="robot", zorder=3)
    lo, hi = env.lo, env.hi
    xmin, xmax = min(lo["x"], lo["x_d"]), max(hi["x"], hi["x_d"])
    ymin, ymax = min(lo["y"], lo["y_d"]), max(hi["y"], hi["y_d"])
    extent = float(max(xmax - xmin, ymax - ymin, 1e-9))
    size, zoom = drawn_size(r, extent)
    t_final = float(r.t[-1])
    labelled: list[np.ndarray] = []
    xspan = xmax - xmin
    for i, j in enumerate(env.nearest(outline_times(t_final)).tolist()):
        draw_robot(
            ax, float(r["x"][j]), float(r["y"][j]), float(r["theta"][j]), size, alpha=0.9, zorder=4 + i / 100
        )
        ax.plot([r["x"][j], r["x_d"][j]], [r["y"][j], r["y_d"][j]], color="0.4", lw=0.8, ls=":", zorder=3)
        ax.plot(
            r["x_d"][j],
            r["y_d"][j],
            "o",
            ms=4,
            mfc="white",
            mec="0.2",
            zorder=3.5,
            label="reference point at the same t" if i == 0 else None,
        )
        here = np.array([r["x"][j], r["y"][j]])
        if all(np.hypot(*(here - p)) > 4 * size for p in labelled):
            labelled.append(here)
            right = here[0] > xmin + 0.8 * xspan  # keep the label inside the axes
            ax.annotate(
                f"t = {r.t[j]:.3g} s",
                (here[0], here[1]),
                xytext=(-10 if right else 10, -16),
                textcoords="offset points",
                ha="right" if right else "left",
                fontsize=8,
                color="0.2",
                zorder=7,
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.75},
            )
    ax.plot(
        r["x"][0], r["y"][0], "o", mfc="none", mec="tab:green", mew=2, ms=16, zorder=6, label="robot start"
    )
    ax.plot(r["x"][-1], r["y"][-1], "s", mfc="none", mec="tab:red", mew=2, ms=15, zorder=6, label="robot end")
    ax.plot(r["x_d"][0], r["y_d"][0], "D", mfc="none", mec="k", ms=8, zorder=6, label="reference start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8, framealpha=0.9, markerscale=0.6)
    drawn = "axle to scale" if zoom == 1 else f"drawn at {zoom:.2g}x its axle width"
    ax.set_title(f"Path in the plane, 0 to {t_final:g} s (robot {drawn})")
    return fig


def states_figure(result: Result, env: Envelopes | None = None) -> Figure:
    """states.png: x, y, theta, v, omega of the robot against t, with the
    reference (and for v, omega the steering law's commands v_c, omega_c)."""
    env = _envelopes(result, env)
    fig, axes = plt.subplots(5, 1, figsize=(8, 9.5), sharex=True, layout="constrained")
    rows = [
        ("x", ["x_d"]),
        ("y", ["y_d"]),
        ("theta", ["theta_d"]),
        ("v", ["v_c", "v_d"]),
        ("omega", ["omega_c", "omega_d"]),
    ]
    for ax, (name, refs) in zip(axes, rows):
        ax.plot(*env[name], color="tab:blue", lw=1.5, label=_label(name, False) + " (robot)")
        for ref, (color, ls) in zip(refs, [("k", "--"), ("tab:orange", ":")]):
            what = "command" if ref.endswith("_c") else "reference"
            ax.plot(*env[ref], color=color, lw=1.1, ls=ls, label=f"{_label(ref, False)} ({what})")
        ax.set_ylabel(_label(name))
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8, ncol=len(refs) + 1)
    axes[0].set_title("States against time")
    axes[-1].set_xlabel("t [s]")
    return fig


def errors_figure(result: Result, env: Envelopes | None = None) -> Figure:
    """errors.png: tracking errors (Eq 6) and velocity errors (Eq 10), with
    their magnitudes on a log scale so the steady state is readable."""
    env = _envelopes(result, env)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True, layout="constrained")
    groups = [
        (axes[0, 0], ("e1", "e2"), "position error [m]"),
        (axes[0, 1], ("e3",), "heading error [rad]"),
        (axes[1, 0], ("v_e", "omega_e"), "velocity error [m/s], [rad/s]"),
    ]
    colors = dict(zip(ERRORS, ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")))
    for ax, names, ylabel in groups:
        for n in names:
            ax.plot(*env[n], color=colors[n], lw=1.2, label=_label(n))
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_ylabel(ylabel)
        ax.legend(loc="upper right", fontsize=8)
    ax = axes[1, 1]
    tiny = np.finfo(float).tiny
    floor = []
    for n in ERRORS:
        ax.semilogy(
            *env.magnitude(n, tiny), color=colors[n], lw=1.0, label=f"|{_label(n, False)}| [{LABELS[n][1]}]"
        )
        if np.isfinite(env.late_min_pos[n]):  # the smallest |n| > 0 over the second half
            floor.append(env.late_min_pos[n])
    low = max(min(floor) / 10, 1e-14) if floor else 1e-14
    ax.set_ylim(bottom=low)
    ax.set_ylabel("magnitude [m], [rad], [m/s], [rad/s]")
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    axes[0, 0].set_title("Tracking errors (world frame, Eq 6)")
    axes[0, 1].set_title(r"Heading error, wrapped to $(-\pi, \pi]$")
    axes[1, 0].set_title("Velocity errors (Eq 10)")
    axes[1, 1].set_title("All errors, magnitude")
    for ax in axes.flat:
        ax.grid(alpha=0.3, which="both" if ax is axes[1, 1] else "major")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    return fig


def controls_figure(result: Result, env: Envelopes | None = None) -> Figure:
    """controls.png: wheel torques, (u1, u2), and the sliding variables of
    Eq 11 with the boundary layer +/- eps of Eq 18 (linear and log scale)."""
    env = _envelopes(result, env)
    fig = plt.figure(figsize=(11, 8.5), layout="constrained")
    gs = fig.add_gridspec(3, 2)
    ax = fig.add_subplot(gs[0, 0])
    ax.plot(*env["tau_l"], color="tab:blue", lw=1.1, label=_label("tau_l", False))
    ax.plot(*env["tau_r"], color="tab:orange", lw=1.1, label=_label("tau_r", False))
    ax.set_ylabel("wheel torque [N m]")
    ax.set_title("Wheel torques")
    top = [ax]
    ax = fig.add_subplot(gs[0, 1], sharex=top[0])
    ax.plot(*env["u1"], color="tab:green", lw=1.1, label=_label("u1", False))
    ax.plot(*env["u2"], color="tab:red", lw=1.1, label=_label("u2", False))
    ax.set_ylabel("torque sum, difference [N m]")
    ax.set_title("Controls (u1, u2)")
    top.append(ax)
    sliding = "eps1" in result.gains
    axes = top
    for row, (name, eps_key, color) in enumerate(
        [("s1", "eps1", "tab:blue"), ("s2", "eps2", "tab:orange")], start=1
    ):
        eps = result.gains.get(eps_key)
        lin = fig.add_subplot(gs[row, 0], sharex=top[0])
        log = fig.add_subplot(gs[row, 1], sharex=top[0])
        tiny = np.finfo(float).tiny
        lin.plot(*env[name], color=color, lw=1.1, label=_label(name, False))
        log.semilogy(*env.magnitude(name, tiny), color=color, lw=1.0, label=f"|{_label(name, False)}|")
        unit = LABELS[name][1]
        what = "sliding variable" if sliding else "velocity error"
        lin.set_ylabel(f"{what} {_label(name, False)} [{unit}]")
        if eps:
            sym = rf"$\varepsilon_{row}$"
            lin.axhspan(-eps, eps, color=color, alpha=0.18, label=f"boundary layer ±{sym} = ±{eps:g}")
            lin.set_ylim(-4 * eps, 4 * eps)  # the reaching phase is on the log panel
            lin.set_ylabel(f"{_label(name, False)} [{unit}], zoom ±4{sym}")
            log.axhline(eps, color="k", lw=0.9, ls="--", label=f"{sym} = {eps:g}")
        log.set_ylabel(f"|{_label(name, False)}| [{unit}] (log)")
        floor = max(env.late_min_abs[name], tiny)  # the smallest |s| over the second half
        log.set_ylim(bottom=max(floor / 10, 1e-14))
        axes += [lin, log]
    axes[2].set_title(
        "Sliding variables (Eq 11) in the boundary layer (Eq 18)"
        if sliding
        else "Velocity errors (this law has no sliding surface)"
    )
    axes[3].set_title("Magnitude, log scale")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    for ax in axes[-2:]:
        ax.set_xlabel("t [s]")
    return fig


RUN_FIGURES: dict[str, Callable[[Result, Envelopes | None], Figure]] = {
    "path.png": path_figure,
    "states.png": states_figure,
    "errors.png": errors_figure,
    "controls.png": controls_figure,
}
"""The figures of one run, by file name."""


@overload
def run_figures(result: Result, folder: None = None) -> dict[str, Figure]: ...
@overload
def run_figures(result: Result, folder: str | PathLike[str]) -> list[Path]: ...
def run_figures(result: Result, folder: str | PathLike[str] | None = None) -> dict[str, Figure] | list[Path]:
    """path.png, states.png, errors.png and controls.png of one run.

    With ``folder``, writes them and returns their paths; without, returns
    the matplotlib figures by file name.
    """
    env = Envelopes(result.data)  # one pass over the samples for the four figures
    if folder is None:
        return {name: make(result, env) for name, make in RUN_FIGURES.items()}
    return [_save(make(result, env), folder, name) for name, make in RUN_FIGURES.items()]


def paper_figures(results: Mapping[str, Result], folder: str | PathLike[str]) -> list[Path]:
    """fig5.png, fig6.png, fig7.png and path.png from :func:`wmrtrack.studies.paper.cases` results."""
    env = {name: Envelopes(r.data) for name, r in results.items()}
    e = env["nominal"]
    out: list[Path] = []
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for ax, (name, ref, label) in zip(
        axes, [("x", "x_d", "x [m]"), ("y", "y_d", "y [m]"), ("theta", "theta_d", "theta [rad]")]
    ):
        ax.plot(*e[name], **ROBOT)
        ax.plot(*e[ref], **REF)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[0].set_title("Fig 5: responses, nominal case (ISMC)")
    axes[-1].set_xlabel("t [s]")
    out.append(_save(fig, folder, "fig5.png"))

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax, (name, label) in zip(axes, [("v_e", "v - v_c [m/s]"), ("omega_e", "omega - omega_c [rad/s]")]):
        ax.plot(*e[name], color="tab:blue", label="full Eq 15")
        ax.plot(
            *env["nominal_as_published"][name], color="tab:green", ls=":", label="as published (no omega_d')"
        )
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[0].set_title("Fig 6: velocity tracking errors, nominal case")
    axes[-1].set_xlabel("t [s]")
    out.append(_save(fig, folder, "fig6.png"))

    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    pairs = [
        ("uncertain", "SMC", "tab:blue", "-"),
        ("ctc", "CTC (with v_c', omega_c')", "tab:red", "-"),
        ("ctc_as_published", "CTC (Eq 23 as printed)", "tab:orange", "--"),
    ]
    for row, (name, label) in enumerate([("v_e", "v - v_c [m/s]"), ("omega_e", "omega - omega_c [rad/s]")]):
        for case, lab, color, ls in pairs:
            t, mag = env[case].magnitude(name)
            axes[row, 0].plot(*env[case][name], color=color, ls=ls, label=lab)
            axes[row, 1].semilogy(t, mag + 1e-300, color=color, ls=ls, label=lab)
        axes[row, 0].set_ylabel(label)
        axes[row, 1].set_ylabel(f"|{name}| (log)")
        axes[row, 1].set_ylim(1e-7, None)
        for ax in axes[row]:
            ax.grid(alpha=0.3)
            ax.legend(loc="best", fontsize=7)
    axes[0, 0].set_title("Fig 7: SMC against computed torque, M and I +10 %")
    axes[0, 1].set_title("magnitude, log scale")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    out.append(_save(fig, folder, "fig7.png"))

    fig, ax = plt.subplots(figsize=(8, 5.5))
    shown = {"ISMC nominal": "nominal", "ISMC +10 %": "uncertain", "CTC +10 %": "ctc"}
    path_axes(
        ax, {label: results[k] for label, k in shown.items()}, {label: env[k] for label, k in shown.items()}
    )
    ax.set_title("Paths in the plane: y = sin(0.5x) + 0.5x + 1")
    out.append(_save(fig, folder, "path.png"))
    return out
