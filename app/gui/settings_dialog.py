"""The Settings dialog: units, job defaults, tracking preset, camera backend, archive location,
and how the program looks here (night mode, large controls, pass colours; `app.gui.theme`)."""

from __future__ import annotations

import dataclasses

from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QSpinBox,
    QWidget,
)

from app.core.errors import SettingsError
from app.core.settings import ARCHIVE_SUFFIX, CAMERA_BACKENDS, PRESETS, UNITS, Settings
from app.gui import theme
from app.gui.context import AppContext
from app.gui.errors import show_error
from app.gui.prefs import UiPrefs
from app.gui.shortcuts import add_mnemonics

BACKEND_LABELS = {
    "auto": "Automatic (OpenCV's choice)",
    "msmf": "Media Foundation (Windows)",
    "dshow": "DirectShow (Windows, analog capture adapters)",
    "v4l2": "Video4Linux2 (Linux)",
    "any": "Any available",
}


class SettingsDialog(QDialog):
    def __init__(self, ctx: AppContext, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.ctx = ctx
        self.setWindowTitle("RollerPath Settings")
        s = ctx.settings
        form = QFormLayout(self)

        self.units = QComboBox()
        self.units.addItems(UNITS)
        self.units.setCurrentText(s.units)
        form.addRow("Units", self.units)

        self.roller_width = QDoubleSpinBox(decimals=2, minimum=0.3, maximum=6.0, singleStep=0.05)
        self.roller_width.setSuffix(" m")
        self.roller_width.setValue(s.roller_width_m)
        form.addRow("Default roller (drum) width", self.roller_width)

        self.required = QSpinBox(minimum=1, maximum=50)
        self.required.setValue(s.required_passes)
        form.addRow("Default required passes", self.required)

        self.cell = QDoubleSpinBox(decimals=2, minimum=0.01, maximum=2.0, singleStep=0.05)
        self.cell.setSuffix(" m")
        self.cell.setValue(s.cell_size_m)
        form.addRow("Pass-map cell size", self.cell)

        self.preset = QComboBox()
        self.preset.addItems(PRESETS)
        self.preset.setCurrentText(s.preset)
        form.addRow("Tracking preset", self.preset)

        self.backend = QComboBox()
        for key in CAMERA_BACKENDS:
            self.backend.addItem(BACKEND_LABELS[key], key)
        self.backend.setCurrentIndex(CAMERA_BACKENDS.index(s.camera_backend))
        form.addRow("Camera capture backend", self.backend)

        row = QHBoxLayout()
        self.archive = QLineEdit(s.archive_path)
        self.archive.setPlaceholderText(str(s.archive_file()))
        browse = QPushButton("Browse…")
        browse.clicked.connect(self._browse_archive)
        row.addWidget(self.archive, 1)
        row.addWidget(browse)
        form.addRow("Job archive", row)
        note = "Leave the archive empty for the default in your data folder."
        if ctx.is_session_only("archive_path"):
            note = (
                "This archive was opened for this session only; the saved default stays "
                f"{ctx.session_only['archive_path'][0] or 'the one in your data folder'}."
            )
        self.archive_note = QLabel(note)
        self.archive_note.setWordWrap(True)
        theme.caption(self.archive_note)
        form.addRow("", self.archive_note)

        ui = theme.prefs()
        self.theme = QComboBox()
        self.theme.setObjectName("theme")
        for key, text in (
            ("auto", "Follow the system"),
            ("light", "Light"),
            ("night", "Night (dark)"),
        ):
            self.theme.addItem(text, key)
        self.theme.setCurrentIndex(max(0, self.theme.findData(ui.theme)))
        self.theme.setToolTip("Night mode: dark windows, map and plots for the cab at night.")
        form.addRow("Night mode", self.theme)
        self.large_controls = QCheckBox("Large controls (touch screen, gloves)")
        self.large_controls.setObjectName("large_controls")
        self.large_controls.setChecked(ui.large_controls)
        form.addRow("", self.large_controls)
        self.pass_palette = QComboBox()
        self.pass_palette.setObjectName("pass_palette")
        self.pass_palette.addItem("Standard (red → green)", "standard")
        self.pass_palette.addItem("Colour-blind safe (yellow → brown, blue)", "colour-blind")
        self.pass_palette.setCurrentIndex(max(0, self.pass_palette.findData(ui.pass_palette)))
        form.addRow("Pass colours", self.pass_palette)

        buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Save | QDialogButtonBox.StandardButton.Cancel
        )
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)
        add_mnemonics(self)

    def _browse_archive(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self,
            "Job archive",
            self.archive.text() or str(self.ctx.settings.archive_file()),
            f"RollerPath archives (*{ARCHIVE_SUFFIX});;All files (*)",
            options=QFileDialog.Option.DontConfirmOverwrite,
        )
        if path:
            self.archive.setText(path)

    def edited(self) -> Settings:
        return dataclasses.replace(
            self.ctx.settings,
            units=self.units.currentText(),
            roller_width_m=round(self.roller_width.value(), 3),
            required_passes=self.required.value(),
            cell_size_m=round(self.cell.value(), 3),
            preset=self.preset.currentText(),
            camera_backend=self.backend.currentData(),
            archive_path=self.archive.text().strip(),
        )

    def accept(self) -> None:
        new = self.edited()
        try:
            new.validate()
        except SettingsError as exc:
            show_error(self, "Settings", str(exc))
            return
        old = self.ctx.settings
        self.ctx.settings = new
        problem = self.ctx.save_settings()
        if problem:
            self.ctx.settings = old
            show_error(self, "Settings not saved", problem)
            return
        theme.set_prefs(self.edited_prefs())
        super().accept()

    def edited_prefs(self) -> UiPrefs:
        return UiPrefs(
            theme=self.theme.currentData(),
            large_controls=self.large_controls.isChecked(),
            pass_palette=self.pass_palette.currentData(),
        )
