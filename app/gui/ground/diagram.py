"""A small top-down sketch that explains the ground-plane inputs W, d1, d2, d3 and the pick
order NL, NR, FR, FL (drawn with QPainter, so it scales and needs no image file). Its paper,
ink and dimension colours follow night mode."""

from __future__ import annotations

from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import QColor, QFont, QPainter, QPaintEvent, QPen, QPolygonF
from PySide6.QtWidgets import QSizePolicy, QWidget

from app.gui import theme
from app.gui.ground.pick_view import PICK_COLOURS, PICK_LABELS

# paper, ink (text), dimension lines, the text boxes' background
DAY_INKS = ("#f6f6f2", "#101010", "#b00000", QColor(255, 255, 255, 210))
NIGHT_INKS = ("#2a2c30", "#d8dbe0", "#ff7b7b", QColor(30, 31, 34, 210))


class GroundDiagram(QWidget):
    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setMinimumSize(220, 200)
        self.setSizePolicy(QSizePolicy.Policy.Preferred, QSizePolicy.Policy.Preferred)
        self.setToolTip(
            "Seen from above. W: lane (mat) width. d1: from the camera sideways to the LEFT mat "
            "edge. d2: from the point on the road under the camera forward to the rectangle's "
            "near side. d3: the rectangle's length along the road. Pick the corners in the "
            "order NL, NR, FR, FL."
        )
        theme.notifier().changed.connect(self.update)

    def paintEvent(self, event: QPaintEvent) -> None:  # noqa: N802 - Qt's name
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        draw_ground_diagram(p, QRectF(self.rect()))


def _arrow(p: QPainter, a: QPointF, b: QPointF, text: str, text_at: QPointF, box: QColor) -> None:
    p.drawLine(a, b)
    for tip, tail in ((a, b), (b, a)):
        d = QPointF(tail.x() - tip.x(), tail.y() - tip.y())
        length = max((d.x() ** 2 + d.y() ** 2) ** 0.5, 1e-6)
        ux, uy = d.x() / length * 6, d.y() / length * 6
        p.drawLine(tip, QPointF(tip.x() + ux - uy * 0.5, tip.y() + uy + ux * 0.5))
        p.drawLine(tip, QPointF(tip.x() + ux + uy * 0.5, tip.y() + uy - ux * 0.5))
    pen = p.pen()
    rect = p.fontMetrics().boundingRect(text)
    p.fillRect(
        QRectF(text_at.x() - 2, text_at.y() - rect.height() + 3, rect.width() + 4, rect.height()),
        box,
    )
    p.setPen(pen)
    p.drawText(text_at, text)


def draw_ground_diagram(p: QPainter, rect: QRectF, night: bool | None = None) -> None:
    paper, ink, dims, box = (
        NIGHT_INKS if (theme.is_night() if night is None else night) else (DAY_INKS)
    )
    p.fillRect(rect, QColor(paper))
    w, h = rect.width(), rect.height()
    x0, y0 = rect.left(), rect.top()
    font = QFont(p.font())
    font.setPointSizeF(max(7.0, min(w, h) / 26))
    p.setFont(font)
    # lane (mat) between two edges
    left, right = x0 + w * 0.30, x0 + w * 0.80
    top, bottom = y0 + h * 0.06, y0 + h * 0.97
    p.fillRect(QRectF(left, top, right - left, bottom - top), QColor("#55585c"))
    p.setPen(QPen(QColor("#202020"), 2))
    p.drawLine(QPointF(left, top), QPointF(left, bottom))
    p.drawLine(QPointF(right, top), QPointF(right, bottom))
    # the picked rectangle
    near, far = y0 + h * 0.58, y0 + h * 0.20
    corners = [QPointF(left, near), QPointF(right, near), QPointF(right, far), QPointF(left, far)]
    p.setPen(QPen(QColor("#ffe000"), 2))
    p.drawPolygon(QPolygonF(corners))
    for i, c in enumerate(corners):
        p.setPen(QPen(QColor("black"), 1))
        p.setBrush(QColor(PICK_COLOURS[i]))
        p.drawEllipse(c, 4.5, 4.5)
        dx = -30 if i in (0, 3) else 8
        p.setPen(QColor(ink))  # the labels stand on the paper beside the lane
        p.drawText(QPointF(c.x() + dx, c.y() + (14 if i < 2 else -6)), PICK_LABELS[i])
    p.setBrush(Qt.BrushStyle.NoBrush)
    # the roller, with the camera on its front edge
    cam = QPointF(x0 + w * 0.47, y0 + h * 0.86)
    p.setPen(QPen(QColor("#1060c0"), 1.5))
    p.setBrush(QColor("#9cc4f0"))
    p.drawRect(QRectF(cam.x() - w * 0.09, cam.y(), w * 0.18, h * 0.07))
    p.setBrush(QColor("#1060c0"))
    p.drawEllipse(cam, 3.5, 3.5)
    p.setBrush(Qt.BrushStyle.NoBrush)
    p.setPen(QColor("white"))
    p.drawText(QPointF(cam.x() + w * 0.10, cam.y() + h * 0.06), "camera")
    # dimensions
    p.setPen(QPen(QColor(dims), 1.2))
    yw = y0 + h * 0.12
    _arrow(
        p, QPointF(left, yw), QPointF(right, yw), "W", QPointF((left + right) / 2 - 5, yw - 3), box
    )
    yd1 = cam.y()
    _arrow(
        p,
        QPointF(left, yd1),
        QPointF(cam.x(), yd1),
        "d1",
        QPointF((left + cam.x()) / 2 - 6, yd1 - 4),
        box,
    )
    xd = cam.x()
    p.setPen(QPen(QColor(dims), 1.2, Qt.PenStyle.DotLine))
    p.drawLine(QPointF(left - 10, near), QPointF(left, near))
    p.setPen(QPen(QColor(dims), 1.2))
    _arrow(
        p,
        QPointF(xd, cam.y()),
        QPointF(xd, near),
        "d2",
        QPointF(xd + 4, (cam.y() + near) / 2 + 4),
        box,
    )
    xd3 = left - w * 0.12
    p.setPen(QPen(QColor(dims), 1.0, Qt.PenStyle.DotLine))
    p.drawLine(QPointF(xd3, near), QPointF(left, near))
    p.drawLine(QPointF(xd3, far), QPointF(left, far))
    p.setPen(QPen(QColor(dims), 1.2))
    _arrow(
        p,
        QPointF(xd3, near),
        QPointF(xd3, far),
        "d3",
        QPointF(xd3 - w * 0.12, (near + far) / 2),
        box,
    )
    p.setPen(QColor(ink))
    p.drawText(QPointF(x0 + 4, y0 + h * 0.99), "forward is up")
    p.drawText(QPointF(x0 + 4, y0 + h * 0.99 - p.fontMetrics().height()), "top view,")


def render_diagram_png(path, width: int = 440, height: int = 400) -> bool:
    """Draw the diagram into a PNG (resources/help/ground-diagram.png is made with this)."""
    from PySide6.QtGui import QImage

    image = QImage(width, height, QImage.Format.Format_ARGB32)
    image.fill(QColor("white"))
    p = QPainter(image)
    p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
    draw_ground_diagram(p, QRectF(0, 0, width, height), night=False)
    p.end()
    return image.save(str(path))
