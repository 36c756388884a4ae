"""Logging to a rotating file in the per-user log folder.

If that folder cannot be written (read-only profile, full disk), logging falls back to a
temporary folder, and the caller gets a message to pass on to the user.
"""

from __future__ import annotations

import logging
import logging.handlers
import tempfile
from dataclasses import dataclass
from pathlib import Path

from app.core import paths

LOG_NAME = "rollerpath.log"
_FORMAT = "%(asctime)s %(levelname)-7s %(name)s [%(threadName)s] %(message)s"


@dataclass(frozen=True)
class LogSetup:
    path: Path | None  # the log file in use, None if no file could be opened at all
    warning: str | None  # message for the user when the preferred folder failed


_current: LogSetup | None = None


def _open_handler(folder: Path) -> logging.Handler:
    folder.mkdir(parents=True, exist_ok=True)
    handler = logging.handlers.RotatingFileHandler(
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
