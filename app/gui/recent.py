"""Recent videos, archives and calibrations (QSettings), newest first, missing files left out."""

from __future__ import annotations

from pathlib import Path

from app.gui.prefs import qsettings

RECENT_KINDS = ("video", "archive", "calibration")
MAX_RECENT = 8


def recent_files(kind: str, existing_only: bool = True) -> list[str]:
    if kind not in RECENT_KINDS:
        raise KeyError(f"no recent list for {kind!r}; lists: {', '.join(RECENT_KINDS)}")
    value = qsettings().value(f"recent/{kind}", [])
    items = [value] if isinstance(value, str) else list(value or [])
    items = [str(i) for i in items if i]
    if existing_only:
        items = [i for i in items if Path(i).exists()]
    return items


def add_recent(kind: str, path: str | Path) -> list[str]:
    """Put `path` first in the list of `kind` (once); returns the new list."""
    text = str(Path(path).resolve()) if Path(path).exists() else str(path)
    items = [i for i in recent_files(kind, existing_only=False) if i != text]
    items = [text, *items][:MAX_RECENT]
    q = qsettings()
    q.setValue(f"recent/{kind}", items)
    q.sync()
    return items


def clear_recent(kind: str) -> None:
    q = qsettings()
    q.remove(f"recent/{kind}")
    q.sync()
