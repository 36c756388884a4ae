"""The standard pass-count colours (white, red to green, purple when over-rolled) and RGB rendering."""

from __future__ import annotations

import numpy as np

from app.core.passmap.grid import PassGrid

# ---------------------------------------------------------------------- colours
WHITE = (255, 255, 255)
OVER_ROLLED = (128, 50, 200)  # purple: beyond required + margin
_RAMP = (  # (position 0..1 from first pass to required, RGB)
    (0.0, (215, 30, 30)),
    (0.35, (245, 130, 25)),
    (0.7, (245, 215, 40)),
    (1.0, (30, 160, 60)),
)


def pass_colour(count: int, required_passes: int, over_margin: int = 2) -> tuple[int, int, int]:
    """Display colour of one pass count (the legend uses it too)."""
    if count <= 0:
        return WHITE
    if count > required_passes + over_margin:
        return OVER_ROLLED
    if count >= required_passes:
        return _RAMP[-1][1]
    t = 0.0 if required_passes <= 1 else (count - 1) / (required_passes - 1)
    for (p0, c0), (p1, c1) in zip(_RAMP, _RAMP[1:]):
        if t <= p1:
            f = (t - p0) / (p1 - p0)
            return tuple(int(round(a + f * (b - a))) for a, b in zip(c0, c1))  # type: ignore[return-value]
    return _RAMP[-1][1]


def colour_table(required_passes: int, over_margin: int = 2) -> np.ndarray:
    """(required + margin + 2, 3) uint8: row k = colour of count k; the last row = over-rolled."""
    n = required_passes + over_margin + 2
    return np.array([pass_colour(k, required_passes, over_margin) for k in range(n)], np.uint8)


def grid_to_rgb(grid: PassGrid, required_passes: int, over_margin: int = 2) -> np.ndarray:
    """HxWx3 uint8 picture of the counts; row 0 = LARGEST y (forward up), white never rolled."""
    lut = colour_table(required_passes, over_margin)
    idx = np.clip(np.asarray(grid.counts), 0, len(lut) - 1)
    return np.ascontiguousarray(lut[idx][::-1])
