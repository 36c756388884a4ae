"""The archive's SQLite connection, its file checks and its write lock.

An archive is one SQLite file in WAL mode. Every write is one `BEGIN IMMEDIATE` transaction
(`transaction`), which takes SQLite's write lock at once, so two writers queue instead of
failing half-way. `connect` waits up to `BUSY_TIMEOUT_S` for that lock; a caller that must not
wait (the live recorder) passes a shorter timeout.

Before a file is opened, `check_new_location` / `check_existing_file` refuse a folder, a
missing or read-only location, a file that is not SQLite, and a file another program holds
open (Windows: PermissionError), each with a message that says what to do. `db_error` turns
an `sqlite3.Error` into an `ArchiveError` with the same kind of message.

This module also knows whether the process that wrote a job is still running (`pid_alive`)
and which jobs this process is recording right now (`LiveJobs`).
"""

from __future__ import annotations

import contextlib
import logging
import os
import sqlite3
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from app.core.errors import RollerPathError

log = logging.getLogger(__name__)

# "RPth" as a big-endian 32-bit number: marks the file as a RollerPath archive.
APPLICATION_ID = 0x52507468
SQLITE_MAGIC = b"SQLite format 3\x00"
BUSY_TIMEOUT_S = 10.0


class ArchiveError(RollerPathError):
    """The archive file cannot be used, or a job operation is not possible."""


# what SQLite raises on a damaged file: its own errors, and undecodable text in its schema or
# in an error message that quotes the damaged bytes
DB_ERRORS = (sqlite3.Error, UnicodeDecodeError)


def connect(path: Path, timeout_s: float = BUSY_TIMEOUT_S) -> sqlite3.Connection:
    """A connection in autocommit mode (transactions are explicit, see `transaction`)."""
    conn = sqlite3.connect(
        str(path), timeout=timeout_s, isolation_level=None, check_same_thread=False
    )
    # text that is not UTF-8 (a damaged or hand-edited file) reads as replacement characters
    conn.text_factory = lambda raw: raw.decode("utf-8", errors="replace")
    conn.execute("PRAGMA foreign_keys = ON")
    conn.execute(f"PRAGMA busy_timeout = {int(timeout_s * 1000)}")
    # FULL: every commit reaches the disk, so a power cut in the cab (not only a killed
    # process) loses at most the last commit interval; in WAL mode that is one fsync a commit
    conn.execute("PRAGMA synchronous = FULL")
    return conn


@contextlib.contextmanager
def transaction(conn: sqlite3.Connection) -> Iterator[sqlite3.Connection]:
    """One write transaction holding the write lock from its first statement."""
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield conn
    except BaseException:
        with contextlib.suppress(*DB_ERRORS):
            conn.execute("ROLLBACK")
        raise
    conn.execute("COMMIT")


def ensure_wal(conn: sqlite3.Connection, path: Path) -> None:
    """Put the file in WAL mode (readers and one writer at once) before the first write; a file
    that is only read is never changed, not even its journal mode."""
    # The switch needs the file to itself for a moment, and SQLite does not call the busy
    # handler for it: while another connection holds a write transaction (a second process
    # creating the same archive, in BEGIN IMMEDIATE) it fails at once with "database is
    # locked". So wait here, as long as the connection's busy timeout.
    timeout_s = conn.execute("PRAGMA busy_timeout").fetchone()[0] / 1000.0
    deadline = time.monotonic() + timeout_s
    pause_s = 0.002
    while True:
        try:
            mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            break
        except sqlite3.OperationalError as exc:
            if not is_busy(exc) or time.monotonic() + pause_s > deadline:
                raise
            time.sleep(pause_s)
            pause_s = min(2 * pause_s, 0.05)
    if str(mode).lower() != "wal":
        log.warning("archive %s: WAL mode not available (journal mode %s)", path, mode)


def is_busy(exc: BaseException) -> bool:
    """The error is another connection holding the lock (retry later), not a broken file."""
    text = str(exc).lower()
    return "locked" in text or "busy" in text


def db_error(path: Path, exc: BaseException, doing: str) -> ArchiveError:
    text = str(exc)
    if isinstance(exc, UnicodeDecodeError):
        text = "malformed text in the file"
    if "readonly" in text or "read-only" in text:
        return ArchiveError(
            f"The archive {path} is read-only, so {doing} is not possible. "
            "Copy it to a writable folder or choose another archive file in the settings."
        )
    if "disk is full" in text or "database or disk is full" in text:
        return ArchiveError(f"The disk is full: {doing} in the archive {path} failed. Free space.")
    if is_busy(exc):
        return ArchiveError(
            f"The archive {path} is busy (another program holds a lock); {doing} failed. "
            "Close the other program or try again."
        )
    if "not a database" in text or "malformed" in text or "corrupt" in text:
        return ArchiveError(
            f"The archive {path} is damaged ({text}); {doing} failed. Keep the file for "
            "recovery and choose another archive file."
        )
    if "unable to open" in text or "disk I/O error" in text:
        return ArchiveError(
            f"The archive {path} could not be opened ({text}); {doing} failed. It may be open "
            "in another program (close it there), or its folder may not be writable."
        )
    return ArchiveError(f"The archive {path} could not be used ({doing}): {text}.")


def held_open_error(path: Path, exc: OSError, doing: str) -> ArchiveError:
    """The message for a file another program has open (Windows refuses with EACCES)."""
    return ArchiveError(
        f"{path} is open in another program, or you may not write it ({exc.strerror or exc}); "
        f"{doing} is not possible. Close the file in the other program (Excel, Acrobat, "
        "another RollerPath) and try again."
    )


# --------------------------------------------------------------------------- file checks
def same_file(a: Path, b: Path) -> bool:
    """`a` and `b` name one file (the same file through links, or one path not yet created)."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.normcase(os.path.abspath(a)) == os.path.normcase(os.path.abspath(b))


def folder_writable(folder: Path) -> bool:
    try:
        fd, probe = tempfile.mkstemp(prefix=".rollerpath-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)
    return True


def file_writable(path: Path) -> bool:
    if not os.access(path, os.W_OK):
        return False
    try:
        with open(path, "r+b"):
            return True
    except OSError:
        return False


def check_new_location(path: Path) -> None:
    """A new archive can be created at `path` (its folder is made when missing)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ArchiveError(
            f"Cannot create the folder {path.parent} for the archive "
            f"({exc.strerror or exc}). Choose another archive location in the settings."
        ) from exc
    if not folder_writable(path.parent):
        raise ArchiveError(
            f"The folder {path.parent} is read-only: the archive {path.name} cannot be "
            "created there. Choose a writable folder (settings: archive file)."
        )


def check_existing_file(path: Path) -> None:
    """`path` looks like SQLite and both it and its folder (for the WAL) can be written."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(100)
    except PermissionError as exc:  # Windows: another program holds the file open
        raise held_open_error(path, exc, "opening the archive") from exc
    except OSError as exc:
        raise ArchiveError(f"The archive {path} cannot be read ({exc.strerror or exc}).") from exc
    if head and not head.startswith(SQLITE_MAGIC):
        raise ArchiveError(
            f"{path} is not a RollerPath archive (it is not an SQLite database). "
            "Choose an archive file (*.sqlite) written by RollerPath, or a new file name."
        )
    if not file_writable(path) or not folder_writable(path.parent):
        where = path if not file_writable(path) else path.parent
        raise ArchiveError(
            f"The archive {path} cannot be written ({where} is read-only). RollerPath "
            "writes to the archive and to its folder (SQLite keeps a journal beside it): "
            "copy the archive to a writable folder, fix the permissions, or choose another "
            "archive file in the settings."
        )


# --------------------------------------------------------------------------- writers
def pid_alive(pid: int | None) -> bool:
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


class LiveJobs:
    """The jobs this process is recording now, so that `Archive.open` leaves them alone."""

    _jobs: set[tuple[str, int]] = set()
    _lock = threading.Lock()

    @staticmethod
    def key(path: Path, job_id: int) -> tuple[str, int]:
        return (str(Path(path).resolve()), int(job_id))

    @classmethod
    def add(cls, key: tuple[str, int]) -> None:
        with cls._lock:
            cls._jobs.add(key)

    @classmethod
    def discard(cls, key: tuple[str, int]) -> None:
        with cls._lock:
            cls._jobs.discard(key)

    @classmethod
    def contains(cls, key: tuple[str, int]) -> bool:
        with cls._lock:
            return key in cls._jobs
