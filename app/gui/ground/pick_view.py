"""Widgets for picking points on a frame: the image canvas with draggable handles, and a
magnifier that shows the pixels around the cursor or the handle being placed.

The canvas shows either the raw frame or its undistorted version; picks are always stored in
RAW pixel coordinates (what the ground-plane core expects) and converted for display through
two functions the owner supplies (`to_display`, `from_display`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from PySide6.QtCore import QPointF, QRectF, Qt, Signal
from PySide6.QtGui import (
    QColor,
    QFont,
    QImage,
    QKeyEvent,
    QMouseEvent,
    QPainter,
    QPainterPath,
    QPaintEvent,
    QPen,
    QPolygonF,
)
from PySide6.QtWidgets import QSizePolicy, QWidget

PICK_LABELS = ("NL", "NR", "FR", "FL")
PICK_COLOURS = ("#ff5050", "#ffb000", "#40d0ff", "#60ff60")
HANDLE_RADIUS = 7  # screen pixels
HIT_RADIUS = 11


def grey_to_qimage(image: np.ndarray) -> QImage:
    """A uint8 grey or BGR numpy image as a QImage that owns a copy of the data."""
    img = np.ascontiguousarray(image)
    h, w = img.shape[:2]
    if img.ndim == 2:
        q = QImage(img.data, w, h, img.strides[0], QImage.Format.Format_Grayscale8)
    else:
        rgb = np.ascontiguousarray(img[:, :, ::-1])
        q = QImage(rgb.data, w, h, rgb.strides[0], QImage.Format.Format_RGB888)
        return q.copy()
    return q.copy()


def _identity(points: np.ndarray) -> np.ndarray:
    return np.asarray(points, dtype=np.float64).reshape(-1, 2)


class PickCanvas(QWidget):
    """Shows a frame; click to place the picks in order, drag a handle to refine it."""

    picks_changed = Signal()  # while placing or dragging
    picks_edited = Signal()  # a pick was placed or a drag ended
    focus_moved = Signal(float, float)  # display image coordinates for the magnifier

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setMouseTracking(True)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setMinimumSize(320, 240)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.image: np.ndarray | None = None  # what is displayed (raw or undistorted)
        self._qimage: QImage | None = None
        self.picks: list[np.ndarray] = []  # RAW pixels
        self.selected: int | None = None
        self._dragging: int | None = None
        self.to_display: Callable[[np.ndarray], np.ndarray] = _identity
        self.from_display: Callable[[np.ndarray], np.ndarray] = _identity
        # overlays in display coordinates
        self.horizon_polyline: np.ndarray | None = None
        self.sky_row: int | None = None
        self.ground_row: int | None = None
        self.placeholder = "No frame yet: choose a source and press Start, or load an image."
        self.focus: tuple[float, float] | None = None

    # ------------------------------------------------------------------ content
    def set_image(self, image: np.ndarray | None) -> None:
        self.image = image
        self._qimage = grey_to_qimage(image) if image is not None else None
        self.update()

    def set_picks(self, raw_points) -> None:
        pts = [] if raw_points is None else [np.array(p, dtype=np.float64) for p in raw_points]
        self.picks = pts[:4]
        self.selected = None
        self.update()
        self.picks_changed.emit()

    def picks_array(self) -> np.ndarray:
        return np.array(self.picks, dtype=np.float64).reshape(-1, 2)

    def clear_picks(self) -> None:
        self.set_picks([])
        self.picks_edited.emit()

    def undo_pick(self) -> None:
        if self.picks:
            self.picks.pop()
            self.selected = None
            self.update()
            self.picks_changed.emit()
            self.picks_edited.emit()

    def set_overlays(self, horizon_polyline=None, sky_row=None, ground_row=None) -> None:
        self.horizon_polyline = horizon_polyline
        self.sky_row = sky_row
        self.ground_row = ground_row
        self.update()

    def display_picks(self) -> np.ndarray:
        if not self.picks:
            return np.zeros((0, 2))
        return self.to_display(self.picks_array())

    # ------------------------------------------------------------------ geometry
    def _layout(self) -> tuple[float, float, float]:
        """(scale, x offset, y offset) of the image inside the widget."""
        if self.image is None:
            return 1.0, 0.0, 0.0
        h, w = self.image.shape[:2]
        scale = min(self.width() / w, self.height() / h)
        return scale, (self.width() - w * scale) / 2.0, (self.height() - h * scale) / 2.0

    def image_to_widget(self, u: float, v: float) -> QPointF:
        s, ox, oy = self._layout()
        return QPointF(ox + (u + 0.5) * s, oy + (v + 0.5) * s)

    def widget_to_image(self, x: float, y: float) -> tuple[float, float]:
        s, ox, oy = self._layout()
        return (x - ox) / s - 0.5, (y - oy) / s - 0.5

    def _inside(self, u: float, v: float) -> bool:
        if self.image is None:
            return False
        h, w = self.image.shape[:2]
        return -0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5

    def _hit(self, x: float, y: float) -> int | None:
        best, best_d = None, HIT_RADIUS
        for i, (u, v) in enumerate(self.display_picks()):
            p = self.image_to_widget(u, v)
            d = float(np.hypot(p.x() - x, p.y() - y))
            if d <= best_d:
                best, best_d = i, d
        return best

    # ------------------------------------------------------------------ mouse & keys
    def mousePressEvent(self, event: QMouseEvent) -> None:  # noqa: N802 - Qt's name
        if self.image is None or event.button() != Qt.MouseButton.LeftButton:
            return
        pos = event.position()
        hit = self._hit(pos.x(), pos.y())
        if hit is not None:
            self._dragging = hit
            self.selected = hit
        else:
            u, v = self.widget_to_image(pos.x(), pos.y())
            if len(self.picks) < 4 and self._inside(u, v):
                self.add_pick_display(u, v)
                self._dragging = len(self.picks) - 1
        self._move_focus(pos.x(), pos.y())
        self.update()

    def add_pick_display(self, u: float, v: float) -> None:
        raw = self.from_display(np.array([[u, v]]))[0]
        self.picks.append(raw)
        self.selected = len(self.picks) - 1
        self.update()
        self.picks_changed.emit()

    def mouseMoveEvent(self, event: QMouseEvent) -> None:  # noqa: N802
        pos = event.position()
        if self._dragging is not None and self.image is not None:
            h, w = self.image.shape[:2]
            u, v = self.widget_to_image(pos.x(), pos.y())
            u = min(max(u, -0.5), w - 0.5)
            v = min(max(v, -0.5), h - 0.5)
            self.picks[self._dragging] = self.from_display(np.array([[u, v]]))[0]
            self.picks_changed.emit()
            self.update()
        self._move_focus(pos.x(), pos.y())

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:  # noqa: N802
        if self._dragging is not None:
            self._dragging = None
            self.picks_edited.emit()

    def keyPressEvent(self, event: QKeyEvent) -> None:  # noqa: N802
        """Arrow keys nudge the selected handle: 1 px, or 0.1 px with Shift."""
        steps = {
            Qt.Key.Key_Left: (-1, 0),
            Qt.Key.Key_Right: (1, 0),
            Qt.Key.Key_Up: (0, -1),
            Qt.Key.Key_Down: (0, 1),
        }
        key = Qt.Key(event.key())
        if self.selected is not None and key in steps and self.selected < len(self.picks):
            step = 0.1 if event.modifiers() & Qt.KeyboardModifier.ShiftModifier else 1.0
            du, dv = steps[key]
            disp = self.to_display(self.picks_array()[[self.selected]])[0]
            disp = disp + np.array([du * step, dv * step])
            self.picks[self.selected] = self.from_display(disp[None, :])[0]
            self.picks_changed.emit()
            self.picks_edited.emit()
            self.focus = (float(disp[0]), float(disp[1]))
            self.focus_moved.emit(*self.focus)
            self.update()
            return
        if key == Qt.Key.Key_Tab and self.picks:
            self.selected = 0 if self.selected is None else (self.selected + 1) % len(self.picks)
            self.update()
            return
        super().keyPressEvent(event)

    def _move_focus(self, x: float, y: float) -> None:
        if self._dragging is not None and self._dragging < len(self.picks):
            u, v = self.to_display(self.picks_array()[[self._dragging]])[0]
        else:
            u, v = self.widget_to_image(x, y)
        if self._inside(u, v):
            self.focus = (float(u), float(v))
            self.focus_moved.emit(self.focus[0], self.focus[1])

    def leaveEvent(self, event) -> None:  # noqa: N802
        if self.selected is not None and self.selected < len(self.picks):
            u, v = self.display_picks()[self.selected]
            self.focus = (float(u), float(v))
            self.focus_moved.emit(self.focus[0], self.focus[1])
        super().leaveEvent(event)

    # ------------------------------------------------------------------ painting
    def paintEvent(self, event: QPaintEvent) -> None:  # noqa: N802
        p = QPainter(self)
        p.fillRect(self.rect(), QColor("#202020"))
        if self._qimage is None:
            p.setPen(QColor("#c0c0c0"))
            p.drawText(self.rect(), Qt.AlignmentFlag.AlignCenter | Qt.TextFlag.TextWordWrap,
                       self.placeholder)  # fmt: skip
            return
        s, ox, oy = self._layout()
        h, w = self.image.shape[:2]
        p.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform, s < 2.0)
        p.drawImage(QRectF(ox, oy, w * s, h * s), self._qimage)
        p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        draw_overlays(p, self, w)

    def grab_overlay_image(self) -> QImage:
        return self.grab().toImage()


def draw_overlays(p: QPainter, view, image_width: int, labels: bool = True) -> None:
    """Horizon, suggested rows and the picks, for a view with `image_to_widget`."""
    font = QFont(p.font())
    font.setBold(True)
    p.setFont(font)
    if view.sky_row is not None:
        _row_line(p, view, view.sky_row, image_width, "#4aa3ff", "sky above" if labels else "")
    if view.ground_row is not None:
        _row_line(
            p, view, view.ground_row, image_width, "#3ed16a", "ground below" if labels else ""
        )
    if view.horizon_polyline is not None and len(view.horizon_polyline) > 1:
        pen = QPen(QColor("#ff8c00"), 1.6, Qt.PenStyle.DashLine)
        p.setPen(pen)
        path = QPainterPath()
        first = True
        for u, v in view.horizon_polyline:
            pt = view.image_to_widget(u, v)
            if first:
                path.moveTo(pt)
                first = False
            else:
                path.lineTo(pt)
        p.drawPath(path)
        if labels:
            u, v = view.horizon_polyline[0]
            pt = view.image_to_widget(u, v)
            p.drawText(QPointF(pt.x() + 4, pt.y() - 4), "horizon")
    pts = view.display_picks()
    if len(pts):
        poly = QPolygonF([view.image_to_widget(u, v) for u, v in pts])
        p.setPen(QPen(QColor(255, 255, 0, 220), 1.5))
        if len(pts) == 4:
            p.drawPolygon(poly)
        else:
            p.drawPolyline(poly)
        for i, (u, v) in enumerate(pts):
            c = view.image_to_widget(u, v)
            colour = QColor(PICK_COLOURS[i])
            selected = getattr(view, "selected", None) == i
            p.setPen(
                QPen(QColor("white") if selected else QColor("black"), 2.5 if selected else 1.5)
            )
            p.setBrush(Qt.BrushStyle.NoBrush)
            p.drawEllipse(c, HANDLE_RADIUS, HANDLE_RADIUS)
            p.setPen(QPen(colour, 1.5))
            p.drawLine(
                QPointF(c.x() - HANDLE_RADIUS - 3, c.y()), QPointF(c.x() + HANDLE_RADIUS + 3, c.y())
            )
            p.drawLine(
                QPointF(c.x(), c.y() - HANDLE_RADIUS - 3), QPointF(c.x(), c.y() + HANDLE_RADIUS + 3)
            )
            if labels:
                _label(
                    p,
                    QPointF(c.x() + HANDLE_RADIUS + 2, c.y() - HANDLE_RADIUS - 2),
                    PICK_LABELS[i],
                    colour,
                )


def _row_line(p: QPainter, view, row: int, image_width: int, colour: str, text: str) -> None:
    a = view.image_to_widget(-0.5, row - 0.5)
    b = view.image_to_widget(image_width - 0.5, row - 0.5)
    p.setPen(QPen(QColor(colour), 1.4))
    p.drawLine(a, b)
    if text:
        label = f"{text} (row {row})"
        width = p.fontMetrics().horizontalAdvance(label)
        _label(p, QPointF(b.x() - width - 6, a.y() - 4), label, QColor(colour))


def _label(p: QPainter, at: QPointF, text: str, colour: QColor) -> None:
    metrics = p.fontMetrics()
    rect = metrics.boundingRect(text)
    box = QRectF(at.x() - 2, at.y() - rect.height() + 2, rect.width() + 5, rect.height() + 1)
    p.fillRect(box, QColor(0, 0, 0, 150))
    p.setPen(colour)
    p.drawText(at, text)


class Magnifier(QWidget):
    """A zoomed view of the canvas around its focus point (cursor or handle), nearest pixels."""

    def __init__(self, canvas: PickCanvas, zoom: int = 8, radius_px: int = 10, parent=None):
        super().__init__(parent)
        self.canvas = canvas
        self.zoom = zoom
        self.radius_px = radius_px
        side = (2 * radius_px + 1) * zoom
        self.setFixedSize(side, side + 18)
        canvas.focus_moved.connect(lambda *_: self.update())
        canvas.picks_changed.connect(self.update)
        self.sky_row = self.ground_row = None
        self.horizon_polyline = None
        self.selected = None

    # the overlay helper's view protocol, in magnifier coordinates
    def _origin(self) -> tuple[float, float]:
        u, v = self.canvas.focus or (0.0, 0.0)
        return round(u) - self.radius_px, round(v) - self.radius_px

    def image_to_widget(self, u: float, v: float) -> QPointF:
        u0, v0 = self._origin()
        return QPointF((u - u0 + 0.5) * self.zoom, (v - v0 + 0.5) * self.zoom)

    def display_picks(self) -> np.ndarray:
        return self.canvas.display_picks()

    def paintEvent(self, event: QPaintEvent) -> None:  # noqa: N802
        p = QPainter(self)
        side = (2 * self.radius_px + 1) * self.zoom
        p.fillRect(self.rect(), QColor("#101010"))
        img = self.canvas.image
        if img is None or self.canvas.focus is None:
            p.setPen(QColor("#a0a0a0"))
            p.drawText(QRectF(0, 0, side, side), Qt.AlignmentFlag.AlignCenter, "magnifier")
            return
        u0, v0 = self._origin()
        h, w = img.shape[:2]
        n = 2 * self.radius_px + 1
        patch = np.zeros((n, n) + img.shape[2:], dtype=np.uint8)
        ys, xs = slice(max(v0, 0), min(v0 + n, h)), slice(max(u0, 0), min(u0 + n, w))
        if ys.start < ys.stop and xs.start < xs.stop:
            patch[ys.start - v0 : ys.stop - v0, xs.start - u0 : xs.stop - u0] = img[ys, xs]
        p.drawImage(QRectF(0, 0, side, side), grey_to_qimage(patch))
        p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        self.selected = self.canvas.selected
        self.sky_row, self.ground_row = self.canvas.sky_row, self.canvas.ground_row
        self.horizon_polyline = self.canvas.horizon_polyline
        p.setClipRect(QRectF(0, 0, side, side))
        draw_overlays(p, self, w, labels=False)
        # crosshair on the focus point
        fu, fv = self.canvas.focus
        c = self.image_to_widget(fu, fv)
        p.setPen(QPen(QColor(255, 255, 255, 160), 1, Qt.PenStyle.DotLine))
        p.drawLine(QPointF(c.x(), 0), QPointF(c.x(), side))
        p.drawLine(QPointF(0, c.y()), QPointF(side, c.y()))
        p.setClipping(False)
        p.setPen(QColor("#e0e0e0"))
        p.drawText(
            QRectF(0, side, side, 18),
            Qt.AlignmentFlag.AlignCenter,
            f"x{self.zoom}  u {fu:.1f}  v {fv:.1f} px",
        )
