"""The archive form's details panel: the selected job's details, its coverage statistics and
the pass histogram (area per pass count, bars in the map's colours). A radiometric job adds
the share of the zone's area compacted above cessation (from its archived `thermal` summary);
a job without temperatures shows no such row. While the map shows a temperature layer
(`set_layer`), the histogram is the zone's temperature at each pass instead (passes per 5 °C,
bars in the map's colours, cessation marked)."""

from __future__ import annotations

import html

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QGroupBox, QLabel, QVBoxLayout, QWidget

from app.core import units as U
from app.core.archive.details import local_time_input
from app.core.archive.exports import JobData
from app.core.archive.records import JobInfo
from app.gui.archive.format import ArchiveUnits, fmt_duration
from app.gui.style import pass_colour, plot_colours, status_colour, tone
from app.gui.widgets.thermal_palette import PASSES, ThermalLayers, histogram_bars

EMPTY_TEXT = "Select a job to see its details."


def _style_plot(plot: pg.PlotWidget) -> None:
    c = plot_colours()  # light or night
    for name in ("left", "bottom"):
        plot.getAxis(name).setPen(pg.mkPen(c.axis))
        plot.getAxis(name).setTextPen(pg.mkPen(c.text))


def _text(value: object) -> str:
    return "–" if value in (None, "") else html.escape(str(value))


def _recorded(job: JobInfo) -> str:
    """The recording time in the site's zone (UTC when unknown), marked when it is a guess."""
    if not job.recorded_at:
        return "– (not given)"
    text = local_time_input(job.recorded_at, job.time_zone)
    where = html.escape(job.time_zone) if job.time_zone else "UTC"
    guess = " <i>(a guess from the file's time)</i>" if job.recorded_at_guessed else ""
    return f"{text.rstrip('Z')} {where}{guess}"


class JobDetails(QGroupBox):
    def __init__(self, units: ArchiveUnits, parent: QWidget | None = None) -> None:
        super().__init__("Job and coverage", parent)
        self.units = units
        self.layer = PASSES  # the map's layer: a temperature layer shows the temperature histogram
        sv = QVBoxLayout(self)
        self.details = QLabel(EMPTY_TEXT)
        self.details.setObjectName("details")
        self.details.setWordWrap(True)
        self.details.setTextFormat(Qt.TextFormat.RichText)
        self.details.setAlignment(Qt.AlignmentFlag.AlignTop | Qt.AlignmentFlag.AlignLeft)
        sv.addWidget(self.details)
        self.histogram = pg.PlotWidget(background=plot_colours().background)
        self.histogram.setObjectName("histogram")
        self.histogram.setMenuEnabled(False)
        self.histogram.setMouseEnabled(x=False, y=False)
        self.histogram.setMinimumHeight(150)
        self.histogram.setMaximumHeight(230)
        self.histogram.setLabel("bottom", "passes")
        _style_plot(self.histogram)
        sv.addWidget(self.histogram, 1)

    def clear(self) -> None:
        self.histogram.clear()
        self.details.setText(EMPTY_TEXT)

    def histogram_bars(self) -> list[pg.BarGraphItem]:
        """The bars drawn now (one BarGraphItem when the zone has rolled cells)."""
        items = self.histogram.getPlotItem().items
        return [i for i in items if isinstance(i, pg.BarGraphItem)]

    def rows(self, data: JobData, zone: int | None) -> list[tuple[str, str]]:
        """(label, rich text) of the details table."""
        job, u = data.job, self.units
        stats = data.zone_stats(zone)
        cfg = data.config
        top = cfg.required_passes + cfg.over_margin
        rows = [
            ("Status", f"<b style='color:{status_colour(job.status)}'>{job.status}</b>"),
            ("Project / lot", f"{_text(job.project)} / {_text(job.lot)}"),
            ("Lift / lane / mix", f"{_text(job.lift)} / {_text(job.lane)} / {_text(job.mix)}"),
            ("Site / roller", f"{_text(job.site)} / {_text(job.roller)}"),
            ("Operator", _text(job.operator)),
            ("Recorded", _recorded(job)),
            ("Processed (UTC)", job.started_iso.replace("T", " ").rstrip("Z")),
            ("Frames / time", f"{job.frames:,} / {fmt_duration(job.duration_s)}"),
            ("Distance", u.dist(job.distance_m)),
            (
                "Roller / cell",
                f"{u.dist(cfg.roller_width_m)} wide, {u.cell(cfg.cell_size_m)} cells",
            ),
            ("Required passes", f"{cfg.required_passes} (preset {job.preset or '–'})"),
            (
                "Rolled area" + (f" (zone {zone})" if len(data.zones) > 1 else ""),
                u.area(stats.area_rolled_m2),
            ),
            (
                "Coverage",
                f"<b>{stats.pct_at:.1f} %</b> at target ({cfg.required_passes}–{top}), "
                f"{stats.pct_below:.1f} % below, {stats.pct_above:.1f} % over-rolled",
            ),
        ]
        hot = self.temperature_row(data, zone)
        if hot is not None:
            rows.append(hot)
        return rows

    def temperature_row(self, data: JobData, zone: int | None) -> tuple[str, str] | None:
        """'Above cessation': the zone's share compacted above cessation (radiometric jobs)."""
        zone = data.main_zone() if zone is None else zone
        lay = ThermalLayers.from_meta(data.meta, zone)
        if lay is None:
            return None
        pct = lay.pct_compacted_above(data.config.required_passes)
        if pct is None:
            return None
        s = lay.summary
        every = s.get("pct_area_all_passes_above_cessation")
        below, passes = s.get("passes_below_cessation"), s.get("passes_with_temperature")
        text = f"<b>{pct:.1f}&nbsp;%</b> compacted above {self.units.temp(lay.cessation_c)}"
        if isinstance(every, (int, float)):
            text += f", every pass above on {every:.1f}&nbsp;%"
        if isinstance(below, int) and isinstance(passes, int):
            text += f"; {below:,} of {passes:,} passes below (surface temperatures)"
        return ("Above cessation", text)

    def show_job(self, data: JobData, zone: int | None) -> None:
        table = (
            "<table cellspacing='0' cellpadding='1'>"
            + "".join(
                f"<tr><td style='color:{tone('caption')}; padding-right:8px'>{k}</td><td>{v}</td></tr>"
                for k, v in self.rows(data, zone)
            )
            + "</table>"
        )
        self.details.setText(table)
        self._draw_histogram(data, zone)

    def set_layer(self, layer: str) -> None:
        self.layer = layer

    def _draw_temperature_histogram(self, data: JobData, zone: int | None) -> bool:
        """The zone's temperature at each pass (from its archived summary); False without."""
        zone = data.main_zone() if zone is None else zone
        lay = ThermalLayers.from_meta(data.meta, zone)
        if lay is None:
            return False
        units = self.units.units
        lo, hi = lay.scale_range()
        drawn = histogram_bars(lay.summary.get("histogram"), lo, hi, lay.cessation_c, units)
        if drawn is None:
            return False
        x, n, width, colours = drawn
        bars = pg.BarGraphItem(
            x=x,
            height=n,
            width=0.9 * width,
            brushes=[pg.mkBrush(*map(int, c)) for c in colours],
            pen=pg.mkPen((90, 90, 90)),
        )
        self.histogram.addItem(bars)
        cess = pg.InfiniteLine(
            pos=float(U.temperature(lay.cessation_c, units)),
            angle=90,
            pen=pg.mkPen(plot_colours().text, width=2, style=Qt.PenStyle.DashLine),
        )
        self.histogram.addItem(cess)
        self.histogram.getAxis("bottom").setTicks(None)
        self.histogram.setXRange(float(x.min() - width), float(x.max() + width), padding=0)
        self.histogram.setYRange(0, float(n.max()) * 1.1, padding=0)
        unit = U.temperature_unit(units)
        self.histogram.setLabel("bottom", f"surface temperature at the pass ({unit})")
        self.histogram.setLabel("left", "passes")
        self.histogram.getPlotItem().setTitle(
            f"Temperature at each pass (dashed: cessation {U.format_temperature(lay.cessation_c, units)})",
            size="9pt",
            color=plot_colours().text,
        )
        return True

    def _draw_histogram(self, data: JobData, zone: int | None) -> None:
        self.histogram.clear()
        if self.layer != PASSES and self._draw_temperature_histogram(data, zone):
            return
        self.histogram.setLabel("bottom", "passes")
        cfg = data.config
        stats = data.zone_stats(zone)
        self.histogram.clear()
        hist = {k: v for k, v in stats.histogram.items() if k > 0}
        if hist:
            ks = np.arange(1, max(hist) + 1)
            area = self.units.area_value(
                np.array([hist.get(int(k), 0) for k in ks]) * cfg.cell_size_m**2
            )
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
        self.histogram.setLabel("left", f"area ({self.units.area_unit})")
        self.histogram.getPlotItem().setTitle(
            "Pass histogram (area per pass count)", size="9pt", color=plot_colours().text
        )
