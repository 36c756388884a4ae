"""Keyboard use of every form, installed from outside through the forms' public methods.

`install_keys(form, name, ctx)` (the start window calls it on each form it opens):
- F1 opens the help, Ctrl+O opens a video, images or an archive (whichever the form takes;
  anything else goes to the form that opens it), Ctrl+E exports, Ctrl+Shift+N switches night
  mode for the session;
- on the tracking form Space pauses and resumes and N starts a new zone;
- every push button and check box gets an `&` mnemonic (Alt+letter), a letter not yet used in
  its window;
- every tracker parameter gets a tooltip saying what it does.
Single-letter keys yield to text fields: Qt gives a focused line edit or spin box the key first
(ShortcutOverride), so typing a name with an N in it never starts a zone.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable
from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import (
    QAbstractButton,
    QCheckBox,
    QFileDialog,
    QPushButton,
    QWidget,
)

from app.core.frames.sources import IMAGE_SUFFIXES, VIDEO_SUFFIXES
from app.core.settings import ARCHIVE_SUFFIX
from app.gui import dragdrop, theme
from app.gui.context import AppContext

log = logging.getLogger(__name__)

NIGHT_KEY = "Ctrl+Shift+N"

# What each tracker parameter does (the tracking form's `params`, by field name).
PARAM_TIPS = {
    "block_size": "Neighbourhood (pixels) the Harris corner measure looks at. Larger finds "
    "fewer, steadier corners on coarse asphalt; smaller finds fine texture.",
    "quality_level": "Weakest corner kept, as a fraction of the strongest in the frame. Lower "
    "keeps more features in the dark; higher keeps only crisp ones.",
    "min_distance": "Closest two features may be (pixels). Larger spreads them over the image, "
    "which steadies the heading.",
    "max_corners": "Most features tracked per frame. More is steadier and slower.",
    "hough_max_lines": "Most straight lines kept when looking for the mat edges.",
    "hough_max_gap": "Longest gap (pixels) bridged inside one mat-edge line: raise it when the "
    "edge is broken by shadows or joints.",
    "hough_min_length": "Shortest line (pixels) taken for a mat edge: raise it when cracks and "
    "markings are mistaken for the edge.",
}
OTHER_TIPS = {
    "preset": "Tracker presets from the method's table 4: low for a slow computer, high for the "
    "best accuracy; auto adapts to the computer and the scene.",
    "required_passes": "Passes each cell needs; the map shows cells at the target in the "
    "target colour.",
    "roller_width": "Width of the drum that compacts: the width of each pass on the map.",
    "units": "Metric or imperial units in the readouts and on the map.",
}

OPEN_FILTERS = {
    "tracking": ("Open a video", f"Videos ({' '.join('*' + s for s in VIDEO_SUFFIXES)})"),
    "calibration": (
        "Open images, a video or a calibration",
        f"Images ({' '.join('*' + s for s in IMAGE_SUFFIXES)});;"
        f"Videos ({' '.join('*' + s for s in VIDEO_SUFFIXES)});;Calibrations (*.yaml *.yml)",
    ),
    "archive": ("Open a job archive", f"RollerPath archives (*{ARCHIVE_SUFFIX})"),
    "homography": (
        "Open an image or a ground plane",
        f"Images ({' '.join('*' + s for s in IMAGE_SUFFIXES)});;Ground planes (*.yaml *.yml)",
    ),
}
ALL_FILTER = (
    "Everything RollerPath opens ("
    + " ".join(f"*{s}" for s in (*VIDEO_SUFFIXES, *IMAGE_SUFFIXES, ARCHIVE_SUFFIX, ".yaml"))
    + ")"
)


def _add(form: QWidget, name: str, key: str, slot: Callable[[], object], text: str) -> QAction:
    action = QAction(text, form)
    action.setObjectName(f"action_{name}")
    action.setShortcut(QKeySequence(key))
    action.setShortcutContext(Qt.ShortcutContext.WindowShortcut)
    action.triggered.connect(lambda _=False: slot())
    form.addAction(action)
    return action


def install_keys(form: QWidget, name: str, ctx: AppContext) -> dict[str, QAction]:
    actions = {
        "help": _add(form, "help", "F1", lambda: ctx.open_form and ctx.open_form("help"), "Help"),
        "open": _add(form, "open", "Ctrl+O", lambda: ask_open(form, name, ctx), "Open…"),
        "export": _add(form, "export", "Ctrl+E", lambda: export(form, name, ctx), "Export…"),
        "night": _add(form, "night", NIGHT_KEY, theme.toggle_night_mode, "Night mode"),
    }
    if name == "tracking":
        for key, method, text in (
            ("Space", "toggle_pause", "Pause / resume"),
            ("N", "new_zone", "New zone"),
        ):
            slot = getattr(form, method, None)
            if callable(slot):
                actions[method] = _add(form, method, key, slot, text)
            else:
                log.warning("the tracking form has no %s(); %s does nothing", method, key)
        add_tooltips(form)
    add_mnemonics(form)
    return actions


# ---------------------------------------------------------------------- open and export
def ask_open(form: QWidget, name: str, ctx: AppContext) -> list[str]:
    title, file_filter = OPEN_FILTERS.get(name, ("Open", ALL_FILTER))
    if name in OPEN_FILTERS:
        file_filter = f"{file_filter};;{ALL_FILTER};;All files (*)"
    paths, _ = QFileDialog.getOpenFileNames(form, title, "", file_filter)
    if not paths:
        return []
    target = (name, form) if name in dragdrop.ACCEPTS else None
    return dragdrop.open_paths(ctx, paths, target=target)


def export_filters() -> dict[str, str]:
    """Format -> file-dialog filter, from the archive viewer's own list of exports."""
    from app.gui.archive.exports_panel import EXPORT_LABELS

    filters = {}
    for fmt, (label, file_filter) in EXPORT_LABELS.items():
        patterns = file_filter[file_filter.find("(") :]
        filters[fmt] = f"{label.rstrip('…').strip()} {patterns}"
    return filters


def export(form: QWidget, name: str, ctx: AppContext) -> bool:
    """Ctrl+E: the archive exports the shown job; calibration and ground plane save their
    result; the tracking form opens the archive viewer on the jobs it recorded."""
    if name == "archive":
        if getattr(form, "data", None) is None:
            return False
        filters = export_filters()
        path, chosen = QFileDialog.getSaveFileName(
            form, "Export the job", "", ";;".join(filters.values()), filters.get("pdf", "")
        )
        if not path:
            return False
        fmt = next((f for f, text in filters.items() if text == chosen), "pdf")
        form.export(fmt, path)  # type: ignore[attr-defined]
        return True
    if name in ("calibration", "homography"):
        button = getattr(form, "save_button", None)
        if isinstance(button, QAbstractButton) and button.isEnabled():
            button.click()
            return True
        return False
    if name == "tracking" and ctx.open_form is not None:
        return ctx.open_form("archive") is not None
    return False


# ---------------------------------------------------------------------- mnemonics and tips
def _clean(text: str) -> str:
    return text.replace("&&", "")


def add_mnemonics(root: QWidget) -> dict[str, str]:
    """Give each push button and check box without one an Alt+letter; returns text -> letter."""
    widgets = [
        w for w in root.findChildren(QAbstractButton) if isinstance(w, (QPushButton, QCheckBox))
    ]
    used: set[str] = set()
    for w in widgets:
        m = re.search(r"&([^&\s])", _clean(w.text()))
        if m:
            used.add(m.group(1).lower())
    given: dict[str, str] = {}
    for w in widgets:
        text = w.text()
        if not text or "&" in text.replace("&&", ""):
            continue
        letter_at = None
        # prefer the first letter of a word, then any letter
        starts = [m.start() for m in re.finditer(r"\b[A-Za-z]", text)]
        others = [i for i, c in enumerate(text) if c.isalpha() and c.isascii()]
        for i in [*starts, *others]:
            if text[i].lower() not in used:
                letter_at = i
                break
        if letter_at is None:
            continue
        used.add(text[letter_at].lower())
        w.setText(text[:letter_at] + "&" + text[letter_at:])
        given[text] = text[letter_at]
    return given


def add_tooltips(form: QWidget) -> int:
    """Tooltips on the tracker parameters that have none yet; returns how many were set."""
    count = 0
    params = getattr(form, "params", {}) or {}
    for field, widget in params.items():
        tip = PARAM_TIPS.get(field)
        if tip and not widget.toolTip():
            widget.setToolTip(tip)
            count += 1
    for object_name, tip in OTHER_TIPS.items():
        widget = form.findChild(QWidget, object_name)
        if widget is not None and not widget.toolTip():
            widget.setToolTip(tip)
            count += 1
    return count


def recent_menu_paths(kind: str) -> list[Path]:
    from app.gui.recent import recent_files

    return [Path(p) for p in recent_files(kind)]
