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

A radiometric run (a 16-bit source with its counts → °C calibration, chosen in the
"Temperatures" box beside the source and remembered in the settings) records the mat's temperature at every pass: the map's layer switch shows the
temperature at the first / last pass and the passes below cessation, refreshed about once a
second from the worker's recorder (`ThermalRecorder.live_layers`, thread-safe, computed in a
short-lived thread of its own so a long zone's layers never hold up the GUI), and the
coverage box the share compacted above cessation. The job set-up's warnings (a 16-bit source
without a calibration, an 8-bit source with one, a bad calibration file) are shown under the
banner; the run goes on without temperatures.

Every run is recorded: into the settings' archive, or into a job folder when the archive
cannot be opened (`app.core.jobs.output.FolderRecorder`). The run is started by the one job
set-up (`app.core.jobs.setup.open_job`, the plan made in `job_setup`); the live state the form
shows is a Qt-free `app.core.jobs.live.LiveRun`; the settings panel is `tracking_settings`.
"""

from __future__ import annotations

import logging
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
    QComboBox,
    QFileDialog,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QMessageBox,
    QProgressBar,
    QPushButton,
    QSpinBox,
    QSplitter,
    QStackedWidget,
    QStyle,
    QVBoxLayout,
    QWidget,
)

from app.core import units as U
from app.core.errors import RollerPathError
from app.core.jobs.live import LiveChange, LiveRun
from app.core.passmap import PassMapConfig
from app.core.vo.frame import tuned_preset
from app.gui.context import AppContext
from app.gui.errors import show_exception
from app.gui.style import banner_style, pass_colour, plot_colours, set_tone, style_plot
from app.gui.tracking.job_setup import JobSetup, RunRequest, SourceChoice
from app.gui.tracking.run import JobReady, RunControl, ThermalFinal, UpdateBatch, run_tracking
from app.gui.tracking.settings_panel import CAPTION_STYLE, TrackingSettingsPanel
from app.gui.widgets.map_view import MapView
from app.gui.widgets.thermal_palette import PASSES, ThermalLayers, histogram_bars, live_layers
from app.gui.widgets.video_view import VideoView
from app.gui.worker import FunctionWorker, GeneratorWorker

log = logging.getLogger(__name__)

GIL_SWITCH_S = 0.001
MAP_INTERVAL_S = 1 / 15
THERMAL_INTERVAL_MS = 1000  # the temperature layers change slowly: refreshed once a second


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
        self._settings_pending = False  # settings accepted during a run, for the next one
        self._switch_interval = sys.getswitchinterval()
        self.control: RunControl | None = None
        self.job: Any = None
        self.state = "idle"
        self.recorded_in = ""
        self.error: BaseException | None = None
        self._reset_run_data()
        self._recorded_job: tuple[Any, str] | None = None  # (archive, job name) of the last run
        self._dirty = False
        self._grid_dirty = False
        self._rows_from_user: tuple[int, int] | None = None
        self.state_history: list[tuple[str, str]] = []
        # GUI-thread cost (ms): batches taken and redraws (count, total, max)
        # "thermal": showing a temperature refresh; "thermal_thread": asked to shown (its thread)
        self.timing = {
            "message": [0, 0.0, 0.0],
            "redraw": [0, 0.0, 0.0],
            "thermal": [0, 0.0, 0.0],
            "thermal_thread": [0, 0.0, 0.0],
        }
        self._thermal_worker: FunctionWorker | None = None
        self._thermal_asked = 0.0

        self._build(realtime)
        self.pm_config = self.passmap_config()
        self._draw_thermal_coverage()  # the temperature row only for a radiometric job
        self.radiometric.textChanged.connect(
            lambda _t: None if self.running else self._draw_thermal_coverage()
        )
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
        self._thermal_timer = QTimer(self)
        self._thermal_timer.setInterval(THERMAL_INTERVAL_MS)
        self._thermal_timer.timeout.connect(self.refresh_thermal)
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
        demo_label.setStyleSheet(CAPTION_STYLE)
        self.camera_index = QSpinBox()
        self.camera_index.setRange(0, 16)
        self.camera_index.setPrefix("index ")
        self.path_edit = QLineEdit()
        self.path_edit.setPlaceholderText("file or folder")
        self.path_edit.editingFinished.connect(self._source_path_set)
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
        top.addWidget(self._build_radiometric())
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
        # the job set-up's warnings (temperatures not recorded, and why)
        self.notes = QLabel("")
        self.notes.setObjectName("job_notes")
        self.notes.setWordWrap(True)
        self.notes.setVisible(False)
        outer.addWidget(self.notes)

        # A recorded source's progress: fraction, rate and time left (LiveRun.progress_text).
        # Qt 6 has no taskbar-progress API on Windows (QtWinExtras ended with Qt 5), so the
        # bar is here only.
        self.progress = QProgressBar()
        self.progress.setObjectName("progress")
        self.progress.setRange(0, 1000)
        self.progress.setTextVisible(True)
        self.progress.setVisible(False)
        outer.addWidget(self.progress)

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
        self.map.layer_changed.connect(self._layer_changed)
        ml.addWidget(self.map, 1)
        ml.addWidget(self._build_site_row())
        split.addWidget(middle)

        split.addWidget(self._build_settings(realtime))
        split.setStretchFactor(0, 5)
        split.setStretchFactor(1, 5)
        split.setStretchFactor(2, 0)
        split.setSizes([520, 520, 270])
        outer.addWidget(split, 1)
        self._update_buttons()

    def _build_radiometric(self) -> QWidget:
        """The source's radiometric calibration (R.yaml), or none: temperatures at the passes."""
        s = self.ctx.settings
        row = QWidget()
        row.setObjectName("temperatures")
        h = QHBoxLayout(row)
        h.setContentsMargins(8, 0, 0, 0)
        h.setSpacing(4)
        label = QLabel("Temperatures:")
        h.addWidget(label)
        self.radiometric = QLineEdit(s.last_radiometric)
        self.radiometric.setObjectName("radiometric")
        self.radiometric.setPlaceholderText("none (radiometric R.yaml)")
        self.radiometric.setClearButtonEnabled(True)
        self.radiometric.setMinimumWidth(190)
        tip = (
            "A radiometric (16-bit) camera's counts → °C conversion (R.yaml: linear, two-point "
            "or Planck) records the mat's surface temperature at every pass; passes below the "
            "cessation temperature (Settings) are flagged. Leave empty for an ordinary video."
        )
        label.setToolTip(tip)

        def show_path(text: str) -> None:
            self.radiometric.setToolTip(f"{text.strip()}\n\n{tip}" if text.strip() else tip)

        self.radiometric.textChanged.connect(show_path)
        show_path(self.radiometric.text())
        h.addWidget(self.radiometric, 1)
        self.radiometric_browse = QPushButton("…")
        self.radiometric_browse.setObjectName("radiometric_browse")
        self.radiometric_browse.setToolTip("Choose the radiometric calibration (R.yaml)")
        self.radiometric_browse.setFixedWidth(30)
        self.radiometric_browse.clicked.connect(self._browse_radiometric)
        h.addWidget(self.radiometric_browse)
        return row

    def _browse_radiometric(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self,
            "Radiometric calibration (counts → °C)",
            self.radiometric.text().strip(),
            "Radiometric calibration (*.yaml *.yml);;All files (*)",
        )
        if path:
            self.radiometric.setText(path)

    def radiometric_file(self) -> str | None:
        """The counts → °C conversion chosen (None: no temperatures asked for)."""
        return self.radiometric.text().strip() or None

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
            cap.setStyleSheet(CAPTION_STYLE)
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
                ("hot", "Compacted above cessation"),
            )
        ):
            cap = QLabel(text)
            cap.setStyleSheet(CAPTION_STYLE)
            form.addWidget(cap, 2 * (i // 2), i % 2)
            self.coverage[name] = self._value_label(f"coverage_{name}")
            form.addWidget(self.coverage[name], 2 * (i // 2) + 1, i % 2)
            if name == "hot":
                self.coverage_hot_caption = cap
                for w in (cap, self.coverage[name]):
                    w.setToolTip(
                        "Share of the rolled area that got the required passes while the mat "
                        "was above the cessation temperature (radiometric jobs only)."
                    )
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
        # with a temperature layer on the map: the cessation temperature on the histogram
        self.cessation_line = pg.InfiniteLine(
            pos=80.0, angle=90, pen=pg.mkPen((30, 30, 30), width=2, style=Qt.PenStyle.DashLine)
        )
        self.cessation_line.setVisible(False)
        self.histogram.addItem(self.cessation_line)
        self.histogram.getAxis("bottom").setTickSpacing(major=5, minor=1)
        self.histogram.setXRange(0.4, 7.6, padding=0)
        self.histogram.setYRange(0, 100, padding=0)
        style_plot(self.histogram)  # night mode: dark background, light axes
        lay.addWidget(self.histogram, 1)
        return box

    def _build_settings(self, realtime: bool | None) -> QWidget:
        panel = TrackingSettingsPanel(self.ctx.settings, realtime)
        self.settings_panel = panel
        # the panel's widgets, reachable from the form (tests, screenshots, shortcuts)
        self.units_box = panel.units_box
        self.roller_width = panel.roller_width
        self.required = panel.required
        self.over_margin = panel.over_margin
        self.drum_offset = panel.drum_offset
        self.realtime = panel.realtime
        self.preset = panel.preset
        self.params = panel.params
        self.preset_note = panel.preset_note
        self.where = panel.where
        self.details = panel.details
        self.recorded_at = panel.recorded_at
        panel.unitsChanged.connect(self.set_units)
        panel.rollerChanged.connect(
            lambda: self.map.set_roller(panel.roller_width_m, panel.drum_offset_m)
        )
        panel.targetsChanged.connect(self._targets_changed)
        panel.presetEdited.connect(self._preset_edited)
        panel.saveDetailsRequested.connect(self.save_job_details)
        self._targets_changed()
        return panel

    # ------------------------------------------------------------------ settings handling
    def apply_settings(self) -> bool:
        """Take the settings just accepted in the Settings dialog into the job panel, so that
        the next Start does not write the panel's older values back over them. A run in
        progress keeps its own; they show once it ends. Returns whether they were applied."""
        if self.running:
            self._settings_pending = True  # (applied when the run ends, see _on_done)
            return False
        self._settings_pending = False
        self.settings_panel.apply_settings(self.ctx.settings)
        return True

    def set_units(self, units: str) -> None:
        self.units = U.IMPERIAL if units == U.IMPERIAL else U.METRIC
        self.settings_panel.set_units(self.units)
        self.ctx.settings.units = self.units
        self.map.set_units(self.units)
        self._draw_thermal_coverage()
        self._dirty = True
        self._grid_dirty = True
        self._redraw()

    def _targets_changed(self, *_a) -> None:
        self.map.set_targets(self.required.value(), self.over_margin.value())
        self._grid_dirty = True

    def _preset_edited(self) -> None:
        if self.job is not None:
            self._preset_timer.start()

    def overrides(self) -> dict:
        return self.settings_panel.overrides()

    def _send_preset(self) -> None:
        if self.job is None:
            return
        name = self.preset.currentData()
        overrides = self.overrides()
        preset: Any = name
        if overrides:
            try:
                preset = tuned_preset(name, overrides)
            except RollerPathError as exc:
                log.warning("cannot apply tuned preset: %s", exc)
        self.job.set_preset(preset)

    def _rows_dragged(self, sky: int, ground: int) -> None:
        self._rows_from_user = (sky, ground)
        if self.job is not None and self.running:
            self.job.set_regions(sky, ground)

    def _source_kind_changed(self, index: int) -> None:
        kind = self.source_kind.itemData(index)
        self._rows_from_user = None  # another camera: its own region rows
        self.source_stack.setCurrentIndex({"demo": 0, "camera": 1}.get(kind, 2))
        self.path_edit.setPlaceholderText(
            "a folder of images" if kind == "folder" else "a video file"
        )
        self._source_path_set()

    def _source_path_set(self) -> None:
        """A video file as the source: ask when it was recorded (a guess to start from)."""
        kind = self.source_kind.currentData()
        path = self.path_edit.text().strip()
        self.settings_panel.set_video(path if kind == "video" and path else None)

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
            self._source_path_set()

    def source_choice(self) -> SourceChoice:
        kind = self.source_kind.currentData()
        value = str(self.camera_index.value()) if kind == "camera" else self.path_edit.text()
        return SourceChoice(kind, value, self.max_frames)

    def passmap_config(self) -> PassMapConfig:
        return self.settings_panel.passmap_config(float(self.ctx.settings.cell_size_m))

    def job_details(self) -> dict:
        """Project, lot, lift, lane, mix, roller ID, operator (and a video's recording time)."""
        return self.settings_panel.job_details()

    def save_job_details(self) -> bool:
        """Write the details to the job just recorded (after a run); True when saved."""
        target = self._recorded_job
        if target is None:
            return False
        from app.core.archive.store import Archive

        path, name = target
        details = self.job_details()
        try:
            with Archive.open(path) as archive:
                archive.update_job(name, **details)
        except RollerPathError as exc:
            if not self.ctx.screenshot_mode:
                QMessageBox.warning(self, "Job details", f"The details were not saved: {exc}")
            log.warning("job details not saved: %s", exc)
            return False
        self.where.setText(f"Recorded to {self.recorded_in}; details saved.")
        return True

    # ------------------------------------------------------------------ run control
    @property
    def running(self) -> bool:
        return self.worker is not None

    def _reset_run_data(self) -> None:
        self.live = LiveRun()
        self._path_reset = False
        self._force_next = True
        self._map_drawn_at = 0.0
        self._shown_frame: Any = None
        self.thermal_recorder: Any = None  # the run's ThermalRecorder (radiometric runs)
        self.thermal_layers: ThermalLayers | None = None  # the map's temperature layers now
        self.thermal_final: ThermalFinal | None = None  # the finished run's temperatures

    # the live run's state, as the form shows it
    zone = property(lambda self: self.live.zone)
    last_result = property(lambda self: self.live.last_result)
    last_stats = property(lambda self: self.live.last_stats)
    last_grid = property(lambda self: self.live.last_grid)
    final_update = property(lambda self: self.live.final_update)
    frames_done = property(lambda self: self.live.frames_done)
    frames_total = property(lambda self: self.live.frames_total)
    fps = property(lambda self: self.live.fps)
    paused = property(lambda self: self.live.paused)
    events = property(lambda self: self.live.events)

    def start(self) -> None:
        if self.running:
            return
        s = self.ctx.settings
        s.roller_width_m = round(self.settings_panel.roller_width_m, 3)
        s.required_passes = self.required.value()
        s.preset = self.preset.currentData()
        s.units = self.units
        radiometric = self.radiometric_file()
        s.last_radiometric = radiometric or ""
        if not self.ctx.screenshot_mode and self._source_factory is None:
            problem = self.ctx.save_settings()
            if problem:
                log.warning(problem)
        self._reset_run_data()
        self.map.clear()
        self.map.set_thermal(None)
        self._show_notes([])
        self._draw_thermal_coverage()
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
            details=self.job_details(),
            source_factory=self._source_factory,
            setup=self._custom_setup,
            tracker_factory=self._tracker_factory,
            radiometric=radiometric,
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

    # ------------------------------------------------------------------ the site's other rollers
    def _build_site_row(self) -> QWidget:
        row = QWidget()
        lay = QHBoxLayout(row)
        lay.setContentsMargins(0, 0, 0, 0)
        self.site_button = QPushButton("Show the site's passes")
        self.site_button.setObjectName("site_overlay")
        self.site_button.setCheckable(True)
        self.site_button.setToolTip(
            "Draw the passes of every roller of this site (Settings → Site link) under this "
            "map, in this job's frame. Needs this job's georeference (control points)."
        )
        self.site_button.toggled.connect(self.show_site_passes)
        lay.addWidget(self.site_button)
        self.site_note = QLabel("")
        self.site_note.setObjectName("site_note")
        self.site_note.setWordWrap(True)
        lay.addWidget(self.site_note, 1)
        self.site_overlay: Any = None
        self.site_georef: Any = None
        return row

    def show_site_passes(self, on: bool = True, georef: Any = None) -> bool:
        """Overlay the site's combined map (app.core.site) on this job's map, or remove it.

        The other rollers' passes come in the site's coordinate system; this job's
        georeference turns them into its own frame. Without one, the georeference dialog asks
        for control points first. Returns whether the overlay is shown."""
        from app.gui.site.form import attach_site_overlay

        if self.site_overlay is not None:
            self.site_overlay.close()
            self.site_overlay = None
        if not on:
            self.site_note.setText("")
            return False
        s = self.ctx.settings
        problem = ""
        if not s.site_name:
            problem = "Set the site name and broker in Settings → Site link first."
        if georef is not None:
            self.site_georef = georef
        if not problem and self.site_georef is None and not self.ctx.screenshot_mode:
            from app.gui.reports.georef_dialog import GeorefDialog

            dialog = GeorefDialog(self, None, "this job")
            if dialog.exec() == GeorefDialog.DialogCode.Accepted:
                self.site_georef = dialog.result_georeference
        if not problem and self.site_georef is None:
            problem = "The site map needs this job's georeference (two or more control points)."
        if not problem:
            try:
                self.site_overlay = attach_site_overlay(self.map, s, self.site_georef)
            except RollerPathError as exc:
                problem = str(exc)
        if self.site_overlay is None:
            self.site_note.setText(f"⚠ {problem}" if problem else "")
            self.site_button.blockSignals(True)
            self.site_button.setChecked(False)
            self.site_button.blockSignals(False)
            return False
        self.site_note.setText(
            f"Site “{s.site_name}” from {s.site_broker_host}:{s.site_broker_port}, under this "
            f"job's cells ({self.site_georef.crs})."
        )
        return True

    def shutdown(self, timeout_ms: int = 10000) -> bool:
        """Stop the run and wait for the worker (window closing)."""
        self._thermal_timer.stop()
        worker = self.worker
        if worker is None:
            return self.wait_for_thermal(timeout_ms)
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
        return self.wait_for_thermal(timeout_ms) and ok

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
            rec = getattr(msg.job, "archive_recorder", None)
            self._recorded_job = (rec.archive_path, rec.name) if rec is not None else None
            panel = self.settings_panel
            if msg.passmap_config.reference_offset_m != panel.drum_offset_m:
                panel.set_drum_offset_m(msg.passmap_config.reference_offset_m)
                self.map.set_roller(panel.roller_width_m, panel.drum_offset_m)
            notes = list(getattr(msg.inputs, "warnings", None) or [])
            if self.radiometric_file() and getattr(msg.job, "thermal", None) is None:
                notes.append(
                    "No temperatures for this job: clear “Temperatures” for an ordinary "
                    "(8-bit) source, or check the calibration file."
                )
            self._show_notes(notes)
            self.thermal_recorder = getattr(msg.job, "thermal", None)
            rec = self.thermal_recorder
            if rec is not None:
                self.map.set_thermal(None, True, float(rec.config.cessation_temp_c))
                self._thermal_timer.start()
            else:
                self.map.set_thermal(None)
            self._set_state("running", f"Tracking {msg.job.source.description}.")
            self._update_buttons()
        elif isinstance(msg, ThermalFinal):
            self._thermal_done(msg)

    def _show_notes(self, notes: list[str]) -> None:
        text = "\n".join(f"⚠ {n[:1].upper()}{n[1:]}" for n in notes if n)
        self.notes.setText(text)
        self.notes.setVisible(bool(text))
        set_tone(self.notes, "warning" if text else None)

    # ------------------------------------------------------------------ temperatures
    def refresh_thermal(self) -> None:
        """Ask for the recorder's layers of the current zone (about once a second). They are
        computed in a thread (the work grows with the zone's passes) and shown when ready; a
        request while one is under way is dropped."""
        rec = self.thermal_recorder
        if rec is None or self.thermal_final is not None or self._thermal_worker is not None:
            return
        # the temperature histogram (each pass's) only while a temperature layer is shown
        worker = FunctionWorker(live_layers, rec, self.map.layer != PASSES)
        zone = self.zone
        worker.returned.connect(lambda layers, z=zone, r=rec: self._thermal_ready(layers, z, r))
        worker.errored.connect(lambda exc: log.warning("temperature layers: %s", exc))
        worker.done.connect(self._thermal_worker_done)
        self._thermal_worker = worker
        self._thermal_asked = time.perf_counter()
        worker.start()

    def _thermal_worker_done(self) -> None:
        worker, self._thermal_worker = self._thermal_worker, None
        if worker is not None:
            worker.wait(1000)
            worker.deleteLater()

    def _thermal_ready(self, layers: ThermalLayers | None, zone: int, asked: Any) -> None:
        rec = self.thermal_recorder
        if rec is not asked or self.thermal_final is not None or zone != self.zone:
            return  # the run ended (its final layers are shown), another began, or a new zone
        ms = (time.perf_counter() - self._thermal_asked) * 1000.0
        rec_ms = self.timing["thermal_thread"]
        rec_ms[0] += 1
        rec_ms[1] += ms
        rec_ms[2] = max(rec_ms[2], ms)
        t0 = time.perf_counter()
        self.thermal_layers = layers  # None: nothing of this zone rolled yet
        self.map.set_thermal(layers, True, float(rec.config.cessation_temp_c))
        self._draw_thermal_coverage()
        self._draw_coverage()
        self._time("thermal", t0)

    def wait_for_thermal(self, timeout_ms: int = 10000) -> bool:
        """Wait for a temperature refresh under way (closing, tests); True when none is left."""
        worker = self._thermal_worker
        if worker is None:
            return True
        ok = worker.wait(timeout_ms)
        QApplication.processEvents()  # deliver its result and its end
        return ok

    def _layer_changed(self, layer: str) -> None:
        """Another map layer: the histogram follows (passes per count, or per temperature)."""
        if layer != PASSES and self.running:
            self.refresh_thermal()  # this zone's temperature histogram now, not in a second
        self._draw_coverage()

    def _thermal_done(self, msg: ThermalFinal) -> None:
        self._thermal_timer.stop()
        self.thermal_final = msg
        zone = max((z for z in msg.layers if z is not None), default=None)
        lay = msg.layers.get(zone)
        if lay is not None:
            self.thermal_layers = ThermalLayers.from_cell_layers(
                lay, msg.cell_size_m, msg.cessation_c, msg.statistics.get(zone)
            )
            self.map.set_thermal(self.thermal_layers)
        self._draw_thermal_coverage()
        if msg.problem:
            self._show_notes([*self.notes.text().split("\n"), msg.problem])

    def _draw_thermal_coverage(self) -> None:
        label = self.coverage["hot"]
        lay = self.thermal_layers
        pct = lay.pct_compacted_above(self.pm_config.required_passes) if lay else None
        # shown for a job with temperatures (or asked for them), not for every ordinary video
        shown = pct is not None or self.radiometric_file() is not None
        label.setVisible(shown)
        self.coverage_hot_caption.setVisible(shown)
        if pct is None:
            label.setText("—")
            self.coverage_hot_caption.setText("Compacted above cessation")
            return
        label.setText(f"{pct:.1f} %")
        cess = U.format_temperature(lay.cessation_c, self.units)  # type: ignore[union-attr]
        self.coverage_hot_caption.setText(f"Compacted above {cess}")

    def _take(self, u: Any) -> None:
        change: LiveChange = self.live.apply(u)
        if change.new_zone:
            self._grid_dirty = True
            self._path_reset = True
            if self.thermal_recorder is not None and self.thermal_final is None:
                # the last zone's temperatures do not belong on the new zone's cells
                self.thermal_layers = None
                self.map.set_thermal(
                    None, True, float(self.thermal_recorder.config.cessation_temp_c)
                )
                self._draw_thermal_coverage()
        if change.result and self.state in ("lost", "stalled", "preparing"):
            self._set_state(
                "running",
                f"Tracking {self.job.source.description if self.job else ''}. Frames flow again.",
            )
        if change.event is not None:
            self._source_event(change.event)
        if change.paused is not None:
            if change.paused:
                self._set_state(
                    "paused", "Paused: the map keeps its counts. Press Resume to go on."
                )
            else:
                self._set_state("running", "Tracking resumed.")
            self._update_buttons()
        if change.grid:
            self._grid_dirty = True

    def _source_event(self, event: Any) -> None:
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
        from app.core.logs import user_message

        self.error = exc  # type: ignore[assignment]
        text = user_message(exc) if isinstance(exc, BaseException) else str(exc)
        self._set_state("failed", f"Tracking stopped: {text}")
        if not self.ctx.screenshot_mode and isinstance(exc, BaseException):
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
        self._thermal_timer.stop()
        if worker is not None:
            worker.wait(2000)
            worker.deleteLater()
        if self.state != "failed":
            stats = self.last_stats
            covered = f", {U.format_area(stats.area_rolled_m2, self.units)} rolled" if stats else ""
            dist = U.format_length(getattr(self.last_result, "distance_m", 0.0) or 0.0, self.units)
            self._set_state(
                "finished",
                f"Finished: {self.frames_done} frames, {dist} driven{covered}. Recorded to {self.recorded_in}.",
            )
        if self._settings_pending:
            self.apply_settings()
        self._update_buttons()

    # ------------------------------------------------------------------ drawing (screen rate)
    def refresh(self) -> None:
        """Draw everything received so far now (not at the next screen tick)."""
        self._redraw(force=True)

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
        fr = self.live.last_frame_result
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
        arr = self.live.trajectory()
        if len(arr):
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
        fraction = self.live.fraction_done
        self.progress.setVisible(fraction is not None)
        if fraction is not None:
            self.progress.setValue(int(round(1000 * fraction)))
            self.progress.setFormat(self.live.progress_text())
        ro["zone"].setText(str(self.zone))
        if r is None:
            for k in ("features", "distance", "speed", "heading", "confidence"):
                ro[k].setText("—")
            return
        ro["features"].setText(f"{r.n_features} · {r.n_green_sky} / {r.n_green_ground}")
        ro["distance"].setText(U.format_length(r.distance_m, u))
        ro["speed"].setText(U.format_speed(r.speed_m_s, u))
        ro["heading"].setText(f"{r.heading_deg:+.1f}°")
        conf = f"{100 * r.confidence:.0f} %"
        if r.low_confidence or r.status != "ok":
            conf += f" · {r.status}"
        ro["confidence"].setText(conf)
        set_tone(ro["confidence"], "error" if r.low_confidence else None)

    def _draw_coverage(self) -> None:
        s = self.last_stats
        c = self.coverage
        if s is None or s.cells_rolled == 0:
            c["area"].setText(U.format_area(0.0, self.units))
            for k in ("below", "at", "above"):
                c[k].setText("—")
            self.bars.setOpts(x=[], height=[], brushes=[])
            return
        c["area"].setText(U.format_area(s.area_rolled_m2, self.units))
        c["below"].setText(f"{s.pct_below:.1f} %")
        c["at"].setText(f"{s.pct_at:.1f} %")
        c["above"].setText(f"{s.pct_above:.1f} %")
        if self._draw_temperature_histogram():
            return
        self._histogram_axes("passes", "cells")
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

    def _histogram_axes(self, bottom: str, left: str) -> None:
        if self.histogram.getAxis("bottom").labelText != bottom:
            self.histogram.setLabel("bottom", bottom)
            self.histogram.setLabel("left", left)
            temperature = bottom != "passes"
            self.cessation_line.setVisible(temperature)
            if not temperature:
                self.histogram.getAxis("bottom").setTickSpacing(major=5, minor=1)
            else:
                self.histogram.getAxis("bottom").setTickSpacing()

    def _draw_temperature_histogram(self) -> bool:
        """With a temperature layer on the map: the zone's temperature at each pass (passes per
        5 °C band, in the map's colours, cessation dashed). False when there is none to draw."""
        lay = self.thermal_layers
        if self.map.layer == PASSES or lay is None:
            return False
        lo, hi = lay.scale_range()
        drawn = histogram_bars(lay.summary.get("histogram"), lo, hi, lay.cessation_c, self.units)
        if drawn is None:
            return False
        x, n, width, colours = drawn
        self._histogram_axes(f"{U.temperature_unit(self.units)} at each pass", "passes")
        self.bars.setOpts(
            x=x,
            height=n,
            width=0.9 * width,
            brushes=[pg.mkBrush(*map(int, c)) for c in colours],
            pen=pg.mkPen((90, 90, 90)),
        )
        self.cessation_line.setValue(float(U.temperature(lay.cessation_c, self.units)))
        self.cessation_line.setPen(
            pg.mkPen(plot_colours().text, width=2, style=Qt.PenStyle.DashLine)
        )
        self.histogram.setXRange(float(x.min() - width), float(x.max() + width), padding=0)
        self.histogram.setYRange(0, float(n.max()) * 1.1, padding=0)
        return True

    # ------------------------------------------------------------------ state
    def _set_state(self, state: str, text: str) -> None:
        self.state = state
        self.state_history.append((state, text))
        self.banner.setStyleSheet(banner_style(state))  # light or night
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
        for w in (self.source_kind, self.source_stack, self.radiometric, self.radiometric_browse):
            w.setEnabled(not running)
        self.settings_panel.set_running(running)
        self.settings_panel.save_details.setEnabled(
            not running and getattr(self, "_recorded_job", None) is not None
        )

    # ------------------------------------------------------------------ results for callers
    def trajectory(self, zone: int | None = None) -> np.ndarray:
        """(N, 3) x_m, y_m, heading_deg of the frames received for a zone (default: current)."""
        return self.live.trajectory(zone)

    def closeEvent(self, event: QCloseEvent) -> None:  # noqa: N802 (Qt name)
        if self.site_overlay is not None:
            self.site_overlay.close()
            self.site_overlay = None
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
    widget.refresh()
    app.processEvents()
