"""What the archive hands out: a job's record (`JobInfo`), its samples and its events.

All three are frozen dataclasses read from the file; nothing here touches the database. The
JSON helpers turn numpy values, paths and dataclasses into text for the `extra` and `job_meta`
columns.

Job details that QC reports print are plain `JobInfo` fields: `project`, `lot`, `lift` (int or
None), `lane`, `mix`, `roller` (the roller's ID), `operator`, `site`, `time_zone` (IANA name
such as "America/Chicago", or "" when not known), `recorded_at` (when the video was recorded,
epoch seconds UTC, or None) as opposed to `started_at` (when it was processed), and
`recorded_at_guessed` (True when the program guessed it from the file's modification time).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from app.core.trajectory import POSE_COLUMNS

STATUSES = ("recording", "complete", "interrupted", "stopped", "failed")
FINAL_STATUSES = ("complete", "stopped", "failed", "interrupted")
# the job details a user enters (app.core.archive.details checks them)
DETAIL_FIELDS = (
    "site",
    "project",
    "lot",
    "lane",
    "mix",
    "roller",
    "operator",
    "notes",
    "lift",
    "time_zone",
    "recorded_at",
    "recorded_at_guessed",
)

# the per-frame samples kept: the pose columns of DESIGN.md (app.core.trajectory) with the
# zone after the frame number, then what the tracker measured
SAMPLE_FIELDS = (
    POSE_COLUMNS[0],
    "zone",
    *POSE_COLUMNS[1:],
    "speed_m_s",
    "distance_m",
    "n_features",
    "confidence",
    "low_confidence",
)


def iso_utc(epoch: float | None) -> str:
    if not epoch:
        return ""
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(epoch)) + "Z"


def maybe_json(text: str) -> Any:
    try:
        return json.loads(text)
    except (ValueError, TypeError):
        return text


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    if isinstance(obj, set | tuple):
        return list(obj)
    return repr(obj)


def to_json(obj: Any, allow_nan: bool = True) -> str:
    """JSON text of `obj` (numpy values, paths, dataclasses, sets and tuples converted)."""
    return json.dumps(obj, default=_json_default, sort_keys=True, allow_nan=allow_nan)


def finite_or(value: Any, default: float | None = None) -> float | None:
    """`value` as a finite float, else `default` (None, text, NaN and infinity all fall back)."""
    if value is None:
        return default
    try:
        out = float(value)
    except (TypeError, ValueError):
        return default
    return out if math.isfinite(out) else default


@dataclass(frozen=True)
class JobInfo:
    id: int
    name: str
    status: str
    site: str = ""
    roller: str = ""
    operator: str = ""
    notes: str = ""
    created_at: float = 0.0
    started_at: float | None = None
    ended_at: float | None = None
    heartbeat_at: float | None = None
    lane_width_m: float | None = None
    roller_width_m: float | None = None
    required_passes: int | None = None
    cell_size_m: float | None = None
    reference_offset_m: float | None = None
    calibration: str = ""
    homography: str = ""
    preset: str = ""
    software_version: str = ""
    source: str = ""
    frames: int = 0
    distance_m: float = 0.0
    duration_s: float = 0.0
    writer_pid: int | None = None
    writer_host: str | None = None
    extra: dict = field(default_factory=dict)
    project: str = ""
    lot: str = ""
    lift: int | None = None
    lane: str = ""
    mix: str = ""
    time_zone: str = ""
    recorded_at: float | None = None
    recorded_at_guessed: bool = False

    @property
    def started_iso(self) -> str:
        return iso_utc(self.started_at or self.created_at)

    @property
    def ended_iso(self) -> str:
        return iso_utc(self.ended_at) if self.ended_at else ""

    @property
    def recorded_iso(self) -> str:
        """When the video was recorded (UTC), or "" when nobody said."""
        return iso_utc(self.recorded_at) if self.recorded_at else ""

    def details(self) -> dict[str, Any]:
        """The job details a user enters (project, lot, lift ...), as stored."""
        return {k: getattr(self, k) for k in DETAIL_FIELDS}

    def settings(self) -> dict:
        """The job's tracking settings, to start a new run with the same ones."""
        keys = (
            "lane_width_m",
            "roller_width_m",
            "required_passes",
            "cell_size_m",
            "reference_offset_m",
            "preset",
            "site",
            "roller",
            "operator",
            "source",
        )
        out = {k: getattr(self, k) for k in keys if getattr(self, k) not in (None, "")}
        for key in ("calibration", "homography"):
            text = getattr(self, key)
            if text:
                out[key] = maybe_json(text)
        out.update({k: v for k, v in self.extra.items() if k not in out})
        return out

    def summary(self) -> dict:
        """What `archive list --json` prints for a job."""
        return {
            "id": self.id,
            "name": self.name,
            "status": self.status,
            "frames": self.frames,
            "distance_m": round(self.distance_m, 3),
            "duration_s": round(self.duration_s, 3),
            "started": self.started_iso,
            "site": self.site,
            "project": self.project,
            "lot": self.lot,
            "lift": self.lift,
            "recorded": self.recorded_iso,
            "recorded_guessed": self.recorded_at_guessed,
        }

    def as_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["started"] = self.started_iso
        out["ended"] = self.ended_iso
        out["recorded"] = self.recorded_iso
        for key in ("calibration", "homography"):
            out[key] = maybe_json(out[key]) if out[key] else None
        return out


@dataclass(frozen=True)
class Samples:
    """A job's per-frame trajectory, one numpy array per column (all the same length)."""

    frame: np.ndarray
    zone: np.ndarray
    time_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    heading_deg: np.ndarray
    speed_m_s: np.ndarray
    distance_m: np.ndarray
    n_features: np.ndarray
    confidence: np.ndarray
    low_confidence: np.ndarray
    status: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.frame.shape[0])


@dataclass(frozen=True)
class Event:
    time_s: float
    frame: int
    kind: str
    message: str
    wall_time: float | None = None
