"""The camera view: the frame, tracked features by maturity, mat edges and the region lines.

Cheap to redraw: the frame goes to one `ImageItem` (row-major, fixed levels, no auto-levelling),
features to three scatter items (one per maturity colour, so no per-point brushes), edge
segments to one line item drawn as pairs. The sky and ground rows are horizontal
`InfiniteLine`s the operator can drag; `rowsChanged(sky_row, ground_row)` reports a drag.
Coordinates are image pixels, row 0 at the top. At night (`app.gui.theme`) the surround goes
black and the frame is dimmed a little, so the screen does not dazzle a driver in the dark.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QSizePolicy

from app.gui import theme
from app.gui.style import MATURITY_COLOURS

SKY_COLOUR = (80, 170, 255)
GROUND_COLOUR = (255, 140, 0)
EDGE_COLOUR = (0, 230, 255)
NIGHT_FRAME_OPACITY = 0.8  # the frame over a black surround at night


class VideoView(pg.GraphicsLayoutWidget):
    rowsChanged = Signal(int, int)  # sky_row, ground_row (after a drag)  # noqa: N815

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setBackground(theme.plot_colours().video_background)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.setMinimumSize(320, 240)
        self.view = self.addViewBox(lockAspect=True, invertY=True, enableMenu=False)
        self.view.setMouseEnabled(False, False)
        self.image = pg.ImageItem(axisOrder="row-major")
        self.view.addItem(self.image)
        self.edges = pg.PlotCurveItem(pen=pg.mkPen(EDGE_COLOUR, width=2), connect="pairs")
        self.view.addItem(self.edges)
        self.features = []
        for colour in MATURITY_COLOURS:
            item = pg.ScatterPlotItem(
                size=7, pen=pg.mkPen((0, 0, 0), width=0.8), brush=pg.mkBrush(*colour), pxMode=True
            )
            self.view.addItem(item)
            self.features.append(item)
        self.sky_line = self._region_line(SKY_COLOUR, "sky")
        self.ground_line = self._region_line(GROUND_COLOUR, "ground")
        self.message = pg.TextItem("", color=(230, 230, 230), anchor=(0.5, 0.5))
        self.view.addItem(self.message)
        self._size: tuple[int, int] | None = None
        self._rows = (0, 0)
        self.show_message("No video yet: choose a source and press Start.")
        self.apply_theme()
        theme.notifier().changed.connect(self.apply_theme)

    def apply_theme(self, *_a) -> None:
        c = theme.plot_colours()
        self.setBackground(c.video_background)
        self.message.setColor(c.video_text)
        self.image.setOpacity(NIGHT_FRAME_OPACITY if theme.is_night() else 1.0)

    def _region_line(self, colour, label) -> pg.InfiniteLine:
        line = pg.InfiniteLine(
            angle=0,
            movable=True,
            pen=pg.mkPen(colour, width=2, style=Qt.PenStyle.DashLine),
            hoverPen=pg.mkPen(colour, width=4),
            label=label,
            labelOpts={"position": 0.06, "color": colour, "anchors": [(0, 1), (0, 1)]},
        )
        line.setZValue(10)
        line.sigPositionChangeFinished.connect(self._line_moved)
        line.setVisible(False)
        self.view.addItem(line)
        return line

    # ------------------------------------------------------------------ content
    def show_message(self, text: str) -> None:
        self.message.setText(text)
        self.message.setVisible(bool(text))
        if text:
            w, h = self._size or (320, 240)
            if self._size is None:
                self.view.setRange(xRange=(0, w), yRange=(0, h), padding=0)
            self.message.setPos(w / 2, h / 2)

    def set_frame(self, image: np.ndarray | None) -> None:
        if image is None:
            return
        h, w = image.shape[:2]
        self.image.setImage(image, autoLevels=False, levels=(0, 255))
        if self._size != (w, h):
            self._size = (w, h)
            self.view.setRange(xRange=(0, w), yRange=(0, h), padding=0)
            for line in (self.sky_line, self.ground_line):
                line.setBounds((0, h))
                line.setVisible(True)
        if self.message.isVisible():
            self.message.setVisible(False)

    def set_features(self, points: np.ndarray | None, maturity: np.ndarray | None) -> None:
        if points is None or len(points) == 0:
            for item in self.features:
                item.setData(x=[], y=[])
            return
        pts = np.asarray(points, dtype=np.float32) + 0.5  # OpenCV pixel centres -> item coords
        mat = np.asarray(maturity) if maturity is not None else np.zeros(len(pts), np.uint8)
        for level, item in enumerate(self.features):
            sel = mat == level
            item.setData(x=pts[sel, 0], y=pts[sel, 1])

    def set_edges(self, lines: np.ndarray | None) -> None:
        if lines is None or len(lines) == 0:
            self.edges.setData(x=[], y=[])
            return
        seg = np.asarray(lines, dtype=np.float32).reshape(-1, 4) + 0.5
        xs = seg[:, [0, 2]].ravel()
        ys = seg[:, [1, 3]].ravel()
        self.edges.setData(x=xs, y=ys, connect="pairs")

    def set_rows(self, sky_row: int, ground_row: int) -> None:
        """Show the region rows (unless the operator is dragging one)."""
        if (int(sky_row), int(ground_row)) == self._rows:
            return
        self._rows = (int(sky_row), int(ground_row))
        for line, row in ((self.sky_line, sky_row), (self.ground_line, ground_row)):
            if not line.moving:
                line.blockSignals(True)
                line.setValue(float(row))
                line.blockSignals(False)
        if self._size is not None:
            self.sky_line.setVisible(True)
            self.ground_line.setVisible(True)

    def rows(self) -> tuple[int, int]:
        return int(round(self.sky_line.value())), int(round(self.ground_line.value()))

    def _line_moved(self, *_a) -> None:
        sky, ground = self.rows()
        if sky > ground:  # the sky line stays above the ground line
            sky, ground = ground, sky
        self.sky_line.setValue(sky)
        self.ground_line.setValue(ground)
        self._rows = (sky, ground)
        self.rowsChanged.emit(sky, ground)

    def clear_overlays(self) -> None:
        self.set_features(None, None)
        self.set_edges(None)
