"""When each cell was passed: a pass map that also keeps the time of every pass, per zone.

`TimedPassMap` counts exactly like `app.core.passmap.PassMap` (it is one) and records, for each
cell that a frame step sweeps, the time of that step. `pass_table()` gives every pass as a row
(ix, iy, pass number 1.., time): the simulator uses it for the temperature truth, the thermal
recorder for the moments it carries each cell's temperature to.

Zones: `reset()` starts a new rolling zone like PassMap's (the counts restart) but the finished
zone's passes stay readable (`pass_table(zone)`), so a JobRun that resets its pass map on a
`new_zone` request and the thermal recorder that shares that very map agree on every zone.

Time: `update_at(t, ...)` stamps the step's passes with t. A map fed by someone else's plain
`update()` (the job's pass map, shared with the thermal recorder) holds its new passes as
pending until `stamp(t)` gives them the frame's time; `pass_table()` shows stamped passes only.
Every change and every read of the records happens under `lock` (the recorder's), so another
thread can take a table while the worker feeds poses.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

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


class _Records:
    """One zone's passes: chunks of (ix, iy, t); chunks are never changed once appended."""

    def __init__(self) -> None:
        self.ix: list[np.ndarray] = []
        self.iy: list[np.ndarray] = []
        self.t: list[np.ndarray] = []
        self.rows = 0

    def add(self, ix: np.ndarray, iy: np.ndarray, t: float) -> None:
        self.ix.append(ix)
        self.iy.append(iy)
        self.t.append(np.full(ix.size, t))
        self.rows += int(ix.size)

    def snapshot(self) -> tuple[list, list, list]:
        return list(self.ix), list(self.iy), list(self.t)


class TimedPassMap(PassMap):
    """A PassMap whose `update_at(t, x, y, heading)` also records when cells are passed."""

    def __init__(self, config: PassMapConfig = PassMapConfig(), lock: Any = None) -> None:
        self.lock = lock if lock is not None else threading.RLock()
        self._zones: list[_Records] = [_Records()]
        self._pending: list[tuple[np.ndarray, np.ndarray]] = []
        self._last_time = 0.0
        super().__init__(config)

    @property
    def zone(self) -> int:
        """The current zone, 1, 2, ... (one more with every reset)."""
        return len(self._zones)

    def reset(self) -> None:
        """A new zone: the counts restart; the finished zone's passes are kept."""
        with self.lock:
            super().reset()
            if self._pending:  # passes no frame time was given for: the last one known
                self.stamp(self._last_time)
            self._zones.append(_Records())

    def update_at(self, time_s: float, x_m: float, y_m: float, heading_deg: float) -> None:
        with self.lock:
            self.update(x_m, y_m, heading_deg)
            self.stamp(time_s)

    def stamp(self, time_s: float) -> None:
        """Give the passes added since the last stamp the time `time_s`."""
        with self.lock:
            t = float(time_s)
            self._last_time = t
            rec = self._zones[-1]
            for ix, iy in self._pending:
                rec.add(ix, iy, t)
            self._pending.clear()

    def _add(self, ix: np.ndarray, iy: np.ndarray) -> None:
        with self.lock:
            super()._add(ix, iy)
            self._pending.append((np.asarray(ix, np.int64).copy(), np.asarray(iy, np.int64).copy()))

    def rows(self, zone: int | None = None) -> int:
        """How many stamped passes `zone` (None: the current one) holds (0 for no such zone)."""
        with self.lock:
            z = self.zone if zone is None else int(zone)
            return self._zones[z - 1].rows if 1 <= z <= len(self._zones) else 0

    def pass_table(self, zone: int | None = None) -> PassTable:
        """The passes of `zone` (None: the current one; an empty table for no such zone)."""
        c = self.config.cell_size_m
        with self.lock:
            z = self.zone if zone is None else int(zone)
            ok = 1 <= z <= len(self._zones)
            chunks = self._zones[z - 1].snapshot() if ok else ([], [], [])
        if not chunks[0]:
            e = np.empty(0, np.int64)
            return PassTable(e, e.copy(), np.empty(0, np.int32), np.empty(0), c)
        ix, iy, t = (np.concatenate(part) for part in chunks)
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
