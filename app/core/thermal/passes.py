"""When each cell was passed: a pass map that also keeps the time of every pass.

`TimedPassMap` counts exactly like `app.core.passmap.PassMap` (it is one) and records, for each
cell that a frame step sweeps, the time of that step. `pass_table()` gives every pass as a row
(ix, iy, pass number 1.., time): the simulator uses it for the temperature truth, the thermal
recorder for the moments it carries each cell's temperature to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.core.passmap import PassMap, PassMapConfig


@dataclass(frozen=True)
class PassTable:
    """Every pass of every cell, sorted by cell then time."""

    ix: np.ndarray  # int64 global cell indices (centre = ix * cell_size_m)
    iy: np.ndarray
    number: np.ndarray  # int32, 1 = the cell's first pass
    time_s: np.ndarray  # float64
    cell_size_m: float

    def __len__(self) -> int:
        return int(self.ix.size)

    @property
    def x_m(self) -> np.ndarray:
        return self.ix * self.cell_size_m

    @property
    def y_m(self) -> np.ndarray:
        return self.iy * self.cell_size_m


class TimedPassMap(PassMap):
    """A PassMap whose `update_at(t, x, y, heading)` also records when cells are passed."""

    def __init__(self, config: PassMapConfig = PassMapConfig()) -> None:
        super().__init__(config)
        self._now = 0.0
        self._ix: list[np.ndarray] = []
        self._iy: list[np.ndarray] = []
        self._t: list[np.ndarray] = []

    def reset(self) -> None:
        super().reset()
        self._ix.clear()
        self._iy.clear()
        self._t.clear()

    def update_at(self, time_s: float, x_m: float, y_m: float, heading_deg: float) -> None:
        self._now = float(time_s)
        self.update(x_m, y_m, heading_deg)

    def _add(self, ix: np.ndarray, iy: np.ndarray) -> None:
        super()._add(ix, iy)
        self._ix.append(np.asarray(ix, np.int64).copy())
        self._iy.append(np.asarray(iy, np.int64).copy())
        self._t.append(np.full(len(ix), self._now))

    def pass_table(self) -> PassTable:
        c = self.config.cell_size_m
        if not self._ix:
            e = np.empty(0, np.int64)
            return PassTable(e, e.copy(), np.empty(0, np.int32), np.empty(0), c)
        ix = np.concatenate(self._ix)
        iy = np.concatenate(self._iy)
        t = np.concatenate(self._t)
        order = np.lexsort((t, ix, iy))
        ix, iy, t = ix[order], iy[order], t[order]
        new = np.ones(ix.size, bool)
        new[1:] = (ix[1:] != ix[:-1]) | (iy[1:] != iy[:-1])
        start = np.flatnonzero(new)
        group_start = start[np.cumsum(new) - 1]
        number = (np.arange(ix.size) - group_start + 1).astype(np.int32)
        return PassTable(ix, iy, number, t, c)


def pass_table_from_trajectory(times, xs, ys, headings, config: PassMapConfig) -> PassTable:
    pm = TimedPassMap(config)
    for t, x, y, h in zip(
        np.asarray(times, float).tolist(),
        np.asarray(xs, float).tolist(),
        np.asarray(ys, float).tolist(),
        np.asarray(headings, float).tolist(),
    ):
        pm.update_at(t, x, y, h)
    return pm.pass_table()
