"""The archive's tables and their migrations.

The file is recognised by `PRAGMA application_id` (`db.APPLICATION_ID`) and versioned by
`PRAGMA user_version`; `MIGRATIONS[i]` takes a file from version i to i + 1, in one transaction.
Opening a current file only reads it; the first write puts it in WAL mode (`db.ensure_wal`).

`prepare` checks a file and brings it to `SCHEMA_VERSION`. The checks that refuse a file (a
foreign SQLite database, a file from a newer RollerPath, a damaged file) only read, so a refused
file is left untouched. The version is read again and the migrations run inside one write
transaction (`BEGIN IMMEDIATE`): two processes that create the same new archive at once queue on
the write lock, and the second finds the schema already there.

Versions:
1. jobs, samples, events, passmaps, stats.
2. job details (project, lot, lift, lane, mix, site time zone, recording time) and `job_meta`,
   a key/value table for what other modules keep per job (see `Archive.set_job_meta`).
3. whether the recording time was guessed (`recorded_at_guessed`).
"""

from __future__ import annotations

import logging
import sqlite3
from collections.abc import Callable
from pathlib import Path

from app import __version__
from app.core.archive.db import (
    APPLICATION_ID,
    DB_ERRORS,
    ArchiveError,
    db_error,
    ensure_wal,
    transaction,
)

log = logging.getLogger(__name__)


def _run_script(conn: sqlite3.Connection, script: str) -> None:
    # not executescript(): that commits first, and a migration must be one transaction
    for statement in script.split(";"):
        if statement.strip():
            conn.execute(statement)


def _migrate_to_v1(conn: sqlite3.Connection) -> None:
    _run_script(
        conn,
        """
        CREATE TABLE jobs (
            id INTEGER PRIMARY KEY AUTOINCREMENT,
            name TEXT NOT NULL UNIQUE COLLATE NOCASE,
            site TEXT NOT NULL DEFAULT '',
            roller TEXT NOT NULL DEFAULT '',
            operator TEXT NOT NULL DEFAULT '',
            notes TEXT NOT NULL DEFAULT '',
            created_at REAL NOT NULL,
            started_at REAL,
            ended_at REAL,
            heartbeat_at REAL,
            status TEXT NOT NULL CHECK (status IN
                ('recording', 'complete', 'interrupted', 'stopped', 'failed')),
            lane_width_m REAL,
            roller_width_m REAL,
            required_passes INTEGER,
            cell_size_m REAL,
            reference_offset_m REAL,
            calibration TEXT NOT NULL DEFAULT '',
            homography TEXT NOT NULL DEFAULT '',
            preset TEXT NOT NULL DEFAULT '',
            software_version TEXT NOT NULL DEFAULT '',
            source TEXT NOT NULL DEFAULT '',
            frames INTEGER NOT NULL DEFAULT 0,
            distance_m REAL NOT NULL DEFAULT 0,
            duration_s REAL NOT NULL DEFAULT 0,
            writer_pid INTEGER,
            writer_host TEXT,
            extra TEXT NOT NULL DEFAULT '{}'
        );
        CREATE TABLE samples (
            job_id INTEGER NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
            frame INTEGER NOT NULL,
            zone INTEGER NOT NULL DEFAULT 0,
            time_s REAL NOT NULL,
            x_m REAL NOT NULL,
            y_m REAL NOT NULL,
            heading_deg REAL NOT NULL,
            speed_m_s REAL,
            distance_m REAL,
            n_features INTEGER,
            confidence REAL,
            low_confidence INTEGER,
            status TEXT
        );
        CREATE INDEX samples_job_frame ON samples (job_id, frame);
        CREATE TABLE events (
            id INTEGER PRIMARY KEY AUTOINCREMENT,
            job_id INTEGER NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
            time_s REAL,
            frame INTEGER,
            kind TEXT NOT NULL,
            message TEXT NOT NULL DEFAULT '',
            wall_time REAL
        );
        CREATE INDEX events_job ON events (job_id, id);
        CREATE TABLE passmaps (
            job_id INTEGER NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
            zone INTEGER NOT NULL,
            rows INTEGER NOT NULL,
            cols INTEGER NOT NULL,
            x0_m REAL NOT NULL,
            y0_m REAL NOT NULL,
            cell_size_m REAL NOT NULL,
            dtype TEXT NOT NULL,
            counts BLOB NOT NULL,
            updated_at REAL,
            PRIMARY KEY (job_id, zone)
        );
        CREATE TABLE stats (
            job_id INTEGER NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
            zone INTEGER NOT NULL,
            data TEXT NOT NULL,
            PRIMARY KEY (job_id, zone)
        );
        """,
    )


def _migrate_to_v2(conn: sqlite3.Connection) -> None:
    _run_script(
        conn,
        """
        ALTER TABLE jobs ADD COLUMN project TEXT NOT NULL DEFAULT '';
        ALTER TABLE jobs ADD COLUMN lot TEXT NOT NULL DEFAULT '';
        ALTER TABLE jobs ADD COLUMN lift INTEGER;
        ALTER TABLE jobs ADD COLUMN lane TEXT NOT NULL DEFAULT '';
        ALTER TABLE jobs ADD COLUMN mix TEXT NOT NULL DEFAULT '';
        ALTER TABLE jobs ADD COLUMN time_zone TEXT NOT NULL DEFAULT '';
        ALTER TABLE jobs ADD COLUMN recorded_at REAL;
        CREATE TABLE job_meta (
            job_id INTEGER NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
            key TEXT NOT NULL,
            value_json TEXT NOT NULL,
            PRIMARY KEY (job_id, key)
        );
        """,
    )


def _migrate_to_v3(conn: sqlite3.Connection) -> None:
    conn.execute("ALTER TABLE jobs ADD COLUMN recorded_at_guessed INTEGER NOT NULL DEFAULT 0")


# MIGRATIONS[i] takes a file from schema version i to i + 1 (inside one transaction).
MIGRATIONS: list[Callable[[sqlite3.Connection], None]] = [
    _migrate_to_v1,
    _migrate_to_v2,
    _migrate_to_v3,
]
SCHEMA_VERSION = len(MIGRATIONS)

JOB_COLUMNS = (
    "id",
    "name",
    "site",
    "roller",
    "operator",
    "notes",
    "created_at",
    "started_at",
    "ended_at",
    "heartbeat_at",
    "status",
    "lane_width_m",
    "roller_width_m",
    "required_passes",
    "cell_size_m",
    "reference_offset_m",
    "calibration",
    "homography",
    "preset",
    "software_version",
    "source",
    "frames",
    "distance_m",
    "duration_s",
    "writer_pid",
    "writer_host",
    "extra",
    "project",
    "lot",
    "lift",
    "lane",
    "mix",
    "time_zone",
    "recorded_at",
    "recorded_at_guessed",
)
# the tables that hold a job's data, all keyed by job_id (the order a copy inserts them)
JOB_TABLES = ("samples", "events", "passmaps", "stats", "job_meta")


def _read_header(conn: sqlite3.Connection, path: Path) -> tuple[int, int, int]:
    try:
        app_id = conn.execute("PRAGMA application_id").fetchone()[0]
        version = conn.execute("PRAGMA user_version").fetchone()[0]
        n_tables = conn.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]
    except (sqlite3.DatabaseError, UnicodeDecodeError) as exc:
        if "locked" in str(exc) or "busy" in str(exc):
            raise db_error(path, exc, "opening") from exc
        raise ArchiveError(
            f"{path} is not a RollerPath archive or is damaged ({exc}). "
            "Choose another archive file; keep this one for recovery."
        ) from exc
    return int(app_id), int(version), int(n_tables)


def _refuse_foreign_or_newer(path: Path, app_id: int, version: int, n_tables: int) -> None:
    if app_id != APPLICATION_ID and (app_id != 0 or version != 0 or n_tables):
        raise ArchiveError(
            f"{path} is an SQLite database of another program, not a RollerPath archive "
            "(its application id does not match). Choose another file; it was left untouched."
        )
    if version > SCHEMA_VERSION:
        raise ArchiveError(
            f"The archive {path} was written by a newer RollerPath (schema {version}; this "
            f"version {__version__} reads up to schema {SCHEMA_VERSION}). Update RollerPath "
            "to open it; the file was left untouched."
        )


def prepare(conn: sqlite3.Connection, path: Path) -> None:
    """Refuse a file that is not ours or too new; otherwise WAL mode and the current schema."""
    app_id, version, n_tables = _read_header(conn, path)
    if app_id == APPLICATION_ID and version == SCHEMA_VERSION:
        return  # up to date: opening only reads
    if app_id == APPLICATION_ID:
        _refuse_foreign_or_newer(path, app_id, version, n_tables)  # newer: refused as it is
    # Anything else is decided under the write lock: a file that another process is creating
    # this moment can look half made from outside (tables, no application id yet).
    try:
        with transaction(conn):
            app_id, version, n_tables = _read_header(conn, path)
            _refuse_foreign_or_newer(path, app_id, version, n_tables)
            for target in range(version, SCHEMA_VERSION):
                MIGRATIONS[target](conn)
                conn.execute(f"PRAGMA user_version = {target + 1}")
                conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                log.info("archive %s: schema %d -> %d", path, target, target + 1)
        ensure_wal(conn, path)  # ours now (WAL mode cannot change inside a transaction)
    except DB_ERRORS as exc:
        raise db_error(path, exc, "opening") from exc
