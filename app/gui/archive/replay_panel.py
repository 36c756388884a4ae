"""The archive form's map and replay: the job's pass map (the tracking form's MapView) and a
slider, play button and speed that move the roller along the recorded path.

The layer switch under the map (the MapView's) shows a radiometric job's temperature layers,
from the archived job's `thermal` metadata for the zone on show (app.gui.widgets.
thermal_palette); for a job without them it stays on the pass count, disabled.

The pass map "so far" at the replay time comes from the Qt-free app.core.archive.replay; this
panel only shows it. Going forward the map is updated at once; a jump back waits for the slider
to settle (the zone's map is rebuilt from its start).
"""

from __future__ import annotations

import time

import pyqtgraph as pg
from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSlider,
    QVBoxLayout,
    QWidget,
)

from app.core.archive.exports import JobData, position_text
from app.core.archive.replay import Replay
from app.core.passmap import PassGrid
from app.gui.archive.format import ArchiveUnits
from app.gui.style import plot_colours
from app.gui.widgets.map_view import MapView
from app.gui.widgets.thermal_palette import LAYER_LABELS, ThermalLayers, job_has_temperatures

REPLAY_SPEEDS = (1, 4, 16, 64)
SETTLE_MS = 120


class ReplayPanel(QWidget):
    """`zone_shown(zone)` when the replay enters another zone; `time_changed(t)` on every move."""

    zone_shown = Signal(object)
    time_changed = Signal(float)

    def __init__(self, units: str, fmt: ArchiveUnits) -> None:
        super().__init__()
        self.fmt = fmt
        self.data: JobData | None = None
        self.replay: Replay | None = None
        self.shown_grid: PassGrid | None = None  # the pass map on screen now
        self.shown_pose: tuple[float, float, float] | None = None  # the roller on screen now
        self.shown_zone: int | None = None
        self._zone_first = 0
        self._play_clock = (0.0, 0)
        self._map_target = 0
        self.has_temperatures = False  # the job on show recorded temperatures
        self.thermal: ThermalLayers | None = None  # the shown zone's temperature layers
        self._build(units)
        self._map_timer = QTimer(self)
        self._map_timer.setSingleShot(True)
        self._map_timer.timeout.connect(self.update_map)
        self.timer = QTimer(self)
        self.timer.setInterval(66)
        self.timer.timeout.connect(self._tick)

    def _build(self, units: str) -> None:
        mv = QVBoxLayout(self)
        mv.setContentsMargins(0, 0, 0, 0)
        self.map_title = QLabel("Pass-count map")
        self.map_title.setStyleSheet("font-weight: bold;")
        mv.addWidget(self.map_title)
        self.map_view = MapView()
        self.map_view.follow.setChecked(False)
        self.map_view.set_units(units)
        self.map_view.layer_changed.connect(self._layer_changed)
        self.travelled = pg.PlotCurveItem(pen=pg.mkPen(plot_colours().path, width=2.5))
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

    # ------------------------------------------------------------------ a job
    def show_job(self, data: JobData) -> None:
        """Show a job at its last sample (its final map)."""
        s, cfg = data.samples, data.config
        self.data = data
        units = self.map_view.units
        self.map_view.set_position_text(lambda x, y: position_text(data, x, y, units))
        self.map_view.set_targets(cfg.required_passes, cfg.over_margin)
        self.map_view.set_roller(cfg.roller_width_m, cfg.reference_offset_m)
        self.has_temperatures = job_has_temperatures(data.meta)
        self.map_view.set_thermal(None, self.has_temperatures)
        self.shown_zone = None
        self.replay = Replay(s, data.grids, cfg)
        n = len(s)
        self.slider.blockSignals(True)
        self.slider.setRange(0, max(0, n - 1))
        self.slider.setValue(max(0, n - 1))
        self.slider.blockSignals(False)
        self.slider.setEnabled(n > 1)
        if n:
            self._slider_moved(n - 1)
        else:
            self._show_zone(data.main_zone())
            self.replay_label.setText("No trajectory samples in this job.")
        self.map_view.fit()

    def clear(self) -> None:
        self.stop()
        self.data, self.replay, self.shown_zone = None, None, None
        self.map_view.clear()
        self.map_view.set_thermal(None)
        self.thermal = None
        self.shown_grid, self.shown_pose = None, None
        self.travelled.setData(x=[], y=[])
        self.slider.setEnabled(False)
        self.replay_label.setText("—")

    def _set_grid(self, grid: PassGrid | None) -> None:
        self.shown_grid = grid
        self.map_view.set_grid(grid)

    def _show_zone(self, zone: int | None) -> None:
        data = self.data
        if data is None or zone == self.shown_zone:
            return
        self.shown_zone = zone
        self.thermal = ThermalLayers.from_meta(data.meta, zone) if self.has_temperatures else None
        self.map_view.set_thermal(self.thermal, self.has_temperatures)
        self._set_grid(data.grids.get(zone) if zone is not None else None)
        mask = data.zone_samples(zone) if zone is not None else data.samples.frame < -1
        self.map_view.set_path(data.samples.x_m[mask], data.samples.y_m[mask])
        self._zone_first = (
            self.replay.zone_first(zone) if self.replay is not None and zone is not None else 0
        )
        self._title()
        self.zone_shown.emit(zone)

    def _layer_changed(self, _layer: str) -> None:
        self.travelled.setPen(pg.mkPen(self.map_view.path_colour(), width=2.5))
        self._title()

    def _title(self) -> None:
        data, zone = self.data, self.shown_zone
        layer = self.map_view.layer
        what = "Pass-count map" if layer == "passes" else f"{LAYER_LABELS[layer]} (surface)"
        if data is None:
            self.map_title.setText(what)
            return
        multi = len(data.zones) > 1
        self.map_title.setText(
            f"{what} — {data.job.name}" + (f", zone {zone} of {len(data.zones)}" if multi else "")
        )

    # ------------------------------------------------------------------ replay
    def _slider_moved(self, index: int) -> None:
        replay = self.replay
        if replay is None or len(replay) == 0:
            return
        p = replay.pose(index)
        self._show_zone(p.zone)
        if p.has_position:
            self.map_view.set_pose(p.x_m, p.y_m, p.heading_deg)
            self.shown_pose = (p.x_m, p.y_m, p.heading_deg)
        s = replay.samples
        first = self._zone_first
        self.travelled.setData(x=s.x_m[first : p.index + 1], y=s.y_m[first : p.index + 1])
        self._schedule_map(p.index)
        self.time_changed.emit(p.time_s)
        speed = float(self.fmt.speed(p.speed_m_s))
        self.replay_label.setText(
            f"t = {p.elapsed_s:.1f} s of {p.total_s:.1f} s · frame {p.frame} · "
            f"zone {p.zone} · {speed:.1f} {self.fmt.speed_unit} · "
            f"heading {round(p.heading_deg, 1) + 0.0:.1f}° · "
            f"{p.n_features} features · confidence {p.confidence:.2f}"
        )

    def _schedule_map(self, index: int) -> None:
        self._map_target = int(index)
        if self.replay is None or len(self.replay) == 0:
            return
        if self.replay.is_cheap(index, self.progressive.isChecked()):
            self._map_timer.stop()
            self.update_map()
        else:
            self._map_timer.start(SETTLE_MS)

    def map_pending(self) -> bool:
        """The map waits for the slider to settle (a jump back) before it is rebuilt."""
        return self._map_timer.isActive()

    def update_map(self) -> None:
        """Bring the map to the replay time now."""
        self._map_timer.stop()
        if self.replay is not None and len(self.replay):
            self._set_grid(self.replay.grid_at(self._map_target, self.progressive.isChecked()))

    def _play_toggled(self, on: bool) -> None:
        if on and self.replay is not None and len(self.replay) > 1:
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
        replay = self.replay
        if replay is None or len(replay) < 2:
            self.stop()
            return
        wall0, index0 = self._play_clock
        speed = float(self.speed_box.currentData() or 1)
        i = replay.index_after(index0, time.monotonic() - wall0, speed)
        self.slider.setValue(i)
        if i >= len(replay) - 1:
            self.stop()

    def stop(self) -> None:
        """Stop playing and any pending map update."""
        self.timer.stop()
        self._map_timer.stop()
        if self.play_button.isChecked():
            self.play_button.setChecked(False)
