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


def inverse_small(m: np.ndarray) -> np.ndarray | None:
    """Inverse of a 2x2 or 3x3 matrix by cofactors (None when singular): the general LAPACK
    call costs more in its checks than the arithmetic of so small a matrix."""
    if m.shape == (2, 2):
        (a, b), (c, d) = m.tolist()
        det = a * d - b * c
        if det == 0.0 or not np.isfinite(det):
            return None
        return np.array([[d, -b], [-c, a]]) / det
    if m.shape == (3, 3):
        (a, b, c), (d, e, f), (g, h, i) = m.tolist()
        co = [e * i - f * h, c * h - b * i, b * f - c * e]
        det = a * co[0] + d * co[1] + g * co[2]
        if det == 0.0 or not np.isfinite(det):
            return None
        return (
            np.array(
                [
                    co,
                    [f * g - d * i, a * i - c * g, c * d - a * f],
                    [d * h - e * g, b * g - a * h, a * e - b * d],
                ]
            )
            / det
        )
    try:
        return np.linalg.inv(m)
    except np.linalg.LinAlgError:
        return None


def trimmed_lstsq(
    a: np.ndarray, d: np.ndarray, rounds: int = 2, k: float = 3.0, min_keep: int = 6
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Least squares a @ coef = d with outliers trimmed at k robust sigmas, `rounds` times.

    Returns (coef, standard errors of coef, kept mask), or None when too few points are left
    or the columns are degenerate. The standard errors come from the kept residuals' scatter,
    so they grow on a frame where the measurement is poor (fewer, noisier features)."""
    n, m = a.shape
    need = max(min_keep, m + 2)
    if n < need:
        return None
    at = np.ascontiguousarray(a.T)  # (m, n): the sums below are row products
    d = np.asarray(d, np.float64)
    keep = np.ones(n, bool)
    ak, dk = at, d
    for r in range(rounds + 1):
        inv = inverse_small(ak @ ak.T)
        if inv is None:
            return None
        coef = inv @ (ak @ dk)
        res = d - coef @ at
        if r == rounds:
            break
        s = 1.4826 * median(np.abs(res[keep])) + 1e-7
        keep = np.abs(res) < k * s
        if np.count_nonzero(keep) < need:
            return None
        ak, dk = at[:, keep], d[keep]
    assert inv is not None
    rk = res[keep]
    dof = max(int(np.count_nonzero(keep)) - m, 1)
    var = float(rk @ rk) / dof
    return coef, np.sqrt(np.maximum(np.diag(inv), 0.0) * var), keep
