"""Statistics of a pass grid (areas under, at and over the required passes) and grid comparison."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.core.passmap.grid import PassGrid, PassMapError


@dataclass(frozen=True)
class PassMapStats:
    area_rolled_m2: float
    pct_below: float  # of the rolled area: 1 .. required-1 passes
    pct_at: float  # required .. required + over_margin
    pct_above: float  # over-rolled: > required + over_margin
    histogram: dict[int, int]  # pass count -> number of cells (counts >= 1 only)
    cells_rolled: int
    required_passes: int
    over_margin: int = 2
    cell_size_m: float = 0.1


def grid_statistics(grid: PassGrid, required_passes: int, over_margin: int = 2) -> PassMapStats:
    """Coverage figures of a grid (the same numbers `PassMap.statistics` gives)."""
    counts = np.asarray(grid.counts)
    rolled = counts[counts > 0]
    n = int(rolled.size)
    values, freq = np.unique(rolled, return_counts=True)
    histogram = {int(v): int(f) for v, f in zip(values, freq)}
    if n:
        below = int(np.count_nonzero(rolled < required_passes))
        above = int(np.count_nonzero(rolled > required_passes + over_margin))
        at = n - below - above
        pct = (100.0 * below / n, 100.0 * at / n, 100.0 * above / n)
    else:
        pct = (0.0, 0.0, 0.0)
    return PassMapStats(
        area_rolled_m2=n * grid.cell_size_m**2,
        pct_below=pct[0],
        pct_at=pct[1],
        pct_above=pct[2],
        histogram=histogram,
        cells_rolled=n,
        required_passes=int(required_passes),
        over_margin=int(over_margin),
        cell_size_m=grid.cell_size_m,
    )


def compare_grids(truth: PassGrid, estimate: PassGrid) -> tuple[float, float]:
    """(% of truth-rolled cells with the exact count, % within +-1), cells aligned by position.

    When the truth rolled nothing: (100, 100) if the estimate rolled nothing either, else (0, 0).
    """
    if not math.isclose(truth.cell_size_m, estimate.cell_size_m, rel_tol=1e-9):
        raise PassMapError(
            f"Cannot compare pass maps with different cell sizes ({truth.cell_size_m} m and "
            f"{estimate.cell_size_m} m); compute both with the same cell size."
        )
    t = np.asarray(truth.counts)
    rr, cc = np.nonzero(t)
    if rr.size == 0:
        return (100.0, 100.0) if not np.any(estimate.counts) else (0.0, 0.0)
    tix0, tiy0 = truth.index_origin()
    eix0, eiy0 = estimate.index_origin()
    er = rr + (tiy0 - eiy0)
    ec = cc + (tix0 - eix0)
    e = np.asarray(estimate.counts)
    inside = (er >= 0) & (er < e.shape[0]) & (ec >= 0) & (ec < e.shape[1])
    est = np.zeros(rr.size, dtype=np.int64)
    est[inside] = e[er[inside], ec[inside]]
    diff = np.abs(est - t[rr, cc])
    n = rr.size
    return 100.0 * np.count_nonzero(diff == 0) / n, 100.0 * np.count_nonzero(diff <= 1) / n
