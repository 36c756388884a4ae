"""The archive form's plots over time: speed, heading, feature count and confidence of the
selected job, linked on their time axis, with a cursor at the replay time and the
low-confidence frames marked on the speed plot."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg

from app.core.archive.records import Samples
from app.gui.archive.format import ArchiveUnits
from app.gui.style import plot_colours


class JobPlots(pg.GraphicsLayoutWidget):
    def __init__(self, units: ArchiveUnits) -> None:
        super().__init__()
        self.units = units
        c = plot_colours()  # light or night
        self.setBackground(c.background)
        self.setObjectName("plots")
        self.curves: dict[str, pg.PlotDataItem] = {}
        self.cursors: list[pg.InfiniteLine] = []
        first = None
        for i, (key, title, colour) in enumerate(
            (
                ("speed", f"Speed ({units.speed_unit})", (30, 110, 200)),
                ("heading", "Heading (°)", (140, 60, 160)),
                ("features", "Features tracked", (40, 140, 60)),
                ("confidence", "Confidence (0–1)", (200, 110, 20)),
            )
        ):
            plot = self.addPlot(row=i, col=0)
            plot.setTitle(title, size="9pt", color=c.text)
            plot.showGrid(x=True, y=True, alpha=0.25)
            plot.setMenuEnabled(False)
            for name in ("left", "bottom"):
                plot.getAxis(name).setPen(pg.mkPen(c.axis))
                plot.getAxis(name).setTextPen(pg.mkPen(c.text))
            if first is None:
                first = plot
            else:
                plot.setXLink(first)
            if i == 3:
                plot.setLabel("bottom", "time (s)")
            self.curves[key] = plot.plot(pen=pg.mkPen(colour, width=1.2))
            cursor = pg.InfiniteLine(angle=90, pen=pg.mkPen(c.cursor, width=1))
            plot.addItem(cursor)
            self.cursors.append(cursor)
        assert first is not None
        self.low_conf = first.plot(
            pen=None, symbol="o", symbolSize=4, symbolBrush=(220, 40, 40), symbolPen=None
        )

    def show_samples(self, s: Samples) -> None:
        t = s.time_s
        self.curves["speed"].setData(t, self.units.speed(s.speed_m_s))
        self.curves["heading"].setData(t, s.heading_deg)
        self.curves["features"].setData(t, s.n_features.astype(float))
        self.curves["confidence"].setData(t, s.confidence)
        low = s.low_confidence
        self.low_conf.setData(t[low], self.units.speed(s.speed_m_s[low]))

    def set_time(self, t: float) -> None:
        for cursor in self.cursors:
            cursor.setValue(t)

    def clear_data(self) -> None:
        for curve in self.curves.values():
            curve.setData([], [])
        self.low_conf.setData(np.array([]), np.array([]))
