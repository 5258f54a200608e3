"""Figures: a run's own figures and the paper's Figures 5-7.

matplotlib is imported here only, so the core and the CLI start fast.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["run_figures", "paper_figures"]

ROBOT = dict(color="tab:blue", lw=1.6, label="robot")
REF = dict(color="k", lw=1.0, ls="--", label="reference")


def _save(fig, folder, name):
    path = Path(folder) / name
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def path_axes(ax, results: dict):
    """XY plane: the reference and each result's path, start and end marked."""
    first = next(iter(results.values()))
    ax.plot(first["x_d"], first["y_d"], **REF)
    for (label, r), color in zip(results.items(), plt.rcParams["axes.prop_cycle"].by_key()["color"]):
        ax.plot(r["x"], r["y"], color=color, lw=1.5, label=label)
        ax.plot(r["x"][0], r["y"][0], "o", color=color, ms=6)
        ax.plot(r["x"][-1], r["y"][-1], "s", color=color, ms=6)
    ax.plot(first["x_d"][0], first["y_d"][0], "ko", mfc="none", ms=7, label="start (reference)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)


def run_figures(result, folder=None):
    """path.png, states.png, errors.png and controls.png of one run."""
    figs = {}
    fig, ax = plt.subplots(figsize=(7, 5))
    path_axes(ax, {"robot": result})
    ax.set_title("Path in the plane")
    figs["path.png"] = fig

    t = result.t
    fig, axes = plt.subplots(5, 1, figsize=(8, 10), sharex=True)
    for ax, (name, ref, unit) in zip(axes, [("x", "x_d", "m"), ("y", "y_d", "m"), ("theta", "theta_d", "rad"),
                                            ("v", "v_c", "m/s"), ("omega", "omega_c", "rad/s")]):
        ax.plot(t, result[name], **ROBOT)
        ax.plot(t, result[ref], **{**REF, "label": ref})
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    figs["states.png"] = fig

    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    spec = [("e1", "m"), ("e2", "m"), ("e3", "rad"), ("v_e", "m/s"), ("omega_e", "rad/s")]
    for name, unit in spec:
        axes[0].plot(t, result[name], lw=1.2, label=f"{name} [{unit}]")
        axes[1].semilogy(t, np.abs(result[name]) + 1e-300, lw=1.0, label=f"|{name}|")
    axes[0].set_ylabel("error")
    axes[1].set_ylabel("|error| (log)")
    axes[1].set_ylim(bottom=max(1e-12, np.nanmin([np.abs(result[n][-1]) for n, _ in spec]) / 100))
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8, ncol=3)
    figs["errors.png"] = fig

    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(t, result["tau_l"], label="tau_L")
    axes[0].plot(t, result["tau_r"], label="tau_R")
    axes[0].set_ylabel("wheel torque [N m]")
    axes[1].plot(t, result["s1"], label="s1 [m/s]")
    axes[1].plot(t, result["s2"], label="s2 [rad/s]")
    eps = [result.gains.get("eps1"), result.gains.get("eps2")]
    for e, c in zip(eps, ("tab:blue", "tab:orange")):
        if e:
            axes[1].axhspan(-e, e, color=c, alpha=0.12)
    axes[1].set_ylabel("sliding variable")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    figs["controls.png"] = fig

    if folder is None:
        return figs
    return [_save(f, folder, name) for name, f in figs.items()]


def paper_figures(results: dict, folder) -> list[Path]:
    """fig5.png, fig6.png, fig7.png and path.png from :func:`wmrtrack.paper.cases` results."""
    nom = results["nominal"]
    t = nom.t
    out = []
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for ax, (name, ref, label) in zip(axes, [("x", "x_d", "x [m]"), ("y", "y_d", "y [m]"),
                                             ("theta", "theta_d", "theta [rad]")]):
        ax.plot(t, nom[name], **ROBOT)
        ax.plot(t, nom[ref], **REF)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[0].set_title("Fig 5: responses, nominal case (ISMC)")
    axes[-1].set_xlabel("t [s]")
    out.append(_save(fig, folder, "fig5.png"))

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax, (name, label) in zip(axes, [("v_e", "v - v_c [m/s]"), ("omega_e", "omega - omega_c [rad/s]")]):
        ax.plot(t, nom[name], color="tab:blue", label="full Eq 15")
        ax.plot(t, results["nominal_as_published"][name], color="tab:green", ls=":",
                label="as published (no omega_d')")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[0].set_title("Fig 6: velocity tracking errors, nominal case")
    axes[-1].set_xlabel("t [s]")
    out.append(_save(fig, folder, "fig6.png"))

    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    pairs = [("uncertain", "SMC", "tab:blue", "-"), ("ctc", "CTC (with v_c', omega_c')", "tab:red", "-"),
             ("ctc_as_published", "CTC (Eq 23 as printed)", "tab:orange", "--")]
    for row, (name, label) in enumerate([("v_e", "v - v_c [m/s]"), ("omega_e", "omega - omega_c [rad/s]")]):
        for case, lab, color, ls in pairs:
            r = results[case]
            axes[row, 0].plot(r.t, r[name], color=color, ls=ls, label=lab)
            axes[row, 1].semilogy(r.t, np.abs(r[name]) + 1e-300, color=color, ls=ls, label=lab)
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
    path_axes(ax, {"ISMC nominal": nom, "ISMC +10 %": results["uncertain"], "CTC +10 %": results["ctc"]})
    ax.set_title("Paths in the plane: y = sin(0.5x) + 0.5x + 1")
    out.append(_save(fig, folder, "path.png"))
    return out
