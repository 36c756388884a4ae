"""The start window: five entries, each doing something sensible; screenshots; errors."""

from __future__ import annotations

import json

import pytest
from PySide6.QtWidgets import QApplication, QWidget

from app.gui import forms
from app.gui.application import make_context
from app.gui.startup import ENTRIES, StartupWindow


@pytest.fixture
def window(startup_window):
    return startup_window


def test_title_and_the_entries(window):
    assert window.windowTitle() == "Path Count Mapping"
    labels = [window.buttons[n].text().replace("&", "") for n in ENTRIES]  # Alt+letter marks
    assert labels == [
        "Calibrate the Camera",
        "Ground Plane (homography)",
        "Start Tracking",
        "View the Archive",
        "Site Map",
        "Help",
    ]
    assert not window.windowIcon().isNull()


@pytest.mark.parametrize("name", ENTRIES)
def test_each_entry_opens_its_form_or_says_it_is_not_ready(window, qtbot, name, monkeypatch):
    # Forms that would start long work on their own are not started here: only opened.
    window.buttons[name].click()
    qtbot.wait(50)
    form = window.forms.get(name)
    if form is not None:
        assert isinstance(form, QWidget) and form.isVisible()
        assert form.windowTitle()
        # a second click raises the same window instead of opening a second one
        window.buttons[name].click()
        assert window.forms[name] is form
        form.close()
    else:
        boxes = [w for w in QApplication.topLevelWidgets() if w.objectName() == "unavailable"]
        assert boxes and "not available" in boxes[-1].text()


def test_unavailable_form_is_polite(window, qtbot, monkeypatch):
    monkeypatch.setitem(
        forms.FORMS,
        "calibration",
        forms.FormInfo("calibration", "Calibrate the Camera", "app.gui._no_such_form", "x"),
    )
    assert window.open_form("calibration") is None
    boxes = [w for w in QApplication.topLevelWidgets() if w.objectName() == "unavailable"]
    assert boxes and "not available in this version yet" in boxes[-1].text()


def test_help_shows_the_guide(qtbot):
    from app.gui.help_form import HelpForm

    form = HelpForm(make_context(screenshot_mode=True))
    qtbot.addWidget(form)
    assert form.topics.count() >= 5
    assert "RollerPath" in form.browser.toPlainText()
    form.topics.setCurrentRow(1)
    assert "Calibrate" in form.browser.toPlainText()


def test_corrupt_settings_start_with_a_notice(qtbot, private_home):
    cfg = private_home / "config"
    cfg.mkdir(parents=True, exist_ok=True)
    (cfg / "settings.json").write_text(json.dumps({"schema_version": 1, "units": 7}))
    ctx = make_context(screenshot_mode=True)
    win = StartupWindow(ctx)
    qtbot.addWidget(win)
    assert ctx.settings.units == "metric"
    assert "units" in win.notice.text() and win.notice.isVisibleTo(win)


@pytest.mark.parametrize("name", ["startup", "help"])
def test_screenshot_command_writes_a_real_picture(tmp_path, name, qapp):
    import cv2

    from app.gui.screenshot import render_form

    out = render_form(name, tmp_path / f"{name}.png")
    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] > 200 and img.shape[1] > 300
    assert img.std() > 10  # not a blank image


def test_settings_dialog_saves_and_validates(qtbot, private_home):
    from app.core.settings import load_settings, settings_file
    from app.gui.settings_dialog import SettingsDialog

    ctx = make_context(screenshot_mode=True)
    dialog = SettingsDialog(ctx)
    qtbot.addWidget(dialog)
    dialog.units.setCurrentText("imperial")
    dialog.required.setValue(6)
    dialog.backend.setCurrentIndex(dialog.backend.findData("dshow"))
    dialog.accept()
    saved = load_settings(settings_file())
    assert (saved.units, saved.required_passes, saved.camera_backend) == ("imperial", 6, "dshow")
    assert ctx.settings == saved


def test_qt_binding_keeps_none_alive(qapp):
    """PySide6 6.12.0 dropped a reference to None on every void call (fatal on Python 3.11)."""
    import sys

    from PySide6.QtWidgets import QLabel

    label = QLabel()
    before = sys.getrefcount(None)
    for _ in range(5000):
        label.setText("x")
    assert sys.getrefcount(None) - before > -100


def test_start_menu_self_test_shows_its_result_in_a_dialog(qapp, qtbot):
    """The Windows Start-menu entry runs `--self-test-dialog`: a window, not a closing console."""
    from PySide6.QtCore import QTimer

    from app.gui.application import run_self_test_dialog

    seen: dict[str, str] = {}

    def close_when_shown() -> None:
        for w in QApplication.topLevelWidgets():
            if w.objectName() == "self_test_result" and w.isVisible():
                seen["text"], seen["details"] = w.text(), w.detailedText()
                w.done(0)
                timer.stop()

    timer = QTimer()
    timer.timeout.connect(close_when_shown)
    timer.start(50)
    status = run_self_test_dialog()
    timer.stop()
    assert status == 0
    assert seen["text"] == "This installation works."
    assert "self-test passed" in seen["details"] and "ok    tracking" in seen["details"]


def test_first_run_checklist_links_each_open_item_to_its_form(window, qtbot, tmp_path):
    from app.gui.startup import checklist

    items = {i.key: i for i in checklist(window.ctx)}
    assert not items["calibration"].done and not items["ground_plane"].done
    label = window.checklist_labels["calibration"]
    assert "href='calibration'" in label.text()
    label.linkActivated.emit("calibration")
    assert "calibration" in window.forms
    cal = tmp_path / "mine.yaml"
    cal.write_text("camera_matrix: []\n", encoding="utf-8")
    window.ctx.settings.last_calibration = str(cal)
    window.refresh_checklist()
    assert "✔" in label.text() and "mine.yaml" in label.text() and "href" not in label.text()


def test_screenshot_command_renders_night_mode(tmp_path):
    """`python -m app screenshot FORM OUT.png --night`, as a process, as the checks run it."""
    import os
    import subprocess
    import sys

    import cv2

    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    pictures = {}
    for mode in ("day", "night"):
        out = tmp_path / f"help-{mode}.png"
        args = [sys.executable, "-m", "app", "screenshot", "help", str(out)]
        result = subprocess.run(
            [*args, *(["--night"] if mode == "night" else [])],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
        assert result.returncode == 0, result.stderr
        pictures[mode] = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    assert pictures["day"].mean() > 180  # white pages
    assert pictures["night"].mean() < 70  # dark pages, light text
    assert pictures["night"].std() > 5


def test_settings_dialog_site_link_and_roller_profile_are_saved(qtbot, private_home, tmp_path):
    from app.core.settings import load_settings, settings_file
    from app.gui.settings_dialog import SettingsDialog

    ctx = make_context(screenshot_mode=True)
    dialog = SettingsDialog(ctx)
    qtbot.addWidget(dialog)
    assert [dialog.tabs.tabText(i).replace("&", "") for i in range(dialog.tabs.count())] == [
        "General",
        "Roller  temperature",
        "Site link",
    ]
    dialog.broker_host.setText("10.0.0.5")
    dialog.broker_port.setValue(8883)
    dialog.broker_tls.setChecked(True)
    dialog.site_name.setText("I-80 lot 12")
    dialog.roller_id.setText("breakdown-1")
    dialog.max_speed.setValue(30.0)
    dialog.cessation.setValue(85.0)
    dialog.max_turn.setValue(dialog.max_turn.maximum() + 100)  # clamped to the settings' range
    dialog.tabs.setCurrentIndex(2)
    dialog.grab().save(str(tmp_path / "settings_site.png"))
    import shutil

    shutil.copy(tmp_path / "settings_site.png", "/tmp/settings_site.png")
    dialog.accept()
    saved = load_settings(settings_file())
    assert (saved.site_broker_host, saved.site_broker_port, saved.site_broker_tls) == (
        "10.0.0.5",
        8883,
        True,
    )
    assert (saved.site_name, saved.site_roller_id) == ("I-80 lot 12", "breakdown-1")
    assert (saved.roller_max_speed_kmh, saved.cessation_temp_c) == (30.0, 85.0)
    assert saved.roller_max_turn_rate_dps == 360.0
