"""Settings accepted while a tracking form is open reach that form (and are not overwritten
by its older values at the next Start)."""

from __future__ import annotations

import pytest


@pytest.fixture
def window(qtbot, private_home):
    from app.gui.application import make_context
    from app.gui.startup import create

    ctx = make_context()
    ctx.screenshot_mode = True  # no files written by Start
    win = create(ctx)
    qtbot.addWidget(win)
    return win


def _accept_settings(qtbot, win, units: str, width_m: float, passes: int, preset: str) -> None:
    from app.gui.settings_dialog import SettingsDialog

    dialog = SettingsDialog(win.ctx, win)
    qtbot.addWidget(dialog)
    dialog.units.setCurrentText(units)
    dialog.roller_width.setValue(width_m)
    dialog.required.setValue(passes)
    dialog.preset.setCurrentText(preset)
    dialog.accept()
    win.settings_accepted()  # what edit_settings does once the dialog is accepted


def test_an_open_tracking_form_takes_the_accepted_settings(qtbot, window):
    form = window.open_form("tracking")
    assert form is not None
    panel = form.settings_panel
    assert panel.roller_width_m != pytest.approx(2.13)
    _accept_settings(qtbot, window, "imperial", 2.13, 6, "medium")
    assert panel.roller_width_m == pytest.approx(2.13)
    assert panel.roller_width.suffix().strip() == "ft"
    assert panel.roller_width.value() == pytest.approx(2.13 / 0.3048, rel=1e-3)
    assert form.required.value() == 6
    assert form.preset.currentData() == "medium"
    assert form.units == "imperial"
    assert form.map.roller_width_m == pytest.approx(2.13)
    assert form.passmap_config().roller_width_m == pytest.approx(2.13)
    assert form.passmap_config().required_passes == 6


def test_settings_accepted_during_a_run_wait_for_its_end(qtbot, window):
    form = window.open_form("tracking")
    width_before = form.settings_panel.roller_width_m
    required_before = form.required.value()
    assert (width_before, required_before) != (pytest.approx(1.7), 3)
    form.worker = object()  # a run in progress
    try:
        _accept_settings(qtbot, window, "metric", 1.7, 3, "low")
        assert form.settings_panel.roller_width_m == pytest.approx(width_before)
        assert form.required.value() == required_before
    finally:
        form.worker = None
    assert form._settings_pending
    assert form.apply_settings()  # what the end of the run does
    assert form.settings_panel.roller_width_m == pytest.approx(1.7)
    assert form.required.value() == 3 and form.preset.currentData() == "low"
