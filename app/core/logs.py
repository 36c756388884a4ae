"""Logging to a rotating file in the per-user log folder.

If that folder cannot be written (read-only profile, full disk), logging falls back to a
temporary folder, and the caller gets a message to pass on to the user.

The GUI, the command line and a second window may all write the same file. On Windows the
rollover (renaming the full file to `.1`) then fails with WinError 32 while another process has
the file open, and the standard handler drops that record and every later one (each retries the
rename and fails again). `SharedRotatingFileHandler` keeps writing to the current file when the
rename fails and tries again only after a pause, so no record is lost; each line names its
process id so that the processes' lines can be told apart.
"""

from __future__ import annotations

import logging
import logging.handlers
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from app.core import paths

LOG_NAME = "rollerpath.log"
_FORMAT = "%(asctime)s %(levelname)-7s %(name)s [%(process)d %(threadName)s] %(message)s"
ROLLOVER_RETRY_S = 60.0  # after a failed rollover, keep appending this long before retrying


@dataclass(frozen=True)
class LogSetup:
    path: Path | None  # the log file in use, None if no file could be opened at all
    warning: str | None  # message for the user when the preferred folder failed


_current: LogSetup | None = None


class SharedRotatingFileHandler(logging.handlers.RotatingFileHandler):
    """A rotating file handler that survives a rollover another process prevents."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.failed_rollovers = 0
        self._retry_at = 0.0

    def shouldRollover(self, record: logging.LogRecord) -> int:  # noqa: N802 (stdlib name)
        if time.monotonic() < self._retry_at:
            return 0
        return super().shouldRollover(record)

    def doRollover(self) -> None:  # noqa: N802 (stdlib name)
        try:
            super().doRollover()
        except OSError:
            # another process holds the file (WinError 32): carry on appending to it
            self.failed_rollovers += 1
            self._retry_at = time.monotonic() + ROLLOVER_RETRY_S
            if self.stream is None:
                self.stream = self._open()


def _open_handler(folder: Path) -> logging.Handler:
    folder.mkdir(parents=True, exist_ok=True)
    handler = SharedRotatingFileHandler(
        folder / LOG_NAME, maxBytes=2_000_000, backupCount=3, encoding="utf-8"
    )
    handler.setFormatter(logging.Formatter(_FORMAT))
    return handler


def setup_logging(folder: Path | None = None, level: int = logging.INFO) -> LogSetup:
    """Attach the rotating file handler to the root logger (once per process)."""
    global _current
    folder = folder or paths.user_log_dir()
    root = logging.getLogger()
    for handler in list(root.handlers):
        if getattr(handler, "_rollerpath", False):
            root.removeHandler(handler)
            handler.close()
    warning = None
    try:
        handler = _open_handler(folder)
        used = folder / LOG_NAME
    except OSError as exc:
        fallback = Path(tempfile.gettempdir()) / "RollerPath-logs"
        warning = (
            f"The log folder {folder} cannot be written ({exc.strerror or exc}); "
            f"logging to {fallback} instead."
        )
        try:
            handler = _open_handler(fallback)
            used = fallback / LOG_NAME
        except OSError:
            handler = logging.NullHandler()
            used = None
            warning = f"The log folder {folder} cannot be written; no log file is kept."
    handler._rollerpath = True  # type: ignore[attr-defined]
    root.addHandler(handler)
    root.setLevel(level)
    _current = LogSetup(used, warning)
    if warning:
        logging.getLogger(__name__).warning(warning)
    return _current


def current_log_path() -> Path | None:
    return _current.path if _current else None


def user_message(exc: BaseException) -> str:
    """A short message for an unexpected error, naming the log that has the details."""
    from app.core.errors import RollerPathError

    if isinstance(exc, RollerPathError):
        return str(exc)
    where = current_log_path()
    tail = f" Details are in the log: {where}" if where else ""
    text = str(exc) or type(exc).__name__
    return f"Unexpected error ({type(exc).__name__}): {text}.{tail}"
