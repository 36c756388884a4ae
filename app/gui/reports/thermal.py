"""The PDF report's temperature page (radiometric jobs): the map of the temperature at the
last pass, the passes below cessation, and the histogram of the temperature at each pass.

Drawn from the archived job's `thermal` metadata (app.core.thermal.output.archive_payload); a
job without it has no such page. The map is in the job's local grid (x right, y up the page).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import QColor, QImage, QPainter, QPen

from app.core.thermal.output import zone_payload
from app.core.thermal.palette import NO_READING, payload_scale, temperature_rgb
from app.gui.reports.map import _GREY, _INK, _font, _label_lines, _title

MARGIN = 36


def _stored(data: Any, zone: int | None) -> dict | None:
    """The zone's archived temperatures (None: the report's zone, data.main_zone())."""
    zone = data.main_zone() if zone is None else zone
    return zone_payload(getattr(data, "meta", None), zone) if zone is not None else None


def has_temperatures(data: Any, zone: int | None = None) -> bool:
    stored = _stored(data, zone)
    return stored is not None and bool(stored["cells"].get("x_m"))


def thermal_pages(data: Any, zone: int | None = None) -> list:
    """[] or one page painter (painter, (w, h)) for `_pdf_bytes`: zone's temperatures."""
    if not has_temperatures(data, zone):
        return []
    return [lambda p, page: paint_temperature_page(p, data, page, zone)]


def _colour(temp_c: float, scale: tuple[float, float, float]) -> QColor:
    lo, hi, cess = scale
    return QColor(*(int(v) for v in temperature_rgb([temp_c], lo, hi, cess)[0]))


def _map_image(
    cells: dict, cell: float, scale: tuple[float, float, float]
) -> tuple[QImage, np.ndarray, tuple[float, float]]:
    x = np.asarray(cells["x_m"], float)
    y = np.asarray(cells["y_m"], float)
    last = np.array([np.nan if v is None else v for v in cells["last_pass_c"]], float)
    below = np.asarray(cells["passes_below_cessation"], int)
    ix = np.rint(x / cell).astype(int)
    iy = np.rint(y / cell).astype(int)
    ix -= ix.min()
    iy -= iy.min()
    rows, cols = int(iy.max()) + 1, int(ix.max()) + 1
    rgb = np.full((rows, cols, 3), 255, np.uint8)
    lo, hi, cess = scale  # the map's palette on screen (app.core.thermal.palette)
    rgb[iy, ix] = temperature_rgb(last, lo, hi, cess)  # grey: rolled, no temperature
    rgb = np.ascontiguousarray(rgb[::-1])  # y up the page
    img = QImage(rgb.data, cols, rows, cols * 3, QImage.Format.Format_RGB888).copy()
    return img, below, (cols * cell, rows * cell)


def paint_temperature_page(
    painter: QPainter, data: Any, page: tuple[int, int], zone: int | None = None
) -> None:
    w, h = page
    stored = _stored(data, zone)
    if stored is None:  # thermal_pages draws this page only for a zone with temperatures
        return
    summary = stored.get("summary", {})
    cells = stored["cells"]
    cell = float(stored.get("cell_size_m") or 0.1)
    x0, width = MARGIN, w - 2 * MARGIN
    painter.fillRect(QRectF(0, 0, w, h), QColor("white"))
    painter.setPen(_INK)
    painter.setFont(_font(17, True))
    painter.drawText(QRectF(x0, 30, width, 24), Qt.AlignmentFlag.AlignLeft, "Mat temperature")
    painter.setFont(_font(13, True))
    painter.drawText(QRectF(x0, 56, width, 20), Qt.AlignmentFlag.AlignLeft, data.job.name)
    painter.setPen(QPen(_GREY, 0.6))
    painter.drawLine(QPointF(x0, 80), QPointF(x0 + width, 80))
    cess = float(summary.get("cessation_temp_c", 80.0))
    colours = payload_scale(stored)  # the scale and colours of the map on screen
    lines = [
        (
            "Compacted above cessation",
            f"{summary.get('pct_area_compacted_above_cessation', 0):.1f} % of the rolled area "
            f"(the required passes made above {cess:g} °C)",
        ),
        ("Every pass above", f"{summary.get('pct_area_all_passes_above_cessation', 0):.1f} %"),
        (
            "Passes below cessation",
            f"{summary.get('passes_below_cessation', 0)} of {summary.get('passes_with_temperature', 0)}"
            " passes with a temperature",
        ),
        (
            "Cells without temperature",
            f"{summary.get('cells_rolled', 0) - summary.get('cells_with_temperature', 0)} "
            f"(of {summary.get('cells_rolled', 0)}; out of range: "
            f"{summary.get('cells_out_of_range', 0)})",
        ),
    ]
    y = 90
    y = _label_lines(painter, x0, y, width, 150, lines)
    painter.setFont(_font(8.5))
    painter.setPen(QColor(170, 20, 20))
    painter.drawText(
        QRectF(x0, y + 2, width, 12),
        Qt.AlignmentFlag.AlignLeft,
        "Surface temperatures from the infrared camera: the core of the lift is hotter.",
    )
    # histogram of the temperature at each pass
    hy = y + 22
    _title(painter, x0, hy, width, "Temperature at each pass (passes per 5 °C)")
    _paint_histogram(
        painter, QRectF(x0, hy + 18, width, 150), summary.get("histogram", []), cess, colours
    )
    # map
    my = hy + 186
    _title(
        painter,
        x0,
        my,
        width,
        "Temperature at the last pass (local grid; grey: rolled, no temperature)",
    )
    img, _below, (mw, mh) = _map_image(cells, cell, colours)
    box = QRectF(x0, my + 20, width - 60, h - 70 - (my + 20))
    scale = min(box.width() / mw, box.height() / mh)
    target = QRectF(box.left(), box.top(), mw * scale, mh * scale)
    painter.drawImage(target, img)
    painter.setPen(QPen(_GREY, 0.6))
    painter.drawRect(target)
    # colour scale
    sx = x0 + width - 50
    lo, hi, _cess = colours
    tops = range(int(hi), int(lo), -10)
    for k, t in enumerate(tops):
        r = QRectF(sx, box.top() + k * 16, 14, 16)
        painter.fillRect(r, _colour(float(t) - 5.0, colours))
        painter.setPen(_INK)
        painter.setFont(_font(7.5))
        painter.drawText(
            QRectF(sx + 17, r.top() + 3, 40, 12), Qt.AlignmentFlag.AlignLeft, f"{t - 10}–{t}"
        )
    r = QRectF(sx, box.top() + len(tops) * 16 + 6, 14, 12)
    painter.fillRect(r, QColor(*NO_READING))
    painter.drawText(QRectF(sx + 17, r.top() + 1, 40, 12), Qt.AlignmentFlag.AlignLeft, "none")
    painter.setFont(_font(7.5))
    painter.setPen(_INK)
    painter.drawText(QRectF(x0, h - 28, width, 11), Qt.AlignmentFlag.AlignRight, "page 2 of 2")


def _paint_histogram(
    painter: QPainter, rect: QRectF, hist: list, cess: float, scale: tuple[float, float, float]
) -> None:
    plot = QRectF(rect.left() + 40, rect.top() + 4, rect.width() - 50, rect.height() - 26)
    painter.setPen(QPen(_GREY, 0.6))
    painter.drawLine(plot.bottomLeft(), plot.bottomRight())
    painter.drawLine(plot.bottomLeft(), plot.topLeft())
    if not hist:
        return
    lo, hi = float(hist[0]["from_c"]), float(hist[-1]["to_c"])
    top = max(int(b["passes"]) for b in hist) or 1
    span = max(hi - lo, 1.0)
    painter.setFont(_font(7.5))
    for b in hist:
        x = plot.left() + plot.width() * (float(b["from_c"]) - lo) / span
        bw = plot.width() * (float(b["to_c"]) - float(b["from_c"])) / span
        bh = plot.height() * int(b["passes"]) / top
        colour = _colour((float(b["from_c"]) + float(b["to_c"])) / 2, scale)
        painter.fillRect(QRectF(x + 0.5, plot.bottom() - bh, bw - 1, bh), colour)
        painter.setPen(_INK)
        painter.drawText(
            QRectF(x - 10, plot.bottom() + 3, 24, 10),
            Qt.AlignmentFlag.AlignLeft,
            f"{float(b['from_c']):g}",
        )
    painter.drawText(
        QRectF(rect.left(), plot.top() - 2, 38, 10), Qt.AlignmentFlag.AlignRight, str(top)
    )
    if lo <= cess <= hi:
        cx = plot.left() + plot.width() * (cess - lo) / span
        painter.setPen(QPen(QColor(120, 0, 160), 1.2, Qt.PenStyle.DashLine))
        painter.drawLine(QPointF(cx, plot.top()), QPointF(cx, plot.bottom()))
        painter.drawText(
            QRectF(cx + 3, plot.top(), 120, 10),
            Qt.AlignmentFlag.AlignLeft,
            f"cessation {cess:g} °C",
        )
