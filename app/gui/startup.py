"""The start window, "Path Count Mapping": one entry per task, each opening its own form."""

from __future__ import annotations

import logging

from PySide6.QtCore import QSettings, Qt
from PySide6.QtGui import QCloseEvent, QFont
from PySide6.QtWidgets import (
    QFrame,
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QMessageBox,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from app import __version__
from app.gui.context import AppContext
from app.gui.errors import show_exception
from app.gui.forms import FORMS, FormUnavailable, load_form_module
from app.gui.style import app_icon, icon_path

log = logging.getLogger(__name__)

ENTRIES = ("calibration", "homography", "tracking", "archive", "help")


class StartupWindow(QMainWindow):
    def __init__(self, ctx: AppContext) -> None:
        super().__init__()
        self.ctx = ctx
        ctx.open_form = self.open_form
        self.forms: dict[str, QWidget] = {}
        self.buttons: dict[str, QPushButton] = {}
        self.setWindowTitle("Path Count Mapping")
        self.setWindowIcon(app_icon())
        self.setObjectName("startup")

        central = QWidget()
        outer = QVBoxLayout(central)
        outer.setContentsMargins(24, 20, 24, 16)
        outer.setSpacing(10)

        header = QHBoxLayout()
        logo = QLabel()
        pix = app_icon().pixmap(64, 64)
        logo.setPixmap(pix)
        header.addWidget(logo)
        titles = QVBoxLayout()
        title = QLabel("Path Count Mapping")
        font = QFont()
        font.setPointSize(18)
        font.setBold(True)
        title.setFont(font)
        titles.addWidget(title)
        titles.addWidget(QLabel("RollerPath — compaction pass mapping from one camera, no GNSS"))
        header.addLayout(titles, 1)
        outer.addLayout(header)

        line = QFrame()
        line.setFrameShape(QFrame.Shape.HLine)
        outer.addWidget(line)

        for step, name in enumerate(ENTRIES, start=1):
            info = FORMS[name]
            row = QHBoxLayout()
            button = QPushButton(info.title)
            button.setObjectName(f"open_{name}")
            button.setMinimumSize(230, 40)
            button.setIconSize(button.iconSize() * 1.5)
            button.clicked.connect(lambda _=False, n=name: self.open_form(n))
            self.buttons[name] = button
            number = QLabel(f"{step}." if name != "help" else "?")
            number.setFixedWidth(22)
            number.setAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
            row.addWidget(number)
            row.addWidget(button)
            summary = QLabel(info.summary)
            summary.setWordWrap(True)
            row.addWidget(summary, 1)
            outer.addLayout(row)

        outer.addStretch(1)
        settings_row = QHBoxLayout()
        settings_row.addStretch(1)
        self.settings_button = QPushButton("Settings…")
        self.settings_button.setObjectName("open_settings")
        self.settings_button.clicked.connect(self.edit_settings)
        settings_row.addWidget(self.settings_button)
        outer.addLayout(settings_row)
        self.notice = QLabel()
        self.notice.setWordWrap(True)
        self.notice.setObjectName("notice")
        self.notice.setStyleSheet("color: #a05a00;")
        outer.addWidget(self.notice)
        self.setCentralWidget(central)
        self._show_settings_summary()
        warnings = [w for w in (ctx.settings_warning, ctx.log_warning) if w]
        self.notice.setText("\n".join(warnings))
        self.notice.setVisible(bool(warnings))
        self.resize(640, 420)
        self._restore_geometry()
        _ = icon_path  # icons are plain files under resources/icons

    def _show_settings_summary(self) -> None:
        s = self.ctx.settings
        self.statusBar().showMessage(
            f"Version {__version__} · units: {s.units} · roller {s.roller_width_m:g} m · "
            f"{s.required_passes} passes required · preset {s.preset}"
        )

    def edit_settings(self) -> bool:
        from app.gui.settings_dialog import SettingsDialog

        dialog = SettingsDialog(self.ctx, self)
        accepted = dialog.exec() == SettingsDialog.DialogCode.Accepted
        if accepted:
            self._show_settings_summary()
            self.notice.setVisible(False)
        return accepted

    # ------------------------------------------------------------------ forms
    def open_form(self, name: str, **kwargs) -> QWidget | None:
        """Open (or raise) a form; tell the user politely if it does not exist yet."""
        existing = self.forms.get(name)
        if existing is not None and not kwargs:
            existing.show()
            existing.raise_()
            existing.activateWindow()
            return existing
        try:
            module = load_form_module(name)
            widget = module.create(self.ctx, **kwargs)
        except FormUnavailable as exc:
            self._polite(str(exc))
            return None
        except Exception as exc:
            show_exception(self, FORMS[name].title, exc)
            return None
        widget.setWindowIcon(app_icon())
        widget.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose, True)
        widget.destroyed.connect(lambda *_a, n=name: self.forms.pop(n, None))
        self.forms[name] = widget
        widget.show()
        return widget

    def _polite(self, text: str) -> None:
        self.statusBar().showMessage(text, 8000)
        box = QMessageBox(QMessageBox.Icon.Information, "Not available yet", text, parent=self)
        box.setObjectName("unavailable")
        box.setModal(False)
        box.show()

    # ------------------------------------------------------------------ geometry
    def _restore_geometry(self) -> None:
        if self.ctx.screenshot_mode:
            return
        geometry = QSettings("RollerPath", "RollerPath").value("startup/geometry")
        if geometry is not None:
            self.restoreGeometry(geometry)

    def closeEvent(self, event: QCloseEvent) -> None:  # noqa: N802 (Qt name)
        if not self.ctx.screenshot_mode:
            QSettings("RollerPath", "RollerPath").setValue("startup/geometry", self.saveGeometry())
        for widget in list(self.forms.values()):
            widget.close()
        super().closeEvent(event)


def create(ctx: AppContext) -> StartupWindow:
    return StartupWindow(ctx)
