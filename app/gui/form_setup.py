"""What the application adds to each form it opens, from outside and through public names.

The forms stay plain widgets that a test can create on their own; when the start window opens
one, `install(form, name, ctx)` adds the shortcuts and mnemonics (`shortcuts`), makes it a drop
target (`dragdrop`), gives its plots the night or day colours (`theme.style_plot`), puts a night
mode switch beside the tracking form's run buttons, and restores and remembers its window
geometry (QSettings, one entry per form).
"""

from __future__ import annotations

import pyqtgraph as pg
from PySide6.QtCore import QEvent, QObject
from PySide6.QtWidgets import QBoxLayout, QLayout, QWidget

from app.gui import dragdrop, prefs, shortcuts, theme
from app.gui.context import AppContext


class GeometryKeeper(QObject):
    """Saves a window's geometry when it closes (and restores it when installed)."""

    def __init__(self, window: QWidget, key: str) -> None:
        super().__init__(window)
        self.window = window
        self.key = key

    def eventFilter(self, obj: QObject, event: QEvent) -> bool:  # noqa: N802 (Qt name)
        if obj is self.window and event.type() == QEvent.Type.Close:
            prefs.save_geometry(self.window, self.key)
        return False


def keep_geometry(window: QWidget, key: str, restore: bool = True) -> GeometryKeeper:
    if restore:
        prefs.restore_geometry(window, key)
    keeper = GeometryKeeper(window, key)
    window.installEventFilter(keeper)
    return keeper


def style_plots(form: QWidget) -> int:
    """Night/day colours for the pyqtgraph plots of a form that do not theme themselves."""
    from app.gui.widgets.map_view import MapView
    from app.gui.widgets.video_view import VideoView

    count = 0
    for view in form.findChildren(pg.GraphicsView):
        if isinstance(view, VideoView) or isinstance(view.parentWidget(), MapView):
            continue
        has_axes = isinstance(view, pg.PlotWidget) or any(
            isinstance(i, pg.PlotItem) for i in getattr(getattr(view, "ci", None), "items", {})
        )
        if has_axes:
            theme.style_plot(view)
            count += 1
    return count


def _layout_holding(layout: QLayout, widget: QWidget) -> QLayout | None:
    if layout.indexOf(widget) >= 0:
        return layout
    for i in range(layout.count()):
        child = layout.itemAt(i).layout()
        if child is not None:
            found = _layout_holding(child, widget)
            if found is not None:
                return found
    return None


def insert_after(anchor: QWidget, widget: QWidget) -> bool:
    """Put `widget` right after `anchor` in the layout that holds it."""
    parent = anchor.parentWidget()
    layout = parent.layout() if parent is not None else None
    holder = _layout_holding(layout, anchor) if layout is not None else None
    if not isinstance(holder, QBoxLayout):
        return False
    holder.insertWidget(holder.indexOf(anchor) + 1, widget)
    return True


def install(form: QWidget, name: str, ctx: AppContext) -> None:
    form.setProperty("form_name", name)
    shortcuts.install_keys(form, name, ctx)
    if name in dragdrop.ACCEPTS or name == "startup":
        dragdrop.install_drop_target(form, name, ctx)
    style_plots(form)
    if name == "tracking" and form.findChild(QWidget, "night_mode") is None:
        anchor = getattr(form, "buttons", {}).get("new_zone")
        if anchor is not None:
            insert_after(anchor, theme.night_mode_button(form))
    if name == "tracking":
        _remember_started_videos(form)
        _recolour_banner_on_switch(form)
    if not ctx.screenshot_mode:
        keep_geometry(form, name)


def _recolour_banner_on_switch(form: QWidget) -> None:
    banner = getattr(form, "banner", None)
    if banner is None or not hasattr(form, "state"):
        return

    def recolour(*_a) -> None:
        banner.setStyleSheet(theme.banner_style(form.state))  # type: ignore[attr-defined]

    theme.notifier().changed.connect(recolour)
    form.destroyed.connect(lambda *_a: theme._disconnect(recolour))


def _remember_started_videos(form: QWidget) -> None:
    """A video the tracking form runs joins the recent videos, however it was chosen."""
    from pathlib import Path

    from app.gui import recent

    start = getattr(form, "buttons", {}).get("start")
    kind, path_edit = getattr(form, "source_kind", None), getattr(form, "path_edit", None)
    if start is None or kind is None or path_edit is None:
        return

    def started() -> None:
        path = Path(path_edit.text().strip())
        if kind.currentData() == "video" and path.is_file():
            recent.add_recent("video", path)

    start.clicked.connect(started)
