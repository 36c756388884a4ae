"""The tracking form's settings panel: job details, roller and targets, tracker preset.

The panel owns its widgets and the metre values behind the length boxes (shown in metres or
feet); the form listens to its signals and asks it for the pass-map config, the preset's tuned
parameters and the job details. Nothing here runs a job.

Job details (project, lot, lift, lane, mix, roller ID, operator) go into the archive's job
record; they can be typed before a run or after it (then "Save details" writes them to the
job just recorded). For a video file the panel asks when it was recorded, and suggests the
file's modification time minus its length, labelled as a guess until the user confirms it.
"""

from __future__ import annotations

import math
from typing import Any

from PySide6.QtCore import QDateTime, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDateTimeEdit,
    QDoubleSpinBox,
    QFormLayout,
    QGroupBox,
    QLabel,
    QLineEdit,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from app.core import units as U
from app.core.passmap import PassMapConfig
from app.core.settings import Settings

PARAMS = (  # field, label, kind, min, max, step/decimals, unit
    ("block_size", "Harris block size", int, 2, 31, 1, "px"),
    ("quality_level", "Quality level", float, 0.0001, 0.5, 4, ""),
    ("min_distance", "Min distance", float, 0.0, 50.0, 1, "px"),
    ("max_corners", "Max features", int, 10, 2000, 10, ""),
    ("hough_max_lines", "Hough max lines", int, 1, 200, 1, ""),
    ("hough_max_gap", "Hough max gap", float, 0.0, 200.0, 1, "px"),
    ("hough_min_length", "Hough min length", float, 1.0, 300.0, 1, "px"),
)
DETAILS = (  # archive key, label
    ("project", "Project"),
    ("lot", "Lot"),
    ("lift", "Lift"),
    ("lane", "Lane"),
    ("mix", "Mix"),
    ("roller", "Roller ID"),
    ("operator", "Operator"),
)
CAPTION_STYLE = "color: palette(placeholder-text);"


def engine_presets() -> dict[str, dict]:
    """The editable parameters of the engine's presets (dissertation table 4); `auto` shows
    the parameters the tracker starts from before it adapts them."""
    from app.core.vo.features import PRESETS
    from app.core.vo.tracker import preset_for

    presets = dict(PRESETS)
    presets["auto"] = preset_for("auto")[1]
    return {name: {f: getattr(p, f) for f, *_ in PARAMS} for name, p in presets.items()}


class TrackingSettingsPanel(QWidget):
    unitsChanged = Signal(str)  # noqa: N815 - Qt signal names
    rollerChanged = Signal()  # noqa: N815
    targetsChanged = Signal()  # noqa: N815
    presetEdited = Signal()  # noqa: N815
    saveDetailsRequested = Signal()  # noqa: N815

    def __init__(self, settings: Settings, realtime: bool | None = None) -> None:
        super().__init__()
        self.setMaximumWidth(330)
        self.units = settings.units if settings.units in U.UNIT_SYSTEMS else U.METRIC
        self.roller_width_m = float(settings.roller_width_m)
        self.drum_offset_m = 0.0
        self._presets = engine_presets()
        self._recorded_guess: float | None = None
        self._is_video = False
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self._build_job(settings, realtime))
        lay.addWidget(self._build_details())
        lay.addWidget(self._build_tracker(settings))
        self.where = QLabel()
        self.where.setWordWrap(True)
        self.where.setObjectName("recorded_in")
        self.where.setStyleSheet(CAPTION_STYLE)
        lay.addWidget(self.where)
        lay.addStretch(1)
        self._show_units()
        self.preset_chosen()

    # ------------------------------------------------------------------ building
    def _build_job(self, s: Settings, realtime: bool | None) -> QWidget:
        job = QGroupBox("Job")
        jf = QFormLayout(job)
        self.units_box = QComboBox()
        self.units_box.setObjectName("units")
        self.units_box.addItem("Metric (m, km/h)", U.METRIC)
        self.units_box.addItem("Imperial (ft, mph)", U.IMPERIAL)
        self.units_box.setCurrentIndex(1 if self.units == U.IMPERIAL else 0)
        self.units_box.currentIndexChanged.connect(
            lambda _i: self.unitsChanged.emit(self.units_box.currentData())
        )
        jf.addRow("Units", self.units_box)
        self.roller_width = QDoubleSpinBox()
        self.roller_width.setObjectName("roller_width")
        self.roller_width.setDecimals(2)
        self.roller_width.valueChanged.connect(self._roller_width_edited)
        jf.addRow("Roller width", self.roller_width)
        self.required = QSpinBox()
        self.required.setObjectName("required_passes")
        self.required.setRange(1, 50)
        self.required.setValue(int(s.required_passes))
        self.required.setSuffix(" passes")
        self.required.valueChanged.connect(lambda _v: self.targetsChanged.emit())
        jf.addRow("Required", self.required)
        self.over_margin = QSpinBox()
        self.over_margin.setRange(0, 20)
        self.over_margin.setValue(2)
        self.over_margin.setPrefix("+")
        self.over_margin.setToolTip("More passes than required + this margin show as over-rolled.")
        self.over_margin.valueChanged.connect(lambda _v: self.targetsChanged.emit())
        jf.addRow("Over-rolled above", self.over_margin)
        self.drum_offset = QDoubleSpinBox()
        self.drum_offset.setDecimals(2)
        self.drum_offset.setToolTip(
            "How far the counted drum line is ahead (+) or behind (−) the camera."
        )
        self.drum_offset.valueChanged.connect(self._drum_offset_edited)
        jf.addRow("Drum ahead of camera", self.drum_offset)
        # A recorded video is processed as fast as the machine goes (a 2-hour video does not
        # take 2 hours); pacing at the recorded speed is for demonstrations.
        self.realtime = QCheckBox("Play files at recorded speed (demo pacing)")
        self.realtime.setObjectName("realtime")
        self.realtime.setToolTip(
            "Off: recorded videos and image folders run at full speed, with the time left shown. "
            "On: they play at the speed they were recorded, as a live camera would."
        )
        self.realtime.setChecked(False if realtime is None else bool(realtime))
        jf.addRow(self.realtime)
        return job

    def _build_details(self) -> QWidget:
        box = QGroupBox("Job details")
        box.setObjectName("job_details")
        form = QFormLayout(box)
        self.details: dict[str, QLineEdit] = {}
        for key, label in DETAILS:
            edit = QLineEdit()
            edit.setObjectName(f"detail_{key}")
            if key == "lift":
                edit.setPlaceholderText("a number, e.g. 2")
            self.details[key] = edit
            form.addRow(label, edit)
        self.recorded_at = QDateTimeEdit()
        self.recorded_at.setObjectName("recorded_at")
        self.recorded_at.setCalendarPopup(True)
        self.recorded_at.setDisplayFormat("yyyy-MM-dd HH:mm:ss")
        self.recorded_at.setDateTime(QDateTime.currentDateTime())
        self.recorded_at.dateTimeChanged.connect(self._recorded_at_edited)
        self.recorded_at_row = QLabel("Recorded at")
        form.addRow(self.recorded_at_row, self.recorded_at)
        self.recorded_note = QLabel()
        self.recorded_note.setObjectName("recorded_note")
        self.recorded_note.setWordWrap(True)
        self.recorded_note.setStyleSheet(CAPTION_STYLE)
        form.addRow(self.recorded_note)
        self.save_details = QPushButton("Save details to the job")
        self.save_details.setObjectName("save_details")
        self.save_details.setToolTip("Write these details to the job that was just recorded.")
        self.save_details.setEnabled(False)
        self.save_details.clicked.connect(self.saveDetailsRequested.emit)
        form.addRow(self.save_details)
        self.set_video(None)
        return box

    def _build_tracker(self, s: Settings) -> QWidget:
        tr = QGroupBox("Tracker")
        tf = QFormLayout(tr)
        self.preset = QComboBox()
        self.preset.setObjectName("preset")
        for name in ("auto", "low", "medium", "high"):
            self.preset.addItem(name, name)
        idx = self.preset.findData(s.preset)
        self.preset.setCurrentIndex(max(0, idx))
        self.preset.currentIndexChanged.connect(self.preset_chosen)
        tf.addRow("Preset", self.preset)
        self.params: dict[str, QSpinBox | QDoubleSpinBox] = {}
        for field, text, kind, lo, hi, step, unit in PARAMS:
            if kind is int:
                w: QSpinBox | QDoubleSpinBox = QSpinBox()
                w.setRange(int(lo), int(hi))
                w.setSingleStep(int(step))
            else:
                w = QDoubleSpinBox()
                w.setRange(lo, hi)
                w.setDecimals(int(step))
                w.setSingleStep(10 ** (1 - int(step)) if step > 1 else 1.0)
            if unit:
                w.setSuffix(f" {unit}")
            w.setObjectName(f"param_{field}")
            w.valueChanged.connect(self._param_edited)
            self.params[field] = w
            tf.addRow(text, w)
        self.preset_note = QLabel()
        self.preset_note.setWordWrap(True)
        self.preset_note.setStyleSheet(CAPTION_STYLE)
        tf.addRow(self.preset_note)
        return tr

    # ------------------------------------------------------------------ units and lengths
    def set_units(self, units: str) -> None:
        self.units = U.IMPERIAL if units == U.IMPERIAL else U.METRIC
        self.units_box.blockSignals(True)
        self.units_box.setCurrentIndex(1 if self.units == U.IMPERIAL else 0)
        self.units_box.blockSignals(False)
        self._show_units()

    def apply_settings(self, s: Settings) -> None:
        """Show the settings' job defaults (after the Settings dialog was accepted): units,
        roller width, required passes and preset. A preset the user tuned here is left as it
        is when the settings name the same one."""
        # (a change of units goes the way of the user's own choice: unitsChanged -> the form)
        self.units_box.setCurrentIndex(1 if s.units == U.IMPERIAL else 0)
        if abs(float(s.roller_width_m) - self.roller_width_m) > 1e-9:
            self.roller_width_m = float(s.roller_width_m)
            self._show_units()
            self.rollerChanged.emit()
        self.required.setValue(int(s.required_passes))  # (emits targetsChanged if it changed)
        idx = self.preset.findData(s.preset)
        if idx >= 0 and idx != self.preset.currentIndex():
            self.preset.setCurrentIndex(idx)  # (preset_chosen: its table values)

    def _show_units(self) -> None:
        unit = U.length_unit(self.units)
        k = U.length_factor(self.units)
        for box, metres, lo, hi in (
            (self.roller_width, self.roller_width_m, 0.3, 6.0),
            (self.drum_offset, self.drum_offset_m, -10.0, 10.0),
        ):
            box.blockSignals(True)
            box.setRange(lo * k, hi * k)
            box.setSingleStep(0.1 if unit == "m" else 0.25)
            box.setSuffix(f" {unit}")
            box.setValue(metres * k)
            box.blockSignals(False)

    def _roller_width_edited(self, value: float) -> None:
        self.roller_width_m = value / U.length_factor(self.units)
        self.rollerChanged.emit()

    def _drum_offset_edited(self, value: float) -> None:
        self.drum_offset_m = value / U.length_factor(self.units)
        self.rollerChanged.emit()

    def set_drum_offset_m(self, value_m: float) -> None:
        self.drum_offset_m = float(value_m)
        self._show_units()

    def passmap_config(self, cell_size_m: float) -> PassMapConfig:
        return PassMapConfig(
            cell_size_m=float(cell_size_m),
            roller_width_m=self.roller_width_m,
            required_passes=self.required.value(),
            reference_offset_m=self.drum_offset_m,
            over_margin=self.over_margin.value(),
        )

    # ------------------------------------------------------------------ preset
    def preset_chosen(self, *_a: Any) -> None:
        name = self.preset.currentData()
        base = self._presets.get(name) or {}
        for field, w in self.params.items():
            w.blockSignals(True)
            if field in base:
                w.setValue(base[field])
            w.setEnabled(name != "auto")
            w.blockSignals(False)
        self.preset_note.setText(
            "The tracker starts from these and adapts them to the scene."
            if name == "auto"
            else f"Table 4 values of the {name} preset; edit to tune."
        )
        self.presetEdited.emit()

    def _param_edited(self, *_a: Any) -> None:
        name = self.preset.currentData()
        if self.overrides():
            self.preset_note.setText(
                f"{name} preset, modified: {', '.join(sorted(self.overrides()))}."
            )
        else:
            self.preset_note.setText(f"Table 4 values of the {name} preset; edit to tune.")
        self.presetEdited.emit()

    def overrides(self) -> dict:
        name = self.preset.currentData()
        base = self._presets.get(name)
        if name == "auto" or not base:
            return {}
        out = {}
        for field, w in self.params.items():
            value = w.value()
            if field in base and not math.isclose(
                float(value), float(base[field]), rel_tol=1e-9, abs_tol=1e-12
            ):
                out[field] = int(value) if isinstance(w, QSpinBox) else float(value)
        return out

    # ------------------------------------------------------------------ job details
    def set_video(self, path: str | None) -> None:
        """The source is this video file (None: not a video): suggest its recording time."""
        from app.core.frames.files import recording_time_guess

        guess = recording_time_guess(path) if path else None
        is_video = bool(path)
        self._is_video = is_video
        for w in (self.recorded_at_row, self.recorded_at, self.recorded_note):
            w.setVisible(is_video)
        self._recorded_guess = guess
        if guess is None:
            self.recorded_note.setText(
                "When was the video recorded? The file's time could not be read." if path else ""
            )
            return
        self.recorded_at.blockSignals(True)
        self.recorded_at.setDateTime(QDateTime.fromSecsSinceEpoch(int(round(guess))))
        self.recorded_at.blockSignals(False)
        self.recorded_note.setText(
            "A guess: the file's modification time minus its length. Correct it if you know better."
        )

    def _recorded_at_edited(self, *_a: Any) -> None:
        self._recorded_guess = None
        self.recorded_note.setText("Recording time as entered.")

    @property
    def recorded_at_is_guess(self) -> bool:
        return self._recorded_guess is not None

    def job_details(self) -> dict[str, Any]:
        """The details typed so far, as the archive's job fields (empty ones left out)."""
        out: dict[str, Any] = {}
        for key, edit in self.details.items():
            text = edit.text().strip()
            if not text:
                continue
            if key == "lift":
                try:
                    out[key] = int(text)
                except ValueError:
                    out[key] = text  # the archive names the problem
                continue
            out[key] = text
        if self._is_video:
            out["recorded_at"] = float(self.recorded_at.dateTime().toSecsSinceEpoch())
            out["recorded_at_guessed"] = self.recorded_at_is_guess
        return out

    def set_running(self, running: bool) -> None:
        for w in (
            self.roller_width,
            self.required,
            self.over_margin,
            self.drum_offset,
            self.realtime,
        ):
            w.setEnabled(not running)
