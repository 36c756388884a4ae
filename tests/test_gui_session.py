"""Session-only settings: a double-clicked archive never becomes the default archive."""

from __future__ import annotations

import json

from app.core.settings import load_settings, settings_file
from app.gui.application import make_context


def test_double_clicked_archive_stays_out_of_the_saved_settings(private_home):
    """Regression: the next save (of any setting) used to make the session's archive the default."""
    ctx = make_context()
    ctx.settings.required_passes = 5
    assert ctx.save_settings() is None
    usb = str(private_home / "usb" / "colleague.rollerpath")
    ctx.set_for_session("archive_path", usb)
    assert ctx.settings.archive_file().name == "colleague.rollerpath"  # in use now

    ctx.settings.required_passes = 7  # e.g. the tracking form saves its job defaults
    assert ctx.save_settings() is None
    on_disk = json.loads(settings_file().read_text(encoding="utf-8"))
    assert on_disk["archive_path"] == ""
    assert on_disk["required_passes"] == 7
    assert ctx.settings.archive_path == usb  # still in use for this session
    # the next start uses the default archive again
    assert make_context().settings.archive_path == ""


def test_settings_dialog_keeps_the_session_archive_out_unless_changed(qtbot, private_home):
    from app.gui.settings_dialog import SettingsDialog

    ctx = make_context()
    usb = str(private_home / "usb" / "colleague.rollerpath")
    ctx.set_for_session("archive_path", usb)
    dialog = SettingsDialog(ctx)
    qtbot.addWidget(dialog)
    dialog.units.setCurrentText("imperial")
    dialog.accept()
    saved = load_settings(settings_file())
    assert (saved.units, saved.archive_path) == ("imperial", "")
    assert ctx.settings.archive_path == usb

    # choosing an archive in the dialog is the user's decision: that one is saved
    mine = str(private_home / "mine.rollerpath")
    dialog = SettingsDialog(ctx)
    qtbot.addWidget(dialog)
    dialog.archive.setText(mine)
    dialog.accept()
    assert load_settings(settings_file()).archive_path == mine
    assert not ctx.is_session_only("archive_path")


def test_the_camera_lever_is_a_roller_setting_saved_from_the_dialog(qtbot, private_home):
    from app.gui.settings_dialog import SettingsDialog

    ctx = make_context()
    dialog = SettingsDialog(ctx)
    qtbot.addWidget(dialog)
    assert dialog.lever.value() == 0.0 and dialog.lever.suffix() == " m"
    assert (dialog.lever.minimum(), dialog.lever.maximum()) == (-5.0, 5.0)
    dialog.lever.setValue(1.7)
    dialog.accept()
    assert load_settings(settings_file()).roller_camera_lever_m == 1.7
    assert ctx.settings.roller_camera_lever_m == 1.7
