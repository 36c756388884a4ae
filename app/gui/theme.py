"""Light and night mode, and the "large controls" setting, for the whole application.

Every colour a form shows comes from here: the Qt palette (windows, text, buttons), a few named
tones for captions and messages (`tone`), and the plot colours (`plot_colours`). Night mode
follows the system's dark setting (`QStyleHints.colorScheme`) unless the user chose light or
night in Settings; `set_night_mode(True)` switches for the session. Widgets that paint their own
colours connect to `notifier().changed` and repaint; labels get their tone through a dynamic
property (`set_tone`) that the application's style sheet colours, so they follow a switch
without any code of their own.
"""

from __future__ import annotations

from dataclasses import dataclass

from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtGui import QColor, QGuiApplication, QPalette
from PySide6.QtWidgets import QApplication, QLabel, QWidget

from app.gui.prefs import UiPrefs, load_ui_prefs


@dataclass(frozen=True)
class Tones:
    caption: str
    ok: str
    warning: str
    error: str
    info: str


LIGHT_TONES = Tones(
    caption="#555555", ok="#1e7b34", warning="#a05a00", error="#b00020", info="#1f5fbf"
)
NIGHT_TONES = Tones(
    caption="#a8adb4", ok="#6fd08c", warning="#f0a84a", error="#ff7b7b", info="#7fb2ff"
)


@dataclass(frozen=True)
class PlotColours:
    background: tuple[int, int, int]
    axis: tuple[int, int, int]
    text: tuple[int, int, int]
    grid: tuple[int, int, int, int]
    path: tuple[int, int, int]
    drum_pen: tuple[int, int, int]
    drum_brush: tuple[int, int, int, int]
    marker_pen: tuple[int, int, int]
    marker_brush: tuple[int, int, int, int]
    cursor: tuple[int, int, int]
    video_background: tuple[int, int, int]
    video_text: tuple[int, int, int]


LIGHT_PLOT = PlotColours(
    background=(255, 255, 255),
    axis=(90, 90, 90),
    text=(50, 50, 50),
    grid=(0, 0, 0, 60),
    path=(40, 80, 200),
    drum_pen=(20, 20, 20),
    drum_brush=(60, 60, 60, 110),
    marker_pen=(0, 0, 0),
    marker_brush=(255, 255, 255, 230),
    cursor=(200, 30, 30),
    video_background=(20, 20, 24),
    video_text=(230, 230, 230),
)
NIGHT_PLOT = PlotColours(
    background=(24, 25, 28),
    axis=(120, 124, 130),
    text=(190, 194, 200),
    grid=(255, 255, 255, 40),
    path=(120, 170, 255),
    drum_pen=(230, 230, 230),
    drum_brush=(200, 200, 200, 90),
    marker_pen=(240, 240, 240),
    marker_brush=(30, 30, 30, 230),
    cursor=(255, 110, 110),
    video_background=(0, 0, 0),
    video_text=(170, 170, 170),
)
NIGHT_EMPTY_CELL = (46, 47, 52)  # a never-rolled cell at night (white would glare)


class ThemeNotifier(QObject):
    changed = Signal(bool)  # night mode on or off, or the pass palette changed


class _State:
    prefs: UiPrefs | None = None
    night: bool = False
    session_night: bool | None = None  # set_night_mode for this session
    notifier: ThemeNotifier | None = None
    base_style: str | None = None
    base_font_pt: float | None = None
    base_palette: QPalette | None = None
    told_platform: bool = False  # we set the platform's colour scheme (an explicit choice)
    watching_system: bool = False


_state = _State()


def notifier() -> ThemeNotifier:
    if _state.notifier is None:
        _state.notifier = ThemeNotifier()
    return _state.notifier


def prefs() -> UiPrefs:
    if _state.prefs is None:
        _state.prefs = load_ui_prefs()
    return _state.prefs


def is_night() -> bool:
    return _state.night


def tones() -> Tones:
    return NIGHT_TONES if _state.night else LIGHT_TONES


def tone(name: str) -> str:
    """The hex colour of a named tone (caption, ok, warning, error, info) in the current mode."""
    return getattr(tones(), name)


def plot_colours() -> PlotColours:
    return NIGHT_PLOT if _state.night else LIGHT_PLOT


def system_is_dark() -> bool:
    hints = QGuiApplication.styleHints()
    scheme = getattr(hints, "colorScheme", None)
    if scheme is None:  # Qt before 6.5: judge from the platform's window colour
        return QGuiApplication.palette().color(QPalette.ColorRole.Window).lightness() < 128
    return scheme() == Qt.ColorScheme.Dark


def wanted_night() -> bool:
    if _state.session_night is not None:
        return _state.session_night
    mode = prefs().theme
    if mode == "auto":
        return system_is_dark()
    return mode == "night"


# ---------------------------------------------------------------------- palettes
def night_palette() -> QPalette:
    p = QPalette()
    role, group = QPalette.ColorRole, QPalette.ColorGroup
    colours = {
        role.Window: "#26282c",
        role.WindowText: "#e3e5e8",
        role.Base: "#1c1d20",
        role.AlternateBase: "#2c2e33",
        role.ToolTipBase: "#33363b",
        role.ToolTipText: "#e3e5e8",
        role.PlaceholderText: "#8a8f96",
        role.Text: "#e3e5e8",
        role.Button: "#33363b",
        role.ButtonText: "#e3e5e8",
        role.BrightText: "#ff6b6b",
        role.Light: "#45484e",
        role.Midlight: "#3a3d42",
        role.Mid: "#2a2c30",
        role.Dark: "#151618",
        role.Shadow: "#000000",
        role.Highlight: "#3d7be0",
        role.HighlightedText: "#ffffff",
        role.Link: "#7fb2ff",
        role.LinkVisited: "#b99cff",
    }
    for r, c in colours.items():
        p.setColor(r, QColor(c))
    for r in (role.WindowText, role.Text, role.ButtonText):
        p.setColor(group.Disabled, r, QColor("#7a7e85"))
    p.setColor(group.Disabled, role.Button, QColor("#2c2e32"))
    return p


def light_palette() -> QPalette:
    base = _state.base_palette
    if base is not None and base.color(QPalette.ColorRole.Window).lightness() >= 128:
        return QPalette(base)  # the platform's own light palette
    from PySide6.QtWidgets import QStyleFactory

    fusion = QStyleFactory.create("Fusion")  # light whatever the system's scheme
    return fusion.standardPalette() if fusion is not None else QPalette()


def _style_sheet(night: bool, large: bool) -> str:
    t = NIGHT_TONES if night else LIGHT_TONES
    sheet = [
        f'QLabel[tone="{name}"] {{ color: {getattr(t, name)}; }}'
        for name in ("caption", "ok", "warning", "error", "info")
    ]
    if large:  # the cab: controls for a gloved finger on a touch screen
        sheet += [
            "QPushButton, QToolButton { min-height: 40px; padding: 4px 14px; }",
            "QComboBox, QSpinBox, QDoubleSpinBox, QLineEdit { min-height: 34px; }",
            "QAbstractSpinBox::up-button, QAbstractSpinBox::down-button { width: 30px; }",
            "QCheckBox::indicator, QRadioButton::indicator { width: 26px; height: 26px; }",
            "QTabBar::tab { min-height: 36px; padding: 4px 16px; }",
            "QScrollBar:vertical { width: 24px; } QScrollBar:horizontal { height: 24px; }",
        ]
    return "\n".join(sheet)


LARGE_FONT_FACTOR = 1.3


def apply(app: QApplication | None = None) -> bool:
    """Bring the palette, style sheet and fonts in line with the preferences; returns night."""
    app = app or QApplication.instance()  # type: ignore[assignment]
    if not isinstance(app, QApplication):
        return _state.night
    if _state.base_style is None:
        _state.base_style = app.style().name()
        _state.base_font_pt = app.font().pointSizeF()
        _state.base_palette = QPalette(app.palette())
    if not _state.watching_system:
        hints = QGuiApplication.styleHints()
        if hasattr(hints, "colorSchemeChanged"):
            hints.colorSchemeChanged.connect(lambda *_a: apply())
        _state.watching_system = True
    night = wanted_night()
    large = prefs().large_controls
    _tell_platform(night)
    if night:
        # native Windows styles ignore a custom palette; Fusion honours every role
        if app.style().name().lower() != "fusion":
            app.setStyle("Fusion")
        app.setPalette(night_palette())
    else:
        if _state.base_style and app.style().name().lower() != _state.base_style.lower():
            app.setStyle(_state.base_style)
        app.setPalette(light_palette())
    font = app.font()
    base = _state.base_font_pt or font.pointSizeF()
    if base > 0:
        font.setPointSizeF(base * (LARGE_FONT_FACTOR if large else 1.0))
        app.setFont(font)
    app.setStyleSheet(_style_sheet(night, large))
    _apply_pyqtgraph_defaults(night)
    changed = night != _state.night
    _state.night = night
    if changed:
        notifier().changed.emit(night)
    return night


def _tell_platform(night: bool) -> None:
    """Qt 6.8+: native parts (title bars, dialogs) follow an explicit choice; "auto" leaves
    the system in charge."""
    hints = QGuiApplication.styleHints()
    if not hasattr(hints, "setColorScheme"):
        return
    explicit = _state.session_night is not None or prefs().theme != "auto"
    if not explicit:
        if _state.told_platform:
            _state.told_platform = False
            hints.unsetColorScheme()
        return
    wanted = Qt.ColorScheme.Dark if night else Qt.ColorScheme.Light
    if hints.colorScheme() != wanted:
        _state.told_platform = True
        hints.setColorScheme(wanted)


def _apply_pyqtgraph_defaults(night: bool) -> None:
    import pyqtgraph as pg

    c = NIGHT_PLOT if night else LIGHT_PLOT
    pg.setConfigOptions(background=c.background, foreground=c.text)


def set_night_mode(on: bool) -> None:
    """Night mode on or off for this session (Settings chooses what the next start uses)."""
    _state.session_night = bool(on)
    apply()


def toggle_night_mode() -> bool:
    set_night_mode(not _state.night)
    return _state.night


def set_prefs(new: UiPrefs, save: bool = True) -> None:
    """New look preferences (from the Settings dialog): saved, then applied at once."""
    from app.gui.prefs import save_ui_prefs

    old_palette = prefs().pass_palette
    new.validate()
    _state.prefs = new
    _state.session_night = None  # an explicit choice replaces the session's toggle
    if save:
        save_ui_prefs(new)
    night_before = _state.night
    apply()
    if new.pass_palette != old_palette and night_before == _state.night:
        notifier().changed.emit(_state.night)


def restore_defaults() -> None:
    """Back to the application's look before the first `apply` (tests use it to clean up)."""
    app = QApplication.instance()
    _state.prefs = UiPrefs()
    _state.session_night = None
    hints = QGuiApplication.styleHints()
    if _state.told_platform and hasattr(hints, "unsetColorScheme"):
        hints.unsetColorScheme()
        _state.told_platform = False
    if isinstance(app, QApplication) and _state.base_style is not None:
        app.setStyleSheet("")
        if app.style().name().lower() != _state.base_style.lower():
            app.setStyle(_state.base_style)
        if _state.base_palette is not None:
            app.setPalette(_state.base_palette)
        font = app.font()
        if _state.base_font_pt and _state.base_font_pt > 0:
            font.setPointSizeF(_state.base_font_pt)
            app.setFont(font)
        _apply_pyqtgraph_defaults(False)
    if _state.night:
        _state.night = False
        notifier().changed.emit(False)


# ---------------------------------------------------------------------- helpers for forms
def set_tone(label: QLabel, name: str | None) -> None:
    """Colour a label by a named tone that follows night mode (None: the normal text colour)."""
    if label.property("tone") == (name or ""):
        return  # cheap when a readout is refreshed many times a second
    label.setProperty("tone", name or "")
    label.style().unpolish(label)
    label.style().polish(label)


def caption(label: QLabel) -> QLabel:
    """A dimmer caption above a value (instead of a hard-coded grey)."""
    set_tone(label, "caption")
    return label


def style_plot(widget: QWidget) -> None:
    """Give a pyqtgraph PlotWidget / GraphicsLayoutWidget of plots the mode's colours, now and
    on every switch."""
    import pyqtgraph as pg

    def restyle(*_a) -> None:
        c = plot_colours()
        widget.setBackground(c.background)  # type: ignore[attr-defined]
        items = []
        if isinstance(widget, pg.PlotWidget):
            items = [widget.getPlotItem()]
        else:
            layout = getattr(widget, "ci", None)
            items = [i for i in getattr(layout, "items", {}) if isinstance(i, pg.PlotItem)]
        for item in items:
            for name in ("left", "bottom", "right", "top"):
                axis = item.getAxis(name)
                axis.setPen(pg.mkPen(c.axis))
                axis.setTextPen(pg.mkPen(c.text))
            title = getattr(item, "titleLabel", None)
            if title is not None and title.text:
                title.setText(title.text, color=pg.mkColor(c.text))

    restyle()
    if not widget.property("theme_styled"):
        widget.setProperty("theme_styled", True)
        notifier().changed.connect(restyle)
        widget.destroyed.connect(lambda *_a: _disconnect(restyle))


def _disconnect(slot) -> None:
    try:
        notifier().changed.disconnect(slot)
    except (RuntimeError, TypeError):
        pass


def night_mode_button(parent: QWidget | None = None):
    """A checkable "Night" button that switches night mode and follows every other switch."""
    from PySide6.QtWidgets import QToolButton

    button = QToolButton(parent)
    button.setObjectName("night_mode")
    button.setText("Night")
    button.setCheckable(True)
    button.setChecked(is_night())
    button.setToolTip(f"Night mode: dark colours for the cab at night ({'Ctrl+Shift+N'})")
    button.toggled.connect(lambda on: on != is_night() and set_night_mode(on))

    def follow(night: bool) -> None:
        if button.isChecked() != night:
            button.blockSignals(True)
            button.setChecked(night)
            button.blockSignals(False)

    notifier().changed.connect(follow)
    button.destroyed.connect(lambda *_a: _disconnect(follow))
    return button


# Background and text of the tracking form's state banner, by state, in light and night mode.
LIGHT_BANNERS = {
    "idle": ("#e8e8e8", "#333333"),
    "preparing": ("#dde8f7", "#112233"),
    "running": ("#d9f2dd", "#0b4d18"),
    "paused": ("#fff1c9", "#5a4300"),
    "lost": ("#f8d0d0", "#7a0000"),
    "stalled": ("#ffe0b8", "#6b3500"),
    "finished": ("#dde8f7", "#112233"),
    "failed": ("#f8d0d0", "#7a0000"),
}
NIGHT_BANNERS = {
    "idle": ("#33363b", "#e3e5e8"),
    "preparing": ("#1f3350", "#cfe0ff"),
    "running": ("#1d3d25", "#a8f0b8"),
    "paused": ("#4a3d12", "#ffe49a"),
    "lost": ("#4d1f1f", "#ffb3b3"),
    "stalled": ("#4d3318", "#ffd29a"),
    "finished": ("#1f3350", "#cfe0ff"),
    "failed": ("#4d1f1f", "#ffb3b3"),
}


def banner_colours(state: str) -> tuple[str, str]:
    """(background, text) of a state banner in the current mode."""
    table = NIGHT_BANNERS if _state.night else LIGHT_BANNERS
    return table.get(state, table["idle"])


# Job status words (archive) and calibration quality words as tones.
STATUS_TONES = {
    "complete": "ok",
    "interrupted": "warning",
    "recording": "info",
    "stopped": "caption",
    "failed": "error",
    "good": "ok",
    "acceptable": "warning",
    "recalibrate": "error",
}


def status_colour(status: str) -> str:
    """Hex colour for a job status or a calibration quality word, in the current mode."""
    return tone(STATUS_TONES.get(status, "caption"))


def bad_row_background() -> QColor:
    """Background of a table row that needs attention (a calibration view that fits badly)."""
    return QColor(96, 44, 44) if _state.night else QColor(250, 205, 200)


def banner_style(state: str) -> str:
    """Style sheet of a state banner (the tracking form's) in the current mode."""
    bg, fg = banner_colours(state)
    return f"background: {bg}; color: {fg}; padding: 5px 8px; border-radius: 4px;"
