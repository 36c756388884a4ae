"""Whole trajectories as jobs: an imported or simulated run stored through the live recorder,
and a synthetic back-and-forth rolling pattern for demos and tests."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from app.core.archive.db import ArchiveError
from app.core.archive.records import JobInfo

if TYPE_CHECKING:
    from app.core.archive.store import Archive


@dataclass(frozen=True)
class _Pose:
    index: int
    time_s: float
    x_m: float
    y_m: float
    heading_deg: float
    speed_m_s: float
    distance_m: float
    n_features: int = 0
    confidence: float = 1.0
    low_confidence: bool = False
    status: str = "imported"


def record_trajectory(
    archive: Archive,
    name: str,
    time_s: np.ndarray,
    x_m: np.ndarray,
    y_m: np.ndarray,
    heading_deg: np.ndarray,
    n_features: np.ndarray | None = None,
    confidence: np.ndarray | None = None,
    zone_starts: tuple[int, ...] = (),
    status: str = "complete",
    **metadata: Any,
) -> JobInfo:
    """Store a whole trajectory (an imported or simulated run) as a job, through the same
    recorder a live run uses, with the pass map of every zone computed from the poses.

    zone_starts: sample indices where a new rolling zone begins.
    """
    from app.core.passmap import PassMapConfig, passmap_from_trajectory

    t = np.asarray(time_s, dtype=float)
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    h = np.asarray(heading_deg, dtype=float)
    if not (t.size == x.size == y.size == h.size) or t.size == 0:
        raise ArchiveError(
            "A trajectory needs equally long, non-empty time, x, y and heading arrays."
        )
    base = PassMapConfig()
    config = PassMapConfig(
        cell_size_m=float(metadata.get("cell_size_m") or base.cell_size_m),
        roller_width_m=float(metadata.get("roller_width_m") or base.roller_width_m),
        required_passes=int(metadata.get("required_passes") or base.required_passes),
        reference_offset_m=float(metadata.get("reference_offset_m") or 0.0),
    )
    metadata.setdefault("cell_size_m", config.cell_size_m)
    metadata.setdefault("roller_width_m", config.roller_width_m)
    metadata.setdefault("required_passes", config.required_passes)
    step = np.hypot(np.diff(x), np.diff(y))
    dist = np.concatenate([[0.0], np.cumsum(step)])
    dt = np.diff(t)
    speed = np.concatenate([[0.0], np.divide(step, dt, out=np.zeros_like(step), where=dt > 0)])
    bounds = sorted({0, *(int(i) for i in zone_starts if 0 < int(i) < t.size), t.size})
    recorder = archive.start_job(name, **metadata)
    try:
        recorder.on_event("start", str(metadata.get("source", "trajectory")))
        for zone_index, (a, b) in enumerate(zip(bounds, bounds[1:]), start=1):
            if zone_index > 1:
                recorder.on_event("new_zone", f"zone {zone_index}")
            for i in range(a, b):
                recorder.on_frame(
                    _Pose(
                        index=i,
                        time_s=float(t[i]),
                        x_m=float(x[i]),
                        y_m=float(y[i]),
                        heading_deg=float(h[i]),
                        speed_m_s=float(speed[i]),
                        distance_m=float(dist[i]),
                        n_features=int(n_features[i]) if n_features is not None else 0,
                        confidence=float(confidence[i]) if confidence is not None else 1.0,
                        low_confidence=bool(confidence is not None and confidence[i] < 0.3),
                    )
                )
            pm = passmap_from_trajectory(x[a:b], y[a:b], h[a:b], config)
            recorder.on_passmap(zone_index, pm.grid(), pm.statistics())
        recorder.on_event("stop", status)
        recorder.close(status)
    except BaseException:
        recorder.close("failed")
        raise
    return archive.get_job(recorder.job_id)


def synthetic_pattern(
    pass_length_m: float = 30.0,
    lanes: int = 2,
    passes_per_lane: int = 4,
    lane_shift_m: float = 1.8,
    speed_m_s: float = 1.4,
    fps: float = 15.0,
) -> dict[str, np.ndarray]:
    """A back-and-forth rolling pattern (forward, reverse, ...) over `lanes` side-by-side strips:
    the ground truth for demos and tests when no simulated scene is at hand."""
    xs, ys, ts = [], [], []
    step = speed_m_s / fps
    n_leg = max(2, int(round(pass_length_m / step)))
    t, x, y = 0.0, 0.0, 0.0
    for lane in range(lanes):
        for _p in range(passes_per_lane):
            end = pass_length_m if y < pass_length_m / 2 else 0.0  # drive to the other end
            start = y
            for k in range(n_leg):
                y = start + (end - start) * k / (n_leg - 1)
                xs.append(x)
                ys.append(y)
                ts.append(t)
                t += 1 / fps
        if lane < lanes - 1:
            # shift sideways where the last pass ended: a short diagonal
            for _k in range(int(fps * 2)):
                x += lane_shift_m / (fps * 2)
                xs.append(x)
                ys.append(y)
                ts.append(t)
                t += 1 / fps
    x_arr, y_arr = np.array(xs), np.array(ys)
    wobble = 0.05 * np.sin(np.arange(x_arr.size) / 20.0)
    return {
        "time_s": np.array(ts),
        "x_m": x_arr + wobble,
        "y_m": y_arr,
        "heading_deg": np.zeros(x_arr.size),  # reversing keeps the heading (DESIGN.md)
    }
