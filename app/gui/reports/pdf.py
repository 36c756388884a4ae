"""PDF reports drawn with Qt: the one-page job report (the daily summary: app.gui.reports.daily).

Qt is not allowed in app/core, so the PDFs live here; the CLI imports this module (headless,
QT_QPA_PLATFORM=offscreen) and the archive form calls it from a worker thread.

Page. A4 or US Letter: by default from the locale (Letter where the system measures in US
units or the territory uses Letter), else as asked. The painter's window is the page in points
(595 x 842 or 612 x 792), so one painting routine serves the PDF and a raster preview
(`render_report_image`) alike.

The map is vector, not a picture. Earlier the map was a bitmap of one pixel per cell, scaled by
the PDF viewer; scaling by a non-integer factor with nearest-neighbour sampling drops whole
rows of cells, and a single straight pass printed with white stripes across it. Now each pass
count is one filled path of the merged cell outlines (app.core.archive.gis.merge_cells), so
every rolled cell is printed whatever the zoom, and the file stays small. `map_transform` is the
one mapping of local metres to page points; tests use it to compare the printed map with the
data cell by cell.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from PySide6.QtCore import (
    QBuffer,
    QByteArray,
    QIODevice,
    QLocale,
    QMarginsF,
    QPointF,
    QRect,
    QRectF,
    Qt,
)
from PySide6.QtGui import (
    QColor,
    QGuiApplication,
    QImage,
    QPageLayout,
    QPageSize,
    QPainter,
    QPdfWriter,
    QPen,
)

from app import __version__
from app.core.archive.exports import (
    AnyGeoref,
    Georef,
    JobData,
    ReportError,
    details_table,
    job_detail,
    write_files,
)
from app.core.passmap import pass_colour
from app.core.stationing import format_station
from app.core.units import format_area
from app.gui.reports.map import _GREY, _INK, MapTransform, _font, _label_lines, _title, paint_map

PAPERS = {
    "a4": (595, 842, QPageSize.PageSizeId.A4),
    "letter": (612, 792, QPageSize.PageSizeId.Letter),
}
PAGE_W, PAGE_H = 595, 842  # A4, the default window (kept for callers)
MARGIN = 36
_LETTER_TERRITORIES = {
    "UnitedStates",
    "Canada",
    "Mexico",
    "Chile",
    "Colombia",
    "Venezuela",
    "Philippines",
    "CostaRica",
    "Guatemala",
    "PuertoRico",
    "Panama",
}
_app = None  # a QApplication made here when none exists (command line)


def _ensure_gui_app() -> None:
    """QPdfWriter needs fonts, hence an application object; make a headless one if needed."""
    global _app
    if QGuiApplication.instance() is None:
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
        from app.gui.application import ensure_qapp

        _app = ensure_qapp()


def default_paper(locale: QLocale | None = None) -> str:
    """'letter' where the locale measures in US units or its territory uses Letter, else 'a4'."""
    loc = locale or QLocale.system()
    if loc.measurementSystem() == QLocale.MeasurementSystem.ImperialUSSystem:
        return "letter"
    return "letter" if loc.territory().name in _LETTER_TERRITORIES else "a4"


def _paper(paper: str | None) -> tuple[int, int, QPageSize.PageSizeId]:
    key = (paper or default_paper()).lower()
    if key not in PAPERS:
        raise ReportError(f"Paper must be a4 or letter (got {paper!r}).")
    return PAPERS[key]


def numpy_to_qimage(rgb: np.ndarray) -> QImage:
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w = rgb.shape[:2]
    return QImage(rgb.data, w, h, 3 * w, QImage.Format.Format_RGB888).copy()


def _fitted(data: JobData, georef: AnyGeoref | None) -> Any:
    if georef is None:
        return data.georeference
    return georef.as_georeference() or georef if isinstance(georef, Georef) else georef


# ------------------------------------------------------------------------------------ the page
def lift_station_range(data: JobData, zone: int | None = None) -> tuple[float, float] | None:
    """Station range (m) of the rolled cells of the job (its lift), or None without stationing."""
    try:
        st = data.stationing
    except Exception:
        return None
    if st is None:
        return None
    lo, hi = math.inf, -math.inf
    for z in data.zones if zone is None else [zone]:
        g = data.grids[z]
        rr, cc = np.nonzero(np.asarray(g.counts) > 0)
        if rr.size:
            station, _ = st.station_offset(g.x0_m + cc * g.cell_size_m, g.y0_m + rr * g.cell_size_m)
            lo, hi = min(lo, float(np.nanmin(station))), max(hi, float(np.nanmax(station)))
    return (lo, hi) if lo <= hi else None


def paint_report(
    painter: QPainter,
    data: JobData,
    zone: int | None = None,
    georef: AnyGeoref | None = None,
    units: str = "metric",
    page: tuple[int, int] = (PAGE_W, PAGE_H),
) -> MapTransform | None:
    """Draw the page into the page-sized window of `painter`; returns the map's transform."""
    page_w, page_h = page
    geo = _fitted(data, georef)
    painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
    painter.fillRect(QRectF(0, 0, page_w, page_h), QColor("white"))
    zone = data.main_zone() if zone is None else zone
    stats = data.zone_stats(zone)
    x0, width = MARGIN, page_w - 2 * MARGIN
    imperial = units == "imperial"

    painter.setPen(_INK)
    painter.setFont(_font(17, True))
    painter.drawText(
        QRectF(x0, 30, width, 24), Qt.AlignmentFlag.AlignLeft, "Compaction pass report"
    )
    painter.setFont(_font(10))
    painter.setPen(_GREY)
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    painter.drawText(
        QRectF(x0, 34, width, 20),
        Qt.AlignmentFlag.AlignRight,
        f"RollerPath {__version__} · {stamp}",
    )
    painter.setPen(_INK)
    painter.setFont(_font(13, True))
    title = data.job.name + (f" — zone {zone}" if len(data.zones) > 1 else "")
    painter.drawText(QRectF(x0, 56, width, 20), Qt.AlignmentFlag.AlignLeft, title)
    painter.setPen(QPen(_GREY, 0.6))
    painter.drawLine(QPointF(x0, 80), QPointF(x0 + width, 80))

    top, col_w = 90, 250
    painter.setFont(_font(11, True))
    painter.setPen(_INK)
    painter.drawText(QRectF(x0, top, col_w, 16), Qt.AlignmentFlag.AlignLeft, "Job")
    y = top + 18
    details = details_table(data, units)
    for label, value in details:
        painter.setFont(_font(8.5))
        painter.setPen(_GREY)
        painter.drawText(QRectF(x0, y, 84, 12), Qt.AlignmentFlag.AlignLeft, label)
        painter.setPen(QColor(170, 20, 20) if value.startswith("LOCAL") else _INK)
        elided = painter.fontMetrics().elidedText(value, Qt.TextElideMode.ElideMiddle, col_w - 86)
        painter.drawText(QRectF(x0 + 86, y, col_w - 86, 12), Qt.AlignmentFlag.AlignLeft, elided)
        y += 12
    details_bottom = y

    sx, sw = x0 + col_w + 16, width - col_w - 16
    painter.setFont(_font(11, True))
    painter.setPen(_INK)
    painter.drawText(QRectF(sx, top, sw, 16), Qt.AlignmentFlag.AlignLeft, "Coverage")
    required = data.config.required_passes
    over = required + data.config.over_margin
    lines = [
        (
            "Rolled area",
            f"{format_area(stats.area_rolled_m2, units)}  ({stats.cells_rolled} cells)",
        ),
        ("At target", f"{stats.pct_at:.1f} %  ({required}–{over} passes)"),
        (
            "Below target",
            f"{stats.pct_below:.1f} %  (1–{required - 1} passes)" if required > 1 else "-",
        ),
        ("Over-rolled", f"{stats.pct_above:.1f} %  (more than {over} passes)"),
    ]
    rng = lift_station_range(data, zone)
    lift = job_detail(data.job, "lift")
    if rng is not None:
        lines.append(
            (
                f"Lift {lift if lift is not None else '-'}",
                f"stations {format_station(rng[0], imperial, 1)} – {format_station(rng[1], imperial, 1)}",
            )
        )
    y = top + 18
    y = _label_lines(painter, sx, y, sw, 80, lines)
    bar = QRectF(sx, y + 4, sw, 12)
    x = bar.left()
    for pct, count in ((stats.pct_below, 1), (stats.pct_at, required), (stats.pct_above, over + 1)):
        w = bar.width() * pct / 100.0
        painter.fillRect(
            QRectF(x, bar.top(), w, bar.height()),
            QColor(*pass_colour(count, required, data.config.over_margin)),
        )
        x += w
    painter.setPen(QPen(_GREY, 0.6))
    painter.drawRect(bar)
    hy = bar.bottom() + 16
    _title(painter, sx, hy, sw, "Pass histogram (area per pass count)")
    _paint_histogram(painter, QRectF(sx, hy + 18, sw, 130), stats, data, units)

    map_top = max(details_bottom, hy + 160) + 10
    painter.setFont(_font(11, True))
    painter.setPen(_INK)
    painter.drawText(QRectF(x0, map_top, width, 16), Qt.AlignmentFlag.AlignLeft, "Pass-count map")
    box = QRectF(x0, map_top + 20, width, page_h - 64 - (map_top + 20))
    tf = paint_map(painter, box, data, zone, geo, units)

    painter.setPen(QPen(_GREY, 0.6))
    painter.drawLine(QPointF(x0, page_h - 44), QPointF(x0 + width, page_h - 44))
    painter.setFont(_font(7.5))
    if geo is not None and hasattr(geo, "describe"):
        coords = f"Coordinates: {geo.describe()}"
    elif geo is not None:
        coords = f"Grid coordinates from E {geo.easting_m:.2f}, N {geo.northing_m:.2f}, bearing {geo.bearing_deg:.2f}°"
    else:
        coords = (
            "LOCAL COORDINATES (the job has no georeference): x right, y forward of the first frame"
        )
    painter.setPen(QColor(170, 20, 20) if geo is None else _INK)
    painter.drawText(
        QRectF(x0, page_h - 40, width, 11),
        Qt.AlignmentFlag.AlignLeft,
        painter.fontMetrics().elidedText(
            f"Pass counts from one roof camera (no GNSS). {coords}.",
            Qt.TextElideMode.ElideRight,
            int(width),
        ),
    )
    painter.setPen(_INK)
    painter.drawText(
        QRectF(x0, page_h - 28, width, 11),
        Qt.AlignmentFlag.AlignLeft,
        painter.fontMetrics().elidedText(
            f"Archive: {data.archive_path}", Qt.TextElideMode.ElideMiddle, int(width - 40)
        ),
    )
    from app.gui.reports.thermal import has_temperatures  # radiometric jobs: a temperature page

    of = 2 if has_temperatures(data, zone) else 1
    painter.drawText(
        QRectF(x0, page_h - 28, width, 11), Qt.AlignmentFlag.AlignRight, f"page 1 of {of}"
    )
    return tf


def _paint_histogram(
    painter: QPainter, rect: QRectF, stats: Any, data: JobData, units: str
) -> None:
    hist = {int(k): int(v) for k, v in stats.histogram.items() if int(k) > 0}
    painter.setPen(QPen(_GREY, 0.6))
    plot = QRectF(rect.left() + 34, rect.top() + 4, rect.width() - 40, rect.height() - 26)
    painter.drawLine(plot.bottomLeft(), plot.bottomRight())
    painter.drawLine(plot.bottomLeft(), plot.topLeft())
    if not hist:
        painter.setFont(_font(9))
        painter.drawText(plot, Qt.AlignmentFlag.AlignCenter, "nothing rolled")
        return
    factor = (1 / 0.3048) ** 2 if units == "imperial" else 1.0
    area = {k: v * data.config.cell_size_m**2 * factor for k, v in hist.items()}
    top = max(area.values())
    step = _nice_step(top / 4)
    ymax = step * math.ceil(top / step)
    kmax = max(hist)
    slot = plot.width() / kmax
    painter.setFont(_font(8))
    for i in range(0, int(round(ymax / step)) + 1):
        value = i * step
        yy = plot.bottom() - plot.height() * value / ymax
        painter.setPen(QPen(QColor(220, 220, 220), 0.4))
        painter.drawLine(QPointF(plot.left(), yy), QPointF(plot.right(), yy))
        painter.setPen(_GREY)
        painter.drawText(
            QRectF(rect.left(), yy - 6, 30, 12), Qt.AlignmentFlag.AlignRight, f"{value:g}"
        )
    painter.save()
    painter.translate(rect.left() - 2, plot.center().y())
    painter.rotate(-90)
    painter.drawText(
        QRectF(-40, -10, 80, 10),
        Qt.AlignmentFlag.AlignCenter,
        "ft²" if units == "imperial" else "m²",
    )
    painter.restore()
    required = data.config.required_passes
    for k in range(1, kmax + 1):
        h = plot.height() * area.get(k, 0.0) / ymax
        bar = QRectF(plot.left() + (k - 1) * slot + slot * 0.15, plot.bottom() - h, slot * 0.7, h)
        painter.fillRect(bar, QColor(*pass_colour(k, required, data.config.over_margin)))
        painter.setPen(QPen(_GREY, 0.4))
        painter.drawRect(bar)
        painter.setPen(_INK)
        painter.drawText(
            QRectF(plot.left() + (k - 1) * slot, plot.bottom() + 2, slot, 12),
            Qt.AlignmentFlag.AlignCenter,
            str(k),
        )
    painter.drawText(
        QRectF(plot.left(), plot.bottom() + 12, plot.width(), 12),
        Qt.AlignmentFlag.AlignCenter,
        "passes",
    )


def _nice_step(raw: float) -> float:
    if raw <= 0:
        return 1.0
    exp = math.floor(math.log10(raw))
    for m in (1, 2, 2.5, 5, 10):
        if m * 10**exp >= raw:
            return m * 10**exp
    return 10 ** (exp + 1)


# ------------------------------------------------------------------------------------ writing
def _pdf_bytes(title: str, paper: str | None, pages: list[Any]) -> bytes:
    """Paint `pages` (callables painter, (w, h) -> None) into a PDF held in memory."""
    _ensure_gui_app()
    w, h, size_id = _paper(paper)
    array = QByteArray()
    buf = QBuffer(array)
    buf.open(QIODevice.OpenModeFlag.WriteOnly)
    writer = QPdfWriter(buf)
    writer.setPageSize(QPageSize(size_id))
    writer.setPageMargins(QMarginsF(0, 0, 0, 0), QPageLayout.Unit.Point)
    writer.setResolution(300)
    writer.setTitle(title)
    writer.setCreator(f"RollerPath {__version__}")
    painter = QPainter()
    if not painter.begin(writer):
        raise ReportError("Could not start the PDF (Qt's PDF writer refused).")
    try:
        for i, paint in enumerate(pages):
            if i:
                writer.newPage()
            painter.setViewport(QRect(0, 0, writer.width(), writer.height()))
            painter.setWindow(QRect(0, 0, w, h))
            paint(painter, (w, h))
    finally:
        painter.end()
        buf.close()
    data = bytes(array.data())
    if not data.startswith(b"%PDF"):
        raise ReportError("The PDF came out empty.")
    return data


def write_pdf_report(
    data: JobData,
    path: str | os.PathLike,
    zone: int | None = None,
    georef: AnyGeoref | None = None,
    units: str = "metric",
    paper: str | None = None,
) -> Path:
    """Write the one-page PDF report (A4 or Letter); nothing is written on an error."""
    path = Path(path)
    pdf = _pdf_bytes(
        f"RollerPath report: {data.job.name}",
        paper,
        [lambda p, page: paint_report(p, data, zone, georef, units, page), *_thermal(data, zone)],
    )
    write_files([(path, pdf)], protect=(data.archive_path,))
    return path


def _thermal(data: JobData, zone: int | None) -> list:
    from app.gui.reports.thermal import thermal_pages

    return thermal_pages(data, zone)


def render_report_image(
    data: JobData,
    zone: int | None = None,
    georef: AnyGeoref | None = None,
    scale: float = 2.0,
    units: str = "metric",
    paper: str = "a4",
) -> QImage:
    """The same page as a QImage (a preview, and how tests and developers look at it)."""
    image, _tf = render_report(data, zone, georef, scale, units, paper)
    return image


def render_report(
    data: JobData,
    zone: int | None = None,
    georef: AnyGeoref | None = None,
    scale: float = 2.0,
    units: str = "metric",
    paper: str = "a4",
) -> tuple[QImage, MapTransform | None]:
    _ensure_gui_app()
    w, h, _ = _paper(paper)
    image = QImage(int(w * scale), int(h * scale), QImage.Format.Format_RGB32)
    image.fill(QColor("white"))
    painter = QPainter(image)
    try:
        painter.setViewport(QRect(0, 0, image.width(), image.height()))
        painter.setWindow(QRect(0, 0, w, h))
        tf = paint_report(painter, data, zone, georef, units, (w, h))
    finally:
        painter.end()
    return image, tf
