"""Small robust statistics for the per-frame fits (a few hundred points each).

numpy's general `median` costs tens of microseconds in checks and copies for the arrays the
tracker has; these do the same sums for a fraction of that, which matters at 400 frames a
second.
"""

from __future__ import annotations

import numpy as np


def median(x: np.ndarray) -> float:
    """Median of a 1-D array (NaN when empty), by partial sorting."""
    a = np.asarray(x, np.float64).ravel()
    n = a.size
    if n == 0:
        return float("nan")
    k = n // 2
    if n % 2:
        return float(np.partition(a, k)[k])
    part = np.partition(a, (k - 1, k))
    return 0.5 * float(part[k - 1] + part[k])


def median_rows(x: np.ndarray) -> np.ndarray:
    """Column-wise median of an (N, M) array (the median point of N points)."""
    a = np.asarray(x, np.float64)
    n = a.shape[0]
    if n == 0:
        return np.full(a.shape[1], np.nan)
    k = n // 2
    if n % 2:
        return np.partition(a, k, axis=0)[k]
    part = np.partition(a, (k - 1, k), axis=0)
    return 0.5 * (part[k - 1] + part[k])


def trimmed_lstsq(
    a: np.ndarray, d: np.ndarray, rounds: int = 2, k: float = 3.0, min_keep: int = 6
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Least squares a @ coef = d with outliers trimmed at k robust sigmas, `rounds` times.

    Returns (coef, standard errors of coef, kept mask), or None when too few points are left
    or the columns are degenerate. The standard errors come from the kept residuals' scatter,
    so they grow on a frame where the measurement is poor (fewer, noisier features)."""
    n, m = a.shape
    if n < max(min_keep, m + 2):
        return None
    keep = np.ones(n, bool)
    try:
        for r in range(rounds + 1):
            ak = a[keep]
            ata = ak.T @ ak
            coef = np.linalg.solve(ata, ak.T @ d[keep])
            res = d - a @ coef
            if r == rounds:
                break
            s = 1.4826 * median(np.abs(res[keep])) + 1e-7
            keep = np.abs(res) < k * s
            if keep.sum() < max(min_keep, m + 2):
                return None
        dof = max(int(keep.sum()) - m, 1)
        var = float(np.sum(res[keep] ** 2)) / dof
        cov = np.linalg.inv(ata) * var
    except np.linalg.LinAlgError:
        return None
    return coef, np.sqrt(np.maximum(np.diag(cov), 0.0)), keep
