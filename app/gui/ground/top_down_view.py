"""The top-down (bird's-eye) preview of the ground plane: the warped frame with a labelled
metric (or feet) grid and the picked rectangle, for checking that the mat edges come out
parallel and the grid cells square."""

from __future__ import annotations

import math

import numpy as np
from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import QColor, QFont, QPainter, QPaintEvent, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget

from app.core.ground import TopDownView
from app.gui.ground.pick_view import PICK_COLOURS, grey_to_qimage


class TopDownWidget(QWidget):
    """The bird's-eye preview with a labelled metric (or feet) grid and the picked rectangle."""

    def __init__(self, imperial: bool = False, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.imperial = imperial
        self.view: TopDownView | None = None
        self.rectangle_m: np.ndarray | None = None
        self.setMinimumSize(200, 300)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)

    def set_view(self, view: TopDownView | None, rectangle_m: np.ndarray | None = None) -> None:
        self.view = view
        self.rectangle_m = rectangle_m
        self._qimage = grey_to_qimage(view.image) if view is not None else None
        self.update()

    def _layout(self) -> tuple[float, float, float]:
        h, w = self.view.image.shape[:2]
        s = min((self.width() - 40) / w, (self.height() - 24) / h)
        return s, 36 + (self.width() - 40 - w * s) / 2.0, 4 + (self.height() - 24 - h * s) / 2.0

    def ground_to_widget(self, x: float, y: float) -> QPointF:
        s, ox, oy = self._layout()
        u, v = self.view.to_view(np.array([[x, y]]))[0]
        return QPointF(ox + u * s, oy + v * s)

    def paintEvent(self, event: QPaintEvent) -> None:  # noqa: N802 - Qt's name
        p = QPainter(self)
        p.fillRect(self.rect(), QColor("#202020"))
        if self.view is None:
            p.setPen(QColor("#c0c0c0"))
            p.drawText(
                self.rect(),
                Qt.AlignmentFlag.AlignCenter | Qt.TextFlag.TextWordWrap,
                "Top-down view\nappears after Compute",
            )
            return
        s, ox, oy = self._layout()
        h, w = self.view.image.shape[:2]
        p.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform, True)
        p.drawImage(QRectF(ox, oy, w * s, h * s), self._qimage)
        p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        x_min, y_max = self.view.x_min_m, self.view.y_max_m
        x_max = x_min + w / self.view.px_per_m
        y_min = y_max - h / self.view.px_per_m
        step = 0.9144 if self.imperial else 1.0  # 3 ft or 1 m
        unit = 3.0 if self.imperial else 1.0
        label_every = 5 if (y_max - y_min) / step > 12 else 2
        font = QFont(p.font())
        font.setPointSizeF(7.5)
        p.setFont(font)
        minor = QPen(QColor(0, 255, 255, 90), 1)
        major = QPen(QColor(0, 255, 255, 170), 1)
        for k in range(math.ceil(x_min / step), math.floor(x_max / step) + 1):
            x = k * step
            a, b = self.ground_to_widget(x, y_min), self.ground_to_widget(x, y_max)
            p.setPen(major if k == 0 else minor)
            p.drawLine(a, b)
        for k in range(math.ceil(y_min / step), math.floor(y_max / step) + 1):
            y = k * step
            a, b = self.ground_to_widget(x_min, y), self.ground_to_widget(x_max, y)
            p.setPen(major if k % label_every == 0 else minor)
            p.drawLine(a, b)
            if k % label_every == 0:
                p.setPen(QColor("#e0e0e0"))
                p.drawText(QPointF(2, a.y() + 3), f"{k * unit:g}")
        p.setPen(QColor("#e0e0e0"))
        units = "ft" if self.imperial else "m"
        p.drawText(
            QRectF(0, self.height() - 18, self.width(), 18),
            Qt.AlignmentFlag.AlignCenter,
            f"grid {unit:g} {units}; numbers: {units} ahead of the camera",
        )
        if self.rectangle_m is not None:
            p.setPen(QPen(QColor("#ffe000"), 1.5))
            corners = [self.ground_to_widget(x, y) for x, y in self.rectangle_m]
            for i in range(4):
                p.drawLine(corners[i], corners[(i + 1) % 4])
            for i, c in enumerate(corners):
                p.setPen(QPen(QColor(PICK_COLOURS[i]), 2))
                p.drawEllipse(c, 3, 3)
