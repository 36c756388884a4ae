"""Opening files by dropping them, by Ctrl+O, from the recent lists or from a second launch.

Every way in ends in `open_paths(ctx, paths, target)`: it sorts the paths by what they are
(a job archive, a video, images or a folder of them, a calibration or ground-plane file) and
hands them to the form that opens that kind, through the form's public methods: the tracking
form takes a video or an image folder as its source, the calibration form adds images (or
opens a video, or loads a calibration), the archive viewer opens an archive, the ground-plane
form loads an image or a ground plane. A file dropped on the wrong form goes to the right one.

`install_drop_target(form, name, ctx)` makes a form accept drops: an event filter on the form
takes the drag events that its child widgets do not want.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable, Sequence
from pathlib import Path

from PySide6.QtCore import QEvent, QObject
from PySide6.QtGui import QDragEnterEvent, QDragMoveEvent, QDropEvent
from PySide6.QtWidgets import QWidget

from app.core.frames.sources import IMAGE_SUFFIXES, VIDEO_SUFFIXES
from app.core.settings import ARCHIVE_SUFFIX
from app.gui import recent
from app.gui.context import AppContext

log = logging.getLogger(__name__)

YAML_SUFFIXES = (".yaml", ".yml", ".xml", ".json")
KINDS = ("archive", "video", "images", "folder", "calibration", "ground_plane")
# which form opens each kind when the drop (or hand-over) has no better target
HOME_FORM = {
    "archive": "archive",
    "video": "tracking",
    "images": "calibration",
    "folder": "calibration",
    "calibration": "calibration",
    "ground_plane": "homography",
}
# what each form accepts itself
ACCEPTS = {
    "tracking": ("video", "folder"),
    "calibration": ("images", "folder", "video", "calibration"),
    "archive": ("archive",),
    "homography": ("images", "ground_plane", "calibration"),
}


def classify(path: str | Path) -> str | None:
    """The kind of a path, or None when RollerPath opens nothing of the kind."""
    p = Path(path)
    if p.is_dir():
        return "folder"
    suffix = p.suffix.lower()
    if suffix == ARCHIVE_SUFFIX:
        return "archive"
    if suffix in VIDEO_SUFFIXES:
        return "video"
    if suffix in IMAGE_SUFFIXES:
        return "images"
    if suffix in YAML_SUFFIXES:
        try:
            head = p.read_text(encoding="utf-8", errors="replace")[:20000]
        except OSError:
            return None
        # a ground plane may name its camera too, so its own key decides first
        if re.search(r"^\s*(homography\s*:|<homography)", head, re.MULTILINE):
            return "ground_plane"
        if "camera_matrix" in head:
            return "calibration"
    return None


def folder_images(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def _choose_index(combo, data: str) -> None:
    i = combo.findData(data)
    if i >= 0:
        combo.setCurrentIndex(i)


# ---------------------------------------------------------------------- per form
def _open_in_tracking(form, kind: str, paths: list[Path]) -> bool:
    path = paths[0]
    if hasattr(form, "open_source"):  # the form's own method, once it has one
        form.open_source(str(path))
        return True
    if getattr(form, "running", False):  # never swap the source under a running job
        from app.gui.errors import show_error

        show_error(form, "Tracking", f"Stop the running job before opening {path.name}.")
        return False
    _choose_index(form.source_kind, "video" if kind == "video" else "folder")
    form.path_edit.setText(str(path))
    return True


def _open_in_calibration(form, kind: str, paths: list[Path]) -> bool:
    if kind == "video":
        form.open_video(paths[0])
    elif kind == "calibration":
        form.load_from(paths[0])
    else:
        images: list[Path] = []
        for p in paths:
            images.extend(folder_images(p) if p.is_dir() else [p])
        if not images:
            return False
        form.add_image_files(images)
    return True


def _open_in_archive(form, kind: str, paths: list[Path]) -> bool:
    return bool(form.set_archive(paths[0]))


def _open_in_homography(form, kind: str, paths: list[Path]) -> bool:
    if kind == "images":
        return bool(form.load_image(paths[0]))
    if kind == "ground_plane":
        return form.load_from(paths[0]) is not None
    if kind == "calibration":
        from app.core.camera import load_camera

        form.set_camera(load_camera(paths[0]), paths[0].name)
        return True
    return False


OPENERS: dict[str, Callable[[object, str, list[Path]], bool]] = {
    "tracking": _open_in_tracking,
    "calibration": _open_in_calibration,
    "archive": _open_in_archive,
    "homography": _open_in_homography,
}
RECENT_KIND = {"video": "video", "archive": "archive", "calibration": "calibration"}


def group_paths(paths: Sequence[str | Path]) -> dict[str, list[Path]]:
    groups: dict[str, list[Path]] = {}
    for raw in paths:
        kind = classify(raw)
        if kind is not None:
            groups.setdefault(kind, []).append(Path(raw))
    return groups


def open_paths(
    ctx: AppContext, paths: Sequence[str | Path], target: tuple[str, QWidget] | None = None
) -> list[str]:
    """Open what can be opened; returns the names of the forms that took something.

    `target` is (form name, form) the paths were dropped on; a kind that form does not take
    goes to the form that does (opened through the start window).
    """
    taken: list[str] = []
    for kind, group in group_paths(paths).items():
        name, form = None, None
        if target is not None and kind in ACCEPTS.get(target[0], ()):
            name, form = target
        else:
            name = HOME_FORM[kind]
            if ctx.open_form is not None:
                if kind == "archive":  # the archive viewer opens it straight away
                    form = ctx.open_form("archive", archive_path=str(group[0]))
                    if form is not None:
                        taken.append("archive")
                        recent.add_recent("archive", group[0])
                        _bring_to_front(form)
                    continue
                form = ctx.open_form(name)
        if form is None:
            continue
        try:
            ok = OPENERS[name](form, kind, group)
        except Exception:  # the form says what is wrong in its own messages
            log.exception("opening %s in the %s form", group[0], name)
            ok = False
        if ok:
            taken.append(name)
            if kind in RECENT_KIND:
                for p in group:
                    recent.add_recent(RECENT_KIND[kind], p)
            _bring_to_front(form)
    return taken


def _bring_to_front(widget: QWidget) -> None:
    window = widget.window()
    if window.isMinimized():
        window.showNormal()
    window.show()
    window.raise_()
    window.activateWindow()


# ---------------------------------------------------------------------- drop events
def dropped_paths(event: QDropEvent | QDragEnterEvent | QDragMoveEvent) -> list[Path]:
    mime = event.mimeData()
    if mime is None or not mime.hasUrls():
        return []
    return [Path(u.toLocalFile()) for u in mime.urls() if u.isLocalFile()]


class DropFilter(QObject):
    """Takes drags of files the form (or another form) opens; hands the drop to `open_paths`."""

    def __init__(self, form: QWidget, name: str, ctx: AppContext) -> None:
        super().__init__(form)
        self.form = form
        self.name = name
        self.ctx = ctx
        self.last_opened: list[str] = []

    def eventFilter(self, obj: QObject, event: QEvent) -> bool:  # noqa: N802 (Qt name)
        kind = event.type()
        if kind in (QEvent.Type.DragEnter, QEvent.Type.DragMove):
            if group_paths(dropped_paths(event)):  # type: ignore[arg-type]
                event.acceptProposedAction()  # type: ignore[attr-defined]
                return True
            return False
        if kind == QEvent.Type.Drop:
            paths = dropped_paths(event)  # type: ignore[arg-type]
            if not group_paths(paths):
                return False
            event.acceptProposedAction()  # type: ignore[attr-defined]
            self.last_opened = open_paths(self.ctx, paths, target=(self.name, self.form))
            return True
        return False


def install_drop_target(form: QWidget, name: str, ctx: AppContext) -> DropFilter:
    form.setAcceptDrops(True)
    drop = DropFilter(form, name, ctx)
    form.installEventFilter(drop)
    form.setProperty("drop_target", name)
    return drop
