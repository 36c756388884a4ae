"""The state of a live run as a viewer sees it, applied update by update (Qt-free).

The tracking form shows a `JobRun` while it runs in another thread. `LiveRun` holds what the
form shows and applies each incoming `JobUpdate` to it: the path of each zone (a growing numpy
buffer, no list-to-array per redraw), the newest result and the newest result with a camera
image, the zone's statistics and latest grid, the counters, the events and the paused flag.
`apply(update)` returns a `LiveChange` saying what changed, so the form only decides how to
show it (banner texts, buttons) and when to redraw.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.core.passmap import PassGrid, PassMapStats


class PoseTrack:
    """x, y, heading per frame, in a growing numpy buffer (no list-to-array per redraw)."""

    def __init__(self) -> None:
        self._buf = np.zeros((1024, 3))
        self._n = 0

    def append(self, x_m: float, y_m: float, heading_deg: float) -> None:
        if self._n == len(self._buf):
            self._buf = np.concatenate([self._buf, np.zeros_like(self._buf)])
        self._buf[self._n] = (x_m, y_m, heading_deg)
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def array(self) -> np.ndarray:
        return self._buf[: self._n]


@dataclass
class LiveChange:
    """What one update changed."""

    new_zone: bool = False  # the path and the map start afresh
    result: bool = False  # a frame was tracked
    grid: bool = False  # a new pass-map grid (and statistics) arrived
    paused: bool | None = None  # the run was paused (True) or resumed (False)
    event: Any = None  # a SourceEvent (camera lost, back, stalled, ended)
    final: bool = False  # the run's last update


@dataclass
class LiveRun:
    """A run's state for the viewer; `apply` each update in order."""

    zone: int = 1
    trajectories: dict[int, PoseTrack] = field(default_factory=lambda: {1: PoseTrack()})
    last_result: Any = None
    last_frame_result: Any = None  # the newest result that carries a camera image
    last_stats: PassMapStats | None = None
    last_grid: PassGrid | None = None  # of the current zone; None right after a new zone
    final_update: Any = None
    frames_done: int = 0
    frames_total: int | None = None
    fps: float = 0.0
    paused: bool = False
    events: list[tuple[str, str]] = field(default_factory=list)

    def apply(self, u: Any) -> LiveChange:
        change = LiveChange()
        if u.zone != self.zone:
            self.zone = u.zone
            self.trajectories.setdefault(u.zone, PoseTrack())
            self.last_grid = None
            change.new_zone = True
        r = u.result
        if r is not None:
            self.trajectories.setdefault(u.zone, PoseTrack()).append(r.x_m, r.y_m, r.heading_deg)
            self.last_result = r
            if getattr(r, "frame", None) is not None:
                self.last_frame_result = r
            change.result = True
        if u.event is not None:
            self.events.append((u.event.kind, u.event.message))
            change.event = u.event
        if u.paused != self.paused:
            self.paused = bool(u.paused)
            change.paused = self.paused
        self.last_stats = u.stats
        if u.grid is not None:
            self.last_grid = u.grid
            change.grid = True
        self.frames_done = u.frames_done
        self.frames_total = u.frames_total
        self.fps = u.fps
        if u.final:
            self.final_update = u
            change.final = True
        return change

    @property
    def distance_m(self) -> float:
        return float(getattr(self.last_result, "distance_m", 0.0) or 0.0)

    @property
    def fraction_done(self) -> float | None:
        """Share of the source tracked (None for a camera or a source of unknown length)."""
        if not self.frames_total:
            return None
        return min(1.0, self.frames_done / self.frames_total)

    @property
    def seconds_left(self) -> float | None:
        """Time left at the recent rate (None while unknown: a camera, or no rate yet)."""
        if not self.frames_total or self.fps <= 0:
            return None
        return max(0.0, (self.frames_total - self.frames_done) / self.fps)

    def progress_text(self) -> str:
        """'42 % · 388 frames/s · 1:05 left', or the frame count for a source of unknown
        length. The same words on the tracking form's bar and in its tests."""
        if self.fraction_done is None:
            return f"{self.frames_done} frames · {self.fps:.0f} frames/s"
        left = self.seconds_left
        eta = "time left unknown" if left is None else f"{_clock(left)} left"
        return f"{100 * self.fraction_done:.0f} % · {self.fps:.0f} frames/s · {eta}"

    def trajectory(self, zone: int | None = None) -> np.ndarray:
        """(N, 3) x_m, y_m, heading_deg of the frames received for a zone (default: current)."""
        track = self.trajectories.get(self.zone if zone is None else zone)
        return track.array().copy() if track is not None else np.zeros((0, 3))


def _clock(seconds: float) -> str:
    """h:mm:ss or m:ss."""
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"
