"""The recorder a live run streams into: one job of the archive, written while it is tracked.

`ArchiveRecorder` is the `Recorder` protocol of app.core.jobs.session: `on_frame(result)`,
`on_event(kind, message)`, `on_passmap(zone, grid, stats)` and `close(status)`. Rows are
buffered and committed when `commit_interval_s` has passed since the last commit (checked on
every frame), at every event, and at `close`, so a killed process loses at most the frames of
the last interval. The recorder has its own connection: a worker thread can record while the
GUI reads the same archive.

The keywords of `Archive.start_job(name, **metadata)` (see `job_columns`):
- job details, checked by app.core.archive.details: `site`, `project`, `lot`, `lift` (whole
  number 0-999), `lane`, `mix`, `roller` (the roller's ID), `operator`, `notes`, `time_zone`
  (IANA name, e.g. "America/Chicago"), `recorded_at` (when the video was recorded: epoch
  seconds, datetime or ISO 8601 text; 2000 .. now) and `recorded_at_guessed` (bool);
- pass-map settings: `lane_width_m`, `roller_width_m`, `required_passes`, `cell_size_m`,
  `reference_offset_m`;
- `preset`, `source`, `software_version`, and `calibration` / `homography` (dict, dataclass,
  text or a file path: a snapshot of the content is stored);
- any other key is kept in the job's `extra` JSON (for example `over_margin`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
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
    BUSY_TIMEOUT_S,
    DB_ERRORS,
    ArchiveError,
    LiveJobs,
    connect,
    db_error,
    ensure_wal,
    is_busy,
    pid_alive,
    transaction,
)
from app.core.archive.details import DETAILS, check_details
from app.core.archive.records import FINAL_STATUSES, finite_or, to_json
from app.core.archive.spool import EVENT_SQL, PASSMAP_SQL, SAMPLE_SQL, STATS_SQL, write_spool

log = logging.getLogger(__name__)

DEFAULT_COMMIT_INTERVAL_S = 0.5
# the recorder writes the job's heartbeat at least this often, frames or not
HEARTBEAT_S = 2.0
# a recording job of this host whose heartbeat is older than this is interrupted even when a
# process with its writer's id runs (the id was reused after a crash); well above any lock wait
STALE_HEARTBEAT_S = 60.0
QUICK_LOCK_WAIT_S = 0.05  # a frame's commit waits this long for another program's write lock
CLOSE_LOCK_WAIT_S = 60.0  # closing (or a full buffer) waits this long
MAX_BUFFERED_SAMPLES = 200_000  # ~3.7 h at 15 frames/s held while the lock is taken
# A recording job of another host whose writer has not committed for this long is interrupted.
STALE_OTHER_HOST_S = 120.0

# metadata keys of start_job that are columns (besides the job details of
# app.core.archive.details); anything else goes into `extra` (JSON)
_TEXT_META = ("preset", "software_version", "source")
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
    keys that are not columns go into the `extra` JSON column. The job details are checked
    (app.core.archive.details): a wrong one raises ArchiveError and no job is created."""
    given = {k: v for k, v in metadata.items() if v is not None}
    columns: dict[str, Any] = check_details({k: v for k, v in given.items() if k in DETAILS})
    extra: dict[str, Any] = {}
    for key, value in given.items():
        if key in DETAILS:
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


class _LockBusy(Exception):
    """Another connection holds the write lock: the commit is put off, nothing is lost."""


def _writer_alive(
    path: Path, job_id: int, pid: int | None, host: str | None, heartbeat: float | None
) -> bool:
    if host == socket.gethostname() or not host:
        if pid == os.getpid():
            return LiveJobs.contains(LiveJobs.key(path, job_id))
        fresh = (time.time() - (heartbeat or 0)) < STALE_HEARTBEAT_S
        return fresh and pid_alive(pid)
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
        ensure_wal(conn, path)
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


def encode_grid(grid: Any) -> tuple:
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


def stats_dict(stats: Any) -> dict:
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

    A background thread commits what is buffered and the job's heartbeat every `HEARTBEAT_S`
    when no frame did (a paused run stays alive). When another program holds the archive's write
    lock, a commit waits at most `QUICK_LOCK_WAIT_S` and the rows stay buffered: the run goes on,
    and the recorder catches up once the lock is free. Only when `MAX_BUFFERED_SAMPLES` rows are
    waiting does a frame wait for the lock (up to `CLOSE_LOCK_WAIT_S`), and `close` waits as long.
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
        ensure_wal(self._conn, self.archive_path)
        self._set_lock_wait(QUICK_LOCK_WAIT_S)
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
        self._last_commit = time.monotonic()  # last commit attempt
        self._last_written = time.monotonic()  # last successful commit
        self._closed = False
        self.commits = 0
        self.deferred_commits = 0  # commits put off because another program held the lock
        self.status: str = "recording"
        LiveJobs.add(self._key)
        self._stop_beat = threading.Event()
        self._beat = threading.Thread(
            target=self._heartbeat_loop, name=f"archive heartbeat {job_id}", daemon=True
        )
        self._beat.start()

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
                self._commit_soon()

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
            self._commit_soon()  # events are rare and matter (camera lost, stop ...): commit now

    def on_passmap(self, zone: int, grid: Any, stats: Any) -> None:
        if self._closed or grid is None:
            return
        with self._lock:
            self._grids[int(zone)] = (grid, stats)  # only the latest snapshot per zone is kept
            self._zone = max(self._zone, int(zone))

    def close(self, status: str = "complete") -> None:
        if status not in FINAL_STATUSES:
            raise ArchiveError(f"A job ends as one of {', '.join(FINAL_STATUSES)}, not {status!r}.")
        self._stop_beat.set()
        if self._beat is not threading.current_thread():
            self._beat.join(timeout=5.0)
        with self._lock:
            if self._closed:
                return
            try:
                self._set_lock_wait(CLOSE_LOCK_WAIT_S)
                self._commit(final_status=status)
            except ArchiveError as exc:
                if not is_busy(exc.__cause__ or exc):
                    raise
                spool = self._spool(status)
                raise ArchiveError(
                    f"The archive {self.archive_path} stayed locked by another program for "
                    f"{CLOSE_LOCK_WAIT_S:.0f} s, so the end of the job {self.name!r} "
                    f"({len(self._samples)} frames) is kept in {spool}; it is added to the "
                    "archive the next time the archive is opened."
                ) from exc
            finally:
                self._closed = True
                self.status = status
                LiveJobs.discard(self._key)
                with contextlib.suppress(*DB_ERRORS):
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

    @property
    def waiting_for_lock(self) -> bool:
        """Rows are buffered because another program holds the archive's write lock."""
        return self._last_written < self._last_commit and bool(self._samples or self._events)

    @property
    def buffered_frames(self) -> int:
        return len(self._samples)

    def flush(self) -> None:
        """Commit what is buffered now, waiting for the write lock if another program holds
        it (the recorder also commits by itself)."""
        with self._lock:
            if not self._closed:
                self._set_lock_wait(BUSY_TIMEOUT_S)
                try:
                    self._commit()
                finally:
                    self._set_lock_wait(QUICK_LOCK_WAIT_S)

    def _set_lock_wait(self, seconds: float) -> None:
        with contextlib.suppress(*DB_ERRORS):
            self._conn.execute(f"PRAGMA busy_timeout = {int(seconds * 1000)}")

    def _commit_soon(self) -> None:
        """Commit now unless another program holds the lock: then keep the rows for later."""
        try:
            self._commit(defer_if_busy=True)
        except _LockBusy:
            self.deferred_commits += 1
            if len(self._samples) >= MAX_BUFFERED_SAMPLES:
                log.warning(
                    "archive %s: %d rows wait for the lock", self.archive_path, MAX_BUFFERED_SAMPLES
                )
                self._set_lock_wait(CLOSE_LOCK_WAIT_S)
                try:
                    self._commit()
                finally:
                    self._set_lock_wait(QUICK_LOCK_WAIT_S)

    def _heartbeat_loop(self) -> None:
        while not self._stop_beat.wait(HEARTBEAT_S / 2):
            with self._lock:
                if self._closed:
                    return
                if time.monotonic() - self._last_written < HEARTBEAT_S:
                    continue
                try:
                    self._commit_soon()
                except Exception as exc:  # noqa: BLE001 - a frame's commit reports it too
                    log.warning("archive %s: heartbeat failed: %s", self.archive_path, exc)

    def _commit(self, final_status: str | None = None, defer_if_busy: bool = False) -> None:
        samples, events, grids = self._samples, self._events, self._grids
        now = time.time()
        duration = self._last_time_s - self._first_time_s if self._first_time_s is not None else 0.0
        self._last_commit = time.monotonic()
        try:
            with transaction(self._conn) as conn:
                self._write_rows(conn, samples, events, grids, now)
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
        except DB_ERRORS as exc:
            # the buffers are kept: the next commit tries again, nothing is dropped
            if is_busy(exc) and defer_if_busy:
                raise _LockBusy(str(exc)) from exc
            raise db_error(self.archive_path, exc, f"recording the job {self.name!r}") from exc
        self._committed_frames += len(samples)
        self._samples, self._events, self._grids = [], [], {}
        self._last_written = time.monotonic()
        self.commits += 1

    def _spool(self, status: str) -> Path:
        now = time.time()
        first = self._first_time_s
        passmaps, stats = self._grid_rows(self._grids, now)
        return write_spool(
            self.archive_path,
            self.job_id,
            self._samples,
            self._events,
            passmaps,
            stats,
            {
                "frames_added": len(self._samples),
                "distance_m": self._distance_m,
                "duration_s": self._last_time_s - first if first is not None else 0.0,
                "status": status,
                "ended_at": now,
            },
        )

    def _write_rows(
        self, conn: sqlite3.Connection, samples: list, events: list, grids: dict, now: float
    ) -> None:
        conn.executemany(SAMPLE_SQL, samples)
        conn.executemany(EVENT_SQL, events)
        passmaps, stats = self._grid_rows(grids, now)
        conn.executemany(PASSMAP_SQL, passmaps)
        conn.executemany(STATS_SQL, stats)

    def _grid_rows(self, grids: dict, now: float) -> tuple[list[tuple], list[tuple]]:
        passmaps = [
            (self.job_id, zone, *encode_grid(grid), now) for zone, (grid, _s) in grids.items()
        ]
        stats = [(self.job_id, zone, to_json(stats_dict(st))) for zone, (_g, st) in grids.items()]
        return passmaps, stats
