"""The recorder a live run streams into: one job of the archive, written while it is tracked.

`ArchiveRecorder` is the `Recorder` protocol of app.core.jobs.session: `on_frame(result)`,
`on_event(kind, message)`, `on_passmap(zone, grid, stats)` and `close(status)`. Rows are
buffered and committed when `commit_interval_s` has passed since the last commit (checked on
every frame), at every event, and at `close`, so a killed process loses at most the frames of
the last interval. The recorder has its own connection: a worker thread can record while the
GUI reads the same archive.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import socket
import sqlite3
import threading
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from app.core.archive.db import (
    ArchiveError,
    LiveJobs,
    connect,
    db_error,
    pid_alive,
    transaction,
)
from app.core.archive.records import FINAL_STATUSES, finite_or, to_json

DEFAULT_COMMIT_INTERVAL_S = 0.5
# A recording job of another host whose writer has not committed for this long is interrupted.
STALE_OTHER_HOST_S = 120.0

# metadata keys of start_job that are columns; anything else goes into `extra` (JSON)
_TEXT_META = ("site", "roller", "operator", "notes", "preset", "software_version", "source")
_REAL_META = ("lane_width_m", "roller_width_m", "cell_size_m", "reference_offset_m")
_INT_META = ("required_passes",)
_SNAPSHOT_META = ("calibration", "homography")


def snapshot_text(value: Any) -> str:
    """A calibration / homography snapshot as text: file content, JSON, or the text itself."""
    if value is None:
        return ""
    if isinstance(value, Path) or (
        isinstance(value, str) and value and len(value) < 4096 and "\n" not in value
    ):
        path = Path(value)
        try:
            if path.is_file() and path.stat().st_size < 5_000_000:
                return path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            pass
        return str(value)
    if isinstance(value, str):
        return value
    if isinstance(value, bytes):
        return value.decode("utf-8", errors="replace")
    return to_json(value)


def job_columns(metadata: dict[str, Any]) -> dict[str, Any]:
    """The `jobs` columns of a new job from `start_job`'s keywords (None values are skipped);
    keys that are not columns go into the `extra` JSON column."""
    columns: dict[str, Any] = {}
    extra: dict[str, Any] = {}
    for key, value in metadata.items():
        if value is None:
            continue
        if key in _TEXT_META:
            columns[key] = str(value)
        elif key in _REAL_META:
            columns[key] = float(value)
        elif key in _INT_META:
            columns[key] = int(value)
        elif key in _SNAPSHOT_META:
            columns[key] = snapshot_text(value)
        else:
            extra[key] = value
    columns["extra"] = to_json(extra)
    return columns


def _writer_alive(
    path: Path, job_id: int, pid: int | None, host: str | None, heartbeat: float | None
) -> bool:
    if host == socket.gethostname() or not host:
        if pid == os.getpid():
            return LiveJobs.contains(LiveJobs.key(path, job_id))
        return pid_alive(pid)
    return (time.time() - (heartbeat or 0)) < STALE_OTHER_HOST_S


def mark_orphaned_jobs(conn: sqlite3.Connection, path: Path) -> list[tuple[str, int]]:
    """Mark `interrupted` every job still `recording` whose writer is gone, keeping what it
    committed; returns (name, frames kept) of each."""
    now = time.time()
    rows = conn.execute(
        "SELECT id, name, writer_pid, writer_host, heartbeat_at, started_at FROM jobs "
        "WHERE status = 'recording'"
    ).fetchall()
    marked = []
    for job_id, name, pid, writer_host, heartbeat, started in rows:
        if _writer_alive(path, job_id, pid, writer_host, heartbeat or started):
            continue
        with transaction(conn):
            count, last_time = conn.execute(
                "SELECT count(*), max(time_s) FROM samples WHERE job_id = ?", (job_id,)
            ).fetchone()
            cur = conn.execute(
                "UPDATE jobs SET status = 'interrupted', ended_at = ?, frames = ? "
                "WHERE id = ? AND status = 'recording'",
                (heartbeat or started or now, count, job_id),
            )
            if cur.rowcount == 0:
                continue  # another process marked it meanwhile
            conn.execute(
                "INSERT INTO events (job_id, time_s, frame, kind, message, wall_time) "
                "VALUES (?, ?, NULL, 'interrupted', ?, ?)",
                (
                    job_id,
                    last_time,
                    f"the recording process (pid {pid} on {writer_host}) ended without "
                    f"closing the job; {count} frames were kept",
                    now,
                ),
            )
        marked.append((name, int(count)))
    return marked


def _encode_grid(grid: Any) -> tuple:
    counts = np.asarray(grid.counts)
    top = int(counts.max()) if counts.size else 0
    low = int(counts.min()) if counts.size else 0
    dtype = (
        np.uint8
        if (low >= 0 and top < 256)
        else (np.uint16 if low >= 0 and top < 65536 else np.int32)
    )
    blob = zlib.compress(np.ascontiguousarray(counts, dtype=dtype).tobytes(), 3)
    rows, cols = counts.shape if counts.ndim == 2 else (0, 0)
    return (
        int(rows),
        int(cols),
        float(grid.x0_m),
        float(grid.y0_m),
        float(grid.cell_size_m),
        np.dtype(dtype).str,
        blob,
    )


def _stats_dict(stats: Any) -> dict:
    if stats is None:
        return {}
    if dataclasses.is_dataclass(stats):
        data = {f.name: getattr(stats, f.name) for f in dataclasses.fields(stats)}
    elif isinstance(stats, dict):
        data = dict(stats)
    else:
        data = {k: v for k, v in vars(stats).items() if not k.startswith("_")}
    hist = data.get("histogram")
    if isinstance(hist, dict):
        data["histogram"] = {str(int(k)): int(v) for k, v in hist.items()}
    return data


class ArchiveRecorder:
    """Writes one job while it is tracked (the `Recorder` protocol of app.core.jobs.session).

    Rows are buffered and committed when `commit_interval_s` has passed since the last commit
    (checked on every frame), at every event, and at `close`. It has its own connection, so a
    worker thread can record while the GUI reads the same archive.
    """

    def __init__(
        self,
        archive_path: Path,
        job_id: int,
        name: str,
        commit_interval_s: float = DEFAULT_COMMIT_INTERVAL_S,
    ) -> None:
        self.archive_path = Path(archive_path)
        self.job_id = job_id
        self.name = name
        self.commit_interval_s = float(commit_interval_s)
        self._key = LiveJobs.key(self.archive_path, job_id)
        self._conn = connect(self.archive_path)
        self._lock = threading.RLock()
        self._samples: list[tuple] = []
        self._events: list[tuple] = []
        self._grids: dict[int, tuple] = {}
        self._zone = 1  # zones count from 1, as in app.core.jobs.session.JobRun
        self._frames = 0
        self._committed_frames = 0
        self._distance_m = 0.0
        self._last_time_s = 0.0
        self._first_time_s: float | None = None
        self._last_frame = -1
        self._last_commit = time.monotonic()
        self._closed = False
        self.commits = 0
        self.status: str = "recording"
        LiveJobs.add(self._key)

    # ------------------------------------------------------------ protocol
    def on_frame(self, result: Any) -> None:
        if self._closed:
            return
        index = getattr(result, "index", None)
        index = self._last_frame + 1 if index is None else int(index)
        time_s = finite_or(getattr(result, "time_s", None), self._last_time_s) or 0.0
        n_features = getattr(result, "n_features", None)
        low = getattr(result, "low_confidence", None)
        row = (
            self.job_id,
            index,
            self._zone,
            time_s,
            finite_or(getattr(result, "x_m", 0.0), 0.0),
            finite_or(getattr(result, "y_m", 0.0), 0.0),
            finite_or(getattr(result, "heading_deg", 0.0), 0.0),
            finite_or(getattr(result, "speed_m_s", None)),
            finite_or(getattr(result, "distance_m", None)),
            None if n_features is None else int(n_features),
            finite_or(getattr(result, "confidence", None)),
            None if low is None else int(bool(low)),
            str(getattr(result, "status", "") or ""),
        )
        with self._lock:
            self._samples.append(row)
            self._frames += 1
            self._last_frame = index
            self._last_time_s = time_s
            if self._first_time_s is None:
                self._first_time_s = time_s
            distance = row[8]
            if distance is not None:
                self._distance_m = distance
            if time.monotonic() - self._last_commit >= self.commit_interval_s:
                self.flush()

    def on_event(self, kind: str, message: str = "") -> None:
        if self._closed:
            return
        with self._lock:
            self._events.append(
                (
                    self.job_id,
                    self._last_time_s,
                    self._last_frame if self._last_frame >= 0 else None,
                    str(kind),
                    str(message or ""),
                    time.time(),
                )
            )
            if kind == "new_zone":
                self._zone += 1
            self.flush()  # events are rare and matter (camera lost, stop ...): commit now

    def on_passmap(self, zone: int, grid: Any, stats: Any) -> None:
        if self._closed or grid is None:
            return
        with self._lock:
            self._grids[int(zone)] = (grid, stats)  # only the latest snapshot per zone is kept
            self._zone = max(self._zone, int(zone))

    def close(self, status: str = "complete") -> None:
        if status not in FINAL_STATUSES:
            raise ArchiveError(f"A job ends as one of {', '.join(FINAL_STATUSES)}, not {status!r}.")
        with self._lock:
            if self._closed:
                return
            try:
                self._commit(final_status=status)
            finally:
                self._closed = True
                self.status = status
                LiveJobs.discard(self._key)
                with contextlib.suppress(sqlite3.Error):
                    self._conn.close()

    # ------------------------------------------------------------ extras
    def __enter__(self) -> ArchiveRecorder:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self.close("failed" if exc_type is not None else "complete")

    @property
    def frames(self) -> int:
        """Frames received so far (committed or buffered)."""
        return self._frames

    @property
    def committed_frames(self) -> int:
        """Frames that are safely in the file."""
        return self._committed_frames

    @property
    def closed(self) -> bool:
        return self._closed

    def flush(self) -> None:
        """Commit what is buffered now (the recorder also does this by itself)."""
        with self._lock:
            if not self._closed:
                self._commit()

    def _commit(self, final_status: str | None = None) -> None:
        samples, events, grids = self._samples, self._events, self._grids
        now = time.time()
        duration = self._last_time_s - self._first_time_s if self._first_time_s is not None else 0.0
        try:
            with transaction(self._conn) as conn:
                if samples:
                    conn.executemany(
                        "INSERT INTO samples (job_id, frame, zone, time_s, x_m, y_m, "
                        "heading_deg, speed_m_s, distance_m, n_features, confidence, "
                        "low_confidence, status) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                        samples,
                    )
                if events:
                    conn.executemany(
                        "INSERT INTO events (job_id, time_s, frame, kind, message, wall_time) "
                        "VALUES (?, ?, ?, ?, ?, ?)",
                        events,
                    )
                for zone, (grid, stats) in grids.items():
                    conn.execute(
                        "INSERT OR REPLACE INTO passmaps (job_id, zone, rows, cols, x0_m, y0_m, "
                        "cell_size_m, dtype, counts, updated_at) "
                        "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                        (self.job_id, zone, *_encode_grid(grid), now),
                    )
                    conn.execute(
                        "INSERT OR REPLACE INTO stats (job_id, zone, data) VALUES (?, ?, ?)",
                        (self.job_id, zone, to_json(_stats_dict(stats))),
                    )
                conn.execute(
                    "UPDATE jobs SET frames = frames + ?, distance_m = ?, duration_s = ?, "
                    "heartbeat_at = ? WHERE id = ?",
                    (len(samples), self._distance_m, duration, now, self.job_id),
                )
                if final_status is not None:
                    conn.execute(
                        "UPDATE jobs SET status = ?, ended_at = ? WHERE id = ?",
                        (final_status, now, self.job_id),
                    )
        except sqlite3.Error as exc:
            # the buffers are kept: the next commit tries again, nothing is dropped
            self._last_commit = time.monotonic()
            raise db_error(self.archive_path, exc, f"recording the job {self.name!r}") from exc
        self._committed_frames += len(samples)
        self._samples, self._events, self._grids = [], [], {}
        self._last_commit = time.monotonic()
        self.commits += 1
