"""The start window, "Path Count Mapping": one entry per task, each opening its own form.

Above the entries a first-run checklist (camera calibrated? ground plane set? archive chosen?)
links each open item to its form; below them the recent videos, archives and calibrations, the
night-mode switch and the settings. Every form opened from here gets the application's
shortcuts, drop target, plot colours and remembered geometry (`app.gui.form_setup`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtGui import QCloseEvent, QFont
from PySide6.QtWidgets import (
    QFrame,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QMenu,
    QMessageBox,
    QPushButton,
    QToolButton,
    QVBoxLayout,
    QWidget,
)

from app import __version__
from app.gui import form_setup, recent, theme
from app.gui.context import AppContext
from app.gui.errors import show_exception
from app.gui.forms import FORMS, FormUnavailable, load_form_module
from app.gui.style import app_icon, icon_path

log = logging.getLogger(__name__)

ENTRIES = ("calibration", "homography", "tracking", "archive", "site_map", "help")


@dataclass(frozen=True)
class ChecklistItem:
    key: str  # calibration, ground_plane, archive
    done: bool
    text: str  # what is the case now
    form: str  # the form that settles it
    action: str  # the link's words


def checklist(ctx: AppContext) -> list[ChecklistItem]:
    """The first-run checks: camera calibrated, ground plane set, archive chosen."""
    s = ctx.settings
    archive = s.archive_file()
    chosen = bool(s.archive_path) or archive.exists()
    items = []
    for key, saved, form, done_text, todo_text, action in (
        (
            "calibration",
            s.last_calibration,
            "calibration",
            "Camera calibrated: {}",
            "Camera not calibrated yet (the shipped nominal model is used)",
            "Calibrate the camera",
        ),
        (
            "ground_plane",
            s.last_homography,
            "homography",
            "Ground plane set: {}",
            "Ground plane not set yet",
            "Set the ground plane",
        ),
    ):
        done = bool(saved) and Path(saved).is_file()
        text = done_text.format(Path(saved).name) if done else todo_text
        items.append(ChecklistItem(key, done, text, form, action))
    archive_text = (
        f"Job archive: {archive.name} in {archive.parent}"
        if chosen
        else f"No job archive yet (new jobs go to {archive.name} in your data folder)"
    )
    items.append(ChecklistItem("archive", chosen, archive_text, "archive", "Open the archive"))
    return items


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

        self.checklist_box = QGroupBox("Before the first job")
        self.checklist_box.setObjectName("checklist")
        self.checklist_layout = QVBoxLayout(self.checklist_box)
        self.checklist_layout.setSpacing(2)
        self.checklist_labels: dict[str, QLabel] = {}
        for key in ("calibration", "ground_plane", "archive"):
            label = QLabel()
            label.setObjectName(f"check_{key}")
            label.setTextFormat(Qt.TextFormat.RichText)
            label.linkActivated.connect(lambda form: self.open_form(form))
            self.checklist_labels[key] = label
            self.checklist_layout.addWidget(label)
        outer.addWidget(self.checklist_box)

        for step, name in enumerate(ENTRIES, start=1):
            info = FORMS[name]
            row = QHBoxLayout()
            button = QPushButton(info.title)
            button.setObjectName(f"open_{name}")
            button.setMinimumSize(230, 40)
            button.setIconSize(button.iconSize() * 1.5)
            button.clicked.connect(lambda _=False, n=name: self.open_form(n))
            self.buttons[name] = button
            number = QLabel({"help": "?", "site_map": "+"}.get(name, f"{step}."))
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
        self.recent_button = QToolButton()
        self.recent_button.setObjectName("recent")
        self.recent_button.setText("Recent")
        self.recent_button.setToolTip("Recent videos, archives and calibrations")
        self.recent_button.setPopupMode(QToolButton.ToolButtonPopupMode.InstantPopup)
        self.recent_menu = QMenu(self.recent_button)
        self.recent_menu.aboutToShow.connect(self.fill_recent_menu)
        self.recent_button.setMenu(self.recent_menu)
        settings_row.addWidget(self.recent_button)
        settings_row.addWidget(theme.night_mode_button(self))
        settings_row.addStretch(1)
        self.settings_button = QPushButton("Settings…")
        self.settings_button.setObjectName("open_settings")
        self.settings_button.clicked.connect(self.edit_settings)
        settings_row.addWidget(self.settings_button)
        outer.addLayout(settings_row)
        self.notice = QLabel()
        self.notice.setWordWrap(True)
        self.notice.setObjectName("notice")
        theme.set_tone(self.notice, "warning")
        outer.addWidget(self.notice)
        self.setCentralWidget(central)
        self._show_settings_summary()
        warnings = [w for w in (ctx.settings_warning, ctx.log_warning) if w]
        self.notice.setText("\n".join(warnings))
        self.notice.setVisible(bool(warnings))
        self.resize(640, 520)
        self.refresh_checklist()
        form_setup.install(self, "startup", ctx)
        _ = icon_path  # icons are plain files under resources/icons

    # ------------------------------------------------------------------ checklist, recent
    def refresh_checklist(self) -> list[ChecklistItem]:
        items = checklist(self.ctx)
        ok, todo = theme.tone("ok"), theme.tone("warning")
        for item in items:
            mark = (
                f"<span style='color:{ok}'>✔</span>"
                if item.done
                else (f"<span style='color:{todo}'>✗</span>")
            )
            link = "" if item.done else f" — <a href='{item.form}'>{item.action}</a>"
            self.checklist_labels[item.key].setText(f"{mark} {item.text}{link}")
        # once everything is set the list is only a reminder of where things are
        self.checklist_box.setTitle(
            "Set up" if all(i.done for i in items) else "Before the first job"
        )
        return items

    def fill_recent_menu(self) -> None:
        from app.gui.dragdrop import open_paths

        menu = self.recent_menu
        menu.clear()
        if (
            self.ctx.settings.last_calibration
            and Path(self.ctx.settings.last_calibration).is_file()
        ):
            if self.ctx.settings.last_calibration not in recent.recent_files("calibration"):
                recent.add_recent("calibration", self.ctx.settings.last_calibration)
        any_item = False
        for kind, title in (
            ("video", "Videos"),
            ("archive", "Archives"),
            ("calibration", "Calibrations"),
        ):
            files = recent.recent_files(kind)
            if not files:
                continue
            menu.addSection(title)
            for path in files:
                action = menu.addAction(Path(path).name)
                action.setToolTip(path)
                action.triggered.connect(
                    lambda _=False, p=path: open_paths(self.ctx, [p], target=None)
                )
                any_item = True
        if not any_item:
            menu.addAction("(nothing opened yet)").setEnabled(False)

    def changeEvent(self, event) -> None:  # noqa: N802 (Qt name)
        super().changeEvent(event)
        if event.type() == event.Type.PaletteChange and hasattr(self, "checklist_labels"):
            self.refresh_checklist()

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
            self.settings_accepted()
        return accepted

    def settings_accepted(self) -> None:
        """After the Settings dialog: the summary, and the open forms' job defaults (an open
        tracking form would otherwise write its older values back at its next Start)."""
        self._show_settings_summary()
        self.notice.setVisible(False)
        for form in list(self.forms.values()):
            apply = getattr(form, "apply_settings", None)
            if callable(apply):
                apply()

    # ------------------------------------------------------------------ forms
    def open_form(self, name: str, **kwargs) -> QWidget | None:
        """Open (or raise) a form; tell the user politely if it does not exist yet."""
        existing = self.forms.get(name)
        reuse = existing is not None and (
            not kwargs or (set(kwargs) == {"archive_path"} and hasattr(existing, "set_archive"))
        )
        if existing is not None and reuse:
            if kwargs:  # the archive viewer is open: show the other archive in it
                existing.set_archive(kwargs["archive_path"])
            if existing.isMinimized():
                existing.showNormal()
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
        widget.destroyed.connect(lambda *_a, n=name: self._form_closed(n))
        self.forms[name] = widget
        try:
            form_setup.install(widget, name, self.ctx)
        except Exception:  # the keys and drops are extras: the form opens without them
            log.exception("installing shortcuts and drops on the %s form", name)
        widget.show()
        return widget

    def _form_closed(self, name: str) -> None:
        self.forms.pop(name, None)
        try:
            self.refresh_checklist()  # a calibration or ground plane may have been saved
        except RuntimeError:  # the start window itself is going away
            pass

    def _polite(self, text: str) -> None:
        self.statusBar().showMessage(text, 8000)
        box = QMessageBox(QMessageBox.Icon.Information, "Not available yet", text, parent=self)
        box.setObjectName("unavailable")
        box.setModal(False)
        box.show()

    def closeEvent(self, event: QCloseEvent) -> None:  # noqa: N802 (Qt name)
        for widget in list(self.forms.values()):
            widget.close()
        super().closeEvent(event)


def create(ctx: AppContext) -> StartupWindow:
    return StartupWindow(ctx)
