"""Interpolating quintic B-splines by the package's own arithmetic.

The waypoint path's coefficients come from here rather than from LAPACK
(whose kernels are chosen per CPU): the collocation matrix is built by the
Cox-de Boor recurrence (Piegl and Tiller, *The NURBS Book*, A2.2-A2.3) and
solved by Gaussian elimination with partial pivoting in a fixed order, with
NumPy's element-wise + - x / only, which are correctly rounded on every
CPU.  The knots are those of ``scipy.interpolate.make_interp_spline`` for the
same conditions, so the spline is the same curve (to rounding).
"""

from __future__ import annotations

import numpy as np

__all__ = ["derivative", "interpolate_open", "interpolate_periodic"]


def _span(knots: np.ndarray, k: int, n: int, x: float) -> int:
    """The index m with knots[m] <= x < knots[m + 1], k <= m < n (n coefficients)."""
    if x >= knots[n]:
        return n - 1
    lo, hi = k, n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if knots[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


def _basis_derivatives(knots: np.ndarray, k: int, m: int, x: float, nd: int) -> np.ndarray:
    """(nd + 1, k + 1): the derivatives 0..nd at x of the k + 1 basis functions
    nonzero on span m (B_{m-k} .. B_m)."""
    ndu = [[0.0] * (k + 1) for _ in range(k + 1)]
    ndu[0][0] = 1.0
    left = [0.0] * (k + 1)
    right = [0.0] * (k + 1)
    for j in range(1, k + 1):
        left[j] = x - knots[m + 1 - j]
        right[j] = knots[m + j] - x
        saved = 0.0
        for r in range(j):
            ndu[j][r] = right[r + 1] + left[j - r]  # lower triangle: knot differences
            temp = ndu[r][j - 1] / ndu[j][r]
            ndu[r][j] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        ndu[j][j] = saved
    ders = np.zeros((nd + 1, k + 1))
    for j in range(k + 1):
        ders[0, j] = ndu[j][k]
    for r in range(k + 1):
        s1, s2 = 0, 1
        a = [[0.0] * (k + 1) for _ in range(2)]
        a[0][0] = 1.0
        for q in range(1, nd + 1):
            d = 0.0
            rk, pk = r - q, k - q
            if r >= q:
                a[s2][0] = a[s1][0] / ndu[pk + 1][rk]
                d = a[s2][0] * ndu[rk][pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = q - 1 if r - 1 <= pk else k - r
            for j in range(j1, j2 + 1):
                a[s2][j] = (a[s1][j] - a[s1][j - 1]) / ndu[pk + 1][rk + j]
                d += a[s2][j] * ndu[rk + j][pk]
            if r <= pk:
                a[s2][q] = -a[s1][q - 1] / ndu[pk + 1][r]
                d += a[s2][q] * ndu[r][pk]
            ders[q, r] = d
            s1, s2 = s2, s1
    factor = float(k)
    for q in range(1, nd + 1):
        ders[q] = ders[q] * factor
        factor *= k - q
    return ders


def _solve(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A X = B by Gaussian elimination with partial pivoting (the first largest
    |pivot|), rows eliminated in order, then back substitution."""
    A = np.array(A, dtype=np.float64)
    B = np.array(B, dtype=np.float64)
    n = A.shape[0]
    for i in range(n):
        p = i + int(np.argmax(np.abs(A[i:, i])))
        if A[p, i] == 0.0:
            raise ValueError("the spline's collocation matrix is singular")
        if p != i:
            A[[i, p]] = A[[p, i]]
            B[[i, p]] = B[[p, i]]
        rows = i + 1 + np.flatnonzero(A[i + 1 :, i])
        if rows.size:
            f = A[rows, i] / A[i, i]
            A[rows, i:] = A[rows, i:] - f[:, None] * A[i, i:][None, :]
            B[rows] = B[rows] - f[:, None] * B[i][None, :]
    X = np.zeros_like(B)
    for i in range(n - 1, -1, -1):
        acc = B[i].copy()
        for j in range(i + 1, n):
            if A[i, j] != 0.0:
                acc = acc - A[i, j] * X[j]
        X[i] = acc / A[i, i]
    return X


def interpolate_open(x: np.ndarray, P: np.ndarray, k: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Knots and coefficients (len(x) + 4, 2) of the degree-5 spline through
    the points P (len(x), 2) at the increasing sites x with x'' = x''' = 0
    (and y'' = y''' = 0) at both ends."""
    if k != 5:
        raise ValueError("only quintic splines")
    n = len(x) + 4
    knots = np.concatenate([[x[0]] * (k + 1), x[1:-1], [x[-1]] * (k + 1)])
    A = np.zeros((n, n))
    B = np.zeros((n, 2))
    row = 0
    for site in (x[0], x[-1]):
        m = _span(knots, k, n, site)
        d = _basis_derivatives(knots, k, m, site, 3)
        for q in (2, 3):
            A[row, m - k : m + 1] = d[q]
            row += 1
    for i, site in enumerate(x):
        m = _span(knots, k, n, site)
        A[row, m - k : m + 1] = _basis_derivatives(knots, k, m, site, 0)[0]
        B[row] = P[i]
        row += 1
    return knots, _solve(A, B)


def interpolate_periodic(x: np.ndarray, P: np.ndarray, k: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Knots and coefficients (len(x) - 1 + k, 2) of the periodic degree-5
    spline through P at the sites x (P[-1] == P[0]; period x[-1] - x[0]):
    scipy's periodic knots, coefficients c[j + m] = c[j] for m = len(x) - 1."""
    if k % 2 != 1:
        raise ValueError("odd degrees only")
    n = len(x)
    m = n - 1
    dx = np.diff(x)
    knots = np.zeros(n + 2 * k)
    knots[k:-k] = x
    for i in range(k):
        knots[k - i - 1] = knots[k - i] - dx[-(i % m) - 1]
        knots[n + k + i] = knots[n + k + i - 1] + dx[i % m]
    nc = m + k
    A = np.zeros((m, m))
    for i in range(m):
        span = _span(knots, k, nc, x[i])
        values = _basis_derivatives(knots, k, span, x[i], 0)[0]
        for j, b in zip(range(span - k, span + 1), values):
            A[i, j % m] = A[i, j % m] + b
    c = _solve(A, P[:m])
    return knots, np.concatenate([c, c[np.arange(k) % m]])


def derivative(knots: np.ndarray, coef: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, int]:
    """The first derivative of the B-spline (knots, coef (n, 2), degree k):
    knots[1:-1], k (c[i+1] - c[i]) / (t[i+k+1] - t[i+1]), degree k - 1."""
    n = len(knots) - k - 1
    c = coef[:n]
    span = knots[k + 1 : k + n] - knots[1:n]
    with np.errstate(divide="ignore", invalid="ignore"):
        dc = np.where(span[:, None] > 0, (c[1:] - c[:-1]) * (float(k) / span)[:, None], 0.0)
    return knots[1:-1], dc, k - 1
