"""The small robust statistics the per-frame fits use."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.vo.robust import inverse_small, median, median_rows, trimmed_lstsq


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 10, 101])
def test_medians_agree_with_numpy(n):
    rng = np.random.default_rng(n)
    x = rng.normal(size=n)
    assert median(x) == pytest.approx(float(np.median(x)), abs=1e-15)
    pts = rng.normal(size=(n, 2))
    assert np.allclose(median_rows(pts), np.median(pts, axis=0))


def test_median_of_nothing_is_nan():
    assert math.isnan(median(np.zeros(0)))
    assert np.isnan(median_rows(np.zeros((0, 2)))).all()


def test_trimmed_lstsq_ignores_outliers_and_reports_its_errors():
    rng = np.random.default_rng(3)
    n = 200
    a = np.column_stack([np.ones(n), rng.uniform(-1, 1, n)])
    truth = np.array([0.5, -2.0])
    noise = 0.01
    d = a @ truth + rng.normal(0, noise, n)
    d[:15] += 1.0  # gross outliers
    coef, se, keep = trimmed_lstsq(a, d)
    assert coef == pytest.approx(truth, abs=4 * noise / math.sqrt(n) * 3)
    assert not keep[:15].any() and keep[15:].mean() > 0.95
    # the standard errors match the noise: sigma / sqrt(n) for the mean
    assert se[0] == pytest.approx(noise / math.sqrt(n - 15), rel=0.25)
    # too few points or degenerate columns: no answer rather than a wild one
    assert trimmed_lstsq(a[:3], d[:3]) is None
    assert trimmed_lstsq(np.column_stack([np.ones(n), np.ones(n)]), d) is None


@pytest.mark.parametrize("m", [2, 3, 4])
def test_small_inverse_agrees_with_lapack_and_refuses_singular_matrices(m):
    rng = np.random.default_rng(m)
    a = rng.normal(size=(m, m)) + m * np.eye(m)
    assert inverse_small(a) == pytest.approx(np.linalg.inv(a), rel=1e-12, abs=1e-12)
    assert inverse_small(np.zeros((m, m))) is None


@pytest.mark.parametrize("m", [2, 3])
def test_small_inverse_of_a_matrix_with_repeated_rows_is_none(m):
    a = np.arange(1.0, m * m + 1).reshape(m, m)
    a[-1] = a[0]
    assert inverse_small(a) is None
    assert inverse_small(np.full((m, m), np.nan)) is None
