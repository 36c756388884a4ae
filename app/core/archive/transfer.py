"""Moving jobs between archive files: copy one job into a new archive (`export_job_archive`),
and add all jobs of another archive to this one (`merge_archive`).

A copy is complete or absent: a new archive is built under a temporary name beside the target
and renamed into place only when it is whole; a merge is one transaction. Jobs keep everything:
the record with its details, samples, events, pass maps, statistics and `job_meta`. Two jobs
with one name both survive a merge: the incoming one is renamed "name (2)" (and so on). A job
still being recorded is not copied.

The other archive of a merge is only read (opened read-only, nothing marked or migrated); it may
be of an older schema version, whose missing columns take their defaults.
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from app.core.archive.db import (
    APPLICATION_ID,
    DB_ERRORS,
    ArchiveError,
    check_existing_file,
    check_new_location,
    db_error,
    held_open_error,
    same_file,
    transaction,
)
from app.core.archive.records import JobInfo
from app.core.archive.schema import JOB_COLUMNS, JOB_TABLES, SCHEMA_VERSION

if TYPE_CHECKING:
    from app.core.archive.store import Archive


@dataclass(frozen=True)
class MergeResult:
    added: list[tuple[str, str]]  # (name in the other archive, name here)
    skipped: list[str]  # jobs still being recorded in the other archive

    @property
    def renamed(self) -> list[tuple[str, str]]:
        return [(a, b) for a, b in self.added if a != b]


def _columns(conn: sqlite3.Connection, table: str) -> list[str]:
    return [row[1] for row in conn.execute(f"PRAGMA table_info({table})")]


def _copy_job(src: sqlite3.Connection, dst: sqlite3.Connection, job_id: int, name: str) -> int:
    """Copy job `job_id` of `src` into `dst` (inside dst's open transaction) as `name`."""
    have = [c for c in _columns(src, "jobs") if c in JOB_COLUMNS and c != "id"]
    row = src.execute(f"SELECT {', '.join(have)} FROM jobs WHERE id = ?", (job_id,)).fetchone()
    values = dict(zip(have, row))
    values["name"] = name
    values["writer_pid"], values["writer_host"] = None, None
    keys = list(values)
    cur = dst.execute(
        f"INSERT INTO jobs ({', '.join(keys)}) VALUES ({', '.join('?' for _ in keys)})",
        tuple(values[k] for k in keys),
    )
    new_id = int(cur.lastrowid or 0)
    src_tables = {r[0] for r in src.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    for table in JOB_TABLES:
        if table not in src_tables:
            continue  # an older archive without job_meta
        cols = [c for c in _columns(src, table) if c not in ("job_id", "id")]
        rows = src.execute(
            f"SELECT {', '.join(cols)} FROM {table} WHERE job_id = ? ORDER BY rowid", (job_id,)
        )
        dst.executemany(
            f"INSERT INTO {table} (job_id, {', '.join(cols)}) "
            f"VALUES (?, {', '.join('?' for _ in cols)})",
            ((new_id, *r) for r in rows),
        )
    return new_id


def export_job_archive(archive: Archive, name_or_id: str | int | JobInfo, out: Path) -> Path:
    """Write a new archive file `out` holding a copy of one job; refuses an existing file."""
    from app.core.archive.store import Archive as _Archive

    job = archive.get_job(name_or_id)
    out = Path(out).expanduser()
    if same_file(out, archive.path):
        raise ArchiveError(f"--out {out} is the archive the job comes from; give a new file name.")
    if out.exists():
        raise ArchiveError(
            f"{out} already exists; export-job writes a new archive and never replaces a file. "
            "Give a new file name (or merge into an existing archive with `archive merge`)."
        )
    if job.status == "recording":
        raise ArchiveError(f"The job {job.name!r} is still being recorded; copy it when it ends.")
    check_new_location(out)
    part = out.with_name(f".{out.name}.part-{os.getpid()}")
    try:
        with _Archive.open(part) as copy:
            with archive._lock, transaction(copy._conn) as conn:
                _copy_job(archive._conn, conn, job.id, job.name)
            copy._conn.execute("PRAGMA journal_mode = DELETE")  # one self-contained file
        if out.exists():
            raise ArchiveError(f"{out} appeared while the job was copied; nothing was replaced.")
        os.replace(part, out)
    except PermissionError as exc:
        raise held_open_error(out, exc, "writing the job's archive") from exc
    except DB_ERRORS as exc:
        raise db_error(out, exc, "copying the job") from exc
    finally:
        for leftover in (part, Path(f"{part}-wal"), Path(f"{part}-shm")):
            with contextlib.suppress(OSError):
                leftover.unlink()
    return out


def _open_other(path: Path) -> sqlite3.Connection:
    check_existing_file(path)
    uri = Path(path).resolve().as_uri() + "?mode=ro"
    conn = sqlite3.connect(uri, uri=True, timeout=10.0)
    conn.text_factory = lambda raw: raw.decode("utf-8", errors="replace")
    app_id = conn.execute("PRAGMA application_id").fetchone()[0]
    version = conn.execute("PRAGMA user_version").fetchone()[0]
    if app_id != APPLICATION_ID:
        conn.close()
        raise ArchiveError(f"{path} is not a RollerPath archive; nothing was merged.")
    if version > SCHEMA_VERSION:
        conn.close()
        raise ArchiveError(
            f"{path} was written by a newer RollerPath (schema {version}, this version reads up "
            f"to {SCHEMA_VERSION}); update RollerPath to merge it. Nothing was merged."
        )
    return conn


def merge_archive(archive: Archive, other: Path) -> MergeResult:
    """Add every finished job of the archive `other` to `archive`, in one transaction."""
    other = Path(other).expanduser()
    if same_file(other, archive.path):
        raise ArchiveError(f"{other} is this archive itself; merging it would copy every job.")
    if not other.is_file():
        raise ArchiveError(f"There is no archive at {other}.")
    try:
        src = _open_other(other)
    except PermissionError as exc:
        raise held_open_error(other, exc, "reading it for the merge") from exc
    except DB_ERRORS as exc:
        raise db_error(other, exc, "reading it for the merge") from exc
    added: list[tuple[str, str]] = []
    skipped: list[str] = []
    try:
        jobs = src.execute("SELECT id, name, status FROM jobs ORDER BY id").fetchall()
        with archive._lock:
            archive._ensure_wal()
            taken = {str(r[0]).lower() for r in archive._query("SELECT name FROM jobs")}
            with transaction(archive._conn) as conn:
                for job_id, name, status in jobs:
                    if status == "recording":
                        skipped.append(str(name))
                        continue
                    new = _free_name(str(name), taken)
                    taken.add(new.lower())
                    new_id = _copy_job(src, conn, int(job_id), new)
                    _check_copied(archive, new_id, other)
                    added.append((str(name), new))
    except DB_ERRORS as exc:
        raise db_error(archive.path, exc, f"merging {other}") from exc
    finally:
        src.close()
    return MergeResult(added, skipped)


def _check_copied(archive: Archive, job_id: int, other: Path) -> None:
    """Read the copied job back through the archive's own decoders (inside the transaction):
    a damaged job of the other file aborts the merge, and nothing is added."""
    try:
        job = archive.get_job(job_id)
        archive.load_samples(job)
        archive.load_events(job)
        archive.load_grids(job)
        archive.passmap_config(job)
    except ArchiveError as exc:
        raise ArchiveError(
            f"{other} holds a damaged job, so nothing was merged: {exc}".replace(
                str(archive.path), str(other)
            )
        ) from exc


def _free_name(base: str, taken: set[str]) -> str:
    name, n = base, 1
    while name.lower() in taken:
        n += 1
        name = f"{base} ({n})"
    return name
