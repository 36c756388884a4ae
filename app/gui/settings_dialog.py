"""The Settings dialog, in three tabs: General (units, job defaults, tracking preset, camera
backend, archive location, and how the program looks: night mode, large controls, pass colours;
`app.gui.theme`), Roller & temperature (the roller profile the tracker's motion gate uses, and
the radiometric camera's emissivity, reflected and cessation temperatures) and Site link (the
MQTT broker several rollers share; `app.core.site`). Number limits come from
`app.core.settings.RANGES`, the same table the command line checks its options against."""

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
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from app.core.errors import SettingsError
from app.core.settings import ARCHIVE_SUFFIX, CAMERA_BACKENDS, PRESETS, RANGES, UNITS, Settings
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
        outer = QVBoxLayout(self)
        self.tabs = QTabWidget()
        outer.addWidget(self.tabs)
        general = QWidget()
        form = QFormLayout(general)
        self.tabs.addTab(general, "&General")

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

        self._build_roller_tab(s)
        self._build_site_tab(s)

        buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Save | QDialogButtonBox.StandardButton.Cancel
        )
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        outer.addWidget(buttons)
        add_mnemonics(self)

    def _build_roller_tab(self, s: Settings) -> None:
        tab = QWidget()
        form = QFormLayout(tab)
        self.tabs.addTab(tab, "&Roller && temperature")
        self.max_speed = _number_box("roller_max_speed_kmh", s.roller_max_speed_kmh, 1)
        self.max_speed.setToolTip(
            "Faster image motion than this is still tracked, with low confidence and a "
            "warning naming this limit. Keep it well above the roller's real top speed."
        )
        form.addRow("Roller maximum speed", self.max_speed)
        self.max_turn = _number_box("roller_max_turn_rate_dps", s.roller_max_turn_rate_dps, 1)
        self.max_turn.setToolTip("Turn rate above which a step is treated as implausible.")
        form.addRow("Roller maximum turn rate", self.max_turn)
        self.lever = _number_box("roller_camera_lever_m", s.roller_camera_lever_m, 2, step=0.05)
        self.lever.setToolTip(
            "Measure along the roller from the drum axle under the cab to the camera (negative "
            "if the camera is behind it). In every turn the camera swings sideways by this "
            "times the turn; the tracker expects that swing. 0: the camera is over the axle."
        )
        form.addRow("Camera ahead of the drum axle", self.lever)
        self.emissivity = _number_box("emissivity", s.emissivity, 2, step=0.01)
        form.addRow("Mat emissivity (radiometric camera)", self.emissivity)
        self.reflected = _number_box("reflected_temp_c", s.reflected_temp_c, 1)
        form.addRow("Reflected temperature", self.reflected)
        self.cessation = _number_box("cessation_temp_c", s.cessation_temp_c, 1)
        form.addRow("Cessation temperature", self.cessation)
        note = QLabel(
            "Temperatures from a radiometric camera are surface temperatures: the mat's core "
            "is hotter. Asphalt's emissivity is about 0.95."
        )
        note.setWordWrap(True)
        theme.caption(note)
        form.addRow("", note)

    def _build_site_tab(self, s: Settings) -> None:
        tab = QWidget()
        form = QFormLayout(tab)
        self.tabs.addTab(tab, "&Site link")
        self.broker_host = QLineEdit(s.site_broker_host)
        self.broker_host.setObjectName("site_broker_host")
        form.addRow("Broker host", self.broker_host)
        self.broker_port = QSpinBox(minimum=1, maximum=65535)
        self.broker_port.setValue(s.site_broker_port)
        form.addRow("Broker port", self.broker_port)
        self.broker_tls = QCheckBox("Use TLS (mqtts://)")
        self.broker_tls.setChecked(s.site_broker_tls)
        form.addRow("", self.broker_tls)
        self.broker_ca = QLineEdit(s.site_broker_ca_file)
        self.broker_ca.setPlaceholderText("the system's certificates")
        form.addRow("CA certificate (PEM)", self.broker_ca)
        self.broker_user = QLineEdit(s.site_broker_user)
        form.addRow("User", self.broker_user)
        self.broker_password = QLineEdit(s.site_broker_password)
        self.broker_password.setEchoMode(QLineEdit.EchoMode.Password)
        form.addRow("Password", self.broker_password)
        self.site_name = QLineEdit(s.site_name)
        self.site_name.setObjectName("site_name")
        self.site_name.setPlaceholderText("e.g. I-80 lot 12 (no + # or /)")
        form.addRow("Site name", self.site_name)
        self.roller_id = QLineEdit(s.site_roller_id)
        self.roller_id.setPlaceholderText("e.g. breakdown-1")
        form.addRow("This roller's ID", self.roller_id)
        note = QLabel(
            "Every roller of a site publishes to one broker. Without a site server, run the "
            "embedded broker on one laptop (Site Map form, or python -m app broker) and point "
            "the rollers at that laptop's address. The password is stored in plain text in "
            "the settings file: use a broker account made for the rollers."
        )
        note.setWordWrap(True)
        theme.caption(note)
        form.addRow("", note)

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
            roller_max_speed_kmh=self.max_speed.value(),
            roller_max_turn_rate_dps=self.max_turn.value(),
            roller_camera_lever_m=round(self.lever.value(), 3),
            emissivity=self.emissivity.value(),
            reflected_temp_c=self.reflected.value(),
            cessation_temp_c=self.cessation.value(),
            site_broker_host=self.broker_host.text().strip(),
            site_broker_port=self.broker_port.value(),
            site_broker_tls=self.broker_tls.isChecked(),
            site_broker_ca_file=self.broker_ca.text().strip(),
            site_broker_user=self.broker_user.text().strip(),
            site_broker_password=self.broker_password.text(),
            site_name=self.site_name.text().strip(),
            site_roller_id=self.roller_id.text().strip(),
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


def _number_box(key: str, value: float, decimals: int, step: float = 1.0) -> QDoubleSpinBox:
    """A spin box limited to the settings' range for `key`, with its unit as the suffix."""
    rng = RANGES[key]
    box = QDoubleSpinBox(decimals=decimals, minimum=rng.low, maximum=rng.high, singleStep=step)
    if rng.unit:
        box.setSuffix(" " + {"C": "°C", "deg/s": "°/s"}.get(rng.unit, rng.unit))
    box.setValue(value)
    box.setObjectName(key)
    return box
