"""The pass-count map: coloured cells, the roller's path and footprint, follow mode, a legend.

Ground metres with x right and y forward (north up); the plot keeps a 1:1 aspect. The cells are
one RGB `ImageItem` placed on the grid's extent (the tracking form refreshes it about four times
a second, from the `PassGrid` the engine sends); the path is one curve, the footprint (drum
rectangle across the reference line, and a triangle at the camera pointing along the heading) a
few points. Follow mode keeps the roller centred at the current zoom; panning by hand turns it
off. Imperial units scale the axes' labels to feet; the data stays in metres.

Colours follow night mode and the chosen pass palette (`app.gui.theme`, `app.gui.widgets.pass_palette`);
the legend writes each class's pass count in its swatch and the share of the rolled area it
covers, so the map can be read without telling the colours apart.

The layer switch (`layer_box`, `set_layer`) shows, instead of the pass count, a radiometric
job's temperature at the first or last pass or its passes below cessation
(`app.gui.widgets.thermal_palette`, given with `set_thermal`), with their own legend
(`app.gui.widgets.thermal_legend`). The temperature cells are painted on the pass grid's
lattice, only where the grid has passes; the switch is disabled, with a tooltip saying why,
for a job without temperatures.
"""

from __future__ import annotations

import math

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, Qt, Signal
from PySide6.QtGui import QPolygonF
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QGraphicsPolygonItem,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSizePolicy,
    QVBoxLayout,
    QWidget,
)

from app.core import units as U
from app.core.passmap import PassGrid
from app.core.units import FEET_PER_METRE
from app.gui import theme
from app.gui.widgets.pass_palette import colour_table, pass_colour
from app.gui.widgets.thermal_legend import ThermalLegend
from app.gui.widgets.thermal_palette import (
    BELOW,
    LAYER_LABELS,
    LAYERS,
    NO_READING,
    NO_TEMPERATURES_TIP,
    PASSES,
    ThermalLayers,
    below_rgb,
    scale_range,
    temperature_rgb,
)

FT_PER_M = FEET_PER_METRE  # the axes of an imperial map are labelled in feet
DRUM_LENGTH_M = 1.2  # drawn size of the drum along the heading
MAX_DISPLAY_CELLS = 600_000
FOLLOW_SLACK = 0.4  # follow mode re-centres when the roller is this far (of half the view) out  # beyond this the picture is reduced (keeps a redraw ~ms)


def legend_classes(required_passes: int, over_margin: int) -> list[tuple[int, int | None, str]]:
    """(first count, last count or None for open-ended, label) of each legend entry."""
    classes: list[tuple[int, int | None, str]] = [(0, 0, "not rolled")]
    below = list(range(1, required_passes))
    if len(below) > 6:  # keep the legend short: first, a few between, last
        below = sorted({below[0], *below[1 : -1 : max(1, len(below) // 4)], below[-1]})
    for k in below:
        classes.append((k, k, f"{k}"))
    top = required_passes + over_margin
    at = f"{required_passes}" if over_margin == 0 else f"{required_passes}–{top}"
    classes.append((required_passes, top, f"{at} target"))
    classes.append((top + 1, None, f"> {top} over-rolled"))
    return classes


def legend_entries(
    required_passes: int, over_margin: int
) -> list[tuple[tuple[int, int, int], str]]:
    return [
        (pass_colour(first, required_passes, over_margin), text)
        for first, _last, text in legend_classes(required_passes, over_margin)
    ]


def swatch_text(first: int, last: int | None) -> str:
    if last is None:
        return f">{first - 1}"
    return f"{first}" if first == last else f"{first}–{last}"


def _polygon(points) -> QPolygonF:
    return QPolygonF([QPointF(float(x), float(y)) for x, y in points])


class MapView(QWidget):
    layer_changed = Signal(str)  # the layer shown now (thermal_palette.LAYERS)
    point_clicked = Signal(float, float)  # a left click on the map: local x, y in metres

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.units = "metric"
        self.roller_width_m = 2.0
        self.reference_offset_m = 0.0
        self.required_passes = 4
        self.over_margin = 2
        self._grid: PassGrid | None = None
        self._pose: tuple[float, float, float] | None = None
        self._auto_range_done = False
        self.layer = PASSES
        self.thermal: ThermalLayers | None = None
        self.thermal_available = False
        self.cessation_c = 80.0
        self._layer_values: np.ndarray | None = None  # the shown layer's value per grid cell
        self._step = 1  # every step-th cell is shown (huge zones)
        self._colour_cache: tuple | None = None

        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.setSpacing(4)

        self.plot = pg.PlotWidget(background=theme.plot_colours().background)
        self.plot.setObjectName("pass_map_plot")
        self.plot.setAspectLocked(True, ratio=1.0)
        # no showGrid: its lines belong to the axes, which then repaint (text and all) on every
        # change inside the plot; a GridItem draws the same lines for a fraction of the cost
        self.grid_lines = pg.GridItem(textPen=None)
        self.grid_lines.setPen(pg.mkPen((0, 0, 0, 60)))
        self.grid_lines.setZValue(-5)
        self.plot.addItem(self.grid_lines)
        self.plot.setMenuEnabled(False)
        self.plot.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        for name in ("left", "bottom"):
            axis = self.plot.getAxis(name)
            axis.setPen(pg.mkPen((90, 90, 90)))
            axis.setTextPen(pg.mkPen((50, 50, 50)))
        self.cells = pg.ImageItem(axisOrder="row-major")
        self.cells.setZValue(-10)
        self.plot.addItem(self.cells)
        self.path = pg.PlotCurveItem(pen=pg.mkPen((40, 80, 200), width=1.5))
        self.plot.addItem(self.path)
        self.drum = QGraphicsPolygonItem()
        self.drum.setPen(pg.mkPen((20, 20, 20), width=2))
        self.drum.setBrush(pg.mkBrush(60, 60, 60, 110))
        self.plot.addItem(self.drum)
        self.marker = QGraphicsPolygonItem()
        self.marker.setPen(pg.mkPen((0, 0, 0), width=1.5))
        self.marker.setBrush(pg.mkBrush(255, 255, 255, 230))
        self.plot.addItem(self.marker)
        self.plot.getViewBox().sigRangeChangedManually.connect(self._manual_range)
        layout.addWidget(self.plot, 1)
        # The ground position under the mouse, in the words the job has: local x/y, and grid
        # easting/northing and station/offset once the job is georeferenced or stationed
        # (`set_position_text`; the archive viewer passes app.core.archive.exports.position_text).
        self.position = QLabel("")
        self.position.setObjectName("map_position")
        theme.caption(self.position)
        layout.addWidget(self.position)
        self._position_text = None
        self.plot.scene().sigMouseMoved.connect(self._mouse_moved)
        self.plot.scene().sigMouseClicked.connect(self._mouse_clicked)

        controls = QHBoxLayout()
        controls.setSpacing(4)
        self.layer_box = QComboBox()
        self.layer_box.setObjectName("map_layer")
        for key, text in LAYERS:
            self.layer_box.addItem(text, key)
        self.layer_box.currentIndexChanged.connect(
            lambda _i: self.set_layer(self.layer_box.currentData())
        )
        controls.addWidget(self.layer_box)
        self.follow = QCheckBox("Follow roller")
        self.follow.setObjectName("follow")
        self.follow.setChecked(True)
        self.follow.toggled.connect(lambda on: on and self._recentre(force=True))
        controls.addWidget(self.follow)
        controls.addStretch(1)
        for text, tip, slot, name in (
            ("−", "Zoom out", lambda: self.zoom(2.0), "zoom_out"),
            ("+", "Zoom in", lambda: self.zoom(0.5), "zoom_in"),
            ("Fit", "Show the whole map", self.fit, "zoom_fit"),
        ):
            button = QPushButton(text)
            button.setObjectName(name)
            button.setToolTip(tip)
            button.setFixedWidth(44)
            button.clicked.connect(slot)
            controls.addWidget(button)
        layout.addLayout(controls)

        self.legend = QHBoxLayout()
        self.legend.setSpacing(6)
        self.legend_labels: list[QLabel] = []  # one per class: its label and share of the area
        self._legend_widget = QWidget()
        self._legend_widget.setLayout(self.legend)
        self._legend_widget.setObjectName("legend")
        layout.addWidget(self._legend_widget)
        self.thermal_legend = ThermalLegend()
        self.thermal_legend.hide()
        layout.addWidget(self.thermal_legend)
        self.set_thermal(None)
        self.set_units("metric")
        self.set_targets(4, 2)
        self.plot.setRange(xRange=(-6, 6), yRange=(-3, 12), padding=0)
        self.apply_theme()
        theme.notifier().changed.connect(self.apply_theme)

    def set_position_text(self, describe) -> None:
        """`describe(x_m, y_m) -> str` words the ground point under the mouse (None: plain x/y)."""
        self._position_text = describe
        self.position.setText("")

    def position_at(self, x_m: float, y_m: float) -> str:
        if self._position_text is not None:
            text = str(self._position_text(x_m, y_m))
        else:
            text = (
                f"x {U.format_length(x_m, self.units, 2)}, y {U.format_length(y_m, self.units, 2)}"
            )
        value = self.layer_value_at(x_m, y_m)
        if value is not None:
            if self.layer == BELOW:
                text += f" · {int(value)} below cessation"
            else:
                text += f" · {LAYER_LABELS[self.layer].lower()} " + (
                    U.format_temperature(value, self.units) if math.isfinite(value) else "unknown"
                )
        return text

    def _mouse_moved(self, scene_pos) -> None:
        vb = self.plot.getViewBox()
        if not vb.sceneBoundingRect().contains(scene_pos):
            return
        p = vb.mapSceneToView(scene_pos)  # metres: imperial units only relabel the axes
        self.position.setText(self.position_at(p.x(), p.y()))

    def use_as_picker(self) -> None:
        """A map to pick points on (point_clicked), not to follow a run: no follow, layer
        switch or legend."""
        self.follow.setChecked(False)
        for w in (self.follow, self.layer_box, self._legend_widget):
            w.hide()

    def _mouse_clicked(self, event) -> None:
        if event.button() != Qt.MouseButton.LeftButton:
            return
        vb = self.plot.getViewBox()
        scene_pos = event.scenePos()
        if vb.sceneBoundingRect().contains(scene_pos):
            p = vb.mapSceneToView(scene_pos)
            self.point_clicked.emit(float(p.x()), float(p.y()))

    def apply_theme(self, *_a) -> None:
        """Night or day colours, and the pass palette now chosen (also after a switch)."""
        c = theme.plot_colours()
        self.plot.setBackground(c.background)
        self.grid_lines.setPen(pg.mkPen(c.grid))
        for name in ("left", "bottom"):
            axis = self.plot.getAxis(name)
            axis.setPen(pg.mkPen(c.axis))
            axis.setTextPen(pg.mkPen(c.text))
        self.path.setPen(pg.mkPen(self.path_colour(), width=1.5))
        self.drum.setPen(pg.mkPen(c.drum_pen, width=2))
        self.drum.setBrush(pg.mkBrush(*c.drum_brush))
        self.marker.setPen(pg.mkPen(c.marker_pen, width=1.5))
        self.marker.setBrush(pg.mkBrush(*c.marker_brush))
        self.set_targets(self.required_passes, self.over_margin, force=True)

    # ------------------------------------------------------------------ settings
    def set_units(self, units: str) -> None:
        self.units = units
        scale, unit = (FT_PER_M, "ft") if units == "imperial" else (1.0, "m")
        self.plot.getAxis("bottom").setScale(scale)
        self.plot.getAxis("left").setScale(scale)
        major, minor = (25 / FT_PER_M, 5 / FT_PER_M) if units == "imperial" else (5.0, 1.0)
        self.grid_lines.setTickSpacing(x=[major, minor], y=[major, minor])  # in metres
        self.plot.setLabel("bottom", f"x, across ({unit})")
        self.plot.setLabel("left", f"y, forward ({unit})")
        if self.layer != PASSES:
            self._show_legend()

    def set_roller(self, roller_width_m: float, reference_offset_m: float = 0.0) -> None:
        self.roller_width_m = float(roller_width_m)
        self.reference_offset_m = float(reference_offset_m)
        if self._pose is not None:
            self.set_pose(*self._pose)

    def set_targets(self, required_passes: int, over_margin: int = 2, force: bool = False) -> None:
        changed = force or (required_passes, over_margin) != (
            self.required_passes,
            self.over_margin,
        )
        self.required_passes = int(required_passes)
        self.over_margin = int(over_margin)
        while self.legend.count():
            item = self.legend.takeAt(0)
            w = item.widget()
            if w is not None:  # unparent now: deleteLater waits for an event loop
                w.hide()
                w.setParent(None)
        title = QLabel("Passes:")
        title.setStyleSheet("font-weight: bold;")
        self.legend.addWidget(title)
        self.legend_labels = []
        self._legend_classes = legend_classes(self.required_passes, self.over_margin)
        border = theme.plot_colours().axis
        for first, last, text in self._legend_classes:
            r, g, b = pass_colour(first, self.required_passes, self.over_margin)
            ink = "#000000" if 0.299 * r + 0.587 * g + 0.114 * b > 140 else "#ffffff"
            swatch = QLabel(swatch_text(first, last) if first > 0 else "")
            swatch.setObjectName(f"swatch_{first}")
            swatch.setMinimumSize(28 if last != first else 20, 16)
            swatch.setAlignment(Qt.AlignmentFlag.AlignCenter)
            swatch.setStyleSheet(
                f"background: rgb({r},{g},{b}); color: {ink}; font-size: 8pt; font-weight: bold;"
                f" border: 1px solid rgb{border}; padding: 0 2px;"
            )
            self.legend.addWidget(swatch)
            label = QLabel(text)
            self.legend_labels.append(label)
            self.legend.addWidget(label)
        self.legend.addStretch(1)
        self._show_shares()
        if changed and self._grid is not None:
            self.set_grid(self._grid)

    # ------------------------------------------------------------------ temperature layers
    def set_thermal(
        self,
        layers: ThermalLayers | None,
        available: bool | None = None,
        cessation_c: float | None = None,
    ) -> None:
        """The job's temperature layers (None: none yet / none at all). `available` (default:
        layers given) enables the layer switch; without it the pass count is shown and the
        switch says why it is disabled."""
        self.thermal = layers
        self.thermal_available = bool(layers is not None if available is None else available)
        if cessation_c is not None:
            self.cessation_c = float(cessation_c)
        elif layers is not None:
            self.cessation_c = float(layers.cessation_c)
        self.layer_box.setEnabled(self.thermal_available)
        self.layer_box.setToolTip(
            "Show the pass count or the mat's surface temperature at the passes."
            if self.thermal_available
            else NO_TEMPERATURES_TIP
        )
        if not self.thermal_available and self.layer != PASSES:
            self.set_layer(PASSES)
            return
        if self.layer != PASSES:
            self._show_legend()
            self._paint_cells()

    def set_layer(self, layer: str) -> None:
        """Show one of `thermal_palette.LAYERS` (the pass count without temperatures)."""
        if layer not in LAYER_LABELS:
            raise ValueError(f"unknown map layer {layer!r}")
        if layer != PASSES and not self.thermal_available:
            layer = PASSES
        idx = self.layer_box.findData(layer)
        if idx != self.layer_box.currentIndex():
            self.layer_box.blockSignals(True)
            self.layer_box.setCurrentIndex(idx)
            self.layer_box.blockSignals(False)
        changed = layer != self.layer
        self.layer = layer
        self.path.setPen(pg.mkPen(self.path_colour(), width=1.5))
        self._show_legend()
        self._paint_cells()
        if changed:
            self.layer_changed.emit(layer)

    def path_colour(self) -> tuple:
        """The roller's path: blue on the pass count, the text colour on a temperature layer
        (a blue line over blue, below-cessation cells would read as cold cells)."""
        c = theme.plot_colours()
        return c.path if self.layer == PASSES else c.text

    def scale(self) -> tuple[float, float]:
        """The temperature colour scale's ends (°C): over the job's temperatures."""
        if self.thermal is not None:
            return self.thermal.scale_range()
        return scale_range(self.cessation_c)

    def _show_legend(self) -> None:
        thermal = self.layer != PASSES
        self._legend_widget.setVisible(not thermal)
        self.thermal_legend.setVisible(thermal)
        if thermal:
            lo, hi = self.scale()
            self.thermal_legend.show_layer(self.layer, lo, hi, self.cessation_c, self.units)

    def _thermal_image(self, grid: PassGrid) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols, 3) colours of the shown temperature layer on the grid's lattice, and
        the layer's value per cell (NaN: none)."""
        counts = grid.counts
        rows, cols = counts.shape
        rolled = counts > 0
        rgb = np.empty((rows, cols, 3), np.uint8)
        rgb[:] = pass_colour(0, self.required_passes, self.over_margin)
        rgb[rolled] = NO_READING
        values = np.full((rows, cols), np.nan)
        lay = self.thermal
        if lay is None or not len(lay):
            return rgb, values
        ix, iy, colours, v = self._thermal_colours(lay)
        gx0, gy0 = grid.index_origin()
        r, c = iy - gy0, ix - gx0
        inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        r, c = r[inside], c[inside]
        keep = rolled[r, c]
        r, c = r[keep], c[keep]
        rgb[r, c] = colours[inside][keep]
        values[r, c] = v[inside][keep]
        return rgb, values

    def _thermal_colours(self, lay: ThermalLayers) -> tuple[np.ndarray, ...]:
        """(ix, iy, colours, values) of the shown layer's cells with a value, kept while the
        layers, the layer and the scale stay the same (the grid changes ~4 times a second, the
        layers once)."""
        lo, hi = self.scale()
        key = (id(lay), self.layer, lo, hi, self.cessation_c, theme.is_night())
        cached = self._colour_cache
        if cached is not None and cached[0] == key and cached[1] is lay:
            return cached[2]
        ix, iy = lay.indices()
        v = np.asarray(lay.values(self.layer), float)
        if self.layer == BELOW:
            known = np.isfinite(lay.first_c)  # no temperature: grey, not "not flagged"
            ix, iy, v = ix[known], iy[known], v[known]
            colours = below_rgb(v.astype(np.int64))
        else:
            colours = temperature_rgb(v, lo, hi, self.cessation_c)
        out = (ix, iy, colours, v)
        self._colour_cache = (key, lay, out)
        return out

    def layer_value_at(self, x_m: float, y_m: float) -> float | None:
        """The shown temperature layer's value at a ground point (°C or a count; NaN for a
        rolled cell without a temperature); None for the pass-count layer or outside."""
        grid, values = self._grid, self._layer_values
        if self.layer == PASSES or grid is None or values is None:
            return None
        gx0, gy0 = grid.index_origin()
        c = int(round(x_m / grid.cell_size_m)) - gx0
        r = int(round(y_m / grid.cell_size_m)) - gy0
        if not (0 <= r < values.shape[0] and 0 <= c < values.shape[1]):
            return None
        if grid.counts[r, c] <= 0:
            return None
        return float(values[r, c])

    def shown_colour_at(self, x_m: float, y_m: float) -> tuple[int, int, int] | None:
        """The colour the map gives the cell at a ground point (None outside the picture)."""
        img = self.cells.image
        grid = self._grid
        if img is None or grid is None or grid.counts.size == 0:
            return None
        step = self._step
        gx0, gy0 = grid.index_origin()
        c = (int(round(x_m / grid.cell_size_m)) - gx0) // step
        r = (int(round(y_m / grid.cell_size_m)) - gy0) // step
        if not (0 <= r < img.shape[0] and 0 <= c < img.shape[1]):
            return None
        return tuple(int(v) for v in img[r, c])  # type: ignore[return-value]

    # ------------------------------------------------------------------ content
    def clear(self) -> None:
        self._layer_values = None
        self._grid = None
        self._pose = None
        self._auto_range_done = False
        self.cells.clear()
        self.path.setData(x=[], y=[])
        self.drum.setPolygon(QPolygonF())
        self.marker.setPolygon(QPolygonF())

    def set_grid(self, grid: PassGrid | None) -> None:
        self._grid = grid
        self._show_shares()
        self._paint_cells()

    def _paint_cells(self) -> None:
        grid = self._grid
        self._step = 1
        self._layer_values = None
        if grid is None or grid.counts.size == 0:
            self.cells.clear()
            return
        counts = grid.counts
        step = int(math.ceil(math.sqrt(counts.size / MAX_DISPLAY_CELLS)))
        self._step = max(1, step)
        if self.layer == PASSES:
            lut = colour_table(self.required_passes, self.over_margin)
            if step > 1:  # a huge zone: show every step-th cell (a view, no copy)
                counts = counts[::step, ::step]
            rgb = lut[np.clip(counts, 0, len(lut) - 1)]  # row 0 = smallest y = bottom here
        else:
            rgb, self._layer_values = self._thermal_image(grid)
            if step > 1:
                rgb = np.ascontiguousarray(rgb[::step, ::step])
                counts = counts[::step, ::step]
        x0, y0, x1, y1 = grid.extent_m()
        if step > 1:  # each shown cell stands for a step x step block
            x1 = x0 + counts.shape[1] * step * grid.cell_size_m
            y1 = y0 + counts.shape[0] * step * grid.cell_size_m
        self.cells.setImage(rgb, autoLevels=False, levels=(0, 255))
        self.cells.setRect(x0, y0, x1 - x0, y1 - y0)

    def class_shares(self) -> list[float]:
        """Share of the rolled cells in each legend class (0 for "not rolled")."""
        classes = getattr(self, "_legend_classes", [])
        if self._grid is None or self._grid.counts.size == 0:
            return [0.0] * len(classes)
        top = self.required_passes + self.over_margin + 1
        hist = np.bincount(np.clip(self._grid.counts.ravel(), 0, top), minlength=top + 1)
        rolled = int(hist[1:].sum())
        shares = []
        for first, last, _text in classes:
            if first == 0 or rolled == 0:
                shares.append(0.0)
                continue
            end = top if last is None else last
            shares.append(float(hist[first : end + 1].sum()) / rolled)
        return shares

    def _show_shares(self) -> None:
        classes = getattr(self, "_legend_classes", [])
        shares = self.class_shares()
        for label, (first, _last, text), share in zip(self.legend_labels, classes, shares):
            label.setText(text if first == 0 or self._grid is None else f"{text} · {share:.0%}")

    def set_path(self, xs: np.ndarray, ys: np.ndarray) -> None:
        n = len(xs)
        if n > 20000:  # plenty for the screen; keep the redraw cheap on long jobs
            step = int(math.ceil(n / 20000))
            idx = np.r_[np.arange(0, n - 1, step), n - 1]
            xs, ys = np.asarray(xs)[idx], np.asarray(ys)[idx]
        self.path.setData(x=np.asarray(xs, float), y=np.asarray(ys, float))

    def set_pose(self, x_m: float, y_m: float, heading_deg: float) -> None:
        self._pose = (float(x_m), float(y_m), float(heading_deg))
        h = math.radians(heading_deg)
        fwd = np.array([-math.sin(h), math.cos(h)])
        right = np.array([math.cos(h), math.sin(h)])
        foot = np.array([x_m, y_m])
        ref = foot + self.reference_offset_m * fwd
        w, d = self.roller_width_m / 2, DRUM_LENGTH_M / 2
        corners = [
            ref + sx * w * right + sy * d * fwd
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1))
        ]
        self.drum.setPolygon(_polygon(corners))
        size = max(0.5, 0.3 * self.roller_width_m)
        tri = np.array(
            [
                foot + size * fwd,
                foot - 0.5 * size * fwd + 0.5 * size * right,
                foot - 0.5 * size * fwd - 0.5 * size * right,
                foot + size * fwd,
            ]
        )
        self.marker.setPolygon(_polygon(tri))
        if self.follow.isChecked():
            self._recentre()

    # ------------------------------------------------------------------ view
    def _recentre(self, force: bool = False) -> None:
        """Centre the view on the roller once it leaves the middle of the view.

        Not on every frame: each move of the view makes the axes regenerate their ticks, the
        most expensive part of painting the map.
        """
        if self._pose is None:
            return
        vb = self.plot.getViewBox()
        (x0, x1), (y0, y1) = vb.viewRange()
        cx, cy = self._pose[0], self._pose[1]
        hx, hy = (x1 - x0) / 2, (y1 - y0) / 2
        limit = 0.02 if force else FOLLOW_SLACK
        if abs(cx - (x0 + hx)) > limit * hx or abs(cy - (y0 + hy)) > limit * hy:
            vb.setRange(
                xRange=(cx - hx, cx + hx), yRange=(cy - hy, cy + hy), padding=0, update=False
            )

    def _manual_range(self, *_a) -> None:
        # a hand pan turns follow mode off (zooming with the wheel keeps it)
        if self.follow.isChecked() and self._pose is not None:
            vb = self.plot.getViewBox()
            (x0, x1), (y0, y1) = vb.viewRange()
            cx, cy = self._pose[0], self._pose[1]
            if not (x0 < cx < x1 and y0 < cy < y1):
                self.follow.setChecked(False)

    def zoom(self, factor: float) -> None:
        vb = self.plot.getViewBox()
        centre = None
        if self.follow.isChecked() and self._pose is not None:
            centre = pg.Point(self._pose[0], self._pose[1])
        vb.scaleBy((factor, factor), center=centre)

    def fit(self) -> None:
        boxes = []
        if self._grid is not None and self._grid.counts.size:
            boxes.append(self._grid.extent_m())
        if self._pose is not None:
            x, y = self._pose[:2]
            r = self.roller_width_m
            boxes.append((x - r, y - r, x + r, y + r))
        if not boxes:
            return
        b = np.array(boxes)
        self.follow.setChecked(False)
        self.plot.setRange(
            xRange=(b[:, 0].min(), b[:, 2].max()),
            yRange=(b[:, 1].min(), b[:, 3].max()),
            padding=0.05,
        )

    def view_span_m(self) -> tuple[float, float]:
        (x0, x1), (y0, y1) = self.plot.getViewBox().viewRange()
        return x1 - x0, y1 - y0
