"""Safe file writing: write to a temporary name beside the target, then rename.

A crash, a full disk or a failed encoder never leaves a half-written file under the real name,
and the previous file stays intact until the new one is complete (and, where the writer gives
a check, read back and found whole).
"""

from __future__ import annotations

import contextlib
import errno
import os
import sys
import threading
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

from app.core.errors import RollerPathError


class WriteError(RollerPathError):
    """A file could not be written; the previous version (if any) is untouched."""


_FULL = {errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)}
# Windows: access denied, sharing and lock violations (the file is open in another program)
_WIN_IN_USE = {5, 32, 33}


#: errors of the disk or the file system, not of the program: reported as a user error
DISK_ERRNOS = _FULL | {errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO}
#: and those of an output path that cannot be (a file where a folder must go, and so on)
USER_ERRNOS = DISK_ERRNOS | {errno.EEXIST, errno.ENOTDIR, errno.EISDIR, errno.ENAMETOOLONG}


def describe_os_error(exc: OSError, path: Path | None = None) -> str:
    """A one-line message for a failed write, saying what to do about it."""
    if path is None:
        path = Path(exc.filename) if exc.filename else Path("a file")
    if exc.errno in _FULL or getattr(exc, "winerror", None) in (39, 112):
        return f"The disk is full: could not write {path}. Free some space and try again."
    if sys.platform == "win32" and getattr(exc, "winerror", None) in _WIN_IN_USE:
        return (
            f"Could not write {path}: it is open in another program or read-only. Close it "
            "there, or choose another name."
        )
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return f"No permission to write {path}. Choose another folder."
    if exc.errno == errno.EISDIR or (
        path.is_dir() and exc.errno in (errno.EEXIST, errno.ENOTEMPTY)
    ):
        return f"Could not write {path}: a folder of that name is in the way. Choose another name."
    if exc.errno in (errno.ENOTDIR, errno.EEXIST):
        blocker = next((p for p in (path, *path.parents) if p.exists() and not p.is_dir()), None)
        where = f"{blocker} is a file, not a folder" if blocker else "a part of the path is a file"
        return f"Could not write {path}: {where}. Choose another folder."
    if exc.errno == errno.ENAMETOOLONG:
        return f"Could not write {path}: the name is too long. Choose a shorter one."
    if exc.errno == errno.EFBIG:
        return (
            f"Could not write {path}: the file is too large for this disk's file system (or the "
            "disk is full)."
        )
    if exc.errno == errno.EIO:
        return f"Could not write {path}: the disk reported an input/output error."
    return f"Could not write {path}: {exc.strerror or exc}"


def _temporary_name(target: Path) -> Path:
    # unique per process, thread and call: two writers of one target never share a temp file
    token = f"{os.getpid()}-{threading.get_ident() % 100000}-{uuid.uuid4().hex[:6]}"
    return target.with_name(f".{target.stem}.tmp-{token}{target.suffix}")


def _sync_folder(folder: Path) -> None:
    """Make the rename itself durable (POSIX; Windows cannot open folders this way)."""
    if sys.platform == "win32":
        return
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_path(
    path: str | os.PathLike, verify: Callable[[Path], None] | None = None
) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces `path` atomically.

    The temporary name keeps the suffix, so writers that choose a format by extension
    (cv2.FileStorage, cv2.imwrite, QPdfWriter) behave as for the real name. `verify(tmp)`, if
    given, reads the finished temporary file back and raises when it is incomplete (a writer
    that does not report a full disk); then the previous file stays.
    """
    target = Path(path)
    tmp = _temporary_name(target)
    try:
        if target.is_dir():
            raise WriteError(
                f"Could not write {target}: a folder of that name is in the way. Choose another "
                "name."
            )
        target.parent.mkdir(parents=True, exist_ok=True)
        yield tmp
        if not tmp.exists():
            raise WriteError(f"Could not write {target}: the writer produced no file.")
        if tmp.stat().st_size == 0 and verify is not None:
            raise WriteError(f"Could not write {target}: the file came out empty (disk full?).")
        if verify is not None:
            try:
                verify(tmp)
            except WriteError:
                raise
            except Exception as exc:
                raise WriteError(
                    f"Could not write {target}: the written file does not read back ({exc}). "
                    "Is the disk full? The previous file is kept."
                ) from exc
        os.replace(tmp, target)
        _sync_folder(target.parent)
    except OSError as exc:
        raise WriteError(describe_os_error(exc, target)) from exc
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))
