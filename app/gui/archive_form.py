"""The archive form, "View the Archive": browse recorded jobs, replay them, export reports.

Left: a searchable, sortable list of the jobs (QTableView over a QSortFilterProxyModel), with
rename, delete and "track a new video with these settings", and below it the selected job's
details, coverage statistics and pass histogram. Middle: the job's pass map (the tracking
form's MapView) with a replay slider that moves the roller along the recorded path. Right:
speed, heading, feature count and confidence over time, with a cursor at the replay time.
Bottom: exports (PNG, Veta cell CSV, trajectory CSV, GeoJSON, PDF), optionally georeferenced.

Loading a job and writing exports run in a worker thread (`FunctionWorker`); the GUI thread only
draws. The core does the work: app.core.archive.store (the store) and app.core.archive.exports (the exports),
app.gui.report_pdf for the PDF.
"""

from __future__ import annotations

import inspect
import logging
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QSortFilterProxyModel, Qt, QTimer, Signal
from PySide6.QtGui import QStandardItem, QStandardItemModel
from PySide6.QtWidgets import (
    QAbstractItemView,
    QApplication,
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QGroupBox,
    QHBoxLayout,
    QHeaderView,
    QInputDialog,
    QLabel,
    QLineEdit,
    QMessageBox,
    QPushButton,
    QSlider,
    QSplitter,
    QTableView,
    QVBoxLayout,
    QWidget,
)

from app.core import paths
from app.core.archive.exports import FORMAT_SUFFIX, Georef, JobData, export_job, load_job_data
from app.core.archive.store import Archive, JobInfo
from app.core.errors import RollerPathError
from app.core.passmap import PassMap, pass_colour
from app.gui.context import AppContext
from app.gui.errors import show_error, show_exception
from app.gui.map_view import MapView
from app.gui.worker import FunctionWorker

log = logging.getLogger(__name__)

FT_PER_M = 3.280839895
COLUMNS = ("Name", "Status", "Started (UTC)", "Frames", "Distance", "Site")
SORT_ROLE = Qt.ItemDataRole.UserRole + 1
NAME_ROLE = Qt.ItemDataRole.UserRole + 2
STATUS_COLOURS = {
    "complete": "#1e7b34",
    "interrupted": "#b35c00",
    "recording": "#1f5fbf",
    "stopped": "#555555",
    "failed": "#b00020",
}
EXPORT_LABELS = {
    "png": ("Map PNG…", "PNG picture (*.png)"),
    "csv": ("Cell CSV (Veta)…", "CSV (*.csv)"),
    "trajectory": ("Trajectory CSV…", "CSV (*.csv)"),
    "geojson": ("GeoJSON…", "GeoJSON (*.geojson *.json)"),
    "pdf": ("PDF report…", "PDF (*.pdf)"),
}
REPLAY_SPEEDS = (1, 4, 16, 64)


def _fmt_duration(seconds: float) -> str:
    seconds = max(0.0, float(seconds))
    if seconds < 60:
        return f"{seconds:.1f} s"
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min" if h else f"{m} min {s:02d} s"


class _Item(QStandardItem):
    def __init__(self, text: str, sort_value: Any = None, name: str = "") -> None:
        super().__init__(text)
        self.setEditable(False)
        self.setData(text.lower() if sort_value is None else sort_value, SORT_ROLE)
        self.setData(name, NAME_ROLE)


class ArchiveForm(QWidget):
    job_loaded = Signal(object)  # JobData, after the worker has loaded a job
    export_done = Signal(object)  # Path of a finished export

    def __init__(self, ctx: AppContext, archive_path: str | os.PathLike | None = None) -> None:
        super().__init__()
        self.ctx = ctx
        self.units = ctx.settings.units
        self.setObjectName("archive")
        self.setWindowTitle("View the Archive — RollerPath")
        self.archive: Archive | None = None
        self.data: JobData | None = None
        self.last_job_settings: dict | None = None
        self.last_export: Path | None = None
        self._workers: list[FunctionWorker] = []
        self._shown_zone: int | None = None
        self._loading_name: str | None = None

        outer = QVBoxLayout(self)
        outer.setContentsMargins(8, 8, 8, 6)
        outer.setSpacing(6)

        # ---- archive file and search
        top = QHBoxLayout()
        self.archive_label = QLabel()
        self.archive_label.setObjectName("archive_path")
        self.archive_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        top.addWidget(QLabel("Archive:"))
        top.addWidget(self.archive_label, 1)
        self.open_button = QPushButton("Open archive…")
        self.open_button.clicked.connect(self._choose_archive)
        top.addWidget(self.open_button)
        self.refresh_button = QPushButton("Refresh")
        self.refresh_button.clicked.connect(self.refresh)
        top.addWidget(self.refresh_button)
        outer.addLayout(top)

        splitter = QSplitter(Qt.Orientation.Horizontal)
        outer.addWidget(splitter, 1)

        # ---- left: job list, actions, statistics
        left = QWidget()
        lv = QVBoxLayout(left)
        lv.setContentsMargins(0, 0, 0, 0)
        self.search = QLineEdit()
        self.search.setObjectName("search")
        self.search.setPlaceholderText("Search jobs: name, site, status…")
        self.search.setClearButtonEnabled(True)
        lv.addWidget(self.search)
        self.model = QStandardItemModel(0, len(COLUMNS), self)
        self.model.setHorizontalHeaderLabels(list(COLUMNS))
        self.proxy = QSortFilterProxyModel(self)
        self.proxy.setSourceModel(self.model)
        self.proxy.setFilterCaseSensitivity(Qt.CaseSensitivity.CaseInsensitive)
        self.proxy.setFilterKeyColumn(-1)
        self.proxy.setSortRole(SORT_ROLE)
        self.search.textChanged.connect(self.proxy.setFilterFixedString)
        self.table = QTableView()
        self.table.setObjectName("jobs")
        self.table.setModel(self.proxy)
        self.table.setSortingEnabled(True)
        self.table.sortByColumn(2, Qt.SortOrder.DescendingOrder)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.table.verticalHeader().setVisible(False)
        self.table.setAlternatingRowColors(True)
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        header.setSectionResizeMode(0, QHeaderView.ResizeMode.Interactive)
        header.setStretchLastSection(True)
        header.resizeSection(0, 165)
        self.table.setWordWrap(False)
        self.table.setTextElideMode(Qt.TextElideMode.ElideRight)
        self.table.selectionModel().selectionChanged.connect(self._selection_changed)
        self.table.doubleClicked.connect(lambda *_: self._selection_changed())
        self.table.setMinimumHeight(150)
        lv.addWidget(self.table, 3)

        actions = QHBoxLayout()
        self.rename_button = QPushButton("Rename…")
        self.rename_button.clicked.connect(self._ask_rename)
        self.delete_button = QPushButton("Delete…")
        self.delete_button.clicked.connect(self._ask_delete)
        self.track_button = QPushButton("Track a new video with these settings")
        self.track_button.setObjectName("track_again")
        self.track_button.clicked.connect(self.track_with_settings)
        for b in (self.rename_button, self.delete_button, self.track_button):
            actions.addWidget(b)
        lv.addLayout(actions)

        stats_box = QGroupBox("Job and coverage")
        sv = QVBoxLayout(stats_box)
        self.details = QLabel("Select a job to see its details.")
        self.details.setObjectName("details")
        self.details.setWordWrap(True)
        self.details.setTextFormat(Qt.TextFormat.RichText)
        self.details.setAlignment(Qt.AlignmentFlag.AlignTop | Qt.AlignmentFlag.AlignLeft)
        sv.addWidget(self.details)
        self.histogram = pg.PlotWidget(background="w")
        self.histogram.setObjectName("histogram")
        self.histogram.setMenuEnabled(False)
        self.histogram.setMouseEnabled(x=False, y=False)
        self.histogram.setMinimumHeight(150)
        self.histogram.setMaximumHeight(230)
        self.histogram.setLabel("bottom", "passes")
        self._style_plot(self.histogram)
        sv.addWidget(self.histogram, 1)
        lv.addWidget(stats_box, 4)
        splitter.addWidget(left)

        # ---- middle: map and replay
        middle = QWidget()
        mv = QVBoxLayout(middle)
        mv.setContentsMargins(0, 0, 0, 0)
        self.map_title = QLabel("Pass-count map")
        self.map_title.setStyleSheet("font-weight: bold;")
        mv.addWidget(self.map_title)
        self.map_view = MapView()
        self.map_view.follow.setChecked(False)
        self.map_view.set_units(self.units)
        self.travelled = pg.PlotCurveItem(pen=pg.mkPen((20, 30, 110), width=2.5))
        self.map_view.plot.addItem(self.travelled)
        mv.addWidget(self.map_view, 1)
        replay = QHBoxLayout()
        self.play_button = QPushButton("▶ Play")
        self.play_button.setObjectName("play")
        self.play_button.setCheckable(True)
        self.play_button.toggled.connect(self._play_toggled)
        replay.addWidget(self.play_button)
        self.speed_box = QComboBox()
        for s in REPLAY_SPEEDS:
            self.speed_box.addItem(f"×{s}", s)
        self.speed_box.setCurrentIndex(1)
        self.speed_box.setToolTip("Replay speed")
        replay.addWidget(self.speed_box)
        self.progressive = QCheckBox("Passes so far")
        self.progressive.setObjectName("progressive")
        self.progressive.setChecked(True)
        self.progressive.setToolTip(
            "Show the pass map as it was at the replay time (off: the final map of the zone)"
        )
        self.progressive.toggled.connect(lambda _on: self._schedule_map(self.slider.value()))
        replay.addWidget(self.progressive)
        self.slider = QSlider(Qt.Orientation.Horizontal)
        self.slider.setObjectName("replay")
        self.slider.setEnabled(False)
        self.slider.valueChanged.connect(self._slider_moved)
        replay.addWidget(self.slider, 1)
        mv.addLayout(replay)
        self.replay_label = QLabel("—")
        self.replay_label.setObjectName("replay_label")
        mv.addWidget(self.replay_label)
        splitter.addWidget(middle)

        # ---- right: plots over time
        self.plots = pg.GraphicsLayoutWidget()
        self.plots.setBackground("w")
        self.plots.setObjectName("plots")
        self.curves: dict[str, pg.PlotDataItem] = {}
        self.cursors: list[pg.InfiniteLine] = []
        speed_unit = "mph" if self.units == "imperial" else "km/h"
        first = None
        for i, (key, title, colour) in enumerate(
            (
                ("speed", f"Speed ({speed_unit})", (30, 110, 200)),
                ("heading", "Heading (°)", (140, 60, 160)),
                ("features", "Features tracked", (40, 140, 60)),
                ("confidence", "Confidence (0–1)", (200, 110, 20)),
            )
        ):
            plot = self.plots.addPlot(row=i, col=0)
            plot.setTitle(title, size="9pt", color="#333")
            plot.showGrid(x=True, y=True, alpha=0.25)
            plot.setMenuEnabled(False)
            for name in ("left", "bottom"):
                plot.getAxis(name).setPen(pg.mkPen((90, 90, 90)))
                plot.getAxis(name).setTextPen(pg.mkPen((50, 50, 50)))
            if first is None:
                first = plot
            else:
                plot.setXLink(first)
            if i == 3:
                plot.setLabel("bottom", "time (s)")
            self.curves[key] = plot.plot(pen=pg.mkPen(colour, width=1.2))
            cursor = pg.InfiniteLine(angle=90, pen=pg.mkPen((200, 30, 30), width=1))
            plot.addItem(cursor)
            self.cursors.append(cursor)
        self.low_conf = first.plot(
            pen=None, symbol="o", symbolSize=4, symbolBrush=(220, 40, 40), symbolPen=None
        )
        splitter.addWidget(self.plots)
        splitter.setStretchFactor(0, 3)
        splitter.setStretchFactor(1, 4)
        splitter.setStretchFactor(2, 3)
        splitter.setSizes([610, 470, 300])

        # ---- bottom: exports
        export_box = QGroupBox("Export the selected job")
        ev = QHBoxLayout(export_box)
        self.export_buttons: dict[str, QPushButton] = {}
        for fmt, (label, _filter) in EXPORT_LABELS.items():
            b = QPushButton(label)
            b.setObjectName(f"export_{fmt}")
            b.clicked.connect(lambda _=False, f=fmt: self._ask_export(f))
            self.export_buttons[fmt] = b
            ev.addWidget(b)
        ev.addSpacing(12)
        self.georef_check = QCheckBox("Grid coordinates from start point:")
        self.georef_check.setToolTip(
            "Rotate and shift the local metres onto a grid (UTM, state plane): the easting and "
            "northing of the first frame's camera foot point and the compass bearing of its "
            "forward direction."
        )
        ev.addWidget(self.georef_check)
        self.easting = self._spin(-1e8, 1e8, 3, " m E")
        self.northing = self._spin(-1e8, 1e8, 3, " m N")
        self.bearing = self._spin(0.0, 360.0, 2, " °", wrap=True)
        for w in (self.easting, self.northing, self.bearing):
            w.setEnabled(False)
            self.georef_check.toggled.connect(w.setEnabled)
            ev.addWidget(w)
        ev.addStretch(1)
        outer.addWidget(export_box)

        self.status = QLabel()
        self.status.setObjectName("status")
        self.status.setWordWrap(True)
        outer.addWidget(self.status)

        self._replay_pm: PassMap | None = None  # pass map rebuilt up to the replay time
        self._replay_upto = -1
        self._replay_zone: int | None = None
        self._map_target = 0
        self._map_timer = QTimer(self)
        self._map_timer.setSingleShot(True)
        self._map_timer.timeout.connect(self._update_replay_map)
        self.timer = QTimer(self)
        self.timer.setInterval(66)
        self.timer.timeout.connect(self._tick)
        self._set_job_actions(False)
        self.resize(1400, 860)
        if archive_path or not ctx.screenshot_mode:  # a screenshot shows a demo archive instead
            self.set_archive(archive_path or ctx.settings.archive_file())

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _style_plot(plot: pg.PlotWidget) -> None:
        for name in ("left", "bottom"):
            plot.getAxis(name).setPen(pg.mkPen((90, 90, 90)))
            plot.getAxis(name).setTextPen(pg.mkPen((50, 50, 50)))

    @staticmethod
    def _spin(
        lo: float, hi: float, decimals: int, suffix: str, wrap: bool = False
    ) -> QDoubleSpinBox:
        box = QDoubleSpinBox()
        box.setRange(lo, hi)
        box.setDecimals(decimals)
        box.setSuffix(suffix)
        box.setWrapping(wrap)
        box.setMinimumWidth(110)
        return box

    def _set_job_actions(self, enabled: bool) -> None:
        for b in (
            self.rename_button,
            self.delete_button,
            self.track_button,
            *self.export_buttons.values(),
        ):
            b.setEnabled(enabled)

    def _say(self, text: str, error: bool = False) -> None:
        self.status.setStyleSheet("color: #b00020;" if error else "color: #333;")
        self.status.setText(text)

    def _dist(self, m: float) -> str:
        return f"{m * FT_PER_M:,.1f} ft" if self.units == "imperial" else f"{m:,.1f} m"

    def _area(self, m2: float) -> str:
        return f"{m2 * FT_PER_M**2:,.0f} ft²" if self.units == "imperial" else f"{m2:,.1f} m²"

    def _cell(self, m: float) -> str:
        return f"{m * 39.37007874:.1f} in" if self.units == "imperial" else f"{m * 100:g} cm"

    def _speed(self, m_s: np.ndarray | float) -> Any:
        return np.asarray(m_s) * (2.2369362921 if self.units == "imperial" else 3.6)

    # ------------------------------------------------------------------ archive
    def set_archive(self, path: str | os.PathLike) -> bool:
        """Open an archive file (created when missing); False with a message when refused."""
        self._stop_replay()
        if self.archive is not None:
            self.archive.close()
            self.archive = None
        self.archive_label.setText(str(path))
        try:
            self.archive = Archive.open(path)
        except RollerPathError as exc:
            self.model.removeRows(0, self.model.rowCount())
            self._clear_job()
            self._say(str(exc), error=True)
            return False
        notes = self.archive.interrupted_on_open
        self._say(
            f"Marked interrupted (the recording program ended): {', '.join(notes)}."
            if notes
            else ""
        )
        self.refresh()
        return True

    def _choose_archive(self) -> None:
        start = str(Path(self.archive_label.text()).parent)
        path, _ = QFileDialog.getOpenFileName(
            self, "Open an archive", start, "RollerPath archive (*.sqlite *.db);;All files (*)"
        )
        if path:
            self.set_archive(path)

    def refresh(self) -> None:
        """Re-read the job list, keeping the selected job selected."""
        if self.archive is None:
            return
        keep = self.selected_name()
        try:
            jobs = self.archive.list_jobs()
        except RollerPathError as exc:
            self._say(str(exc), error=True)
            return
        self.table.setSortingEnabled(False)
        self.model.removeRows(0, self.model.rowCount())
        for job in jobs:
            self.model.appendRow(self._row(job))
        self.table.setSortingEnabled(True)
        if keep:
            self.select_job(keep)
        if not jobs:
            self._say("The archive has no jobs yet: record one from “Start Tracking”.")

    def _row(self, job: JobInfo) -> list[QStandardItem]:
        started = job.started_iso.replace("T", " ")[:16]
        status = _Item(job.status, name=job.name)
        status.setForeground(pg.mkColor(STATUS_COLOURS.get(job.status, "#333")))
        dist = job.distance_m
        name = _Item(job.name, name=job.name)
        name.setToolTip(f"{job.name}\n{job.source}" if job.source else job.name)
        return [
            name,
            status,
            _Item(started, job.started_at or job.created_at, job.name),
            _Item(f"{job.frames:,}", job.frames, job.name),
            _Item(self._dist(dist), dist, job.name),
            _Item(job.site, name=job.name),
        ]

    def job_names(self) -> list[str]:
        """Names in the table's current (sorted, filtered) order."""
        return [self.proxy.index(r, 0).data(NAME_ROLE) for r in range(self.proxy.rowCount())]

    def selected_name(self) -> str | None:
        rows = self.table.selectionModel().selectedRows()
        return rows[0].data(NAME_ROLE) if rows else None

    def select_job(self, name: str) -> bool:
        for r in range(self.proxy.rowCount()):
            if self.proxy.index(r, 0).data(NAME_ROLE) == name:
                self.table.selectRow(r)
                return True
        return False

    # ------------------------------------------------------------------ one job
    def _selection_changed(self, *_a) -> None:
        name = self.selected_name()
        if name is None:
            return
        if self.data is not None and self.data.job.name == name:
            return
        self.load_job(name)

    def load_job(self, name: str) -> None:
        """Load a job in a worker; `job_loaded` fires when it is shown."""
        if self.archive is None:
            return
        self._stop_replay()
        self._loading_name = name
        self._say(f"Loading “{name}”…")
        worker = FunctionWorker(load_job_data, self.archive, name)
        worker.returned.connect(self._job_ready)
        worker.errored.connect(lambda exc: self._failed("Open job", exc))
        self._start(worker)

    def _start(self, worker: FunctionWorker) -> None:
        self._workers.append(worker)
        worker.done.connect(
            lambda w=worker: self._workers.remove(w) if w in self._workers else None
        )
        worker.start()

    def _failed(self, title: str, exc: BaseException) -> None:
        self._say(str(exc) if isinstance(exc, RollerPathError) else f"{title} failed: {exc}", True)
        if not isinstance(exc, RollerPathError) or not self.ctx.screenshot_mode:
            show_exception(self, title, exc)

    def _job_ready(self, data: JobData) -> None:
        if data is None or data.job.name != self._loading_name:
            return  # a newer selection is on its way
        self.data = data
        self._show_job(data)
        self._say(f"“{data.job.name}”: {len(data.samples):,} frames, {len(data.zones)} zone(s).")
        self.job_loaded.emit(data)

    def _clear_job(self) -> None:
        self.data = None
        self._shown_zone = None
        self.map_view.clear()
        self.travelled.setData(x=[], y=[])
        for curve in self.curves.values():
            curve.setData([], [])
        self.low_conf.setData([], [])
        self.histogram.clear()
        self.details.setText("Select a job to see its details.")
        self.slider.setEnabled(False)
        self.replay_label.setText("—")
        self._set_job_actions(False)

    def _show_job(self, data: JobData) -> None:
        s = data.samples
        cfg = data.config
        self.map_view.set_targets(cfg.required_passes, cfg.over_margin)
        self.map_view.set_roller(cfg.roller_width_m, cfg.reference_offset_m)
        self._shown_zone = None
        self._replay_pm, self._replay_zone, self._replay_upto = None, None, -1
        self._set_job_actions(True)
        # plots over time
        t = s.time_s
        self.curves["speed"].setData(t, self._speed(s.speed_m_s))
        self.curves["heading"].setData(t, s.heading_deg)
        self.curves["features"].setData(t, s.n_features.astype(float))
        self.curves["confidence"].setData(t, s.confidence)
        low = s.low_confidence
        self.low_conf.setData(t[low], self._speed(s.speed_m_s[low]))
        # replay slider over all samples
        n = len(s)
        self.slider.blockSignals(True)
        self.slider.setRange(0, max(0, n - 1))
        self.slider.setValue(max(0, n - 1))
        self.slider.blockSignals(False)
        self.slider.setEnabled(n > 1)
        if n:
            self._slider_moved(n - 1)
        else:
            zone = data.main_zone()
            self._show_zone(zone)
            self.replay_label.setText("No trajectory samples in this job.")
        self._show_stats(self._shown_zone if self._shown_zone is not None else data.main_zone())
        self.map_view.fit()

    def _show_zone(self, zone: int | None) -> None:
        data = self.data
        if data is None or zone == self._shown_zone:
            return
        self._shown_zone = zone
        grid = data.grids.get(zone) if zone is not None else None
        self.map_view.set_grid(grid)
        mask = data.zone_samples(zone) if zone is not None else np.zeros(len(data.samples), bool)
        self.map_view.set_path(data.samples.x_m[mask], data.samples.y_m[mask])
        self._zone_first = int(np.argmax(mask)) if mask.any() else 0
        multi = len(data.zones) > 1
        self.map_title.setText(
            f"Pass-count map — {data.job.name}"
            + (f", zone {zone} of {len(data.zones)}" if multi else "")
        )
        if multi:
            self._show_stats(zone)

    def _show_stats(self, zone: int | None) -> None:
        data = self.data
        if data is None:
            return
        job = data.job
        stats = data.zone_stats(zone)
        cfg = data.config
        top = cfg.required_passes + cfg.over_margin
        status_colour = STATUS_COLOURS.get(job.status, "#333")
        rows = [
            ("Status", f"<b style='color:{status_colour}'>{job.status}</b>"),
            ("Site / roller", f"{job.site or '–'} / {job.roller or '–'}"),
            ("Operator", job.operator or "–"),
            ("Started (UTC)", job.started_iso.replace("T", " ").rstrip("Z")),
            ("Frames / time", f"{job.frames:,} / {_fmt_duration(job.duration_s)}"),
            ("Distance", self._dist(job.distance_m)),
            (
                "Roller / cell",
                f"{self._dist(cfg.roller_width_m)} wide, {self._cell(cfg.cell_size_m)} cells",
            ),
            ("Required passes", f"{cfg.required_passes} (preset {job.preset or '–'})"),
            (
                "Rolled area" + (f" (zone {zone})" if len(data.zones) > 1 else ""),
                self._area(stats.area_rolled_m2),
            ),
            (
                "Coverage",
                f"<b>{stats.pct_at:.1f} %</b> at target ({cfg.required_passes}–{top}), "
                f"{stats.pct_below:.1f} % below, {stats.pct_above:.1f} % over-rolled",
            ),
        ]
        html = (
            "<table cellspacing='0' cellpadding='1'>"
            + "".join(
                f"<tr><td style='color:#666; padding-right:8px'>{k}</td><td>{v}</td></tr>"
                for k, v in rows
            )
            + "</table>"
        )
        self.details.setText(html)
        # histogram: area per pass count, bars in the map's colours
        self.histogram.clear()
        hist = {k: v for k, v in stats.histogram.items() if k > 0}
        if hist:
            ks = np.arange(1, max(hist) + 1)
            area = np.array([hist.get(int(k), 0) for k in ks]) * cfg.cell_size_m**2
            if self.units == "imperial":
                area = area * FT_PER_M**2
            brushes = [
                pg.mkBrush(*pass_colour(int(k), cfg.required_passes, cfg.over_margin)) for k in ks
            ]
            bars = pg.BarGraphItem(
                x=ks, height=area, width=0.7, brushes=brushes, pen=pg.mkPen((90, 90, 90))
            )
            self.histogram.addItem(bars)
            self.histogram.getAxis("bottom").setTicks([[(int(k), str(int(k))) for k in ks]])
            self.histogram.setXRange(0.4, ks[-1] + 0.6, padding=0)
            self.histogram.setYRange(0, float(area.max()) * 1.1, padding=0)
        self.histogram.setLabel("left", f"area ({'ft²' if self.units == 'imperial' else 'm²'})")
        self.histogram.getPlotItem().setTitle(
            "Pass histogram (area per pass count)",
            size="9pt",
            color="#333",
        )

    # ------------------------------------------------------------------ replay
    def _slider_moved(self, index: int) -> None:
        data = self.data
        if data is None or len(data.samples) == 0:
            return
        s = data.samples
        i = int(np.clip(index, 0, len(s) - 1))
        self._show_zone(int(s.zone[i]))
        x, y, h = float(s.x_m[i]), float(s.y_m[i]), float(s.heading_deg[i])
        if np.isfinite([x, y, h]).all():
            self.map_view.set_pose(x, y, h)
        first = getattr(self, "_zone_first", 0)
        self.travelled.setData(x=s.x_m[first : i + 1], y=s.y_m[first : i + 1])
        self._schedule_map(i)
        t = float(s.time_s[i])
        for cursor in self.cursors:
            cursor.setValue(t)
        speed_unit = "mph" if self.units == "imperial" else "km/h"
        speed = self._speed(s.speed_m_s[i]) if np.isfinite(s.speed_m_s[i]) else float("nan")
        self.replay_label.setText(
            f"t = {t - s.time_s[0]:.1f} s of {s.time_s[-1] - s.time_s[0]:.1f} s · frame {int(s.frame[i])} · "
            f"zone {int(s.zone[i])} · {speed:.1f} {speed_unit} · heading {round(h, 1) + 0.0:.1f}° · "
            f"{int(s.n_features[i])} features · confidence {s.confidence[i]:.2f}"
        )

    def _schedule_map(self, index: int) -> None:
        """Bring the map to the replay time: at once when going forward (a few new poses),
        after a short pause when going back (the zone's pass map is rebuilt from its start)."""
        self._map_target = int(index)
        data = self.data
        if data is None or len(data.samples) == 0:
            return
        forward = (
            self._replay_pm is not None
            and self._replay_zone == int(data.samples.zone[index])
            and index >= self._replay_upto
            and index - self._replay_upto < 3000
        )
        if forward or not self.progressive.isChecked() or self._at_zone_end(index):
            self._map_timer.stop()
            self._update_replay_map()
        else:
            self._map_timer.start(120)

    def _at_zone_end(self, index: int) -> bool:
        z = self.data.samples.zone
        return index == len(z) - 1 or z[index + 1] != z[index]

    def _update_replay_map(self) -> None:
        data = self.data
        if data is None or len(data.samples) == 0:
            return
        s = data.samples
        i = int(np.clip(self._map_target, 0, len(s) - 1))
        zone = int(s.zone[i])
        if not self.progressive.isChecked() or self._at_zone_end(i):
            self._replay_pm = None  # the final map of the zone, as stored
            self._replay_zone, self._replay_upto = None, -1
            self.map_view.set_grid(data.grids.get(zone))
            return
        if self._replay_pm is None or self._replay_zone != zone or i < self._replay_upto:
            self._replay_pm = PassMap(data.config)
            self._replay_zone = zone
            self._replay_upto = int(np.argmax(s.zone == zone)) - 1
        a = self._replay_upto + 1
        if i >= a:
            self._replay_pm.update_many(
                s.x_m[a : i + 1], s.y_m[a : i + 1], s.heading_deg[a : i + 1]
            )
            self._replay_upto = i
        self.map_view.set_grid(self._replay_pm.grid())

    def _play_toggled(self, on: bool) -> None:
        if on and self.data is not None and len(self.data.samples) > 1:
            if self.slider.value() >= self.slider.maximum():
                self.slider.setValue(0)
            self._play_clock = (time.monotonic(), self.slider.value())
            self.play_button.setText("❚❚ Pause")
            self.timer.start()
        else:
            self.timer.stop()
            self.play_button.setText("▶ Play")
            if on:
                self.play_button.setChecked(False)

    def _tick(self) -> None:
        data = self.data
        if data is None or len(data.samples) < 2:
            self._stop_replay()
            return
        s = data.samples
        wall0, index0 = self._play_clock
        speed = float(self.speed_box.currentData() or 1)
        target_t = s.time_s[index0] + (time.monotonic() - wall0) * speed
        i = int(np.searchsorted(s.time_s, target_t, side="right") - 1)
        if i >= len(s) - 1:
            self.slider.setValue(len(s) - 1)
            self._stop_replay()
            return
        self.slider.setValue(max(i, index0))

    def _stop_replay(self) -> None:
        self.timer.stop()
        self._map_timer.stop()
        if self.play_button.isChecked():
            self.play_button.setChecked(False)

    # ------------------------------------------------------------------ actions
    def _confirm(self, title: str, text: str) -> bool:
        answer = QMessageBox.question(
            self,
            title,
            text,
            QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No,
            QMessageBox.StandardButton.No,
        )
        return answer == QMessageBox.StandardButton.Yes

    def _ask_rename(self) -> None:
        name = self.selected_name()
        if not name:
            return
        new, ok = QInputDialog.getText(self, "Rename job", "New name:", text=name)
        if ok and new.strip() and new.strip() != name:
            self.rename_job(name, new)

    def rename_job(self, old: str, new: str) -> bool:
        try:
            job = self.archive.rename(old, new)
        except RollerPathError as exc:
            self._say(str(exc), error=True)
            show_error(self, "Rename job", str(exc))
            return False
        self.data = None
        self.refresh()
        self.select_job(job.name)
        self._say(f"Renamed “{old}” to “{job.name}”.")
        return True

    def _ask_delete(self) -> None:
        name = self.selected_name()
        if not name:
            return
        job = self.archive.find_job(name)
        frames = f" ({job.frames:,} frames)" if job else ""
        if self._confirm(
            "Delete job",
            f"Delete the job “{name}”{frames} and all its data from the archive? "
            "This cannot be undone; export it first if you need a copy.",
        ):
            self.delete_job(name)

    def delete_job(self, name: str) -> bool:
        try:
            self.archive.delete(name)
        except RollerPathError as exc:
            self._say(str(exc), error=True)
            show_error(self, "Delete job", str(exc))
            return False
        self._clear_job()
        self.refresh()
        self._say(f"Deleted “{name}”.")
        return True

    def track_with_settings(self) -> dict | None:
        """Open the tracking form with the selected job's roller, passes, cells, preset and its
        calibration / homography (written back to files from the archived snapshots)."""
        if self.data is None:
            return None
        job = self.data.job
        settings = job.settings()
        s = self.ctx.settings
        for key in ("roller_width_m", "required_passes", "cell_size_m"):
            if key in settings:
                setattr(s, key, type(getattr(s, key))(settings[key]))
        if settings.get("preset") in ("auto", "low", "medium", "high"):
            s.preset = settings["preset"]
        folder = paths.user_data_dir() / "from_archive"
        safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in job.name)[:60]
        for key, attr in (("calibration", "last_calibration"), ("homography", "last_homography")):
            text = getattr(job, key)
            if text.lstrip().startswith("%YAML"):
                from app.core.fileio import atomic_write_text

                path = folder / f"{safe}_{key}.yaml"
                try:
                    atomic_write_text(path, text)
                    setattr(s, attr, str(path))
                    settings[f"{key}_file"] = str(path)
                except RollerPathError as exc:
                    log.warning("could not restore the %s snapshot: %s", key, exc)
        self.last_job_settings = settings
        if self.ctx.open_form is not None:
            if self._tracking_accepts_job_settings():
                self.ctx.open_form("tracking", job_settings=settings)
            else:
                self.ctx.open_form("tracking")
        self._say(
            f"Tracking settings taken from “{job.name}”: roller {self._dist(s.roller_width_m)}, "
            f"{s.required_passes} passes, {self._cell(s.cell_size_m)} cells, preset {s.preset}."
        )
        return settings

    @staticmethod
    def _tracking_accepts_job_settings() -> bool:
        try:
            from app.gui.forms import load_form_module

            module = load_form_module("tracking")
        except Exception:
            return False
        target = getattr(module, "TrackingForm", None) or module.create
        try:
            params = inspect.signature(target).parameters.values()
        except (TypeError, ValueError):
            return False
        return any(p.name == "job_settings" or p.kind is p.VAR_KEYWORD for p in params)

    # ------------------------------------------------------------------ exports
    def georef(self) -> Georef | None:
        if not self.georef_check.isChecked():
            return None
        return Georef(self.easting.value(), self.northing.value(), self.bearing.value())

    def _ask_export(self, fmt: str) -> None:
        if self.data is None:
            return
        label, file_filter = EXPORT_LABELS[fmt]
        safe = "".join(c if c.isalnum() or c in "-_ " else "_" for c in self.data.job.name).strip()
        stem = (
            f"{safe}_cells"
            if fmt == "csv"
            else (f"{safe}_trajectory" if fmt == "trajectory" else safe)
        )
        start = str(Path.home() / f"{stem}{FORMAT_SUFFIX[fmt]}")
        path, _ = QFileDialog.getSaveFileName(
            self, f"Export {label.rstrip('…')}", start, file_filter
        )
        if path:
            self.export(fmt, path)

    def export(self, fmt: str, path: str | os.PathLike) -> None:
        """Write an export in a worker; `export_done(path)` when it is written."""
        if self.data is None:
            return
        path = Path(path)
        if not path.suffix:
            path = path.with_suffix(FORMAT_SUFFIX[fmt])
        data, georef = self.data, self.georef()
        zone = self._shown_zone
        if fmt == "pdf":
            from app.gui.report_pdf import write_pdf_report

            worker = FunctionWorker(write_pdf_report, data, path, zone, georef)
        else:
            worker = FunctionWorker(export_job, data, fmt, path, georef, zone)
        self._say(f"Writing {path.name}…")
        for b in self.export_buttons.values():
            b.setEnabled(False)
        worker.returned.connect(self._exported)
        worker.errored.connect(lambda exc: self._failed("Export", exc))
        worker.done.connect(lambda: self._set_job_actions(self.data is not None))
        self._start(worker)

    def _exported(self, path: Path) -> None:
        self.last_export = Path(path)
        self._set_job_actions(self.data is not None)
        self._say(f"Wrote {path} ({Path(path).stat().st_size / 1024:,.0f} kB).")
        self.export_done.emit(Path(path))

    def changeEvent(self, event) -> None:  # noqa: N802 (Qt name)
        # coming back to the window: a job may have been recorded or finished meanwhile
        if event.type() == event.Type.ActivationChange and self.isActiveWindow():
            if self.archive is not None and not self._workers:
                self.refresh()
        super().changeEvent(event)

    # ------------------------------------------------------------------ closing
    def wait_for_workers(self, timeout_s: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while self._workers and time.monotonic() < deadline:
            QApplication.processEvents()
            for w in list(self._workers):
                w.wait(20)
        QApplication.processEvents()
        return not self._workers

    def closeEvent(self, event) -> None:  # noqa: N802 (Qt name)
        self._stop_replay()
        for w in list(self._workers):
            w.stop_and_wait(10000)
        QApplication.processEvents()
        if self.archive is not None:
            self.archive.close()
            self.archive = None
        super().closeEvent(event)


def create(ctx: AppContext, **kwargs: Any) -> ArchiveForm:
    return ArchiveForm(ctx, archive_path=kwargs.get("archive_path"))


# ---------------------------------------------------------------------- screenshot / demo
def make_demo_archive(folder: str | os.PathLike) -> Path:
    """An archive with a few jobs: a simulated night scene (the simulator's ground truth when
    it is available, else a synthetic back-and-forth pattern), a longer day job in two zones,
    and an interrupted one."""
    from app.core.archive.store import record_trajectory, synthetic_pattern

    folder = Path(folder)
    db = folder / "demo-archive.sqlite"
    rng = np.random.default_rng(7)
    with Archive.open(db) as archive:
        truth = None
        try:
            from app.core.simulate import make_scenario

            scenario = make_scenario("demo-night", passes=8)  # 4 passes a strip
            truth = scenario.truth
            setup = scenario.setup
        except Exception as exc:  # the simulator is optional here
            log.info("demo archive without the simulator: %s", exc)
        if truth is not None:
            t, x, y, h = truth.time_s, truth.x_m, truth.y_m, truth.heading_deg
            meta = {
                "lane_width_m": setup.get("lane_width_m"),
                "roller_width_m": setup.get("roller_width_m", 2.0),
                "required_passes": setup.get("required_passes", 4),
                "cell_size_m": setup.get("cell_size_m", 0.1),
                "reference_offset_m": setup.get("reference_offset_m", 0.0),
                "source": "simulated scene demo-night (ground truth)",
            }
        else:
            p = synthetic_pattern(pass_length_m=15.0, lanes=2, passes_per_lane=4)
            t, x, y, h = p["time_s"], p["x_m"], p["y_m"], p["heading_deg"]
            meta = {"lane_width_m": 3.7, "source": "synthetic pattern"}
        n = len(t)
        features = np.clip(90 + 25 * np.sin(np.arange(n) / 40.0) + rng.normal(0, 8, n), 5, None)
        confidence = np.clip(
            0.82 + 0.1 * np.sin(np.arange(n) / 25.0) + rng.normal(0, 0.05, n), 0, 1
        )
        confidence[int(n * 0.62) : int(n * 0.64)] = 0.2  # a short dropout, as a real night has
        record_trajectory(
            archive,
            "I-90 EB night, lift 2",
            t,
            x,
            y,
            h,
            n_features=features.astype(int),
            confidence=confidence,
            site="I-90 km 12.4",
            roller="CB-54 #3",
            operator="M. Rossi",
            preset="high",
            **meta,
        )
        day = synthetic_pattern(pass_length_m=40.0, lanes=2, passes_per_lane=5, speed_m_s=1.6)
        record_trajectory(
            archive,
            "County road 17, base course",
            day["time_s"],
            day["x_m"],
            day["y_m"],
            day["heading_deg"],
            n_features=np.full(len(day["time_s"]), 140),
            confidence=np.full(len(day["time_s"]), 0.9),
            zone_starts=(len(day["time_s"]) // 2,),
            site="CR-17",
            roller="HAMM HD+ 120",
            operator="A. Chen",
            lane_width_m=3.3,
            preset="medium",
            source="camera 0",
        )
        short = synthetic_pattern(pass_length_m=12.0, lanes=1, passes_per_lane=2)
        rec = archive.start_job("Freeway ramp C (power cut)", site="I-94 ramp C", roller="CB-54 #1")
        for i in range(len(short["time_s"])):
            rec.on_frame(
                _DemoFrame(
                    i, short["time_s"][i], short["x_m"][i], short["y_m"][i], short["heading_deg"][i]
                )
            )
        rec.close("interrupted")
    return db


class _DemoFrame:
    def __init__(self, i: int, t: float, x: float, y: float, h: float) -> None:
        self.index, self.time_s, self.x_m, self.y_m, self.heading_deg = (
            i,
            float(t),
            float(x),
            float(y),
            float(h),
        )
        self.speed_m_s, self.distance_m = 1.4, 1.4 * float(t)
        self.n_features, self.confidence, self.low_confidence, self.status = 70, 0.8, False, "ok"


def prepare_for_screenshot(widget: ArchiveForm) -> None:
    folder = Path(tempfile.mkdtemp(prefix="rollerpath-archive-demo-"))
    db = make_demo_archive(folder)
    widget.set_archive(db)
    name = "I-90 EB night, lift 2"
    widget.select_job(name)
    deadline = time.monotonic() + 20
    while (widget.data is None or widget.data.job.name != name) and time.monotonic() < deadline:
        QApplication.processEvents()
        time.sleep(0.01)
    if widget.data is not None:
        widget.slider.setValue(int(widget.slider.maximum() * 0.7))
        widget._map_timer.stop()
        widget._update_replay_map()  # no waiting for the debounce
        widget.map_view.fit()
    for _ in range(10):
        QApplication.processEvents()
