"""The archive of jobs: one SQLite file that keeps every tracking run for QC/QA.

A job is its metadata (site, roller, widths, snapshots of the calibration and homography used),
one trajectory sample per frame, the events of the run (start, pause, new zone, camera lost ...),
the latest pass-map grid of each rolling zone and that zone's coverage statistics.

Crash safety: the file runs in WAL mode and an `ArchiveRecorder` commits its buffered rows at
least every `commit_interval_s` (0.5 s by default, checked on every frame), so a process that is
killed loses at most the frames of the last interval. The recorder stores its process id and host
name with the job; the next `Archive.open` marks a job still `recording` whose writer is gone as
`interrupted`. Such a job keeps everything committed and stays viewable and exportable.

The file is recognised by `PRAGMA application_id` (APPLICATION_ID below) and versioned by
`PRAGMA user_version`; `MIGRATIONS[i]` takes a file from version i to i + 1. A foreign SQLite
file, a file from a newer RollerPath, a file that is not SQLite, and a read-only file or folder
are refused with a message that says what to do.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import socket
import sqlite3
import tempfile
import threading
import time
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from app import __version__
from app.core.errors import RollerPathError

log = logging.getLogger(__name__)

# "RPth" as a big-endian 32-bit number: marks the file as a RollerPath archive.
APPLICATION_ID = 0x52507468
SQLITE_MAGIC = b"SQLite format 3\x00"
STATUSES = ("recording", "complete", "interrupted", "stopped", "failed")
FINAL_STATUSES = ("complete", "stopped", "failed", "interrupted")
# A recording job of another host whose writer has not committed for this long is interrupted.
STALE_OTHER_HOST_S = 120.0
DEFAULT_COMMIT_INTERVAL_S = 0.5
SORT_KEYS = {
    "started": "COALESCE(started_at, created_at)",
    "created": "created_at",
    "name": "name COLLATE NOCASE",
    "status": "status",
    "frames": "frames",
    "distance": "distance_m",
    "site": "site COLLATE NOCASE",
    "duration": "duration_s",
}


class ArchiveError(RollerPathError):
    """The archive file cannot be used, or a job operation is not possible."""


# --------------------------------------------------------------------------------- schema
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


# MIGRATIONS[i] takes a file from schema version i to i + 1 (inside one transaction).
MIGRATIONS: list[Callable[[sqlite3.Connection], None]] = [_migrate_to_v1]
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
)
# metadata keys of start_job that are columns; anything else goes into `extra` (JSON)
_TEXT_META = ("site", "roller", "operator", "notes", "preset", "software_version", "source")
_REAL_META = ("lane_width_m", "roller_width_m", "cell_size_m", "reference_offset_m")
_INT_META = ("required_passes",)
_SNAPSHOT_META = ("calibration", "homography")

SAMPLE_FIELDS = (
    "frame",
    "zone",
    "time_s",
    "x_m",
    "y_m",
    "heading_deg",
    "speed_m_s",
    "distance_m",
    "n_features",
    "confidence",
    "low_confidence",
)


# --------------------------------------------------------------------------------- records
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

    @property
    def started_iso(self) -> str:
        return _iso(self.started_at or self.created_at)

    @property
    def ended_iso(self) -> str:
        return _iso(self.ended_at) if self.ended_at else ""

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
                out[key] = _maybe_json(text)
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
        }

    def as_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["started"] = self.started_iso
        out["ended"] = self.ended_iso
        for key in ("calibration", "homography"):
            out[key] = _maybe_json(out[key]) if out[key] else None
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


# --------------------------------------------------------------------------------- helpers
def _iso(epoch: float | None) -> str:
    if not epoch:
        return ""
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(epoch)) + "Z"


def _maybe_json(text: str) -> Any:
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


def to_json(obj: Any) -> str:
    return json.dumps(obj, default=_json_default, sort_keys=True)


def _snapshot_text(value: Any) -> str:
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


def _pid_alive(pid: int | None) -> bool:
    if not pid or pid <= 0:
        return False
    if os.name == "nt":  # os.kill(pid, 0) would terminate the process on Windows
        import ctypes

        kernel32 = ctypes.windll.kernel32  # type: ignore[attr-defined]
        handle = kernel32.OpenProcess(0x1000, False, pid)  # PROCESS_QUERY_LIMITED_INFORMATION
        if not handle:
            return False
        code = ctypes.c_ulong()
        ok = kernel32.GetExitCodeProcess(handle, ctypes.byref(code))
        kernel32.CloseHandle(handle)
        return bool(ok) and code.value == 259  # STILL_ACTIVE
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    except OSError:
        return False
    # a killed child that nobody reaped yet is a zombie: not a live writer
    with contextlib.suppress(OSError, IndexError):
        stat = Path(f"/proc/{pid}/stat").read_text()
        if stat.rsplit(")", 1)[1].split()[0] in ("Z", "X"):
            return False
    return True


def _folder_writable(folder: Path) -> bool:
    try:
        fd, probe = tempfile.mkstemp(prefix=".rollerpath-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)
    return True


def _file_writable(path: Path) -> bool:
    if not os.access(path, os.W_OK):
        return False
    try:
        with open(path, "r+b"):
            return True
    except OSError:
        return False


# live recorders of this process (job ids), so that open() in the same process leaves them alone
_LIVE_JOBS: set[tuple[str, int]] = set()
_LIVE_LOCK = threading.Lock()


def _connect(path: Path) -> sqlite3.Connection:
    conn = sqlite3.connect(str(path), timeout=10.0, isolation_level=None, check_same_thread=False)
    conn.execute("PRAGMA foreign_keys = ON")
    conn.execute("PRAGMA busy_timeout = 10000")
    # FULL: every commit reaches the disk, so a power cut in the cab (not only a killed
    # process) loses at most the last commit interval; in WAL mode that is one fsync a commit
    conn.execute("PRAGMA synchronous = FULL")
    return conn


@contextlib.contextmanager
def _transaction(conn: sqlite3.Connection) -> Iterator[sqlite3.Connection]:
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield conn
    except BaseException:
        with contextlib.suppress(sqlite3.Error):
            conn.execute("ROLLBACK")
        raise
    conn.execute("COMMIT")


def _db_error(path: Path, exc: sqlite3.Error, doing: str) -> ArchiveError:
    text = str(exc)
    if "readonly" in text or "read-only" in text:
        return ArchiveError(
            f"The archive {path} is read-only, so {doing} is not possible. "
            "Copy it to a writable folder or choose another archive file in the settings."
        )
    if "disk is full" in text or "database or disk is full" in text:
        return ArchiveError(f"The disk is full: {doing} in the archive {path} failed. Free space.")
    if "locked" in text or "busy" in text:
        return ArchiveError(
            f"The archive {path} is busy (another program holds a lock); {doing} failed. "
            "Close the other program or try again."
        )
    return ArchiveError(f"The archive {path} could not be used ({doing}): {text}.")


# --------------------------------------------------------------------------------- archive
class Archive:
    """One archive file. Open with `Archive.open(path)`; close when done (or use `with`)."""

    def __init__(self, path: Path, conn: sqlite3.Connection) -> None:
        self.path = path
        self._conn = conn
        self._lock = threading.RLock()
        self.interrupted_on_open: list[str] = []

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
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise ArchiveError(
                    f"Cannot create the folder {path.parent} for the archive "
                    f"({exc.strerror or exc}). Choose another archive location in the settings."
                ) from exc
            if not _folder_writable(path.parent):
                raise ArchiveError(
                    f"The folder {path.parent} is read-only: the archive {path.name} cannot be "
                    "created there. Choose a writable folder (settings: archive file)."
                )
        else:
            cls._check_existing_file(path)
        try:
            conn = _connect(path)
        except sqlite3.Error as exc:
            raise _db_error(path, exc, "opening") from exc
        archive = cls(path, conn)
        try:
            archive._prepare()
        except BaseException:
            conn.close()
            raise
        return archive

    @staticmethod
    def _check_existing_file(path: Path) -> None:
        try:
            with open(path, "rb") as fh:
                head = fh.read(100)
        except OSError as exc:
            raise ArchiveError(
                f"The archive {path} cannot be read ({exc.strerror or exc})."
            ) from exc
        if head and not head.startswith(SQLITE_MAGIC):
            raise ArchiveError(
                f"{path} is not a RollerPath archive (it is not an SQLite database). "
                "Choose an archive file (*.sqlite) written by RollerPath, or a new file name."
            )
        if not _file_writable(path) or not _folder_writable(path.parent):
            where = path if not _file_writable(path) else path.parent
            raise ArchiveError(
                f"The archive {path} cannot be written ({where} is read-only). RollerPath "
                "writes to the archive and to its folder (SQLite keeps a journal beside it): "
                "copy the archive to a writable folder, fix the permissions, or choose another "
                "archive file in the settings."
            )

    def _prepare(self) -> None:
        conn, path = self._conn, self.path
        try:
            app_id = conn.execute("PRAGMA application_id").fetchone()[0]
            version = conn.execute("PRAGMA user_version").fetchone()[0]
            n_tables = conn.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            raise ArchiveError(
                f"{path} is not a RollerPath archive or is damaged ({exc}). "
                "Choose another archive file; keep this one for recovery."
            ) from exc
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
        try:
            mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                log.warning("archive %s: WAL mode not available (journal mode %s)", path, mode)
            if version < SCHEMA_VERSION:
                self._migrate(version)
            self._mark_interrupted()
        except sqlite3.Error as exc:
            raise _db_error(path, exc, "opening") from exc

    def _migrate(self, version: int) -> None:
        for target in range(version, SCHEMA_VERSION):
            with _transaction(self._conn) as conn:
                MIGRATIONS[target](conn)
                conn.execute(f"PRAGMA user_version = {target + 1}")
                conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            log.info("archive %s: schema %d -> %d", self.path, target, target + 1)

    def _mark_interrupted(self) -> None:
        host = socket.gethostname()
        now = time.time()
        rows = self._conn.execute(
            "SELECT id, name, writer_pid, writer_host, heartbeat_at, started_at FROM jobs "
            "WHERE status = 'recording'"
        ).fetchall()
        for job_id, name, pid, writer_host, heartbeat, started in rows:
            if writer_host == host or not writer_host:
                if pid == os.getpid():
                    with _LIVE_LOCK:
                        alive = (str(self.path.resolve()), job_id) in _LIVE_JOBS
                else:
                    alive = _pid_alive(pid)
            else:
                alive = (now - (heartbeat or started or 0)) < STALE_OTHER_HOST_S
            if alive:
                continue
            with _transaction(self._conn) as conn:
                count, last_time = conn.execute(
                    "SELECT count(*), max(time_s) FROM samples WHERE job_id = ?", (job_id,)
                ).fetchone()
                conn.execute(
                    "UPDATE jobs SET status = 'interrupted', ended_at = ?, frames = ? "
                    "WHERE id = ? AND status = 'recording'",
                    (heartbeat or started or now, count, job_id),
                )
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
            self.interrupted_on_open.append(name)
            log.warning(
                "archive %s: job %r marked interrupted (%d frames kept)", self.path, name, count
            )

    # ---------------------------------------------------------------- basics
    def close(self) -> None:
        with self._lock:
            with contextlib.suppress(sqlite3.Error):
                self._conn.close()

    def __enter__(self) -> Archive:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _query(self, sql: str, params: tuple = ()) -> list[tuple]:
        with self._lock:
            try:
                return self._conn.execute(sql, params).fetchall()
            except sqlite3.Error as exc:
                raise _db_error(self.path, exc, "reading") from exc

    def integrity_check(self) -> str:
        return str(self._query("PRAGMA integrity_check")[0][0])

    @property
    def schema_version(self) -> int:
        return int(self._query("PRAGMA user_version")[0][0])

    # ---------------------------------------------------------------- jobs
    def _row_to_job(self, row: tuple) -> JobInfo:
        values = dict(zip(JOB_COLUMNS, row))
        values["extra"] = _maybe_json(values.get("extra") or "{}")
        if not isinstance(values["extra"], dict):
            values["extra"] = {}
        for key in ("site", "roller", "operator", "notes", "calibration", "homography"):
            values[key] = values[key] or ""
        for key in ("preset", "software_version", "source"):
            values[key] = values[key] or ""
        return JobInfo(**values)

    def list_jobs(
        self, search: str = "", sort: str = "started", descending: bool = True
    ) -> list[JobInfo]:
        """Jobs whose name, site, roller, operator, source or status contain `search`."""
        if sort not in SORT_KEYS:
            raise ArchiveError(f"Cannot sort jobs by {sort!r}; use one of {', '.join(SORT_KEYS)}.")
        order = f"{SORT_KEYS[sort]} {'DESC' if descending else 'ASC'}, id"
        sql = f"SELECT {', '.join(JOB_COLUMNS)} FROM jobs"
        params: tuple = ()
        text = search.strip()
        if text:
            like = "%" + text.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_") + "%"
            cols = ("name", "site", "roller", "operator", "source", "status", "notes")
            sql += " WHERE " + " OR ".join(f"{c} LIKE ? ESCAPE '\\'" for c in cols)
            params = (like,) * len(cols)
        return [self._row_to_job(r) for r in self._query(f"{sql} ORDER BY {order}", params)]

    def find_job(self, name_or_id: str | int) -> JobInfo | None:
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

        metadata: site, roller, operator, notes, lane_width_m, roller_width_m, required_passes,
        cell_size_m, reference_offset_m, preset, calibration and homography (dict, dataclass,
        text or a file path: a snapshot is stored), source, software_version; any other key is
        kept in the job's `extra` JSON.
        """
        name = self._check_name(name)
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
                columns[key] = _snapshot_text(value)
            else:
                extra[key] = value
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
            extra=to_json(extra),
        )
        keys = list(columns)
        with self._lock:
            if self.find_job(name) is not None:
                raise ArchiveError(
                    f"A job named {name!r} already exists in the archive {self.path}. Choose "
                    "another name, or rename or delete the old job."
                )
            try:
                with _transaction(self._conn) as conn:
                    cur = conn.execute(
                        f"INSERT INTO jobs ({', '.join(keys)}) VALUES "
                        f"({', '.join('?' for _ in keys)})",
                        tuple(columns[k] for k in keys),
                    )
                    job_id = int(cur.lastrowid)
            except sqlite3.IntegrityError as exc:
                raise ArchiveError(
                    f"A job named {name!r} already exists in the archive {self.path}."
                ) from exc
            except sqlite3.Error as exc:
                raise _db_error(self.path, exc, "starting a job") from exc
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

    def update_job(self, name_or_id: str | int, **fields: Any) -> JobInfo:
        """Edit descriptive fields (site, roller, operator, notes)."""
        job = self.get_job(name_or_id)
        allowed = ("site", "roller", "operator", "notes")
        bad = [k for k in fields if k not in allowed]
        if bad:
            raise ArchiveError(f"Cannot edit {', '.join(bad)}; editable: {', '.join(allowed)}.")
        for key, value in fields.items():
            self._write(
                "editing a job", f"UPDATE jobs SET {key} = ? WHERE id = ?", (str(value), job.id)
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
                with _transaction(self._conn) as conn:
                    for table in ("samples", "events", "passmaps", "stats"):
                        conn.execute(f"DELETE FROM {table} WHERE job_id = ?", (job.id,))
                    conn.execute("DELETE FROM jobs WHERE id = ?", (job.id,))
            except sqlite3.Error as exc:
                raise _db_error(self.path, exc, "deleting a job") from exc

    def _write(self, doing: str, sql: str, params: tuple) -> None:
        with self._lock:
            try:
                with _transaction(self._conn) as conn:
                    conn.execute(sql, params)
            except sqlite3.IntegrityError as exc:
                raise ArchiveError(f"{doing.capitalize()} failed: {exc}.") from exc
            except sqlite3.Error as exc:
                raise _db_error(self.path, exc, doing) from exc

    # ---------------------------------------------------------------- job data
    def load_samples(self, name_or_id: str | int | JobInfo) -> Samples:
        job = self.get_job(name_or_id)
        rows = self._query(
            f"SELECT {', '.join(SAMPLE_FIELDS)}, status FROM samples WHERE job_id = ? "
            "ORDER BY frame, rowid",
            (job.id,),
        )
        floats = ("time_s", "x_m", "y_m", "heading_deg", "speed_m_s", "distance_m", "confidence")
        columns: dict[str, Any] = {}
        for i, key in enumerate(SAMPLE_FIELDS):
            values = [r[i] for r in rows]
            if key in floats:
                columns[key] = np.array(
                    [np.nan if v is None else v for v in values], dtype=np.float64
                )
            elif key == "low_confidence":
                columns[key] = np.array([bool(v) for v in values], dtype=bool)
            else:
                columns[key] = np.array([v or 0 for v in values], dtype=np.int64)
        columns["status"] = tuple(r[-1] or "" for r in rows)
        return Samples(**columns)

    def load_events(self, name_or_id: str | int | JobInfo) -> list[Event]:
        job = self.get_job(name_or_id)
        rows = self._query(
            "SELECT time_s, frame, kind, message, wall_time FROM events WHERE job_id = ? "
            "ORDER BY id",
            (job.id,),
        )
        return [
            Event(
                float(t) if t is not None else 0.0,
                int(f) if f is not None else -1,
                k,
                m or "",
                w,
            )
            for t, f, k, m, w in rows
        ]

    def zones(self, name_or_id: str | int | JobInfo) -> list[int]:
        job = self.get_job(name_or_id)
        return [
            r[0]
            for r in self._query(
                "SELECT zone FROM passmaps WHERE job_id = ? ORDER BY zone", (job.id,)
            )
        ]

    def load_grids(self, name_or_id: str | int | JobInfo) -> dict:
        """{zone: PassGrid} of the latest pass-map snapshot of every zone."""
        from app.core.passmap import PassGrid

        job = self.get_job(name_or_id)
        rows = self._query(
            "SELECT zone, rows, cols, x0_m, y0_m, cell_size_m, dtype, counts FROM passmaps "
            "WHERE job_id = ? ORDER BY zone",
            (job.id,),
        )
        grids = {}
        for zone, n_rows, n_cols, x0, y0, cell, dtype, blob in rows:
            try:
                counts = np.frombuffer(zlib.decompress(blob), dtype=np.dtype(dtype))
                counts = counts.reshape(n_rows, n_cols).astype(np.int32)
            except (zlib.error, ValueError, TypeError) as exc:
                raise ArchiveError(
                    f"The pass map of zone {zone} of job {job.name!r} is damaged ({exc})."
                ) from exc
            grids[int(zone)] = PassGrid(
                counts=counts, x0_m=float(x0), y0_m=float(y0), cell_size_m=float(cell)
            )
        return grids

    def passmap_config(self, name_or_id: str | int | JobInfo):
        """The job's pass-map settings (defaults where the job did not record them)."""
        from app.core.passmap import PassMapConfig

        job = self.get_job(name_or_id)
        base = PassMapConfig()
        return PassMapConfig(
            cell_size_m=job.cell_size_m or base.cell_size_m,
            roller_width_m=job.roller_width_m or base.roller_width_m,
            required_passes=int(job.required_passes or base.required_passes),
            reference_offset_m=job.reference_offset_m or 0.0,
            over_margin=int(job.extra.get("over_margin", base.over_margin)),
        )

    def job_grids(self, name_or_id: str | int | JobInfo) -> dict:
        """{zone: PassGrid} for every zone with data: the stored snapshot, or, where none was
        stored (a run killed before its zone closed), the pass map rebuilt from the samples."""
        from app.core.passmap import passmap_from_trajectory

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
            pm = passmap_from_trajectory(
                samples.x_m[sel], samples.y_m[sel], samples.heading_deg[sel], config
            )
            grids[int(zone)] = pm.grid()
        return dict(sorted(grids.items()))

    def load_stats(self, name_or_id: str | int | JobInfo) -> dict[int, dict]:
        """{zone: statistics dict} (histogram keys as ints)."""
        job = self.get_job(name_or_id)
        out = {}
        for zone, text in self._query(
            "SELECT zone, data FROM stats WHERE job_id = ? ORDER BY zone", (job.id,)
        ):
            data = _maybe_json(text)
            if isinstance(data, dict):
                hist = data.get("histogram")
                if isinstance(hist, dict):
                    data["histogram"] = {int(k): int(v) for k, v in hist.items()}
                out[int(zone)] = data
        return out


# --------------------------------------------------------------------------------- trajectories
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


# --------------------------------------------------------------------------------- recorder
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


def _num(value: Any, default: float | None = None) -> float | None:
    if value is None:
        return default
    try:
        out = float(value)
    except (TypeError, ValueError):
        return default
    return out if np.isfinite(out) else default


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
        self._key = (str(self.archive_path.resolve()), job_id)
        self._conn = _connect(self.archive_path)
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
        with _LIVE_LOCK:
            _LIVE_JOBS.add(self._key)

    # ------------------------------------------------------------ protocol
    def on_frame(self, result: Any) -> None:
        if self._closed:
            return
        index = getattr(result, "index", None)
        index = self._last_frame + 1 if index is None else int(index)
        time_s = _num(getattr(result, "time_s", None), self._last_time_s) or 0.0
        n_features = getattr(result, "n_features", None)
        low = getattr(result, "low_confidence", None)
        row = (
            self.job_id,
            index,
            self._zone,
            time_s,
            _num(getattr(result, "x_m", 0.0), 0.0),
            _num(getattr(result, "y_m", 0.0), 0.0),
            _num(getattr(result, "heading_deg", 0.0), 0.0),
            _num(getattr(result, "speed_m_s", None)),
            _num(getattr(result, "distance_m", None)),
            None if n_features is None else int(n_features),
            _num(getattr(result, "confidence", None)),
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
                with _LIVE_LOCK:
                    _LIVE_JOBS.discard(self._key)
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
            with _transaction(self._conn) as conn:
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
            raise _db_error(self.archive_path, exc, f"recording the job {self.name!r}") from exc
        self._committed_frames += len(samples)
        self._samples, self._events, self._grids = [], [], {}
        self._last_commit = time.monotonic()
        self.commits += 1
