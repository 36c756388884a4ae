"""Safe file writing: write to a temporary name beside the target, then rename.

A crash, a full disk or a failed encoder never leaves a half-written file under the real name,
and the previous file stays intact until the new one is complete.
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Iterator
from pathlib import Path

from app.core.errors import RollerPathError


class WriteError(RollerPathError):
    """A file could not be written; the previous version (if any) is untouched."""


def describe_os_error(exc: OSError, path: Path) -> str:
    if exc.errno == errno.ENOSPC:
        return f"The disk is full: could not write {path}. Free some space and try again."
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return f"No permission to write {path}. Choose another folder."
    return f"Could not write {path}: {exc.strerror or exc}"


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces `path` atomically.

    The temporary name keeps the suffix, so writers that choose a format by extension
    (cv2.FileStorage, cv2.imwrite, QPdfWriter) behave as for the real name.
    """
    target = Path(path)
    tmp = target.with_name(f".{target.stem}.tmp-{os.getpid()}{target.suffix}")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        yield tmp
        if not tmp.exists():
            raise WriteError(f"Could not write {target}: the writer produced no file.")
        os.replace(tmp, target)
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
