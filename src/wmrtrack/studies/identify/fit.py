"""The least-squares fit of Eq 3 in integral form, its intervals and its excitation check.

Eq 3, with friction (``model.plants.effects_plant``)::

    M v'     = u1/r   + f_f   - c_f sign(v)     - b_f v
    I omega' = L u2/r + tau_f - c_tau sign(omega) - b_tau omega

Divided by M (by I) it is linear in theta = (1/M, f_f/M, c_f/M, b_f/M).
Integrated over a window [t_a, t_b] it needs no derivative of a measured
velocity::

    v(t_b) - v(t_a) = (1/M) int u1/r + (f_f/M) (t_b - t_a)
                      - (c_f/M) int sign(v) - (b_f/M) int v,

and the same for omega.  Each window is one equation; the windows do not
overlap and share no sample (one sample is skipped between two), so with
white measurement noise of variance s^2 on v the equation errors are
independent with variance 2 s^2 and the noise sits in the response, where
ordinary least squares puts it.  The torque integrals are exact for
held (``zoh``) torques; the velocity integrals are trapezoid sums (their
O(h^2) error, and the Coulomb term's sign changes inside a step, limit the
friction terms; docs/identify.md).

The intervals: theta's are Student-t intervals from s^2 (X^T X)^-1
(``confidence``, n - p degrees of freedom).  1/M and 1/I are one-to-one with
M and I, so M's interval is the image of that of 1/M, [1/hi, 1/lo], and
covers whenever 1/M's does; the friction terms, ratios theta_j / theta_0,
get first-order (delta-method) intervals from the covariance
J cov(theta) J^T, which is also the covariance reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wmrtrack.errors import ScenarioError

V_TERMS = ("mass", "friction_force", "coulomb_force", "viscous_force")
"""Parameters of the v equation of Eq 3, by their scenario names."""
OMEGA_TERMS = ("inertia", "friction_torque", "coulomb_torque", "viscous_torque")
"""Parameters of the omega equation."""
TERM_OF = {"constant": 1, "coulomb": 2, "viscous": 3}
"""Friction term -> its index in :data:`V_TERMS` and :data:`OMEGA_TERMS`."""

COLLINEAR = 1e-3
"""A regressor whose distance to the span of the others is below this share of
its own norm is not excited (the parameter is not identifiable)."""
WIDE = 0.5
"""1/M (1/I) whose interval half-width exceeds this share of the estimate is
not identified: the log does not excite it above the noise."""


@dataclass(frozen=True)
class Windows:
    """Start and end sample of each integration window (arrays of indices)."""

    start: np.ndarray
    end: np.ndarray

    @classmethod
    def of(cls, t: np.ndarray, first: int, last: int, width: float) -> Windows:
        """Windows of about ``width`` seconds over samples first..last, none
        overlapping and none sharing a sample (one sample between two)."""
        dt = float(np.median(np.diff(t[first : last + 1]))) if last > first else 0.0
        k = max(1, round(width / dt)) if dt > 0 else 1
        starts = np.arange(first, last - k + 1, k + 1)
        return cls(starts, starts + k)

    def __len__(self) -> int:
        return len(self.start)


@dataclass(frozen=True)
class EquationFit:
    """One equation of Eq 3 fitted: ``names`` (the first is mass or inertia),
    the raw parameters ``theta`` (1/M, then each term over M) and their
    covariance, the physical ``estimates`` (SI units of the scenario keys),
    their ``covariance`` and ``intervals`` (rows lo, hi), the residual RMS of the
    windows' velocity change [m/s or rad/s], the condition number of the
    column-scaled regressors, the number of windows and degrees of freedom."""

    equation: str
    names: tuple[str, ...]
    theta: np.ndarray
    theta_covariance: np.ndarray
    estimates: np.ndarray
    covariance: np.ndarray
    intervals: np.ndarray
    residual_rms: float
    condition: float
    windows: int
    dof: int


@dataclass(frozen=True)
class Regression:
    """The integral form of one equation: the windows' velocity changes
    ``y`` and the regressors ``X`` (one column per name of ``names``)."""

    equation: str
    names: tuple[str, ...]
    X: np.ndarray
    y: np.ndarray


def regression(
    equation: str,
    names: tuple[str, ...],
    gain_integral: np.ndarray,
    t: np.ndarray,
    speed: np.ndarray,
    windows: Windows,
) -> Regression:
    """The regressors of ``names`` over ``windows``.

    ``gain_integral`` is the running integral of u1/r (of L u2/r) [N s],
    ``speed`` v (omega) at the motion samples ``t``.
    """
    from wmrtrack.studies.identify.integrals import sign_integral, trapezoid_integral

    a, b = windows.start, windows.end
    cols = []
    for name in names:
        if name in ("mass", "inertia"):
            run = gain_integral
        elif name.startswith("friction"):
            run = t - t[0]
        elif name.startswith("coulomb"):
            run = -sign_integral(t, speed)
        else:
            run = -trapezoid_integral(t, speed)
        cols.append(run[b] - run[a])
    return Regression(equation, names, np.column_stack(cols), speed[b] - speed[a])


def _physical(theta: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(M, theta_j / theta_0 ...) and their first-order covariance."""
    p = len(theta)
    est = np.empty(p)
    J = np.zeros((p, p))
    est[0] = 1.0 / theta[0]
    J[0, 0] = -1.0 / theta[0] ** 2
    for j in range(1, p):
        est[j] = theta[j] / theta[0]
        J[j, 0] = -theta[j] / theta[0] ** 2
        J[j, j] = 1.0 / theta[0]
    return est, J @ cov @ J.T


def solve(reg: Regression, confidence: float, source: str) -> EquationFit:
    """Ordinary least squares of ``reg``, with the excitation check: a
    ScenarioError naming each parameter the log does not excite."""
    from scipy import stats

    X, y = reg.X, reg.y
    n, p = X.shape
    if n < p + 2:
        raise ScenarioError(
            [
                f"{source}: too few samples: {n} integration windows for the {p} parameters "
                f"of the {reg.equation} equation; at least {p + 2} needed (a longer log or a "
                "shorter window)"
            ],
            source,
        )
    norms = np.sqrt(np.sum(X * X, axis=0))
    problems = _collinear(reg, norms)
    if problems:
        raise ScenarioError([f"{source}: {m}" for m in problems], source)
    Xs = X / norms
    sv = np.linalg.svd(Xs, compute_uv=False)
    condition = float(sv[0] / sv[-1])
    coef, *_ = np.linalg.lstsq(Xs, y, rcond=None)
    theta = coef / norms
    resid = y - X @ theta
    dof = n - p
    s2 = float(resid @ resid) / dof
    inv = np.linalg.inv(Xs.T @ Xs)
    cov = s2 * inv / np.outer(norms, norms)
    q = float(stats.t.ppf(0.5 + 0.5 * confidence, dof))
    half = q * np.sqrt(np.diag(cov))
    head = reg.names[0]
    what = "M" if head == "mass" else "I"
    motion = _missing_motion(reg.equation)
    if not theta[0] > 0.0 or half[0] > WIDE * theta[0]:
        raise ScenarioError(
            [
                f"{source}: {head} ({what}) is not identifiable from this log: {motion} "
                f"(1/{what} = {theta[0]:.3g} +/- {half[0]:.3g}); run the scenario "
                "`wmrtrack identify --design` writes"
            ],
            source,
        )
    est, pcov = _physical(theta, cov)
    intervals = np.empty((p, 2))
    lo0, hi0 = theta[0] - half[0], theta[0] + half[0]
    intervals[0] = (1.0 / hi0, 1.0 / lo0)
    ph = q * np.sqrt(np.diag(pcov))
    intervals[1:, 0] = est[1:] - ph[1:]
    intervals[1:, 1] = est[1:] + ph[1:]
    return EquationFit(
        reg.equation,
        reg.names,
        theta,
        cov,
        est,
        pcov,
        intervals,
        float(np.sqrt(np.mean(resid * resid))),
        condition,
        n,
        dof,
    )


def _missing_motion(equation: str) -> str:
    if equation == "v":
        return "v hardly changes (constant speed): the log needs accelerations and decelerations"
    return "omega hardly changes (no turning): the log needs turns that speed up and slow down"


def _collinear(reg: Regression, norms: np.ndarray) -> list[str]:
    """One line per regressor the others (nearly) explain, or that is zero."""
    X = reg.X
    signal = "v" if reg.equation == "v" else "omega"
    scale = float(np.max(np.abs(reg.y))) if len(reg.y) else 0.0
    out: list[str] = []
    flagged: list[int] = []  # a column the others explain is not held against them again
    for j, name in enumerate(reg.names):
        rest = [k for k in range(len(reg.names)) if k != j and k not in flagged]
        if norms[j] == 0.0:
            rho = 0.0
        elif not rest:
            rho = 1.0
        else:
            others = X[:, rest] / norms[rest]
            c, *_ = np.linalg.lstsq(others, X[:, j] / norms[j], rcond=None)
            rho = float(np.linalg.norm(X[:, j] / norms[j] - others @ c))
        if j == 0 and scale == 0.0:
            rho = 0.0
        if rho >= COLLINEAR:
            continue
        flagged.append(j)
        if j == 0:
            what = "M" if name == "mass" else "I"
            out.append(f"{name} ({what}) is not identifiable from this log: {_missing_motion(reg.equation)}")
        elif name.startswith(("coulomb", "friction")) and _one_sign(reg, j):
            pair = [n for n in reg.names if n.startswith(("coulomb", "friction"))]
            line = (
                f"{' and '.join(pair)} cannot be told apart: {signal} keeps one sign throughout; "
                f"the log needs motion with {signal} both > 0 and < 0"
            )
            if line not in out:
                out.append(line)
        elif name.startswith("viscous"):
            out.append(
                f"{name} is not identifiable from this log: {signal} varies too little to tell "
                "a force proportional to it from the other terms"
            )
        else:
            out.append(
                f"{name} is not identifiable from this log: its regressor is (nearly) a "
                "combination of the others'"
            )
    return out


def _one_sign(reg: Regression, j: int) -> bool:
    """True when the Coulomb regressor of ``reg`` is (nearly) the window length."""
    names = reg.names
    if not any(n.startswith("coulomb") for n in names):
        return False
    c = reg.X[:, names.index(next(n for n in names if n.startswith("coulomb")))]
    if not any(n.startswith("friction") for n in names):
        return False
    T = reg.X[:, names.index(next(n for n in names if n.startswith("friction")))]
    return bool(np.all(np.abs(np.abs(c) - T) <= 1e-9 * np.maximum(T, 1e-300)))
