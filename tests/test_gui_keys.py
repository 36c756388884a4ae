"""Keyboard shortcuts, mnemonics, tooltips, drag-and-drop and recent files, driven like a user."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from PySide6.QtCore import QMimeData, QPoint, QPointF, Qt, QUrl
from PySide6.QtGui import QAction, QDragEnterEvent, QDropEvent
from PySide6.QtWidgets import QApplication

from app.gui import recent
from app.gui.application import make_context
from app.gui.startup import StartupWindow


@pytest.fixture
def window(startup_window):
    return startup_window


def _video(path: Path, frames: int = 6) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    rng = np.random.default_rng(1)
    for _ in range(frames):
        writer.write((rng.random((48, 64, 3)) * 255).astype(np.uint8))
    writer.release()
    assert path.stat().st_size > 0
    return path


def drop(widget, paths) -> bool:
    """Drag `paths` over `widget` and drop them, as the file manager would."""
    mime = QMimeData()
    mime.setUrls([QUrl.fromLocalFile(str(p)) for p in paths])
    centre = widget.rect().center()
    enter = QDragEnterEvent(
        QPoint(centre),
        Qt.DropAction.CopyAction,
        mime,
        Qt.MouseButton.LeftButton,
        Qt.KeyboardModifier.NoModifier,
    )
    QApplication.sendEvent(widget, enter)
    if not enter.isAccepted():
        return False
    event = QDropEvent(
        QPointF(centre),
        Qt.DropAction.CopyAction,
        mime,
        Qt.MouseButton.LeftButton,
        Qt.KeyboardModifier.NoModifier,
    )
    QApplication.sendEvent(widget, event)
    return event.isAccepted()


def test_a_video_dropped_on_the_tracking_form_becomes_its_source(window, qtbot, tmp_path):
    form = window.open_form("tracking")
    video = _video(tmp_path / "night run.avi")
    assert drop(form, [video])
    assert form.source_kind.currentData() == "video"
    assert Path(form.path_edit.text()) == video
    assert recent.recent_files("video") == [str(video.resolve())]
    # something RollerPath does not open is refused at the door
    other = tmp_path / "notes.txt"
    other.write_text("hello", encoding="utf-8")
    assert not drop(form, [other])


def test_images_and_a_folder_dropped_on_calibration_become_views(window, qtbot, tmp_path):
    form = window.open_form("calibration")
    folder = tmp_path / "views"
    folder.mkdir()
    for i in range(3):
        img = np.full((120, 160), 40 * i + 30, np.uint8)
        cv2.imwrite(str(folder / f"view{i}.png"), img)
    assert drop(form, [folder])
    assert len(form.views) == 3
    assert drop(form, [folder / "view0.png"])
    assert len(form.views) == 4


def test_an_archive_dropped_anywhere_opens_in_the_archive_viewer(window, qtbot, tmp_path):
    from app.core.archive.store import Archive

    archive_path = tmp_path / "usb" / "colleague.rollerpath"
    archive_path.parent.mkdir()
    Archive.open(archive_path, create=True).close()
    tracking = window.open_form("tracking")
    assert drop(tracking, [archive_path])  # the wrong form: goes to the archive viewer
    viewer = window.forms["archive"]
    assert viewer.archive is not None and Path(viewer.archive.path) == archive_path
    assert recent.recent_files("archive") == [str(archive_path.resolve())]
    # and the default archive is not changed by it
    assert window.ctx.settings.archive_path == ""
    second = tmp_path / "other.rollerpath"
    Archive.open(second, create=True).close()
    assert drop(viewer, [second])
    assert window.forms["archive"] is viewer and Path(viewer.archive.path) == second


def test_f1_opens_help_and_the_night_key_switches_every_view(window, qtbot):
    from app.gui import theme

    form = window.open_form("tracking")
    form.activateWindow()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is form, timeout=5000)
    qtbot.keyClick(form, Qt.Key.Key_F1)
    assert "help" in window.forms
    form.activateWindow()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is form, timeout=5000)
    was_night = theme.is_night()
    qtbot.keyClick(
        form, Qt.Key.Key_N, Qt.KeyboardModifier.ControlModifier | Qt.KeyboardModifier.ShiftModifier
    )
    try:
        assert theme.is_night() != was_night
        night = theme.is_night()
        bg = form.map.plot.backgroundBrush().color()
        assert (bg.lightness() < 80) == night  # the map follows
        button = form.findChild(type(form.buttons["start"]).__mro__[1], "night_mode")
        assert button is not None and button.isChecked() == night
    finally:
        theme.restore_defaults()


def test_space_pauses_and_n_starts_a_zone_on_a_running_job(window, qtbot):
    pytest.importorskip("app.core.simulate", reason="the demo scene needs app.core.simulate")
    form = window.open_form("tracking")
    form.max_frames = 100_000
    form.realtime.setChecked(True)  # the demo at its own pace: plenty of time for the keys
    form.start()
    qtbot.waitUntil(lambda: form.state == "running" and form.frames_done >= 5, timeout=60_000)
    form.activateWindow()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is form, timeout=5000)
    form.buttons["start"].setFocus()  # a focused button must not swallow the Space key
    qtbot.keyClick(form, Qt.Key.Key_Space)
    qtbot.waitUntil(lambda: form.state == "paused", timeout=30_000)
    qtbot.keyClick(form, Qt.Key.Key_Space)
    qtbot.waitUntil(lambda: form.state == "running", timeout=30_000)
    # an N typed into a number field belongs to the field, not to the new-zone key
    new_zone = form.findChild(QAction, "action_new_zone")
    fired = []
    new_zone.triggered.connect(lambda *_a: fired.append(1))
    form.required.setFocus()
    qtbot.keyClick(form.required, Qt.Key.Key_N)
    assert fired == [] and form.zone == 1
    form.map.setFocus()
    qtbot.keyClick(form, Qt.Key.Key_N)
    assert fired == [1]
    qtbot.waitUntil(lambda: form.zone == 2, timeout=30_000)
    form.close()


def test_buttons_get_mnemonics_and_tracker_parameters_tooltips(window):
    form = window.open_form("tracking")
    texts = [b.text() for b in form.buttons.values()]
    assert all("&" in t for t in texts), texts
    letters = [t[t.index("&") + 1].lower() for t in texts]
    assert len(set(letters)) == len(letters)  # one letter per button
    for field, widget in form.params.items():
        assert len(widget.toolTip()) > 20, field
    start_texts = [b.text() for b in window.buttons.values()]
    assert all("&" in t for t in start_texts)


def test_recent_files_are_newest_first_without_repeats_or_missing_files(tmp_path):
    a, b = tmp_path / "a.mp4", tmp_path / "b.mp4"
    a.write_bytes(b"x")
    b.write_bytes(b"x")
    recent.add_recent("video", a)
    recent.add_recent("video", b)
    recent.add_recent("video", a)
    assert recent.recent_files("video") == [str(a.resolve()), str(b.resolve())]
    b.unlink()
    assert recent.recent_files("video") == [str(a.resolve())]
    for i in range(recent.MAX_RECENT + 3):
        p = tmp_path / f"v{i}.mp4"
        p.write_bytes(b"x")
        recent.add_recent("video", p)
    assert len(recent.recent_files("video")) == recent.MAX_RECENT
    with pytest.raises(KeyError, match="no recent list"):
        recent.recent_files("spreadsheets")


def test_every_form_remembers_its_window_geometry(qtbot):
    ctx = make_context()  # not a screenshot: geometry is kept
    win = StartupWindow(ctx)
    qtbot.addWidget(win)
    win.show()
    form = win.open_form("help")
    form.resize(777, 555)
    form.close()
    QApplication.processEvents()
    again = win.open_form("help")
    assert (again.width(), again.height()) == (777, 555)
    again.close()
    win.close()


def test_what_a_path_is_decides_where_it_opens(tmp_path):
    from app.core.camera import load_camera, save_camera
    from app.core.paths import default_calibration_file
    from app.gui.dragdrop import HOME_FORM, classify

    video = _video(tmp_path / "run.avi")
    image = tmp_path / "view.png"
    cv2.imwrite(str(image), np.zeros((8, 8), np.uint8))
    cal = save_camera(load_camera(default_calibration_file()), tmp_path / "cam.yaml")
    plane = tmp_path / "plane.yaml"
    plane.write_text("%YAML 1.2\n---\nhomography: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n", "utf-8")
    notes = tmp_path / "notes.yaml"
    notes.write_text("shopping: [milk]\n", "utf-8")
    kinds = {
        p.name: classify(p)
        for p in (video, image, cal, plane, notes, tmp_path, tmp_path / "jobs.rollerpath")
    }
    assert kinds == {
        "run.avi": "video",
        "view.png": "images",
        "cam.yaml": "calibration",
        "plane.yaml": "ground_plane",
        "notes.yaml": None,
        tmp_path.name: "folder",
        "jobs.rollerpath": "archive",
    }
    assert [HOME_FORM[k] for k in ("video", "archive", "images", "ground_plane")] == [
        "tracking",
        "archive",
        "calibration",
        "homography",
    ]


def test_a_video_started_from_the_tracking_form_joins_the_recent_videos(window, qtbot, tmp_path):
    form = window.open_form("tracking")
    video = _video(tmp_path / "typed.avi", frames=3)
    form.source_kind.setCurrentIndex(form.source_kind.findData("video"))
    form.path_edit.setText(str(video))  # as the Browse button would
    assert recent.recent_files("video") == []
    qtbot.mouseClick(form.buttons["start"], Qt.MouseButton.LeftButton)
    assert recent.recent_files("video") == [str(video.resolve())]
    qtbot.waitUntil(lambda: not form.running, timeout=60_000)  # 3 frames, or refused
    form.close()


def test_ctrl_e_exports_the_shown_job_in_the_chosen_format(window, qtbot, tmp_path, monkeypatch):
    from PySide6.QtWidgets import QFileDialog

    from app.gui.archive.demo import make_demo_archive

    db = make_demo_archive(tmp_path)
    viewer = window.open_form("archive", archive_path=str(db))
    name = viewer.job_names()[0]
    with qtbot.waitSignal(viewer.job_loaded, timeout=20000):
        viewer.select_job(name)
    out = tmp_path / "map.png"
    # the user picks the PNG picture in the save dialog
    monkeypatch.setattr(
        QFileDialog, "getSaveFileName", staticmethod(lambda *a, **k: (str(out), "Map PNG (*.png)"))
    )
    viewer.activateWindow()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is viewer, timeout=5000)
    with qtbot.waitSignal(viewer.export_done, timeout=30000):
        qtbot.keyClick(viewer, Qt.Key.Key_E, Qt.KeyboardModifier.ControlModifier)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
