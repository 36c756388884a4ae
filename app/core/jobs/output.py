"""Inputs and outputs of a tracking job run from files (the `track` and `bench` commands).

* A simulator folder (`setup.json` beside `video.avi`) carries its own ground-plane picks;
  `ground_from_setup` builds the homography from them exactly as the homography form would.
* `FolderRecorder` keeps a run without the archive (when it cannot be opened): trajectory CSV
  and each zone's pass map (CSV + PNG) in `user_data_dir()/jobs/<timestamp>/`, written
  atomically when the run ends.
* `TrajectoryCsvWriter` is a `Recorder` that streams one CSV row per frame to a temporary file
  and renames it into place when the run ends, so the file is never half-written and the
  memory stays flat however long the run is. Columns: DESIGN.md's `frame,time_s,x_m,y_m,
  heading_deg`, then the frame's motion, speed, distance, confidence and feature counts.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import time
from pathlib import Path
from typing import Any

from app.core import paths
from app.core.camera import CameraModel
from app.core.errors import RollerPathError
from app.core.fileio import WriteError, atomic_path, atomic_write_text
from app.core.passmap import PassGrid, PassMapStats, save_passmap_csv, save_passmap_png
from app.core.trajectory import trajectory_header, trajectory_row

log = logging.getLogger(__name__)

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
        from app.core.frames.demo import demo_video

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
        try:
            self._fh.flush()
            with contextlib.suppress(OSError):
                os.fsync(self._fh.fileno())
            self._fh.close()
        except OSError as exc:
            # A full disk shows here, when the buffered rows reach it: the temporary file is
            # removed (never renamed into place half-written) and the message names the file.
            with contextlib.suppress(OSError):
                self._fh.close()
            self._stack.__exit__(type(exc), exc, exc.__traceback__)
            raise WriteError(f"Could not write {self.path}: {exc.strerror or exc}") from exc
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


class FolderRecorder:
    """The `Recorder` protocol without the archive: a folder per job, written at the end."""

    def __init__(self, folder: Path | None = None, metadata: dict | None = None) -> None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.folder = Path(folder) if folder else paths.user_data_dir() / "jobs" / stamp
        self.metadata = dict(metadata or {})
        self.rows: list[str] = []
        self.events: list[tuple[float, str, str]] = []
        self.zones: dict[int, tuple[PassGrid, PassMapStats]] = {}
        self.status = "recording"
        self._zone = 1

    def on_frame(self, result: Any) -> None:
        self.rows.append(
            f"{result.index},{result.time_s:.4f},{result.x_m:.4f},{result.y_m:.4f},"
            f"{result.heading_deg:.3f},{self._zone},{result.n_features},{result.confidence:.3f}"
        )

    def on_event(self, kind: str, message: str = "") -> None:
        self.events.append((time.time(), kind, message))
        if kind == "new_zone":
            self._zone += 1

    def on_passmap(self, zone: int, grid: PassGrid, stats: PassMapStats) -> None:
        self.zones[zone] = (grid, stats)

    def close(self, status: str) -> None:
        self.status = status
        f = self.folder
        header = "frame,time_s,x_m,y_m,heading_deg,zone,n_features,confidence"
        atomic_write_text(f / "trajectory.csv", "\n".join([header, *self.rows]) + "\n")
        required = int(self.metadata.get("required_passes", 4))
        for zone, (grid, _stats) in self.zones.items():
            save_passmap_csv(grid, f / f"passmap_zone{zone}.csv")
            save_passmap_png(grid, f / f"passmap_zone{zone}.png", required, scale=4)
        info = {
            "status": status,
            "metadata": self.metadata,
            "events": [{"time": t, "kind": k, "message": m} for t, k, m in self.events],
            "zones": {
                str(z): s.__dict__ | {"histogram": {str(k): v for k, v in s.histogram.items()}}
                for z, (_g, s) in self.zones.items()
            },
        }
        atomic_write_text(f / "job.json", json.dumps(info, indent=2, default=str) + "\n")
        log.info("job recorded in %s (%s)", f, status)


# ---------------------------------------------------------------------- the output folder
class RunFolder:
    """A run's output folder, written as one consistent set.

    The run writes into a hidden staging folder inside `out` (`.run-<pid>-<time>.partial`);
    `commit` moves the set into place only when it is complete. A run that ended as asked
    replaces the files of an earlier run in `out` (the earlier summary.json goes first and the
    new one comes last, so `out` never holds a summary that describes other files). A run that
    was interrupted or failed while `out` holds an earlier run is kept beside it, complete, in
    `out/<status>-<time>/`, and the earlier run stays as it was.
    """

    SUMMARY = "summary.json"

    def __init__(self, out: str | os.PathLike) -> None:
        self.out = Path(out)
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RollerPathError(
                f"Cannot create the output folder {self.out}: {exc.strerror or exc}."
            ) from exc
        self.stamp = time.strftime("%Y%m%d-%H%M%S")
        self._remove_abandoned()
        self.staging = self.out / f".run-{os.getpid()}-{self.stamp}.partial"
        try:
            self.staging.mkdir()
        except OSError as exc:
            raise RollerPathError(
                f"Cannot write in the output folder {self.out}: {exc.strerror or exc}."
            ) from exc
        self.committed: Path | None = None

    def _remove_abandoned(self) -> None:
        """Staging folders of runs that were killed (their process is gone, or on Windows,
        where that cannot be asked safely, a day old): nothing in them is a result."""
        import shutil

        for old in self.out.glob(".run-*.partial"):
            try:
                pid = int(old.name.split("-")[1])
                age_s = time.time() - old.stat().st_mtime
            except (ValueError, IndexError, OSError):
                continue
            if pid != os.getpid() and not _process_alive(pid, age_s):
                shutil.rmtree(old, ignore_errors=True)

    def path(self, name: str) -> Path:
        """Where the run writes `name` now (inside the staging folder)."""
        return self.staging / name

    def holds_earlier_run(self) -> bool:
        return (self.out / self.SUMMARY).is_file()

    def destination(self, replace: bool) -> Path:
        """Where the set will be after `commit(replace)`."""
        if replace or not self.holds_earlier_run():
            return self.out
        return self.out / f"{self._label}-{self.stamp}"

    _label = "stopped"

    def label(self, status: str) -> None:
        self._label = status if status in ("stopped", "failed", "interrupted") else "stopped"

    def commit(self, replace: bool) -> Path:
        """Move the staged files into place; returns the folder that now holds them."""
        dest = self.destination(replace)
        if dest != self.out:
            n = 2
            while dest.exists():
                dest = self.out / f"{self._label}-{self.stamp}-{n}"
                n += 1
            os.replace(self.staging, dest)
        else:
            names = sorted(p.name for p in self.staging.iterdir() if p.is_file())
            old_summary = self.out / self.SUMMARY
            with contextlib.suppress(FileNotFoundError):
                old_summary.unlink()  # from here on the folder claims nothing
            for name in names:
                if name != self.SUMMARY:
                    os.replace(self.staging / name, self.out / name)
            if self.SUMMARY in names:
                os.replace(self.staging / self.SUMMARY, self.out / self.SUMMARY)
            with contextlib.suppress(OSError):
                self.staging.rmdir()
        self.committed = dest
        return dest

    def discard(self) -> None:
        import shutil

        shutil.rmtree(self.staging, ignore_errors=True)


def _process_alive(pid: int, age_s: float) -> bool:
    if os.name != "posix":
        return age_s < 86_400.0  # os.kill(pid, 0) would end the process on Windows
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # it exists (another user's)
    return True


def archive_temperatures(job: Any, recorder: Any) -> str | None:
    """A radiometric run's per-zone temperatures (app.core.thermal.output.archive_payload)
    into the metadata of the archive job it was recorded as; that job's name, or None when the
    run was not recorded to an archive."""
    arch = getattr(job, "archive_recorder", None)
    path = getattr(arch, "archive_path", None)
    name = getattr(arch, "name", None)
    key = getattr(arch, "job_id", None) or name  # the id names the job even after a rename
    if arch is None or path is None or key is None:
        return None
    from app.core.archive.store import Archive
    from app.core.thermal.output import ARCHIVE_KEY, archive_payload

    with Archive.open(path) as archive:
        archive.set_job_meta(key, ARCHIVE_KEY, archive_payload(recorder))
    return str(name if name is not None else key)
