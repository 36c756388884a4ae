"""Inputs and outputs of a tracking job run from files (the `track` and `bench` commands).

* A simulator folder (`setup.json` beside `video.avi`) carries its own ground-plane picks;
  `ground_from_setup` builds the homography from them exactly as the homography form would.
* `TrajectoryCsvWriter` is a `Recorder` that streams one CSV row per frame to a temporary file
  and renames it into place when the run ends, so the file is never half-written and the
  memory stays flat however long the run is. Columns: DESIGN.md's `frame,time_s,x_m,y_m,
  heading_deg`, then the frame's motion, speed, distance, confidence and feature counts.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Any

from app.core.camera import CameraModel
from app.core.errors import RollerPathError
from app.core.fileio import WriteError, atomic_path
from app.core.trajectory import trajectory_header, trajectory_row

SETUP_FILE = "setup.json"


class JobInputError(RollerPathError):
    """A job's inputs (simulator setup, options) are unusable."""


def find_setup(spec: Any) -> Path | None:
    """The simulator `setup.json` that belongs to a source spec, if there is one."""
    if isinstance(spec, int) or spec is None:
        return None
    text = str(spec).strip()
    if text.isdigit():
        return None
    if text.lower() == "demo":
        from app.core.frames.sources import demo_video

        return _existing(demo_video().parent / SETUP_FILE)
    path = Path(text).expanduser()
    if path.is_dir():
        return _existing(path / SETUP_FILE)
    if path.is_file():
        return _existing(path.parent / SETUP_FILE)
    return None


def _existing(path: Path) -> Path | None:
    return path if path.is_file() else None


def load_setup(path: str | os.PathLike) -> dict:
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise JobInputError(f"The simulator setup file {path} cannot be read: {exc}") from exc
    if not isinstance(data, dict):
        raise JobInputError(f"The simulator setup file {path} is not a JSON object.")
    return data


def ground_from_setup(camera: CameraModel, setup: dict, where: str = SETUP_FILE):
    """The ground plane from a simulator setup's picks (NL, NR, FR, FL raw px) and distances."""
    from app.core.ground import ground_from_picks

    missing = [k for k in ("points_px", "lane_width_m", "d1_m", "d2_m", "d3_m") if k not in setup]
    if missing:
        raise JobInputError(f"{where} lacks {', '.join(missing)}; it is not a simulator setup.")
    return ground_from_picks(
        camera,
        setup["points_px"],
        setup["lane_width_m"],
        setup["d1_m"],
        setup["d2_m"],
        setup["d3_m"],
    )


class TrajectoryCsvWriter:
    """A Recorder writing DIR/trajectory.csv row by row, renamed into place on close."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._stack = contextlib.ExitStack()
        tmp = self._stack.enter_context(atomic_path(self.path))
        try:
            self._fh = open(tmp, "w", encoding="utf-8", newline="")  # noqa: SIM115
        except OSError as exc:
            self._stack.close()
            raise WriteError(f"Could not write {self.path}: {exc.strerror or exc}") from exc
        self._fh.write(trajectory_header())
        self.rows = 0
        self.closed = False

    def on_frame(self, result: Any) -> None:
        self._fh.write(trajectory_row(result))
        self.rows += 1

    def on_event(self, kind: str, message: str = "") -> None:
        pass

    def on_passmap(self, zone: int, grid: Any, stats: Any) -> None:
        pass

    def close(self, status: str) -> None:
        """Keep what was tracked whatever the status: a stopped run's rows are still true."""
        if self.closed:
            return
        self.closed = True
        self._fh.flush()
        with contextlib.suppress(OSError):
            os.fsync(self._fh.fileno())
        self._fh.close()
        self._stack.close()


class MultiRecorder:
    """Fan one run out to several recorders (archive + trajectory file)."""

    def __init__(self, *recorders: Any) -> None:
        self.recorders = [r for r in recorders if r is not None]

    def on_frame(self, result: Any) -> None:
        for r in self.recorders:
            r.on_frame(result)

    def on_event(self, kind: str, message: str = "") -> None:
        for r in self.recorders:
            r.on_event(kind, message)

    def on_passmap(self, zone: int, grid: Any, stats: Any) -> None:
        for r in self.recorders:
            r.on_passmap(zone, grid, stats)

    def close(self, status: str) -> None:
        errors = []
        for r in self.recorders:
            try:
                r.close(status)
            except Exception as exc:  # noqa: BLE001 - close the others, then report
                errors.append(exc)
        if errors:
            raise errors[0]


def stats_dict(stats: Any) -> dict:
    return {
        "area_rolled_m2": round(float(stats.area_rolled_m2), 3),
        "cells_rolled": int(stats.cells_rolled),
        "required_passes": int(stats.required_passes),
        "pct_below": round(float(stats.pct_below), 2),
        "pct_at": round(float(stats.pct_at), 2),
        "pct_above": round(float(stats.pct_above), 2),
        "histogram": {str(k): int(v) for k, v in sorted(stats.histogram.items())},
    }
