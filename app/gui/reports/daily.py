"""The daily summary PDF: every job of a site and day, and each lot's coverage."""

from __future__ import annotations

import datetime as dt
import os
from pathlib import Path
from typing import Any

from PySide6.QtCore import (
    QPointF,
    QRectF,
    Qt,
)
from PySide6.QtGui import (
    QColor,
    QPainter,
    QPen,
)

from app import __version__
from app.core.archive.exports import (
    JobData,
    ReportError,
    job_detail,
    load_job_data,
    local_time_text,
    write_files,
)
from app.core.stationing import format_station
from app.core.units import format_area
from app.gui.reports.map import _GREY, _INK, _font, _title
from app.gui.reports.pdf import MARGIN, _pdf_bytes, lift_station_range


# ------------------------------------------------------------------------------------ daily
def _local_day(job: Any) -> dt.date | None:
    from app.core.archive.exports import site_timezone

    when = job_detail(job, "recorded_at") or job.started_at or job.created_at
    if not when:
        return None
    try:
        tz = site_timezone(str(job_detail(job, "time_zone") or ""))
    except ReportError:
        tz = dt.UTC
    return dt.datetime.fromtimestamp(float(when), tz).date()


def daily_jobs(archive: Any, site: str, day: dt.date) -> list[JobData]:
    jobs = [j for j in archive.list_jobs() if (j.site or "") == site and _local_day(j) == day]
    return [load_job_data(archive, j) for j in sorted(jobs, key=lambda j: j.started_at or 0)]


def write_daily_report(
    archive: Any,
    site: str,
    day: dt.date,
    path: str | os.PathLike,
    units: str = "metric",
    paper: str | None = None,
) -> tuple[Path, int]:
    """PDF of all jobs of a site and day: one table row per job, each lot's coverage summed."""
    datas = daily_jobs(archive, site, day)
    if not datas:
        sites = sorted({j.site for j in archive.list_jobs() if j.site})
        raise ReportError(
            f"No jobs of site {site!r} on {day.isoformat()} in {archive.path}"
            + (f"; sites: {', '.join(sites)}." if sites else ".")
        )
    per_page = 24
    chunks = [datas[i : i + per_page] for i in range(0, len(datas), per_page)]
    pages = [
        (
            lambda p, page, chunk=chunk, i=i: _paint_daily(
                p, page, site, day, datas, chunk, i, len(chunks), units
            )
        )
        for i, chunk in enumerate(chunks)
    ]
    pdf = _pdf_bytes(f"RollerPath daily summary: {site} {day.isoformat()}", paper, pages)
    path = Path(path)
    write_files([(path, pdf)], protect=(str(archive.path),))
    return path, len(datas)


def lot_coverage(datas: list[JobData]) -> list[tuple[str, int, float, float, float, float]]:
    """(lot, jobs, rolled m², % at, % below, % over) per lot, area-weighted over its jobs."""
    lots: dict[str, list[float]] = {}
    for d in datas:
        lot = str(job_detail(d.job, "lot") or "-")
        acc = lots.setdefault(lot, [0, 0.0, 0.0, 0.0, 0.0])
        acc[0] += 1
        for z in d.zones:
            st = d.zone_stats(z)
            a = st.area_rolled_m2
            acc[1] += a
            acc[2] += a * st.pct_at
            acc[3] += a * st.pct_below
            acc[4] += a * st.pct_above
    out = []
    for lot, (n, area, at, below, above) in sorted(lots.items()):
        k = 1.0 / area if area > 0 else 0.0
        out.append((lot, int(n), area, at * k, below * k, above * k))
    return out


def _paint_daily(
    painter: QPainter,
    page: tuple[int, int],
    site: str,
    day: dt.date,
    datas: list[JobData],
    chunk: list[JobData],
    index: int,
    n_pages: int,
    units: str,
) -> None:
    w, h = page
    x0, width = MARGIN, w - 2 * MARGIN
    painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
    painter.fillRect(QRectF(0, 0, w, h), QColor("white"))
    painter.setPen(_INK)
    painter.setFont(_font(17, True))
    painter.drawText(
        QRectF(x0, 30, width, 24), Qt.AlignmentFlag.AlignLeft, "Daily compaction summary"
    )
    painter.setFont(_font(12, True))
    painter.drawText(
        QRectF(x0, 56, width, 18), Qt.AlignmentFlag.AlignLeft, f"{site} — {day.isoformat()}"
    )
    painter.setFont(_font(9))
    painter.setPen(_GREY)
    painter.drawText(
        QRectF(x0, 58, width, 18),
        Qt.AlignmentFlag.AlignRight,
        f"{len(datas)} jobs · RollerPath {__version__}",
    )
    y = 86.0
    if index == 0:
        y = _heading(painter, x0, y, width, "Coverage per lot")
        cols = [
            ("Lot", 0),
            ("Jobs", 110),
            ("Rolled area", 150),
            ("At target", 250),
            ("Below", 320),
            ("Over-rolled", 380),
        ]
        y = _row(painter, x0, y, cols, [c for c, _ in cols], bold=True)
        for lot, n, area, at, below, above in lot_coverage(datas):
            y = _row(
                painter,
                x0,
                y,
                cols,
                [
                    lot,
                    str(n),
                    format_area(area, units),
                    f"{at:.1f} %",
                    f"{below:.1f} %",
                    f"{above:.1f} %",
                ],
            )
        y += 14
    y = _heading(painter, x0, y, width, "Jobs")
    cols = [
        ("Job", 0),
        ("Lot", 100),
        ("Lift", 135),
        ("Lane", 160),
        ("Roller", 200),
        ("Operator", 245),
        ("Start", 300),
        ("Area", 332),
        ("At", 380),
        ("Stations", 418),
    ]
    y = _row(painter, x0, y, cols, [c for c, _ in cols], bold=True)
    for d in chunk:
        j = d.job
        tz = str(job_detail(j, "time_zone") or "")
        start = local_time_text(job_detail(j, "recorded_at") or j.started_at, tz)[11:16]
        area = sum(d.zone_stats(z).area_rolled_m2 for z in d.zones)
        at = (
            (sum(d.zone_stats(z).area_rolled_m2 * d.zone_stats(z).pct_at for z in d.zones) / area)
            if area
            else 0.0
        )
        y = _row(
            painter,
            x0,
            y,
            cols,
            [
                j.name,
                str(job_detail(j, "lot") or "-"),
                str(job_detail(j, "lift") or "-"),
                str(job_detail(j, "lane") or "-"),
                j.roller or "-",
                j.operator or "-",
                start,
                format_area(area, units),
                f"{at:.1f} %",
                _stations(d, units),
            ],
        )
    painter.setPen(QPen(_GREY, 0.6))
    painter.drawLine(QPointF(x0, h - 44), QPointF(x0 + width, h - 44))
    painter.setFont(_font(7.5))
    painter.setPen(_INK)
    painter.drawText(
        QRectF(x0, h - 40, width, 11),
        Qt.AlignmentFlag.AlignLeft,
        "Pass counts from one roof camera (no GNSS); coverage is the share of each lot's rolled area.",
    )
    painter.drawText(
        QRectF(x0, h - 28, width, 11), Qt.AlignmentFlag.AlignRight, f"page {index + 1} of {n_pages}"
    )


def _stations(data: JobData, units: str) -> str:
    """The job's (lift's) station range, '-' without stationing."""
    rng = lift_station_range(data)
    if rng is None:
        return "-"
    imperial = units == "imperial"
    return f"{format_station(rng[0], imperial, 1)}–{format_station(rng[1], imperial, 1)}"


def _heading(painter: QPainter, x0: float, y: float, width: float, title: str) -> float:
    """A section title; the y below it."""
    _title(painter, x0, y, width, title, 11)
    return y + 18


def _row(
    painter: QPainter,
    x0: float,
    y: float,
    cols: list[tuple[str, int]],
    values: list[str],
    bold: bool = False,
) -> float:
    painter.setFont(_font(8.5, bold))
    painter.setPen(_INK)
    for i, ((_name, x), value) in enumerate(zip(cols, values)):
        nxt = cols[i + 1][1] if i + 1 < len(cols) else x + 80
        text = painter.fontMetrics().elidedText(
            value, Qt.TextElideMode.ElideRight, int(nxt - x - 4)
        )
        painter.drawText(QRectF(x0 + x, y, nxt - x, 12), Qt.AlignmentFlag.AlignLeft, text)
    painter.setPen(QPen(QColor(220, 220, 220), 0.4))
    painter.drawLine(QPointF(x0, y + 13), QPointF(x0 + cols[-1][1] + 80, y + 13))
    return y + 14
