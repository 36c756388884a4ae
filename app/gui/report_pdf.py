"""The one-page PDF report of a job (details, map, statistics, pass histogram), drawn with Qt.

Qt is not allowed in app/core, so the PDF lives here; the CLI imports it (headless, with
QT_QPA_PLATFORM=offscreen) and the archive form calls it from a worker thread. The page is laid
out in a fixed 595 x 842 window (A4 in points), so one painting routine serves the PDF and a
PNG preview (`render_report_image`) alike.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np
from PySide6.QtCore import QMarginsF, QPointF, QRect, QRectF, Qt
from PySide6.QtGui import (
    QColor,
    QFont,
    QGuiApplication,
    QImage,
    QPageLayout,
    QPageSize,
    QPainter,
    QPdfWriter,
    QPen,
)

from app import __version__
from app.core.archive.exports import Georef, JobData, ReportError, details_table, job_map
from app.core.fileio import WriteError, atomic_path
from app.core.passmap import pass_colour

PAGE_W, PAGE_H = 595, 842  # A4 in points: the painter's window
MARGIN = 36
_app = None  # a QGuiApplication made here when none exists (command line)


def _ensure_gui_app() -> None:
    """QPdfWriter needs fonts, hence an application object; make a headless one if needed.

    A full QApplication (not a QGuiApplication), so that widgets made later in the same
    process (tests, the GUI) still work.
    """
    global _app
    if QGuiApplication.instance() is None:
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
        from app.gui.application import ensure_qapp

        _app = ensure_qapp()


def numpy_to_qimage(rgb: np.ndarray) -> QImage:
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w = rgb.shape[:2]
    return QImage(rgb.data, w, h, 3 * w, QImage.Format.Format_RGB888).copy()


def _font(size: float, bold: bool = False) -> QFont:
    font = QFont("Helvetica")
    font.setPixelSize(max(1, int(round(size))))
    font.setBold(bold)
    return font


def paint_report(
    painter: QPainter, data: JobData, zone: int | None = None, georef: Georef | None = None
) -> None:
    """Draw the page into the 595 x 842 window of `painter`."""
    painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
    painter.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform, True)
    painter.fillRect(QRectF(0, 0, PAGE_W, PAGE_H), QColor("white"))
    ink = QColor(30, 30, 30)
    grey = QColor(110, 110, 110)
    zone = data.main_zone() if zone is None else zone
    stats = data.zone_stats(zone)
    x0, width = MARGIN, PAGE_W - 2 * MARGIN

    # header
    painter.setPen(ink)
    painter.setFont(_font(17, True))
    painter.drawText(
        QRectF(x0, 30, width, 24), Qt.AlignmentFlag.AlignLeft, "Compaction pass report"
    )
    painter.setFont(_font(11))
    painter.setPen(grey)
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    painter.drawText(
        QRectF(x0, 34, width, 20),
        Qt.AlignmentFlag.AlignRight,
        f"RollerPath {__version__} · {stamp}",
    )
    painter.setPen(ink)
    painter.setFont(_font(13, True))
    title = data.job.name + (f" — zone {zone}" if len(data.zones) > 1 else "")
    painter.drawText(QRectF(x0, 56, width, 20), Qt.AlignmentFlag.AlignLeft, title)
    painter.setPen(QPen(grey, 0.6))
    painter.drawLine(QPointF(x0, 80), QPointF(x0 + width, 80))

    # left column: job details
    top = 92
    col_w = 230
    painter.setFont(_font(11, True))
    painter.setPen(ink)
    painter.drawText(QRectF(x0, top, col_w, 16), Qt.AlignmentFlag.AlignLeft, "Job")
    y = top + 20
    for label, value in details_table(data):
        painter.setFont(_font(9))
        painter.setPen(grey)
        painter.drawText(QRectF(x0, y, 92, 13), Qt.AlignmentFlag.AlignLeft, label)
        painter.setPen(ink)
        elided = painter.fontMetrics().elidedText(value, Qt.TextElideMode.ElideMiddle, col_w - 96)
        painter.drawText(QRectF(x0 + 94, y, col_w - 94, 13), Qt.AlignmentFlag.AlignLeft, elided)
        y += 13.5

    # right column: coverage statistics
    sx = x0 + col_w + 20
    sw = width - col_w - 20
    painter.setFont(_font(11, True))
    painter.drawText(QRectF(sx, top, sw, 16), Qt.AlignmentFlag.AlignLeft, "Coverage")
    required = data.config.required_passes
    over = required + data.config.over_margin
    lines = [
        ("Rolled area", f"{stats.area_rolled_m2:.1f} m²  ({stats.cells_rolled} cells)"),
        ("At target", f"{stats.pct_at:.1f} %  ({required}–{over} passes)"),
        (
            "Below target",
            f"{stats.pct_below:.1f} %  (1–{required - 1} passes)" if required > 1 else "-",
        ),
        ("Over-rolled", f"{stats.pct_above:.1f} %  (more than {over} passes)"),
    ]
    y = top + 20
    for label, value in lines:
        painter.setFont(_font(10))
        painter.setPen(grey)
        painter.drawText(QRectF(sx, y, 90, 15), Qt.AlignmentFlag.AlignLeft, label)
        painter.setPen(ink)
        painter.drawText(QRectF(sx + 90, y, sw - 90, 15), Qt.AlignmentFlag.AlignLeft, value)
        y += 16
    # stacked share bar
    bar = QRectF(sx, y + 4, sw, 14)
    x = bar.left()
    for pct, count in ((stats.pct_below, 1), (stats.pct_at, required), (stats.pct_above, over + 1)):
        w = bar.width() * pct / 100.0
        painter.fillRect(
            QRectF(x, bar.top(), w, bar.height()),
            QColor(*pass_colour(count, required, data.config.over_margin)),
        )
        x += w
    painter.setPen(QPen(grey, 0.6))
    painter.drawRect(bar)

    # histogram of pass counts (area per count)
    hy = bar.bottom() + 22
    painter.setFont(_font(11, True))
    painter.setPen(ink)
    painter.drawText(
        QRectF(sx, hy, sw, 16), Qt.AlignmentFlag.AlignLeft, "Pass histogram (area per pass count)"
    )
    _paint_histogram(painter, QRectF(sx, hy + 20, sw, 150), stats, data)

    # map
    map_top = max(top + 20 + 13.5 * len(details_table(data)), hy + 190) + 14
    painter.setFont(_font(11, True))
    painter.setPen(ink)
    painter.drawText(QRectF(x0, map_top, width, 16), Qt.AlignmentFlag.AlignLeft, "Pass-count map")
    picture = job_map(data, zone, georef, with_title=False, target_px=420)
    image = numpy_to_qimage(picture.image)
    box = QRectF(x0, map_top + 20, width, PAGE_H - 60 - (map_top + 20))
    scale = min(box.width() / image.width(), box.height() / image.height())
    target = QRectF(box.left(), box.top(), image.width() * scale, image.height() * scale)
    target.moveLeft(box.left() + (box.width() - target.width()) / 2)
    painter.drawImage(target, image)

    # footer
    painter.setPen(QPen(grey, 0.6))
    painter.drawLine(QPointF(x0, PAGE_H - 44), QPointF(x0 + width, PAGE_H - 44))
    painter.setFont(_font(8))
    coords = (
        f"grid coordinates from E {georef.easting_m:.2f} m, N {georef.northing_m:.2f} m, "
        f"bearing {georef.bearing_deg:.2f}°"
        if georef
        else "local coordinates: x right, y forward of the first frame (metres)"
    )
    painter.drawText(
        QRectF(x0, PAGE_H - 40, width, 12),
        Qt.AlignmentFlag.AlignLeft,
        f"Pass counts from one roof camera (no GNSS). {coords}.",
    )
    painter.drawText(
        QRectF(x0, PAGE_H - 28, width, 12),
        Qt.AlignmentFlag.AlignLeft,
        painter.fontMetrics().elidedText(
            f"Archive: {data.archive_path}", Qt.TextElideMode.ElideMiddle, int(width - 40)
        ),
    )
    painter.drawText(QRectF(x0, PAGE_H - 28, width, 12), Qt.AlignmentFlag.AlignRight, "page 1 of 1")


def _paint_histogram(painter: QPainter, rect: QRectF, stats, data: JobData) -> None:
    hist = {int(k): int(v) for k, v in stats.histogram.items() if int(k) > 0}
    grey = QColor(110, 110, 110)
    painter.setPen(QPen(grey, 0.6))
    plot = QRectF(rect.left() + 34, rect.top() + 4, rect.width() - 40, rect.height() - 26)
    painter.drawLine(plot.bottomLeft(), plot.bottomRight())
    painter.drawLine(plot.bottomLeft(), plot.topLeft())
    if not hist:
        painter.setFont(_font(9))
        painter.drawText(plot, Qt.AlignmentFlag.AlignCenter, "nothing rolled")
        return
    area = {k: v * data.config.cell_size_m**2 for k, v in hist.items()}
    top = max(area.values())
    step = _nice_step(top / 4)
    ymax = step * math.ceil(top / step)
    kmax = max(hist)
    n = kmax
    slot = plot.width() / n
    painter.setFont(_font(8))
    for i in range(0, int(round(ymax / step)) + 1):
        value = i * step
        yy = plot.bottom() - plot.height() * value / ymax
        painter.setPen(QPen(QColor(220, 220, 220), 0.4))
        painter.drawLine(QPointF(plot.left(), yy), QPointF(plot.right(), yy))
        painter.setPen(grey)
        painter.drawText(
            QRectF(rect.left(), yy - 6, 30, 12), Qt.AlignmentFlag.AlignRight, f"{value:g}"
        )
    painter.save()
    painter.translate(rect.left() - 2, plot.center().y())
    painter.rotate(-90)
    painter.drawText(QRectF(-40, -10, 80, 10), Qt.AlignmentFlag.AlignCenter, "m²")
    painter.restore()
    required = data.config.required_passes
    for k in range(1, kmax + 1):
        v = area.get(k, 0.0)
        h = plot.height() * v / ymax
        bar = QRectF(plot.left() + (k - 1) * slot + slot * 0.15, plot.bottom() - h, slot * 0.7, h)
        painter.fillRect(bar, QColor(*pass_colour(k, required, data.config.over_margin)))
        painter.setPen(QPen(grey, 0.4))
        painter.drawRect(bar)
        painter.setPen(QColor(30, 30, 30))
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


def write_pdf_report(
    data: JobData, path: str | os.PathLike, zone: int | None = None, georef: Georef | None = None
) -> Path:
    """Write the one-page A4 PDF report atomically."""
    _ensure_gui_app()
    path = Path(path)
    with atomic_path(path) as tmp:
        writer = QPdfWriter(str(tmp))
        writer.setPageSize(QPageSize(QPageSize.PageSizeId.A4))
        writer.setPageMargins(QMarginsF(0, 0, 0, 0), QPageLayout.Unit.Point)
        writer.setResolution(300)
        writer.setTitle(f"RollerPath report: {data.job.name}")
        writer.setCreator(f"RollerPath {__version__}")
        painter = QPainter()
        if not painter.begin(writer):
            raise WriteError(f"Could not start the PDF {path}: is the folder writable?")
        try:
            painter.setViewport(QRect(0, 0, writer.width(), writer.height()))
            painter.setWindow(QRect(0, 0, PAGE_W, PAGE_H))
            paint_report(painter, data, zone, georef)
        finally:
            painter.end()
    if path.stat().st_size == 0:
        raise ReportError(f"The PDF {path} came out empty.")
    return path


def render_report_image(
    data: JobData, zone: int | None = None, georef: Georef | None = None, scale: float = 2.0
) -> QImage:
    """The same page as a QImage (a preview, and how tests and developers look at it)."""
    _ensure_gui_app()
    image = QImage(int(PAGE_W * scale), int(PAGE_H * scale), QImage.Format.Format_RGB32)
    image.fill(QColor("white"))
    painter = QPainter(image)
    try:
        painter.setViewport(QRect(0, 0, image.width(), image.height()))
        painter.setWindow(QRect(0, 0, PAGE_W, PAGE_H))
        paint_report(painter, data, zone, georef)
    finally:
        painter.end()
    return image
