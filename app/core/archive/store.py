"""The archive of jobs: one SQLite file that keeps every tracking run for QC/QA.

A job is its metadata (site, roller, widths, snapshots of the calibration and homography used),
one trajectory sample per frame, the events of the run (start, pause, new zone, camera lost ...),
the latest pass-map grid of each rolling zone and that zone's coverage statistics.

`Archive` opens a file (app.core.archive.db checks it, app.core.archive.schema brings it up to
date), lists, finds, renames, edits and deletes jobs, starts a live recording
(`start_job` -> app.core.archive.recorder.ArchiveRecorder) and reads a job's data back.

Crash safety: the file runs in WAL mode and the recorder commits its buffered rows at least
every `commit_interval_s`, so a process that is killed loses at most the frames of the last
interval. The recorder stores its process id and host name with the job; the next
`Archive.open` marks a job still `recording` whose writer is gone as `interrupted`. Such a job
keeps everything committed and stays viewable and exportable.

Per-job metadata of other modules (a georeference, a stationing ...):
`set_job_meta(job, key, value)` stores any JSON-able value under a text key for that job,
replacing the previous value of that key; `job_meta(job)` returns all of them as a dict
{key: value} (an empty dict for a job without any). The values are stored as JSON text, so a
tuple comes back as a list and dict keys as strings; NaN and infinity are refused. Deleting a job
deletes its metadata; copying or merging a job copies it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import sqlite3
import threading
import time
from pathlib import Path
from typing import Any

from app import __version__
from app.core.archive import rows
from app.core.archive.db import (
    APPLICATION_ID,
    DB_ERRORS,
    ArchiveError,
    check_existing_file,
    check_new_location,
    connect,
    db_error,
    ensure_wal,
    transaction,
)
from app.core.archive.details import check_details
from app.core.archive.recorder import (
    DEFAULT_COMMIT_INTERVAL_S,
    ArchiveRecorder,
    job_columns,
    mark_orphaned_jobs,
)
from app.core.archive.records import (
    FINAL_STATUSES,
    SAMPLE_FIELDS,
    STATUSES,
    Event,
    JobInfo,
    Samples,
    maybe_json,
    to_json,
)
from app.core.archive.schema import JOB_COLUMNS, JOB_TABLES, SCHEMA_VERSION, prepare
from app.core.archive.search import search_condition
from app.core.archive.spool import replay_spools, spool_files
from app.core.archive.trajectories import record_trajectory, synthetic_pattern
from app.core.passmap import PassGrid, PassMapConfig, passmap_from_trajectory

log = logging.getLogger(__name__)

__all__ = [
    "APPLICATION_ID",
    "FINAL_STATUSES",
    "SCHEMA_VERSION",
    "STATUSES",
    "Archive",
    "ArchiveError",
    "ArchiveRecorder",
    "Event",
    "JobInfo",
    "Samples",
    "record_trajectory",
    "synthetic_pattern",
]

SORT_KEYS = {
    "started": "COALESCE(started_at, created_at)",
    "recorded": "COALESCE(recorded_at, started_at, created_at)",
    "project": "project COLLATE NOCASE",
    "lot": "lot COLLATE NOCASE",
    "lift": "lift",
    "created": "created_at",
    "name": "name COLLATE NOCASE",
    "status": "status",
    "frames": "frames",
    "distance": "distance_m",
    "site": "site COLLATE NOCASE",
    "duration": "duration_s",
}


class Archive:
    """One archive file. Open with `Archive.open(path)`; close when done (or use `with`)."""

    def __init__(self, path: Path, conn: sqlite3.Connection) -> None:
        self.path = path
        self._conn = conn
        self._lock = threading.RLock()
        self.interrupted_on_open: list[str] = []
        self.damaged_jobs: list[str] = []  # what the last list_jobs left out, and why
        self._wal = False

    # ---------------------------------------------------------------- opening
    @classmethod
    def open(cls, path: str | os.PathLike, create: bool = True) -> Archive:
        path = Path(path).expanduser()
        if path.is_dir():
            raise ArchiveError(f"{path} is a folder; an archive is one file (*.sqlite).")
        if not path.exists():
            if not create:
                raise ArchiveError(
                    f"There is no archive at {path}. Check the path, or record a job first "
                    "(`python -m app track ... --archive FILE --job NAME`)."
                )
            check_new_location(path)
        else:
            check_existing_file(path)
        try:
            conn = connect(path)
        except DB_ERRORS as exc:
            raise db_error(path, exc, "opening") from exc
        archive = cls(path, conn)
        try:
            prepare(conn, path)
            archive._add_spools()
            archive._mark_interrupted()
        except DB_ERRORS as exc:
            conn.close()
            raise db_error(path, exc, "opening") from exc
        except BaseException:
            conn.close()
            raise
        return archive

    def _add_spools(self) -> None:
        if spool_files(self.path):
            self._ensure_wal()
            for name in replay_spools(self._conn, self.path):
                log.warning("archive %s: the end of job %r added from its spool", self.path, name)

    def _mark_interrupted(self) -> None:
        for name, count in mark_orphaned_jobs(self._conn, self.path):
            self.interrupted_on_open.append(name)
            log.warning(
                "archive %s: job %r marked interrupted (%d frames kept)", self.path, name, count
            )

    def _ensure_wal(self) -> None:
        if not self._wal:
            ensure_wal(self._conn, self.path)
            self._wal = True

    # ---------------------------------------------------------------- basics
    def close(self) -> None:
        with self._lock:
            with contextlib.suppress(*DB_ERRORS):
                self._conn.close()

    def __enter__(self) -> Archive:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _query(self, sql: str, params: tuple = ()) -> list[tuple]:
        with self._lock:
            try:
                return self._conn.execute(sql, params).fetchall()
            except DB_ERRORS as exc:
                raise db_error(self.path, exc, "reading") from exc

    def integrity_check(self) -> str:
        return str(self._query("PRAGMA integrity_check")[0][0])

    @property
    def schema_version(self) -> int:
        return int(self._query("PRAGMA user_version")[0][0])

    # ---------------------------------------------------------------- jobs
    def _row_to_job(self, row: tuple) -> JobInfo:
        return rows.job_from_row(row, self.path)

    def list_jobs(
        self, search: str = "", sort: str = "started", descending: bool = True
    ) -> list[JobInfo]:
        """Jobs that match `search` (see `search_condition`), sorted by `sort`. A job whose
        record is damaged is left out and described in `damaged_jobs`."""
        if sort not in SORT_KEYS:
            raise ArchiveError(f"Cannot sort jobs by {sort!r}; use one of {', '.join(SORT_KEYS)}.")
        order = f"{SORT_KEYS[sort]} {'DESC' if descending else 'ASC'}, id"
        where, params = search_condition(search)
        sql = f"SELECT {', '.join(JOB_COLUMNS)} FROM jobs WHERE {where} ORDER BY {order}"
        jobs, self.damaged_jobs = [], []
        for row in self._query(sql, params):
            try:
                jobs.append(self._row_to_job(row))
            except ArchiveError as exc:  # list the others; `show` of this one says why
                self.damaged_jobs.append(str(exc))
        return jobs

    def find_job(self, name_or_id: str | int | JobInfo) -> JobInfo | None:
        if isinstance(name_or_id, JobInfo):
            name_or_id = name_or_id.id
        cols = ", ".join(JOB_COLUMNS)
        if isinstance(name_or_id, int):
            rows = self._query(f"SELECT {cols} FROM jobs WHERE id = ?", (name_or_id,))
        else:
            rows = self._query(f"SELECT {cols} FROM jobs WHERE name = ?", (str(name_or_id),))
            if not rows and str(name_or_id).isdigit():
                rows = self._query(f"SELECT {cols} FROM jobs WHERE id = ?", (int(name_or_id),))
        return self._row_to_job(rows[0]) if rows else None

    def get_job(self, name_or_id: str | int | JobInfo) -> JobInfo:
        job = self.find_job(name_or_id)
        if job is None:
            names = [j.name for j in self.list_jobs(sort="name", descending=False)][:10]
            hint = f" Jobs: {', '.join(names)}." if names else " The archive has no jobs yet."
            raise ArchiveError(f"There is no job {name_or_id!r} in the archive {self.path}.{hint}")
        return job

    def unique_name(self, base: str) -> str:
        """`base`, or `base (2)`, `base (3)` ... whichever is still free."""
        base = base.strip() or "Job"
        name, n = base, 1
        while self.find_job(name) is not None:
            n += 1
            name = f"{base} ({n})"
        return name

    @staticmethod
    def _check_name(name: str) -> str:
        if not isinstance(name, str) or not name.strip():
            raise ArchiveError("A job needs a name (for example the site and the date).")
        name = name.strip()
        if len(name) > 200:
            raise ArchiveError("A job name can be at most 200 characters long.")
        if any(ord(c) < 32 for c in name):
            raise ArchiveError("A job name cannot contain line breaks or control characters.")
        return name

    def start_job(
        self, name: str, commit_interval_s: float = DEFAULT_COMMIT_INTERVAL_S, **metadata: Any
    ) -> ArchiveRecorder:
        """Create a job in state `recording` and return the recorder that fills it.

        metadata: the keywords of app.core.archive.recorder.job_columns (job details, pass-map
        settings, calibration and homography snapshots ...); any other key is kept in the job's
        `extra` JSON.
        """
        name = self._check_name(name)
        columns = job_columns(metadata)
        columns.setdefault("software_version", f"RollerPath {__version__}")
        now = time.time()
        columns.update(
            name=name,
            created_at=now,
            started_at=now,
            heartbeat_at=now,
            status="recording",
            writer_pid=os.getpid(),
            writer_host=socket.gethostname(),
        )
        keys = list(columns)
        with self._lock:
            if self.find_job(name) is not None:
                raise ArchiveError(
                    f"A job named {name!r} already exists in the archive {self.path}. Choose "
                    "another name, or rename or delete the old job."
                )
            try:
                self._ensure_wal()
                with transaction(self._conn) as conn:
                    cur = conn.execute(
                        f"INSERT INTO jobs ({', '.join(keys)}) VALUES "
                        f"({', '.join('?' for _ in keys)})",
                        tuple(columns[k] for k in keys),
                    )
                    job_id = int(cur.lastrowid or 0)
            except sqlite3.IntegrityError as exc:
                raise ArchiveError(
                    f"A job named {name!r} already exists in the archive {self.path}."
                ) from exc
            except DB_ERRORS as exc:
                raise db_error(self.path, exc, "starting a job") from exc
        return ArchiveRecorder(self.path, job_id, name, commit_interval_s=commit_interval_s)

    def rename(self, old: str | int, new: str) -> JobInfo:
        job = self.get_job(old)
        new = self._check_name(new)
        other = self.find_job(new)
        if other is not None and other.id != job.id:
            raise ArchiveError(
                f"Cannot rename {job.name!r} to {new!r}: another job already has that name."
            )
        self._write("renaming a job", "UPDATE jobs SET name = ? WHERE id = ?", (new, job.id))
        return self.get_job(job.id)

    def update_job(self, name_or_id: str | int | JobInfo, **fields: Any) -> JobInfo:
        """Edit the job's details (app.core.archive.details.DETAILS: project, lot, lift, lane,
        mix, roller, operator, site, notes, time_zone, recorded_at, recorded_at_guessed). All are
        checked first and written in one transaction: one wrong value writes nothing."""
        job = self.get_job(name_or_id)
        values = check_details(fields, time_zone=job.time_zone)
        new_time = values.get("recorded_at", job.recorded_at)
        moved = (new_time is None) != (job.recorded_at is None) or (
            new_time is not None and abs(new_time - (job.recorded_at or 0.0)) > 1e-3
        )
        if "recorded_at_guessed" not in fields and moved:
            values["recorded_at_guessed"] = 0  # a time someone changed is no longer a guess
        if not values:
            return job
        sets = ", ".join(f"{key} = ?" for key in values)
        self._write(
            "editing a job", f"UPDATE jobs SET {sets} WHERE id = ?", (*values.values(), job.id)
        )
        return self.get_job(job.id)

    def delete(self, name_or_id: str | int) -> None:
        job = self.get_job(name_or_id)
        if job.status == "recording":
            raise ArchiveError(
                f"The job {job.name!r} is still being recorded; stop it before deleting it."
            )
        with self._lock:
            try:
                self._ensure_wal()
                with transaction(self._conn) as conn:
                    for table in JOB_TABLES:
                        conn.execute(f"DELETE FROM {table} WHERE job_id = ?", (job.id,))
                    conn.execute("DELETE FROM jobs WHERE id = ?", (job.id,))
            except DB_ERRORS as exc:
                raise db_error(self.path, exc, "deleting a job") from exc

    def _write(self, doing: str, sql: str, params: tuple) -> None:
        with self._lock:
            try:
                self._ensure_wal()
                with transaction(self._conn) as conn:
                    conn.execute(sql, params)
            except sqlite3.IntegrityError as exc:
                raise ArchiveError(f"{doing.capitalize()} failed: {exc}.") from exc
            except DB_ERRORS as exc:
                raise db_error(self.path, exc, doing) from exc

    # ---------------------------------------------------------------- per-job metadata
    def set_job_meta(self, name_or_id: str | int | JobInfo, key: str, value: Any) -> None:
        """Store `value` (anything JSON can hold) under `key` for the job; None removes the key.
        See the module docstring for the contract."""
        job = self.get_job(name_or_id)
        if not isinstance(key, str) or not key.strip() or len(key) > 200:
            raise ArchiveError(
                f"A job metadata key is a non-empty text of at most 200 characters, not {key!r}."
            )
        if value is None:
            self._write(
                "removing job metadata",
                "DELETE FROM job_meta WHERE job_id = ? AND key = ?",
                (job.id, key),
            )
            return
        try:
            text = to_json(value, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ArchiveError(
                f"The job metadata {key!r} cannot be stored ({exc}); use numbers, text, lists "
                "and dicts, without NaN or infinity."
            ) from exc
        self._write(
            "storing job metadata",
            "INSERT OR REPLACE INTO job_meta (job_id, key, value_json) VALUES (?, ?, ?)",
            (job.id, key, text),
        )

    def job_meta(self, name_or_id: str | int | JobInfo) -> dict[str, Any]:
        """All metadata of the job, {key: value}; {} when it has none."""
        job = self.get_job(name_or_id)
        rows = self._query(
            "SELECT key, value_json FROM job_meta WHERE job_id = ? ORDER BY key", (job.id,)
        )
        return {key: maybe_json(text) for key, text in rows}

    # ---------------------------------------------------------------- job data
    def load_samples(self, name_or_id: str | int | JobInfo) -> Samples:
        job = self.get_job(name_or_id)
        found = self._query(
            f"SELECT {', '.join(SAMPLE_FIELDS)}, status FROM samples WHERE job_id = ? "
            "ORDER BY frame, rowid",
            (job.id,),
        )
        return rows.samples_from_rows(found, job, self.path)

    def load_events(self, name_or_id: str | int | JobInfo) -> list[Event]:
        job = self.get_job(name_or_id)
        found = self._query(
            "SELECT time_s, frame, kind, message, wall_time FROM events WHERE job_id = ? "
            "ORDER BY id",
            (job.id,),
        )
        return rows.events_from_rows(found, job, self.path)

    def zones(self, name_or_id: str | int | JobInfo) -> list[int]:
        job = self.get_job(name_or_id)
        return [
            r[0]
            for r in self._query(
                "SELECT zone FROM passmaps WHERE job_id = ? ORDER BY zone", (job.id,)
            )
        ]

    def load_grids(self, name_or_id: str | int | JobInfo) -> dict[int, PassGrid]:
        """{zone: PassGrid} of the latest pass-map snapshot of every zone."""
        job = self.get_job(name_or_id)
        found = self._query(
            "SELECT zone, rows, cols, x0_m, y0_m, cell_size_m, dtype, counts FROM passmaps "
            "WHERE job_id = ? ORDER BY zone",
            (job.id,),
        )
        return dict(rows.grid_from_row(row, job, self.path) for row in found)

    def passmap_config(self, name_or_id: str | int | JobInfo) -> PassMapConfig:
        """The job's pass-map settings (defaults where the job did not record them)."""
        return rows.passmap_config(self.get_job(name_or_id), self.path)

    def job_grids(self, name_or_id: str | int | JobInfo) -> dict[int, PassGrid]:
        """{zone: PassGrid} for every zone with data: the stored snapshot, or, where none was
        stored (a run killed before its zone closed), the pass map rebuilt from the samples."""
        job = self.get_job(name_or_id)
        grids = self.load_grids(job)
        samples = self.load_samples(job)
        config = None
        for zone in sorted(set(samples.zone.tolist())):
            stored = grids.get(zone)
            if stored is not None and (stored.counts.size or job.status != "interrupted"):
                continue
            config = config or self.passmap_config(job)
            sel = samples.zone == zone
            rows.check_rebuild_size(samples.x_m[sel], samples.y_m[sel], config)
            pm = passmap_from_trajectory(
                samples.x_m[sel], samples.y_m[sel], samples.heading_deg[sel], config
            )
            grids[int(zone)] = pm.grid()
        return dict(sorted(grids.items()))

    def load_stats(self, name_or_id: str | int | JobInfo) -> dict[int, dict]:
        """{zone: statistics dict} (histogram keys as ints)."""
        job = self.get_job(name_or_id)
        found = self._query(
            "SELECT zone, data FROM stats WHERE job_id = ? ORDER BY zone", (job.id,)
        )
        decoded = (rows.stats_from_row(zone, text, job, self.path) for zone, text in found)
        return dict(item for item in decoded if item is not None)
