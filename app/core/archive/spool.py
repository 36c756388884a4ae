"""The recorder's last resort: rows that could not reach the archive at the end of a run.

When a run ends while another program still holds the archive's write lock after the recorder
has waited `recorder.CLOSE_LOCK_WAIT_S`, the rows it holds and the job's end (status, time,
totals) are written to a spool file beside the archive, `<archive>.spool-<job id>-<pid>.json`
(written atomically). The next `Archive.open` that can write adds every spool of its archive
in one transaction per file and deletes the file; a spool whose job is gone or that cannot be
read is left in place and named in the log. Nothing a run recorded is dropped.
"""

from __future__ import annotations

import base64
import json
import logging
import os
import sqlite3
from pathlib import Path
from typing import Any

from app.core.archive.db import transaction
from app.core.fileio import atomic_write_text

log = logging.getLogger(__name__)

SPOOL_VERSION = 1
SAMPLE_SQL = (
    "INSERT INTO samples (job_id, frame, zone, time_s, x_m, y_m, heading_deg, speed_m_s, "
    "distance_m, n_features, confidence, low_confidence, status) "
    "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
)
EVENT_SQL = (
    "INSERT INTO events (job_id, time_s, frame, kind, message, wall_time) VALUES (?, ?, ?, ?, ?, ?)"
)
PASSMAP_SQL = (
    "INSERT OR REPLACE INTO passmaps (job_id, zone, rows, cols, x0_m, y0_m, cell_size_m, "
    "dtype, counts, updated_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
)
STATS_SQL = "INSERT OR REPLACE INTO stats (job_id, zone, data) VALUES (?, ?, ?)"


def spool_files(archive_path: Path) -> list[Path]:
    path = Path(archive_path)
    return sorted(path.parent.glob(f"{path.name}.spool-*.json"))


def write_spool(
    archive_path: Path,
    job_id: int,
    samples: list[tuple],
    events: list[tuple],
    passmaps: list[tuple],
    stats: list[tuple],
    job_update: dict[str, Any],
) -> Path:
    """Write what is pending for `job_id`; `job_update` holds the jobs columns to set, with
    `frames_added` counting the spooled samples."""
    path = Path(archive_path)
    spool = path.with_name(f"{path.name}.spool-{job_id}-{os.getpid()}.json")
    data = {
        "version": SPOOL_VERSION,
        "job_id": job_id,
        "samples": [list(r) for r in samples],
        "events": [list(r) for r in events],
        "passmaps": [
            [*r[:8], base64.b64encode(bytes(r[8])).decode("ascii"), r[9]] for r in passmaps
        ],
        "stats": [list(r) for r in stats],
        "job": job_update,
    }
    atomic_write_text(spool, json.dumps(data))
    return spool


def _apply(conn: sqlite3.Connection, data: dict) -> str:
    job_id = int(data["job_id"])
    row = conn.execute("SELECT name FROM jobs WHERE id = ?", (job_id,)).fetchone()
    if row is None:
        raise ValueError(f"job {job_id} is not in the archive")
    conn.executemany(SAMPLE_SQL, [tuple(r) for r in data["samples"]])
    conn.executemany(EVENT_SQL, [tuple(r) for r in data["events"]])
    conn.executemany(
        PASSMAP_SQL,
        [(*r[:8], base64.b64decode(r[8]), r[9]) for r in data["passmaps"]],
    )
    conn.executemany(STATS_SQL, [tuple(r) for r in data["stats"]])
    job = data["job"]
    conn.execute(
        "UPDATE jobs SET frames = frames + ?, distance_m = ?, duration_s = ?, heartbeat_at = ?, "
        "status = ?, ended_at = ? WHERE id = ?",
        (
            int(job["frames_added"]),
            float(job["distance_m"]),
            float(job["duration_s"]),
            float(job["ended_at"]),
            str(job["status"]),
            float(job["ended_at"]),
            job_id,
        ),
    )
    return str(row[0])


def replay_spools(conn: sqlite3.Connection, archive_path: Path) -> list[str]:
    """Add every spool of the archive (see the module docstring); the names of the jobs."""
    done = []
    for spool in spool_files(archive_path):
        try:
            data = json.loads(spool.read_text(encoding="utf-8"))
            if data.get("version") != SPOOL_VERSION:
                raise ValueError(f"spool version {data.get('version')!r}")
            with transaction(conn):
                name = _apply(conn, data)
        except (OSError, ValueError, KeyError, TypeError, IndexError, sqlite3.Error) as exc:
            log.warning("archive %s: spool %s not added (%s); it is kept", archive_path, spool, exc)
            continue
        spool.unlink(missing_ok=True)
        log.info("archive %s: added the spooled end of job %r", archive_path, name)
        done.append(name)
    return done
