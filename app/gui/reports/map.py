"""The vector pass-count map of the PDF report: merged cell outlines, path, legend, arrow, bar.

The cells are filled vector paths of merged cell outlines (app.core.archive.gis.merge_cells),
stacked by colour band (`cell_layers`), so every rolled cell is printed at any zoom and no
viewer draws a white seam between cells; a bitmap scaled by the viewer lost rows of cells
(white stripes across a straight pass). `map_transform` is the one mapping of
local metres to page points; tests compare the printed map with the data through it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from PySide6.QtCore import (
    QPointF,
    QRectF,
    Qt,
)
from PySide6.QtGui import (
    QColor,
    QFont,
    QPainter,
    QPainterPath,
    QPen,
    QPolygonF,
)

from app.core.archive.exports import (
    JobData,
    legend_entries,
)
from app.core.archive.gis import merge_cells
from app.core.passmap import PassGrid, pass_colour
from app.core.stationing import format_station
from app.core.units import format_length

_INK = QColor(30, 30, 30)
_GREY = QColor(110, 110, 110)
_PATH = QColor(40, 60, 160)


def _font(size: float, bold: bool = False) -> QFont:
    font = QFont("Helvetica")
    font.setPixelSize(max(1, int(round(size))))
    font.setBold(bold)
    return font


def _title(
    painter: QPainter, x: float, y: float, width: float, text: str, size: float = 10
) -> None:
    """A bold line of text (a section or figure title) at the top-left of (x, y, width, 16)."""
    painter.setPen(_INK)
    painter.setFont(_font(size, True))
    painter.drawText(QRectF(x, y, width, 16), Qt.AlignmentFlag.AlignLeft, text)


def _label_lines(
    painter: QPainter, x: float, y: float, width: float, label_w: float, lines: list
) -> float:
    """(label, value) rows: grey labels in a `label_w` column, values after; the y below."""
    for label, value in lines:
        painter.setFont(_font(9.5))
        painter.setPen(_GREY)
        painter.drawText(QRectF(x, y, label_w, 14), Qt.AlignmentFlag.AlignLeft, label)
        painter.setPen(_INK)
        painter.drawText(
            QRectF(x + label_w, y, width - label_w, 14), Qt.AlignmentFlag.AlignLeft, value
        )
        y += 15
    return y


# ------------------------------------------------------------------------------------ the map
@dataclass(frozen=True)
class MapTransform:
    """Local metres -> page points: u = left + (x - x_min) * s, v = top + (y_max - y) * s."""

    left: float
    top: float
    x_min: float
    y_max: float
    scale: float  # points per metre

    def to_page(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        return self.left + (x - self.x_min) * self.scale, self.top + (self.y_max - y) * self.scale


def map_transform(grid: PassGrid, box: QRectF) -> MapTransform:
    rows, cols = grid.counts.shape
    c = grid.cell_size_m
    w_m, h_m = max(cols, 1) * c, max(rows, 1) * c
    s = min(box.width() / w_m, box.height() / h_m)
    left = box.left() + (box.width() - w_m * s) / 2
    x_min = grid.x0_m - c / 2
    y_max = grid.y0_m + (rows - 0.5) * c
    return MapTransform(left, box.top(), x_min, y_max, s)


def cell_layers(
    grid: PassGrid, tf: MapTransform, required: int, margin: int
) -> list[tuple[tuple[int, int, int], QPainterPath]]:
    """(colour, path) layers to paint in order: for each colour band of the pass counts (its
    lowest count k), the outline of all cells with k or more passes.

    Layers stack: a cell ends with the colour of the highest band it reaches, i.e. its own.
    Every boundary between two rolled colours lies on top of the lower layer's solid fill, so
    a viewer's anti-aliasing blends two pass colours there, never the white paper: no hairline
    seams between adjacent cells of different counts (or of counts with the same colour).
    """
    counts = np.asarray(grid.counts)
    c = grid.cell_size_m
    layers: list[tuple[tuple[int, int, int], QPainterPath]] = []
    last_colour: tuple[int, int, int] | None = None
    for k in np.unique(counts[counts > 0]).tolist():
        colour = tuple(int(v) for v in pass_colour(int(k), required, margin))
        if colour == last_colour:
            continue  # the layer below already covers these cells in this colour
        last_colour = colour  # type: ignore[assignment]
        path = QPainterPath()
        path.setFillRule(Qt.FillRule.WindingFill)
        for poly in merge_cells(counts >= k):
            for ring in (poly.outer, *poly.holes):
                a = np.asarray(ring, dtype=np.float64)
                u, v = tf.to_page(grid.x0_m + (a[:, 0] - 0.5) * c, grid.y0_m + (a[:, 1] - 0.5) * c)
                path.addPolygon(QPolygonF([QPointF(p, q) for p, q in zip(u, v)]))
        layers.append((colour, path))  # type: ignore[arg-type]
    return layers


def paint_map(
    painter: QPainter,
    box: QRectF,
    data: JobData,
    zone: int | None,
    georef: Any = None,
    units: str = "metric",
    draw_path: bool = True,
) -> MapTransform | None:
    """Cells, path, legend, north (or forward) arrow, scale bar and station ticks in `box`."""
    grid = data.grid(zone)
    required, margin = data.config.required_passes, data.config.over_margin
    legend_w = 118.0
    map_box = QRectF(box.left() + 30, box.top(), box.width() - legend_w - 40, box.height() - 30)
    painter.setFont(_font(7.5))
    # legend
    lx, ly = box.right() - legend_w, box.top()
    painter.setPen(_INK)
    painter.drawText(QRectF(lx, ly, legend_w, 12), Qt.AlignmentFlag.AlignLeft, "Pass count")
    for i, (label, colour) in enumerate(legend_entries(required, margin)):
        r = QRectF(lx, ly + 16 + 13 * i, 14, 9)
        painter.fillRect(r, QColor(*colour))
        painter.setPen(QPen(_GREY, 0.4))
        painter.drawRect(r)
        painter.setPen(_INK)
        painter.drawText(
            QRectF(lx + 18, r.top() - 1.5, legend_w - 18, 12), Qt.AlignmentFlag.AlignLeft, label
        )
    if grid.counts.size == 0 or not grid.counts.any():
        painter.drawText(map_box, Qt.AlignmentFlag.AlignCenter, "nothing rolled")
        return None
    tf = map_transform(grid, map_box)
    rows, cols = grid.counts.shape
    frame = QRectF(
        tf.left, tf.top, cols * grid.cell_size_m * tf.scale, rows * grid.cell_size_m * tf.scale
    )
    painter.setPen(QPen(QColor(150, 150, 150), 0.5))
    painter.drawRect(frame)
    painter.save()
    painter.setRenderHint(QPainter.RenderHint.Antialiasing, False)  # no hairline seams
    for colour, path in cell_layers(grid, tf, required, margin):
        painter.fillPath(path, QColor(*colour))
    painter.restore()
    s = data.samples
    mask = data.zone_samples(zone) & np.isfinite(s.x_m) & np.isfinite(s.y_m)
    if draw_path and mask.sum() >= 2:
        u, v = tf.to_page(s.x_m[mask], s.y_m[mask])
        painter.setPen(QPen(_PATH, 0.7))
        painter.drawPolyline(QPolygonF([QPointF(a, b) for a, b in zip(u, v)]))
        painter.setBrush(QColor(0, 0, 0))
        painter.drawEllipse(QPointF(u[0], v[0]), 2.0, 2.0)
        painter.setBrush(Qt.BrushStyle.NoBrush)
        ly2 = ly + 16 + 13 * len(legend_entries(required, margin)) + 4
        painter.drawLine(QPointF(lx, ly2 + 4), QPointF(lx + 14, ly2 + 4))
        painter.setPen(_INK)
        painter.drawText(
            QRectF(lx + 18, ly2 - 2, legend_w, 12), Qt.AlignmentFlag.AlignLeft, "roller path"
        )
        _station_ticks(painter, data, mask, tf, units)
    # north (or forward) arrow left of the map
    nx, ny = georef.north_in_local() if georef is not None else (0.0, 1.0)
    ax, ay, half = box.left() + 12, box.top() + 24, 10.0
    painter.setPen(QPen(_INK, 1.2))
    tip = QPointF(ax + nx * half, ay - ny * half)
    painter.drawLine(QPointF(ax - nx * half, ay + ny * half), tip)
    for turn in (150, -150):
        t = math.atan2(-ny, nx) + math.radians(turn)
        painter.drawLine(tip, QPointF(tip.x() + 4 * math.cos(t), tip.y() + 4 * math.sin(t)))
    painter.setFont(_font(8, True))
    painter.drawText(
        QRectF(ax - 15, ay + half + 2, 30, 10),
        Qt.AlignmentFlag.AlignCenter,
        "N" if georef else "Fwd",
    )
    # scale bar
    imperial = units == "imperial"
    unit_m = 0.3048 if imperial else 1.0
    bar_units = _nice(frame.width() * 0.4 / tf.scale / unit_m)
    bar = bar_units * unit_m * tf.scale
    by = frame.bottom() + 8
    painter.fillRect(QRectF(frame.left(), by, bar / 2, 4), _INK)
    painter.setPen(QPen(_INK, 0.5))
    painter.drawRect(QRectF(frame.left(), by, bar, 4))
    painter.setFont(_font(7))
    painter.drawText(
        QRectF(frame.left() + bar + 4, by - 3, 160, 10),
        Qt.AlignmentFlag.AlignLeft,
        f"{bar_units:g} {'ft' if imperial else 'm'}; cell {format_length(grid.cell_size_m, units, 2)}",
    )
    return tf


def _station_ticks(
    painter: QPainter, data: JobData, mask: np.ndarray, tf: MapTransform, units: str
) -> None:
    try:
        st = data.stationing
    except Exception:  # a damaged stationing is reported in the details table
        st = None
    if st is None:
        return
    s = data.samples
    station, _off = st.station_offset(s.x_m[mask], s.y_m[mask])
    if not np.isfinite(station).any():
        return
    imperial = units == "imperial"
    unit = 1200 / 3937 if imperial else 1.0  # stations in US survey feet or metres
    span = float(np.nanmax(station) - np.nanmin(station))
    if not span > 0:
        return
    step = _nice(span / unit / 6) * unit
    u, v = tf.to_page(s.x_m[mask], s.y_m[mask])
    painter.setFont(_font(6.5))
    painter.setPen(QPen(QColor(90, 20, 20), 0.6))
    done: set[int] = set()
    for i in range(1, station.size):
        a, b = station[i - 1], station[i]
        if not (np.isfinite(a) and np.isfinite(b)):
            continue
        for k in range(int(math.ceil(min(a, b) / step)), int(math.floor(max(a, b) / step)) + 1):
            if k in done or a == b:
                continue
            done.add(k)
            painter.drawLine(QPointF(u[i] - 3, v[i]), QPointF(u[i] + 3, v[i]))
            painter.drawText(QPointF(u[i] + 4, v[i] + 2), format_station(k * step, imperial, 1))


def _nice(raw: float) -> float:
    if not raw > 0:
        return 1.0
    exp = math.floor(math.log10(raw))
    best = 10.0**exp
    for m in (1, 2, 5, 10):
        if m * 10**exp <= raw:
            best = m * 10**exp
    return best
