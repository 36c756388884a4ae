"""Night mode, captions that stay readable, the dark map, and the colour-blind-safe palette."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from PySide6.QtGui import QPalette
from PySide6.QtWidgets import QLabel

from app.core.passmap import PassGrid
from app.gui import prefs, theme
from app.gui.widgets import pass_palette as pass_palette

# Machado, Oliveira & Fernandes (2009), severity 1.0, applied to linear RGB
CVD = {
    "protanopia": np.array(
        [
            [0.152286, 1.052583, -0.204868],
            [0.114503, 0.786281, 0.099216],
            [-0.003882, -0.048116, 1.051998],
        ]
    ),
    "deuteranopia": np.array(
        [
            [0.367322, 0.860646, -0.227968],
            [0.280085, 0.672501, 0.047413],
            [-0.011820, 0.042940, 0.968881],
        ]
    ),
    "tritanopia": np.array(
        [
            [1.255528, -0.076749, -0.178779],
            [-0.078411, 0.930809, 0.147602],
            [0.004733, 0.691367, 0.303900],
        ]
    ),
}


def _linear(rgb: np.ndarray) -> np.ndarray:
    c = rgb / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return lin


def _min_delta_e(colours: np.ndarray, matrix: np.ndarray) -> float:
    lin = _linear(colours.astype(float)) @ matrix.T
    lin = np.clip(lin, 0, 1)
    srgb = np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1 / 2.4) - 0.055)
    lab = cv2.cvtColor(np.float32(srgb)[None], cv2.COLOR_RGB2LAB)[0].astype(float)
    return min(
        float(np.linalg.norm(lab[i] - lab[j]))
        for i in range(len(lab))
        for j in range(i + 1, len(lab))
    )


def _classes(palette: str, required: int, night: bool) -> np.ndarray:
    table = pass_palette.colour_table(required, 2, palette, night)
    # never rolled, each count below the target, the target, over-rolled
    return np.vstack([table[: required + 1], table[-1:]])


@pytest.mark.parametrize("night", [False, True])
@pytest.mark.parametrize("required", [2, 3, 4])
def test_colour_blind_palette_keeps_every_class_apart(required, night):
    for name, matrix in CVD.items():
        assert _min_delta_e(_classes("colour-blind", required, night), matrix) > 18, name


def test_the_standard_ramp_is_what_colour_blind_drivers_cannot_read():
    worst_standard = min(_min_delta_e(_classes("standard", 4, False), m) for m in CVD.values())
    worst_safe = min(_min_delta_e(_classes("colour-blind", 4, False), m) for m in CVD.values())
    assert worst_standard < 13 < 19 < worst_safe


def _contrast(a, b) -> float:
    def lum(c):
        c = np.asarray(c, float) / 255
        c = np.where(c <= 0.03928, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
        return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]

    hi, lo = sorted((lum(a), lum(b)), reverse=True)
    return (hi + 0.05) / (lo + 0.05)


@pytest.fixture
def restore_mode(qapp):
    yield
    theme.restore_defaults()


def _rendered_text_contrast(label: QLabel) -> float:
    image = label.grab().toImage().convertToFormat(label.grab().toImage().Format.Format_RGB888)
    w, h = image.width(), image.height()
    arr = np.frombuffer(image.constBits(), np.uint8, image.bytesPerLine() * h).reshape(h, -1)
    arr = arr[:, : w * 3].reshape(h, w, 3)
    background = np.median(arr.reshape(-1, 3), axis=0)
    far = np.abs(arr.astype(int) - background).sum(axis=2)
    ink = arr[np.unravel_index(np.argmax(far), far.shape)]
    return _contrast(ink, background)


@pytest.mark.parametrize("night", [False, True])
def test_captions_stay_readable_in_both_modes(qtbot, restore_mode, night):
    theme.set_night_mode(night)
    window_colour = qtbot_app_palette_window()
    assert (window_colour.lightness() < 100) == night
    caption = theme.caption(QLabel("Frame rate MMMM"))
    qtbot.addWidget(caption)
    caption.resize(200, 30)
    caption.show()
    assert _rendered_text_contrast(caption) >= 4.5  # WCAG AA for normal text
    for name in ("ok", "warning", "error"):
        label = QLabel("Status MMMM")
        qtbot.addWidget(label)
        theme.set_tone(label, name)
        label.resize(200, 30)
        label.show()
        assert _rendered_text_contrast(label) >= 3.0, name


def qtbot_app_palette_window():
    from PySide6.QtWidgets import QApplication

    return QApplication.palette().color(QPalette.ColorRole.Window)


def test_the_map_goes_dark_and_follows_the_palette_at_once(qtbot, restore_mode):
    from app.gui.widgets.map_view import MapView

    theme.set_night_mode(False)
    view = MapView()
    qtbot.addWidget(view)
    view.resize(400, 400)
    view.show()
    view.set_grid(PassGrid(np.array([[0, 1, 4], [9, 2, 0]], np.int32), 0.0, 0.0, 0.5))
    assert tuple(view.cells.image[0, 0]) == (255, 255, 255)
    day = view.plot.grab().toImage().pixelColor(5, 5).lightness()
    theme.set_night_mode(True)
    night = view.plot.grab().toImage().pixelColor(5, 5).lightness()
    assert day > 200 and night < 60
    assert tuple(view.cells.image[0, 0]) == theme.NIGHT_EMPTY_CELL  # no glaring white cells
    # the legend writes the counts and their share of the rolled cells
    texts = [label.text() for label in view.legend_labels]
    assert texts[1].startswith("1 ·") and texts[1].endswith("25%")
    assert view.class_shares()[-1] == pytest.approx(0.25)  # the 9: over-rolled


def test_palette_choice_is_kept_and_applied(qtbot, restore_mode):
    from app.gui.widgets.map_view import MapView

    view = MapView()
    qtbot.addWidget(view)
    view.set_grid(PassGrid(np.array([[4]], np.int32), 0.0, 0.0, 0.5))
    standard = tuple(view.cells.image[0, 0])
    theme.set_prefs(prefs.UiPrefs(theme="light", pass_palette="colour-blind"))
    try:
        assert tuple(view.cells.image[0, 0]) == pass_palette.CB_TARGET != standard
        assert prefs.load_ui_prefs().pass_palette == "colour-blind"  # saved for the next start
    finally:
        theme.set_prefs(prefs.UiPrefs())


def test_night_follows_the_system_setting_when_asked(qapp, restore_mode):
    from PySide6.QtCore import Qt
    from PySide6.QtGui import QGuiApplication

    hints = QGuiApplication.styleHints()
    if not hasattr(hints, "setColorScheme"):
        pytest.skip("Qt before 6.8 cannot set the colour scheme")
    theme.set_prefs(prefs.UiPrefs(theme="auto"), save=False)
    try:
        hints.setColorScheme(Qt.ColorScheme.Dark)
        if hints.colorScheme() != Qt.ColorScheme.Dark:
            pytest.skip("this platform plugin has no colour scheme")
        theme.apply()
        assert theme.is_night()
        hints.setColorScheme(Qt.ColorScheme.Light)
        theme.apply()
        assert not theme.is_night()
    finally:
        hints.unsetColorScheme()
        theme.set_prefs(prefs.UiPrefs(), save=False)


def test_large_controls_make_buttons_bigger(qtbot, restore_mode):
    from PySide6.QtWidgets import QPushButton

    small = QPushButton("Start")
    qtbot.addWidget(small)
    normal_height = small.sizeHint().height()
    theme.set_prefs(prefs.UiPrefs(large_controls=True), save=False)
    try:
        big = QPushButton("Start")
        qtbot.addWidget(big)
        assert big.sizeHint().height() >= 40 > normal_height
    finally:
        theme.set_prefs(prefs.UiPrefs(), save=False)


def test_settings_dialog_switches_night_mode_and_keeps_the_choice(qtbot, restore_mode):
    from app.gui.application import make_context
    from app.gui.settings_dialog import SettingsDialog

    dialog = SettingsDialog(make_context())
    qtbot.addWidget(dialog)
    dialog.theme.setCurrentIndex(dialog.theme.findData("night"))
    dialog.pass_palette.setCurrentIndex(dialog.pass_palette.findData("colour-blind"))
    dialog.accept()
    assert theme.is_night()
    saved = prefs.load_ui_prefs()
    assert (saved.theme, saved.pass_palette, saved.large_controls) == (
        "night",
        "colour-blind",
        False,
    )
    theme.set_night_mode(False)  # the session switch overrides the saved choice ...
    assert not theme.is_night()
    assert prefs.load_ui_prefs().theme == "night"  # ... without changing it


@pytest.mark.parametrize("palette", ["standard", "colour-blind"])
def test_pass_colours_stay_apart_at_night_for_normal_vision(palette):
    night = _min_delta_e(_classes(palette, 4, True), np.eye(3))
    day = _min_delta_e(_classes(palette, 4, False), np.eye(3))
    assert night > 20 and day > 20
