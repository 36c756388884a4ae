"""The live tracking form: camera view, read-outs, pass map, and the controls of a run.

The engine (`app.core.jobs.session.JobRun`: source -> Tracker -> PassMap -> recorder) runs in a
`GeneratorWorker`. Everything slow happens in that thread too: rendering the demo scene on first
use, opening the source and the archive. The worker batches the run's updates (at most ~60
batches a second, each carrying only the newest camera image) so a fast replay cannot flood the
GUI thread; the form stores what arrives and a screen-rate timer redraws only what changed.
The pass-map picture follows the grids the run sends (about 4 a second). Controls (pause, new
zone, preset) are thread-safe requests to the run. Closing the window stops the run and waits
for the worker.

Source faults come as `SourceEvent`s: "lost" (camera unplugged; the source reconnects by
itself), "reconnected", "stalled" (nothing delivered for a while) — each turns the state banner
into a clear message, and the run carries on when frames flow again.

Every run is recorded: into the archive when `app.core.archive.store` is there, else into a job folder
(see `job_setup.FolderRecorder`).
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt, QTimer
from PySide6.QtGui import QCloseEvent, QFont, QGuiApplication
from PySide6.QtWidgets import (
    QApplication,
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QSpinBox,
    QSplitter,
    QStackedWidget,
    QStyle,
    QVBoxLayout,
    QWidget,
)

from app.core.errors import RollerPathError
from app.core.passmap import PassGrid, PassMapConfig, PassMapStats, pass_colour
from app.core.vo.features import PRESETS
from app.gui.context import AppContext
from app.gui.errors import show_exception
from app.gui.job_setup import JobSetup, SourceChoice
from app.gui.map_view import FT_PER_M, MapView
from app.gui.tracking_run import JobReady, RunControl, RunRequest, UpdateBatch, run_tracking
from app.gui.video_view import VideoView
from app.gui.worker import GeneratorWorker

log = logging.getLogger(__name__)

FT2_PER_M2 = FT_PER_M**2
GIL_SWITCH_S = 0.001
MAP_INTERVAL_S = 1 / 15


class PoseTrack:
    """x, y, heading per frame, in a growing numpy buffer (no list-to-array per redraw)."""

    def __init__(self) -> None:
        self._buf = np.zeros((1024, 3))
        self._n = 0

    def append(self, x_m: float, y_m: float, heading_deg: float) -> None:
        if self._n == len(self._buf):
            self._buf = np.concatenate([self._buf, np.zeros_like(self._buf)])
        self._buf[self._n] = (x_m, y_m, heading_deg)
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def array(self) -> np.ndarray:
        return self._buf[: self._n]


PARAMS = (  # field, label, kind, min, max, step/decimals, unit
    ("block_size", "Harris block size", int, 2, 31, 1, "px"),
    ("quality_level", "Quality level", float, 0.0001, 0.5, 4, ""),
    ("min_distance", "Min distance", float, 0.0, 50.0, 1, "px"),
    ("max_corners", "Max features", int, 10, 2000, 10, ""),
    ("hough_max_lines", "Hough max lines", int, 1, 200, 1, ""),
    ("hough_max_gap", "Hough max gap", float, 0.0, 200.0, 1, "px"),
    ("hough_min_length", "Hough min length", float, 1.0, 300.0, 1, "px"),
)
BANNER_STYLES = {
    "idle": ("#e8e8e8", "#333"),
    "preparing": ("#dde8f7", "#123"),
    "running": ("#d9f2dd", "#0b4d18"),
    "paused": ("#fff1c9", "#5a4300"),
    "lost": ("#f8d0d0", "#7a0000"),
    "stalled": ("#ffe0b8", "#6b3500"),
    "finished": ("#dde8f7", "#123"),
    "failed": ("#f8d0d0", "#7a0000"),
}


def engine_presets() -> dict[str, dict]:
    """The editable parameters of the engine's presets (dissertation table 4); `auto` shows
    the parameters the tracker starts from before it adapts them."""
    from app.core.vo.tracker import preset_for

    presets = dict(PRESETS)
    presets["auto"] = preset_for("auto")[1]
    return {name: {f: getattr(p, f) for f, *_ in PARAMS} for name, p in presets.items()}


# ---------------------------------------------------------------------- units
def fmt_distance(m: float, units: str) -> str:
    return f"{m * FT_PER_M:,.1f} ft" if units == "imperial" else f"{m:,.1f} m"


def fmt_speed(m_s: float, units: str) -> str:
    return f"{m_s * 2.236936:.1f} mph" if units == "imperial" else f"{m_s * 3.6:.1f} km/h"


def fmt_area(m2: float, units: str) -> str:
    return f"{m2 * FT2_PER_M2:,.0f} ft²" if units == "imperial" else f"{m2:,.1f} m²"


# ---------------------------------------------------------------------- the form
class TrackingForm(QWidget):
    def __init__(
        self,
        ctx: AppContext,
        max_frames: int | None = None,
        realtime: bool | None = None,
        source_factory: Callable[[], Any] | None = None,
        setup: JobSetup | None = None,
        tracker_factory: Callable[..., Any] | None = None,
        record: bool = True,
    ) -> None:
        super().__init__()
        self.ctx = ctx
        self.max_frames = max_frames
        self._source_factory = source_factory
        self._custom_setup = setup
        self._tracker_factory = tracker_factory
        self._record = record
        self.units = ctx.settings.units
        self.setObjectName("tracking")
        self.setWindowTitle("Start Tracking — RollerPath")

        self.worker: GeneratorWorker | None = None
        self._switch_interval = sys.getswitchinterval()
        self.control: RunControl | None = None
        self.job: Any = None
        self.state = "idle"
        self.recorded_in = ""
        self.error: BaseException | None = None
        self._reset_run_data()
        self._presets = engine_presets()
        self._dirty = False
        self._grid_dirty = False
        self._rows_from_user: tuple[int, int] | None = None
        self.state_history: list[tuple[str, str]] = []
        # GUI-thread cost (ms): batches taken and redraws (count, total, max)
        self.timing = {"message": [0, 0.0, 0.0], "redraw": [0, 0.0, 0.0]}

        self._build(realtime)
        self.pm_config = self.passmap_config()
        self._timer = QTimer(self)
        rate = 60.0
        screen = QGuiApplication.primaryScreen()
        if screen is not None and screen.refreshRate() > 1:
            rate = min(60.0, screen.refreshRate())
        self._timer.setInterval(int(1000 / rate))
        self._timer.timeout.connect(self._redraw)
        self._preset_timer = QTimer(self)
        self._preset_timer.setSingleShot(True)
        self._preset_timer.setInterval(300)
        self._preset_timer.timeout.connect(self._send_preset)
        self._set_state(
            "idle", "Ready. Choose a source and press Start (the built-in demo needs no camera)."
        )
        self.resize(1320, 800)

    # ------------------------------------------------------------------ building
    def _build(self, realtime: bool | None) -> None:
        outer = QVBoxLayout(self)
        outer.setContentsMargins(8, 8, 8, 8)
        outer.setSpacing(6)

        # --- source and run controls
        top = QHBoxLayout()
        top.addWidget(QLabel("Source:"))
        self.source_kind = QComboBox()
        self.source_kind.setObjectName("source_kind")
        for kind, text in (
            ("demo", "Built-in demo"),
            ("camera", "Camera"),
            ("video", "Video file"),
            ("folder", "Image folder"),
        ):
            self.source_kind.addItem(text, kind)
        top.addWidget(self.source_kind)
        self.source_stack = QStackedWidget()
        demo_label = QLabel("a short night scene with ground truth")
        demo_label.setStyleSheet("color: #555;")
        self.camera_index = QSpinBox()
        self.camera_index.setRange(0, 16)
        self.camera_index.setPrefix("index ")
        self.path_edit = QLineEdit()
        self.path_edit.setPlaceholderText("file or folder")
        path_box = QWidget()
        pl = QHBoxLayout(path_box)
        pl.setContentsMargins(0, 0, 0, 0)
        pl.addWidget(self.path_edit, 1)
        self.browse = QPushButton("Browse…")
        self.browse.clicked.connect(self._browse)
        pl.addWidget(self.browse)
        for w in (demo_label, self.camera_index, path_box):
            self.source_stack.addWidget(w)
        self.source_kind.currentIndexChanged.connect(self._source_kind_changed)
        top.addWidget(self.source_stack, 1)
        self.buttons: dict[str, QPushButton] = {}
        sp = QStyle.StandardPixmap
        self._icons = {
            "start": self.style().standardIcon(sp.SP_MediaPlay),
            "pause": self.style().standardIcon(sp.SP_MediaPause),
            "stop": self.style().standardIcon(sp.SP_MediaStop),
            "new_zone": self.style().standardIcon(sp.SP_FileDialogNewFolder),
        }
        for name, text, slot in (
            ("start", "Start", self.start),
            ("pause", "Pause", self.toggle_pause),
            ("stop", "Stop", self.stop),
            ("new_zone", "New zone", self.new_zone),
        ):
            b = QPushButton(self._icons[name], text)
            b.setObjectName(name)
            b.setMinimumWidth(92)
            b.clicked.connect(slot)
            top.addWidget(b)
            self.buttons[name] = b
        outer.addLayout(top)

        self.banner = QLabel()
        self.banner.setObjectName("state_banner")
        self.banner.setWordWrap(True)
        self.banner.setMinimumHeight(30)
        f = QFont()
        f.setBold(True)
        self.banner.setFont(f)
        outer.addWidget(self.banner)

        # --- views
        split = QSplitter(Qt.Orientation.Horizontal)
        left = QWidget()
        ll = QVBoxLayout(left)
        ll.setContentsMargins(0, 0, 0, 0)
        self.video = VideoView()
        self.video.rowsChanged.connect(self._rows_dragged)
        ll.addWidget(self.video, 1)
        ll.addWidget(self._build_readouts())
        ll.addWidget(self._build_coverage())
        split.addWidget(left)

        middle = QWidget()
        ml = QVBoxLayout(middle)
        ml.setContentsMargins(0, 0, 0, 0)
        self.map = MapView()
        self.map.set_units(self.units)
        ml.addWidget(self.map, 1)
        split.addWidget(middle)

        split.addWidget(self._build_settings(realtime))
        split.setStretchFactor(0, 5)
        split.setStretchFactor(1, 5)
        split.setStretchFactor(2, 0)
        split.setSizes([520, 520, 270])
        outer.addWidget(split, 1)
        self._update_buttons()

    def _value_label(self, name: str) -> QLabel:
        label = QLabel("—")
        label.setObjectName(name)
        f = QFont()
        f.setPointSize(f.pointSize() + 2)
        f.setBold(True)
        label.setFont(f)
        label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        return label

    def _build_readouts(self) -> QWidget:
        box = QGroupBox("Tracking")
        grid = QGridLayout(box)
        grid.setHorizontalSpacing(14)
        grid.setVerticalSpacing(2)
        self.readouts: dict[str, QLabel] = {}
        items = (
            ("fps", "Frame rate"),
            ("features", "Features · green sky / ground"),
            ("distance", "Distance"),
            ("speed", "Speed"),
            ("heading", "Heading"),
            ("confidence", "Confidence"),
            ("frames", "Frames"),
            ("zone", "Zone"),
        )
        for i, (name, text) in enumerate(items):
            r, c = divmod(i, 4)
            cap = QLabel(text)
            cap.setStyleSheet("color: #555;")
            grid.addWidget(cap, 2 * r, c)
            self.readouts[name] = self._value_label(name)
            grid.addWidget(self.readouts[name], 2 * r + 1, c)
        return box

    def _build_coverage(self) -> QWidget:
        box = QGroupBox("Coverage of this zone")
        lay = QHBoxLayout(box)
        form = QGridLayout()
        form.setVerticalSpacing(2)
        self.coverage: dict[str, QLabel] = {}
        for i, (name, text) in enumerate(
            (
                ("area", "Area rolled"),
                ("below", "Below target"),
                ("at", "At target"),
                ("above", "Over-rolled"),
            )
        ):
            cap = QLabel(text)
            cap.setStyleSheet("color: #555;")
            form.addWidget(cap, 2 * (i // 2), i % 2)
            self.coverage[name] = self._value_label(f"coverage_{name}")
            form.addWidget(self.coverage[name], 2 * (i // 2) + 1, i % 2)
        lay.addLayout(form)
        self.histogram = pg.PlotWidget(background="w")
        self.histogram.setObjectName("histogram")
        self.histogram.setMenuEnabled(False)
        self.histogram.setMouseEnabled(False, False)
        self.histogram.setFixedHeight(110)
        self.histogram.setLabel("bottom", "passes")
        self.histogram.setLabel("left", "cells")
        self.histogram.hideButtons()
        self.bars = pg.BarGraphItem(x=[], height=[], width=0.8)
        self.histogram.addItem(self.bars)
        self.histogram.getAxis("bottom").setTickSpacing(major=5, minor=1)
        self.histogram.setXRange(0.4, 7.6, padding=0)
        self.histogram.setYRange(0, 100, padding=0)
        lay.addWidget(self.histogram, 1)
        return box

    def _build_settings(self, realtime: bool | None) -> QWidget:
        panel = QWidget()
        panel.setMaximumWidth(320)
        lay = QVBoxLayout(panel)
        lay.setContentsMargins(0, 0, 0, 0)
        s = self.ctx.settings

        job = QGroupBox("Job")
        jf = QFormLayout(job)
        self.units_box = QComboBox()
        self.units_box.setObjectName("units")
        self.units_box.addItem("Metric (m, km/h)", "metric")
        self.units_box.addItem("Imperial (ft, mph)", "imperial")
        self.units_box.setCurrentIndex(1 if self.units == "imperial" else 0)
        self.units_box.currentIndexChanged.connect(
            lambda _i: self.set_units(self.units_box.currentData())
        )
        jf.addRow("Units", self.units_box)
        self.roller_width = QDoubleSpinBox()
        self.roller_width.setObjectName("roller_width")
        self.roller_width.setDecimals(2)
        self._roller_width_m = float(s.roller_width_m)
        self.roller_width.valueChanged.connect(self._roller_width_edited)
        jf.addRow("Roller width", self.roller_width)
        self.required = QSpinBox()
        self.required.setObjectName("required_passes")
        self.required.setRange(1, 50)
        self.required.setValue(int(s.required_passes))
        self.required.setSuffix(" passes")
        self.required.valueChanged.connect(self._targets_changed)
        jf.addRow("Required", self.required)
        self.over_margin = QSpinBox()
        self.over_margin.setRange(0, 20)
        self.over_margin.setValue(2)
        self.over_margin.setPrefix("+")
        self.over_margin.setToolTip("More passes than required + this margin show as over-rolled.")
        self.over_margin.valueChanged.connect(self._targets_changed)
        jf.addRow("Over-rolled above", self.over_margin)
        self.drum_offset = QDoubleSpinBox()
        self.drum_offset.setDecimals(2)
        self._drum_offset_m = 0.0
        self.drum_offset.setToolTip(
            "How far the counted drum line is ahead (+) or behind (−) the camera."
        )
        self.drum_offset.valueChanged.connect(self._drum_offset_edited)
        jf.addRow("Drum ahead of camera", self.drum_offset)
        self.realtime = QCheckBox("Play files at recorded speed")
        self.realtime.setObjectName("realtime")
        self.realtime.setChecked(True if realtime is None else bool(realtime))
        jf.addRow(self.realtime)
        lay.addWidget(job)

        tr = QGroupBox("Tracker")
        tf = QFormLayout(tr)
        self.preset = QComboBox()
        self.preset.setObjectName("preset")
        for name in ("auto", "low", "medium", "high"):
            self.preset.addItem(name, name)
        idx = self.preset.findData(s.preset)
        self.preset.setCurrentIndex(max(0, idx))
        self.preset.currentIndexChanged.connect(self._preset_chosen)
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
        self.preset_note.setStyleSheet("color: #555;")
        tf.addRow(self.preset_note)
        lay.addWidget(tr)
        self.where = QLabel()
        self.where.setWordWrap(True)
        self.where.setObjectName("recorded_in")
        self.where.setStyleSheet("color: #555;")
        lay.addWidget(self.where)
        lay.addStretch(1)
        self._show_units()
        self._preset_chosen()
        self._targets_changed()
        return panel

    # ------------------------------------------------------------------ settings handling
    def _len_scale(self) -> float:
        return FT_PER_M if self.units == "imperial" else 1.0

    def _show_units(self) -> None:
        unit = "ft" if self.units == "imperial" else "m"
        k = self._len_scale()
        for box, metres, lo, hi in (
            (self.roller_width, self._roller_width_m, 0.3, 6.0),
            (self.drum_offset, self._drum_offset_m, -10.0, 10.0),
        ):
            box.blockSignals(True)
            box.setRange(lo * k, hi * k)
            box.setSingleStep(0.1 if unit == "m" else 0.25)
            box.setSuffix(f" {unit}")
            box.setValue(metres * k)
            box.blockSignals(False)

    def set_units(self, units: str) -> None:
        self.units = "imperial" if units == "imperial" else "metric"
        self.units_box.blockSignals(True)
        self.units_box.setCurrentIndex(1 if self.units == "imperial" else 0)
        self.units_box.blockSignals(False)
        self.ctx.settings.units = self.units
        self._show_units()
        self.map.set_units(self.units)
        self._dirty = True
        self._grid_dirty = True
        self._redraw()

    def _roller_width_edited(self, value: float) -> None:
        self._roller_width_m = value / self._len_scale()
        self.map.set_roller(self._roller_width_m, self._drum_offset_m)

    def _drum_offset_edited(self, value: float) -> None:
        self._drum_offset_m = value / self._len_scale()
        self.map.set_roller(self._roller_width_m, self._drum_offset_m)

    def _targets_changed(self, *_a) -> None:
        self.map.set_targets(self.required.value(), self.over_margin.value())
        self._grid_dirty = True

    def _preset_chosen(self, *_a) -> None:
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
        if self.job is not None:
            self._preset_timer.start()

    def _param_edited(self, *_a) -> None:
        name = self.preset.currentData()
        if self.overrides():
            self.preset_note.setText(
                f"{name} preset, modified: {', '.join(sorted(self.overrides()))}."
            )
        else:
            self.preset_note.setText(f"Table 4 values of the {name} preset; edit to tune.")
        if self.job is not None:
            self._preset_timer.start()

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

    def _send_preset(self) -> None:
        if self.job is None:
            return
        name = self.preset.currentData()
        overrides = self.overrides()
        preset: Any = name
        if overrides:
            try:
                preset = PRESETS[name].with_overrides(overrides)
            except (KeyError, RollerPathError) as exc:
                log.warning("cannot apply tuned preset: %s", exc)
        self.job.set_preset(preset)

    def _rows_dragged(self, sky: int, ground: int) -> None:
        self._rows_from_user = (sky, ground)
        if self.control is not None and self.running:
            self.control.request_rows(sky, ground)

    def _source_kind_changed(self, index: int) -> None:
        kind = self.source_kind.itemData(index)
        self._rows_from_user = None  # another camera: its own region rows
        self.source_stack.setCurrentIndex({"demo": 0, "camera": 1}.get(kind, 2))
        self.path_edit.setPlaceholderText(
            "a folder of images" if kind == "folder" else "a video file"
        )

    def _browse(self) -> None:
        kind = self.source_kind.currentData()
        if kind == "folder":
            path = QFileDialog.getExistingDirectory(self, "Folder of images")
        else:
            from app.core.frames.sources import VIDEO_SUFFIXES

            pattern = " ".join(f"*{s}" for s in VIDEO_SUFFIXES)
            path, _ = QFileDialog.getOpenFileName(
                self, "Video file", "", f"Videos ({pattern});;All files (*)"
            )
        if path:
            self.path_edit.setText(path)

    def source_choice(self) -> SourceChoice:
        kind = self.source_kind.currentData()
        value = str(self.camera_index.value()) if kind == "camera" else self.path_edit.text()
        return SourceChoice(kind, value, self.max_frames)

    def passmap_config(self) -> PassMapConfig:
        return PassMapConfig(
            cell_size_m=float(self.ctx.settings.cell_size_m),
            roller_width_m=self._roller_width_m,
            required_passes=self.required.value(),
            reference_offset_m=self._drum_offset_m,
            over_margin=self.over_margin.value(),
        )

    # ------------------------------------------------------------------ run control
    @property
    def running(self) -> bool:
        return self.worker is not None

    def _reset_run_data(self) -> None:
        self.zone = 1
        self.trajectories: dict[int, PoseTrack] = {1: PoseTrack()}
        self.last_result: Any = None
        self.last_frame_result: Any = None
        self.last_stats: PassMapStats | None = None
        self.last_grid: PassGrid | None = None
        self.final_update: Any = None
        self.frames_done = 0
        self.frames_total: int | None = None
        self.fps = 0.0
        self.events: list[tuple[str, str]] = []
        self.paused = False
        self._path_reset = False
        self._force_next = True
        self._map_drawn_at = 0.0
        self._shown_frame: Any = None

    def start(self) -> None:
        if self.running:
            return
        s = self.ctx.settings
        s.roller_width_m = round(self._roller_width_m, 3)
        s.required_passes = self.required.value()
        s.preset = self.preset.currentData()
        s.units = self.units
        if not self.ctx.screenshot_mode and self._source_factory is None:
            problem = self.ctx.save_settings()
            if problem:
                log.warning(problem)
        self._reset_run_data()
        self.map.clear()
        self.video.clear_overlays()
        self.error = None
        self.pm_config = self.passmap_config()
        request = RunRequest(
            choice=self.source_choice(),
            settings=s,
            passmap_config=self.pm_config,
            preset=self.preset.currentData(),
            overrides=self.overrides(),
            rows=self._rows_from_user,
            realtime=self.realtime.isChecked(),
            record=self._record,
            source_factory=self._source_factory,
            setup=self._custom_setup,
            tracker_factory=self._tracker_factory,
        )
        self.control = RunControl()
        self.worker = GeneratorWorker(run_tracking, request, self.control)
        self.worker.yielded.connect(self._on_message)
        self.worker.errored.connect(self._on_error)
        self.worker.done.connect(self._on_done)
        self._set_state("preparing", "Preparing…")
        # The engine thread runs Python code flat out; with the default 5 ms GIL switch
        # interval every slot of the GUI thread may wait that long for the GIL, and the view
        # stutters. 1 ms keeps the GUI responsive at a small cost in throughput.
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch_interval, GIL_SWITCH_S))
        self.worker.start()
        self._timer.start()
        self._update_buttons()

    def toggle_pause(self) -> None:
        if self.job is None:
            return
        if self.paused:
            self.job.resume()
        else:
            self.job.pause()

    def stop(self) -> None:
        """Ask the run to end; the final map and the recording are completed by the worker."""
        if self.job is not None:
            self.job.stop()
        elif self.worker is not None and self.control is not None:
            self.control.stop.set()
            self.worker.quit()

    def new_zone(self) -> None:
        if self.job is not None:
            self.job.new_zone()

    def shutdown(self, timeout_ms: int = 10000) -> bool:
        """Stop the run and wait for the worker (window closing)."""
        worker = self.worker
        if worker is None:
            return True
        self.stop()
        if self.control is not None:
            self.control.stop.set()
        ok = worker.stop_and_wait(timeout_ms)
        if not ok:
            log.warning("tracking worker did not stop within %d ms", timeout_ms)
            _ORPHANS.append(worker)  # keep the QThread alive until it ends by itself
        QApplication.processEvents()  # deliver what the worker sent before it ended
        if ok and self.worker is worker:
            self._on_done()
        return ok

    # ------------------------------------------------------------------ messages (GUI thread)
    def _on_message(self, msg: object) -> None:
        t0 = time.perf_counter()
        try:
            self._handle(msg)
        finally:
            self._time("message", t0)

    def _time(self, what: str, t0: float) -> None:
        ms = (time.perf_counter() - t0) * 1000.0
        rec = self.timing[what]
        rec[0] += 1
        rec[1] += ms
        rec[2] = max(rec[2], ms)

    def _handle(self, msg: object) -> None:
        if isinstance(msg, UpdateBatch):
            for update in msg.updates:
                self._take(update)
            self._dirty = True
        elif isinstance(msg, JobReady):
            self.job = msg.job
            self.pm_config = msg.passmap_config
            self.recorded_in = msg.recorded_in
            self.where.setText(f"Recording to {msg.recorded_in}.")
            if msg.passmap_config.reference_offset_m != self._drum_offset_m:
                self._drum_offset_m = msg.passmap_config.reference_offset_m
                self._show_units()
                self.map.set_roller(self._roller_width_m, self._drum_offset_m)
            self._set_state("running", f"Tracking {msg.job.source.description}.")
            self._update_buttons()

    def _take(self, u: Any) -> None:
        if u.zone != self.zone:
            self.zone = u.zone
            self.trajectories.setdefault(u.zone, PoseTrack())
            self.last_grid = None
            self._grid_dirty = True
            self._path_reset = True
        r = u.result
        if r is not None:
            self.trajectories[u.zone].append(r.x_m, r.y_m, r.heading_deg)
            self.last_result = r
            if getattr(r, "frame", None) is not None:
                self.last_frame_result = r
            if self.state in ("lost", "stalled", "preparing"):
                self._set_state(
                    "running",
                    f"Tracking {self.job.source.description if self.job else ''}. Frames flow again.",
                )
        if u.event is not None:
            self._source_event(u.event)
        if u.paused != self.paused:
            self.paused = u.paused
            if self.paused:
                self._set_state(
                    "paused", "Paused: the map keeps its counts. Press Resume to go on."
                )
            else:
                self._set_state("running", "Tracking resumed.")
            self._update_buttons()
        self.last_stats = u.stats
        if u.grid is not None:
            self.last_grid = u.grid
            self._grid_dirty = True
        self.frames_done = u.frames_done
        self.frames_total = u.frames_total
        self.fps = u.fps
        if u.final:
            self.final_update = u

    def _source_event(self, event: Any) -> None:
        self.events.append((event.kind, event.message))
        detail = f" ({event.message})" if event.message else ""
        if event.kind == "lost":
            self._set_state(
                "lost",
                f"⚠ Camera lost{detail}. Reconnecting by itself — the job continues when it is back.",
            )
        elif event.kind == "reconnected":
            self._set_state("running", f"Camera back{detail}. Tracking continues.")
        elif event.kind == "stalled":
            self._set_state(
                "stalled",
                f"⚠ The source stalled: no frames{detail}. Check the cable or the file; Stop ends the job.",
            )
        elif event.kind == "ended":
            self._set_state("finished", f"The source ended{detail}.")

    def _on_error(self, exc: object) -> None:
        self.error = exc  # type: ignore[assignment]
        if isinstance(exc, ModuleNotFoundError):
            text = f"The tracking engine is not available in this build ({exc.name} is missing)."
        else:
            from app.core.logs import user_message

            text = user_message(exc) if isinstance(exc, BaseException) else str(exc)
        self._set_state("failed", f"Tracking stopped: {text}")
        if (
            not self.ctx.screenshot_mode
            and isinstance(exc, BaseException)
            and not isinstance(exc, ModuleNotFoundError)
        ):
            show_exception(self, "Tracking", exc)

    def _on_done(self) -> None:
        worker = self.worker
        if worker is None:
            return
        sys.setswitchinterval(self._switch_interval)
        self.worker = None
        self.job = None
        self._redraw(force=True)
        self._timer.stop()
        if worker is not None:
            worker.wait(2000)
            worker.deleteLater()
        if self.state != "failed":
            stats = self.last_stats
            covered = f", {fmt_area(stats.area_rolled_m2, self.units)} rolled" if stats else ""
            dist = fmt_distance(getattr(self.last_result, "distance_m", 0.0) or 0.0, self.units)
            self._set_state(
                "finished",
                f"Finished: {self.frames_done} frames, {dist} driven{covered}. Recorded to {self.recorded_in}.",
            )
        self._update_buttons()

    # ------------------------------------------------------------------ drawing (screen rate)
    def _redraw(self, force: bool = False) -> None:
        if self.control is not None and self.state == "preparing" and self.control.progress_text:
            self.banner.setText(self.control.progress_text)
        if not (self._dirty or force):
            return
        self._dirty = False
        self._force_next = self._force_next or force
        t0 = time.perf_counter()
        try:
            self._draw()
        finally:
            self._time("redraw", t0)

    def _draw(self) -> None:
        r = self.last_result
        fr = self.last_frame_result
        if fr is not None and fr is not self._shown_frame:
            self._shown_frame = fr
            self.video.set_frame(fr.frame)
            self.video.set_features(fr.points, fr.maturity)
            self.video.set_edges(fr.edge_lines)
            self.video.set_rows(fr.sky_row, fr.ground_row)
        # The map and the numbers change slowly: ~15 redraws a second are plenty, and each
        # repaint of the map (axes, grid) costs several ms of the GUI thread.
        now = time.monotonic()
        if not (self._force_next or self._grid_dirty or now - self._map_drawn_at >= MAP_INTERVAL_S):
            self._dirty = True  # come back for the map on a later tick
            return
        self._force_next = False
        self._map_drawn_at = now
        if self._path_reset:
            self._path_reset = False
            self.map.clear()
        track = self.trajectories.get(self.zone)
        if track is not None and len(track):
            arr = track.array()
            self.map.set_path(arr[:, 0], arr[:, 1])
        if r is not None:
            self.map.set_pose(r.x_m, r.y_m, r.heading_deg)
        if self._grid_dirty:
            self._grid_dirty = False
            self.map.set_grid(self.last_grid)
            self._draw_coverage()
        self._draw_readouts()

    def _draw_readouts(self) -> None:
        r = self.last_result
        u = self.units
        ro = self.readouts
        ro["fps"].setText(
            f"{self.fps:.1f} fps" + (f" · {r.processing_ms:.0f} ms" if r is not None else "")
        )
        total = f" / {self.frames_total}" if self.frames_total else ""
        ro["frames"].setText(f"{self.frames_done}{total}")
        ro["zone"].setText(str(self.zone))
        if r is None:
            for k in ("features", "distance", "speed", "heading", "confidence"):
                ro[k].setText("—")
            return
        ro["features"].setText(f"{r.n_features} · {r.n_green_sky} / {r.n_green_ground}")
        ro["distance"].setText(fmt_distance(r.distance_m, u))
        ro["speed"].setText(fmt_speed(r.speed_m_s, u))
        ro["heading"].setText(f"{r.heading_deg:+.1f}°")
        conf = f"{100 * r.confidence:.0f} %"
        if r.low_confidence or r.status != "ok":
            conf += f" · {r.status}"
        ro["confidence"].setText(conf)
        ro["confidence"].setStyleSheet("color: #a00000;" if r.low_confidence else "")

    def _draw_coverage(self) -> None:
        s = self.last_stats
        c = self.coverage
        if s is None or s.cells_rolled == 0:
            c["area"].setText(fmt_area(0.0, self.units))
            for k in ("below", "at", "above"):
                c[k].setText("—")
            self.bars.setOpts(x=[], height=[], brushes=[])
            return
        c["area"].setText(fmt_area(s.area_rolled_m2, self.units))
        c["below"].setText(f"{s.pct_below:.1f} %")
        c["at"].setText(f"{s.pct_at:.1f} %")
        c["above"].setText(f"{s.pct_above:.1f} %")
        ks = sorted(s.histogram)
        heights = [s.histogram[k] for k in ks]
        brushes = [pg.mkBrush(*pass_colour(k, s.required_passes, s.over_margin)) for k in ks]
        self.bars.setOpts(
            x=ks, height=heights, width=0.8, brushes=brushes, pen=pg.mkPen((90, 90, 90))
        )
        self.histogram.setXRange(
            0.4, max(ks[-1], s.required_passes + s.over_margin + 1) + 0.6, padding=0
        )
        self.histogram.setYRange(0, max(heights) * 1.1, padding=0)

    # ------------------------------------------------------------------ state
    def _set_state(self, state: str, text: str) -> None:
        self.state = state
        self.state_history.append((state, text))
        bg, fg = BANNER_STYLES.get(state, BANNER_STYLES["idle"])
        self.banner.setStyleSheet(
            f"background: {bg}; color: {fg}; padding: 5px 8px; border-radius: 4px;"
        )
        self.banner.setText(text)

    def _update_buttons(self) -> None:
        running = self.running
        active = self.job is not None
        self.buttons["start"].setEnabled(not running)
        self.buttons["stop"].setEnabled(running)
        self.buttons["pause"].setEnabled(active)
        self.buttons["new_zone"].setEnabled(active)
        self.buttons["pause"].setText("Resume" if self.paused else "Pause")
        self.buttons["pause"].setIcon(self._icons["start" if self.paused else "pause"])
        for w in (
            self.source_kind,
            self.source_stack,
            self.roller_width,
            self.required,
            self.over_margin,
            self.drum_offset,
            self.realtime,
        ):
            w.setEnabled(not running)

    # ------------------------------------------------------------------ results for callers
    def trajectory(self, zone: int | None = None) -> np.ndarray:
        """(N, 3) x_m, y_m, heading_deg of the frames received for a zone (default: current)."""
        track = self.trajectories.get(self.zone if zone is None else zone)
        return track.array().copy() if track is not None else np.zeros((0, 3))

    def closeEvent(self, event: QCloseEvent) -> None:  # noqa: N802 (Qt name)
        self.shutdown()
        self._timer.stop()
        super().closeEvent(event)


_ORPHANS: list[GeneratorWorker] = []


def create(ctx: AppContext, **kwargs: Any) -> TrackingForm:
    return TrackingForm(ctx, **kwargs)


def prepare_for_screenshot(widget: TrackingForm, frames: int = 540, limit_s: float = 120.0) -> None:
    """Run the demo (as fast as it tracks) until `frames` frames in, bounded in time.

    The first run may render the demo scene; the wait is bounded by `limit_s` either way. The
    run keeps going while the picture is taken (the screenshot closes the form, which stops it).
    """
    app = QApplication.instance()
    widget.realtime.setChecked(False)
    widget.start()
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit_s and widget.running and widget.frames_done < frames:
        app.processEvents()
        time.sleep(0.005)
    widget._redraw(force=True)
    app.processEvents()
