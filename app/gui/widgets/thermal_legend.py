"""The legend of the map's temperature layers (app.gui.widgets.thermal_palette).

Temperature at the first / last pass: a colour bar in °C (°F with imperial units) with ticks,
the cessation temperature marked on it, and a grey swatch for rolled cells without a
temperature. Passes below cessation: one swatch per count (0 = not flagged) and the cessation
temperature in the title. The texts are reachable for tests (`title.text()`, `ticks`,
`cessation_text`).
"""

from __future__ import annotations

import math

import numpy as np
from PySide6.QtCore import QPointF, QRectF, QSize, Qt
from PySide6.QtGui import QColor, QFont, QImage, QPainter, QPalette, QPen, QPolygonF
from PySide6.QtWidgets import QHBoxLayout, QLabel, QSizePolicy, QVBoxLayout, QWidget

from app.core import units as U
from app.gui.widgets.thermal_palette import (
    BELOW,
    LAYER_LABELS,
    NO_READING,
    below_classes,
    temperature_rgb,
)

BAR_H = 12
LABEL_H = 14


def nice_step(span: float, most: int = 6) -> float:
    """A round tick step (1, 2, 2.5, 5 x 10^k) giving at most `most` intervals over span."""
    raw = max(span, 1e-9) / most
    k = 10 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * k >= raw:
            return m * k
    return 10.0 * k


class ScaleBar(QWidget):
    """The colour bar: cessation label above, the bar, tick labels below."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.lo_c, self.hi_c, self.cessation_c = 60.0, 160.0, 80.0
        self.units = U.METRIC
        self.ticks: list[tuple[float, str]] = []  # (°C, label)
        self.cessation_text = ""
        self.setMinimumHeight(2 * LABEL_H + BAR_H + 4)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Fixed)

    def sizeHint(self) -> QSize:  # noqa: N802 (Qt name)
        return QSize(320, 2 * LABEL_H + BAR_H + 4)

    def set_scale(self, lo_c: float, hi_c: float, cessation_c: float, units: str) -> None:
        self.lo_c, self.hi_c, self.cessation_c, self.units = lo_c, hi_c, cessation_c, units
        lo, hi = U.temperature(lo_c, units), U.temperature(hi_c, units)
        step = nice_step(hi - lo)
        first = math.ceil(lo / step - 1e-9) * step
        values = np.arange(first, hi + 1e-6, step)
        to_c = (lambda v: (v - 32.0) / 1.8) if units == U.IMPERIAL else (lambda v: v)
        self.ticks = [(float(to_c(v)), f"{v:g}") for v in values]
        self.cessation_text = f"cessation {U.format_temperature(cessation_c, units)}"
        self.update()

    def _x(self, temp_c: float, left: float, width: float) -> float:
        f = (temp_c - self.lo_c) / (self.hi_c - self.lo_c)
        return left + float(np.clip(f, 0.0, 1.0)) * width

    def paintEvent(self, _event) -> None:  # noqa: N802 (Qt name)
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing)
        ink = self.palette().color(QPalette.ColorRole.WindowText)
        font = QFont(self.font())
        font.setPointSizeF(max(7.0, font.pointSizeF() - 1))
        p.setFont(font)
        fm = p.fontMetrics()
        pad = fm.horizontalAdvance("000") / 2 + 2
        left, width = pad, max(10.0, self.width() - 2 * pad)
        top = LABEL_H + 2
        n = max(2, int(width))
        temps = np.linspace(self.lo_c, self.hi_c, n)
        rgb = np.ascontiguousarray(
            temperature_rgb(temps, self.lo_c, self.hi_c, self.cessation_c)[None, :, :]
        )
        img = QImage(rgb.data, n, 1, 3 * n, QImage.Format.Format_RGB888).copy()
        p.drawImage(QRectF(left, top, width, BAR_H), img)
        p.setPen(QPen(ink, 1))
        p.setBrush(Qt.BrushStyle.NoBrush)
        p.drawRect(QRectF(left, top, width, BAR_H))
        # ticks and their labels below the bar; the end labels are kept inside the widget
        for value_c, text in self.ticks:
            x = self._x(value_c, left, width)
            p.drawLine(QPointF(x, top + BAR_H), QPointF(x, top + BAR_H + 3))
            tw = fm.horizontalAdvance(text)
            tx = min(max(0.0, x - tw / 2), self.width() - tw)
            p.drawText(QPointF(tx, top + BAR_H + 3 + fm.ascent()), text)
        # the cessation temperature: a mark through the bar, its label above
        x = self._x(self.cessation_c, left, width)
        p.setPen(QPen(ink, 2))
        p.drawLine(QPointF(x, top - 2), QPointF(x, top + BAR_H + 2))
        p.setBrush(ink)
        p.drawPolygon(
            QPolygonF([QPointF(x - 4, top - 6), QPointF(x + 4, top - 6), QPointF(x, top - 1)])
        )
        bold = QFont(font)
        bold.setBold(True)
        p.setFont(bold)
        tw = p.fontMetrics().horizontalAdvance(self.cessation_text)
        tx = min(max(0.0, x - tw / 2), self.width() - tw)
        p.setPen(ink)
        p.drawText(QPointF(tx, top - 7), self.cessation_text)
        p.end()


def _swatch(text: str, rgb: tuple[int, int, int], border: str) -> QLabel:
    r, g, b = rgb
    ink = "#000000" if 0.299 * r + 0.587 * g + 0.114 * b > 140 else "#ffffff"
    label = QLabel(text)
    label.setMinimumSize(24, 16)
    label.setAlignment(Qt.AlignmentFlag.AlignCenter)
    label.setStyleSheet(
        f"background: rgb({r},{g},{b}); color: {ink}; font-size: 8pt; font-weight: bold;"
        f" border: 1px solid {border}; padding: 0 3px;"
    )
    return label


class ThermalLegend(QWidget):
    """`show_layer(layer, lo_c, hi_c, cessation_c, units)`; hidden for the pass-count layer."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("thermal_legend")
        self.layer = ""
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.setSpacing(2)
        top = QHBoxLayout()
        top.setSpacing(6)
        self.title = QLabel()
        self.title.setObjectName("thermal_legend_title")
        self.title.setStyleSheet("font-weight: bold;")
        top.addWidget(self.title)
        top.addStretch(1)
        self.no_reading = _swatch("", NO_READING, "gray")
        self.no_reading.setFixedSize(20, 14)
        top.addWidget(self.no_reading)
        self.no_reading_label = QLabel("no temperature")
        top.addWidget(self.no_reading_label)
        lay.addLayout(top)
        self.bar = ScaleBar()
        lay.addWidget(self.bar)
        self.swatches_box = QWidget()
        self.swatches = QHBoxLayout(self.swatches_box)
        self.swatches.setContentsMargins(0, 0, 0, 0)
        self.swatches.setSpacing(6)
        self.swatch_labels: list[QLabel] = []
        lay.addWidget(self.swatches_box)

    @property
    def ticks(self) -> list[tuple[float, str]]:
        return self.bar.ticks

    @property
    def cessation_text(self) -> str:
        return self.bar.cessation_text

    def show_layer(
        self, layer: str, lo_c: float, hi_c: float, cessation_c: float, units: str
    ) -> None:
        self.layer = layer
        unit = U.temperature_unit(units)
        cess = U.format_temperature(cessation_c, units)
        if layer == BELOW:
            self.title.setText(f"Passes below cessation ({cess}):")
            self.bar.hide()
            self._fill_swatches()
            self.swatches_box.show()
            self.bar.set_scale(lo_c, hi_c, cessation_c, units)  # keeps cessation_text
        else:
            self.title.setText(f"{LAYER_LABELS.get(layer, layer)} ({unit}, surface)")
            self.swatches_box.hide()
            self.bar.set_scale(lo_c, hi_c, cessation_c, units)
            self.bar.show()

    def _fill_swatches(self) -> None:
        while self.swatches.count():
            item = self.swatches.takeAt(0)
            w = item.widget()
            if w is not None:
                w.hide()
                w.setParent(None)
        self.swatch_labels = []
        for count, text, rgb in below_classes():
            sw = _swatch(text, rgb, "gray")
            sw.setObjectName(f"below_swatch_{count}")
            self.swatches.addWidget(sw)
            label = QLabel("not flagged" if count == 0 else ("passes" if count > 1 else "pass"))
            self.swatch_labels.append(label)
            self.swatches.addWidget(label)
        self.swatches.addStretch(1)


def colour_of(label: QLabel) -> QColor:
    """The background colour a swatch was given (tests)."""
    sheet = label.styleSheet()
    start = sheet.index("rgb(") + 4
    r, g, b = (int(v) for v in sheet[start : sheet.index(")", start)].split(","))
    return QColor(r, g, b)
