"""The progressive replay of a recorded job, without Qt: where the roller was at any sample and
what the pass map looked like then.

The archive stores only the final pass map of each zone. `Replay.grid_at(i)` rebuilds the map of
sample i's zone from the zone's first sample up to i with the same `PassMap` the live run used,
so it equals what the operator saw at that moment. Going forward it only adds the new poses;
going back (or to another zone) it starts the zone again. At the zone's last sample it returns
the stored map, so the end of a replay is exactly the archived result.

The archive form drives a `Replay` from its slider and play timer; tests drive it directly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.core.archive.records import Samples
from app.core.passmap import PassGrid, PassMap, PassMapConfig

# Moving forward by more poses than this is treated like a jump: worth a short debounce.
CHEAP_FORWARD_POSES = 3000


@dataclass(frozen=True)
class ReplayPose:
    """One sample of the replay, as the form shows it."""

    index: int
    frame: int
    zone: int
    time_s: float
    elapsed_s: float  # since the job's first sample
    total_s: float  # the job's length
    x_m: float
    y_m: float
    heading_deg: float
    speed_m_s: float
    n_features: int
    confidence: float
    zone_first: int  # index of the first sample of this zone

    @property
    def has_position(self) -> bool:
        return bool(np.isfinite([self.x_m, self.y_m, self.heading_deg]).all())


class Replay:
    """Replay over one job's samples, with the stored final map of each zone."""

    def __init__(self, samples: Samples, grids: dict[int, PassGrid], config: PassMapConfig):
        self.samples = samples
        self.grids = grids
        self.config = config
        self._pm: PassMap | None = None  # pass map of _zone, built up to sample _upto
        self._zone: int | None = None
        self._upto = -1

    def __len__(self) -> int:
        return len(self.samples)

    def clamp(self, index: int) -> int:
        return int(np.clip(index, 0, max(0, len(self) - 1)))

    def zone_first(self, zone: int) -> int:
        mask = self.samples.zone == zone
        return int(np.argmax(mask)) if mask.any() else 0

    def at_zone_end(self, index: int) -> bool:
        z = self.samples.zone
        return index >= len(z) - 1 or z[index + 1] != z[index]

    def pose(self, index: int) -> ReplayPose:
        s = self.samples
        i = self.clamp(index)
        zone = int(s.zone[i])
        return ReplayPose(
            index=i,
            frame=int(s.frame[i]),
            zone=zone,
            time_s=float(s.time_s[i]),
            elapsed_s=float(s.time_s[i] - s.time_s[0]),
            total_s=float(s.time_s[-1] - s.time_s[0]),
            x_m=float(s.x_m[i]),
            y_m=float(s.y_m[i]),
            heading_deg=float(s.heading_deg[i]),
            speed_m_s=float(s.speed_m_s[i]),
            n_features=int(s.n_features[i]),
            confidence=float(s.confidence[i]),
            zone_first=self.zone_first(zone),
        )

    def is_cheap(self, index: int, progressive: bool = True) -> bool:
        """`grid_at(index)` only adds a few poses to the map built so far (or needs none)."""
        if not progressive or self.at_zone_end(index):
            return True
        return (
            self._pm is not None
            and self._zone == int(self.samples.zone[index])
            and self._upto <= index < self._upto + CHEAP_FORWARD_POSES
        )

    def grid_at(self, index: int, progressive: bool = True) -> PassGrid | None:
        """The pass map of sample `index`'s zone as it was at that sample (progressive), or the
        zone's stored final map (not progressive, or at the zone's last sample)."""
        if len(self) == 0:
            return None
        s = self.samples
        i = self.clamp(index)
        zone = int(s.zone[i])
        if not progressive or self.at_zone_end(i):
            self._pm, self._zone, self._upto = None, None, -1
            return self.grids.get(zone)
        if self._pm is None or self._zone != zone or i < self._upto:
            self._pm = PassMap(self.config)
            self._zone = zone
            self._upto = self.zone_first(zone) - 1
        a = self._upto + 1
        if i >= a:
            self._pm.update_many(s.x_m[a : i + 1], s.y_m[a : i + 1], s.heading_deg[a : i + 1])
            self._upto = i
        return self._pm.grid()

    def index_after(self, start_index: int, elapsed_s: float, speed: float = 1.0) -> int:
        """The sample a playback started at `start_index` has reached after `elapsed_s` seconds
        of wall time at `speed` times real time (never before the start)."""
        s = self.samples
        start = self.clamp(start_index)
        target_t = s.time_s[start] + max(0.0, elapsed_s) * max(speed, 0.0)
        i = int(np.searchsorted(s.time_s, target_t, side="right") - 1)
        return self.clamp(max(i, start))
