"""The results panel of the calibration form: verdict, intrinsics, per-view errors, coverage map.

The per-view table lists every view offered: its RMS error and a note. Bad views (much worse
than the others, with the likely reason: ordering, blur or detection), views the calibration left
out (with why) and views without the whole pattern are on a red background. A Remove cell per
row emits `remove_requested(name)` and the form recalibrates without that view.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QColor, QImage, QPixmap
from PySide6.QtWidgets import (
    QAbstractItemView,
    QGroupBox,
    QHeaderView,
    QLabel,
    QSplitter,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from app.core.calibration import CENTRE_LABELS, CalibrationResult
from app.core.camera import CameraModel
from app.gui.style import bad_row_background, status_colour, tone

VERDICTS = {"good": "Good", "acceptable": "Acceptable", "recalibrate": "Recalibrate"}
BAD_ROW = QColor(250, 205, 200)  # by day; theme.bad_row_background() follows night mode
NOTE_COLUMN = 2
REMOVE_COLUMN = 3


def qpixmap(rgb: np.ndarray) -> QPixmap:
    """A QPixmap (deep copy) of an RGB uint8 array."""
    rgb = np.ascontiguousarray(rgb)
    h, w = rgb.shape[:2]
    qimg = QImage(rgb.data, w, h, 3 * w, QImage.Format.Format_RGB888)
    return QPixmap.fromImage(qimg.copy())


def coverage_image(result: CalibrationResult, base_grey: np.ndarray | None) -> np.ndarray:
    """RGB picture of the coverage map over a dimmed view, with the pattern points as dots."""
    heat = result.coverage_map
    top = max(float(heat.max()), 1.0)
    colour = cv2.applyColorMap((heat / top * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)
    colour[heat == 0] = (60, 60, 60)
    w, h = result.image_width, result.image_height
    colour = cv2.resize(colour, (w, h), interpolation=cv2.INTER_NEAREST)
    if base_grey is not None and base_grey.shape[:2] == (h, w):
        colour = cv2.addWeighted(colour, 0.8, cv2.cvtColor(base_grey, cv2.COLOR_GRAY2BGR), 0.2, 0)
    step = max(1, result.pattern.point_count // 40)
    for pts in result.image_points:
        for x, y in np.asarray(pts).reshape(-1, 2)[::step]:
            cv2.circle(colour, (int(x), int(y)), max(1, w // 320), (255, 255, 255), -1)
    return cv2.cvtColor(colour, cv2.COLOR_BGR2RGB)


class ResultsPanel(QWidget):
    remove_requested = Signal(str)
    view_requested = Signal(str)

    def __init__(self) -> None:
        super().__init__()
        self._result: CalibrationResult | None = None
        self._base: np.ndarray | None = None
        layout = QVBoxLayout(self)
        layout.setContentsMargins(4, 0, 0, 0)
        self.summary = QLabel("No calibration yet.")
        self.summary.setObjectName("summary")
        self.summary.setWordWrap(True)
        self.summary.setTextFormat(Qt.TextFormat.RichText)
        self.summary.setAlignment(Qt.AlignmentFlag.AlignTop | Qt.AlignmentFlag.AlignLeft)
        self.summary.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        layout.addWidget(self.summary)

        split = QSplitter(Qt.Orientation.Vertical)
        self.table = QTableWidget(0, 4)
        self.table.setObjectName("per_view_table")
        self.table.setHorizontalHeaderLabels(["View", "RMS (px)", "Note", ""])
        self.table.verticalHeader().setVisible(False)
        self.table.verticalHeader().setDefaultSectionSize(24)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(0, QHeaderView.ResizeMode.ResizeToContents)
        header.setSectionResizeMode(1, QHeaderView.ResizeMode.ResizeToContents)
        header.setSectionResizeMode(NOTE_COLUMN, QHeaderView.ResizeMode.Stretch)
        header.setSectionResizeMode(REMOVE_COLUMN, QHeaderView.ResizeMode.ResizeToContents)
        self.table.cellClicked.connect(self.cell_clicked)
        split.addWidget(self.table)
        box = QGroupBox("Coverage of the image")
        bl = QVBoxLayout(box)
        bl.setContentsMargins(4, 4, 4, 4)
        self.coverage_label = QLabel()
        self.coverage_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.coverage_label.setMinimumSize(240, 150)
        self.coverage_text = QLabel("")
        self.coverage_text.setWordWrap(True)
        bl.addWidget(self.coverage_label, 1)
        bl.addWidget(self.coverage_text)
        split.addWidget(box)
        split.setSizes([330, 300])
        layout.addWidget(split, 1)
        self.clear()

    # ----------------------------------------------------------------- events
    def cell_clicked(self, row: int, column: int) -> None:
        item = self.table.item(row, 0)
        if item is None:
            return
        if column == REMOVE_COLUMN:
            self.remove_requested.emit(item.text())
        else:
            self.view_requested.emit(item.text())

    def resizeEvent(self, event) -> None:  # noqa: N802 (Qt name)
        super().resizeEvent(event)
        self.refresh_coverage()

    # ----------------------------------------------------------------- content
    def clear(self) -> None:
        self._result = None
        self.summary.setText("No calibration yet.")
        self.table.setRowCount(0)
        self.coverage_label.clear()
        self.coverage_label.setText("The coverage map appears after a calibration.")
        self.coverage_text.setText("")

    def show_result(self, result: CalibrationResult | None, base_grey: np.ndarray | None) -> None:
        if result is None:
            self.clear()
            return
        self._result, self._base = result, base_grey
        self.summary.setText(self._summary_html(result))
        self._fill_table(result)
        self.refresh_coverage()

    def show_loaded(self, cam: CameraModel, path: Path) -> None:
        self.clear()
        err = cam.avg_reprojection_error
        extra = cam.extra
        per_view = extra.get("per_view_errors")
        per_view = np.ravel(per_view) if per_view is not None else np.zeros(0)
        fov = cam.fov_deg()
        lines = [
            f"<span style='font-size:14pt; font-weight:600'>Loaded {path.name}</span>",
            f"Camera: {cam.camera_name or '(no name)'}; {cam.image_width} x {cam.image_height} px",
            f"RMS error: {err:.3f} px"
            if np.isfinite(err)
            else "RMS error: not recorded (nominal model)",
            f"fx {cam.fx:.2f} px, fy {cam.fy:.2f} px, cx {cam.cx:.2f} px, cy {cam.cy:.2f} px",
            "Distortion: " + ", ".join(f"{v:.4f}" for v in cam.distortion_coefficients.ravel()),
            f"Field of view: {fov[0]:.1f}° x {fov[1]:.1f}°",
        ]
        if extra.get("pattern"):
            lines.append(f"Pattern: {extra['pattern']}")
        if extra.get("calibration_date"):
            lines.append(f"Calibrated: {extra['calibration_date']}")
        if per_view.size:
            lines.append(
                f"{per_view.size} views, per-view RMS {per_view.min():.3f}–{per_view.max():.3f} px"
            )
        self.summary.setText("<br>".join(lines))

    def refresh_coverage(self) -> None:
        result = self._result
        if result is None or result.coverage_map is None:
            return
        pix = qpixmap(coverage_image(result, self._base))
        self.coverage_label.setPixmap(
            pix.scaled(
                max(self.coverage_label.width(), 1),
                max(self.coverage_label.height(), 1),
                Qt.AspectRatioMode.KeepAspectRatio,
                Qt.TransformationMode.SmoothTransformation,
            )
        )
        top = int(max(float(result.coverage_map.max()), 1.0))
        missing = result.uncovered_regions
        todo = (
            f"No view reached the {', '.join(missing)}: add views with the pattern there."
            if missing
            else "Every part of the image was reached."
        )
        self.coverage_text.setText(
            f"The pattern covered {result.coverage_pct:.0f} % of the image. Colour: how many views "
            f"covered each part (dark grey none, bright yellow {top}). {todo}"
        )

    # ----------------------------------------------------------------- pieces
    @staticmethod
    def _summary_html(result: CalibrationResult) -> str:
        colour = status_colour(result.quality)  # light or night
        s = result.std_intrinsics
        lines = [
            f"<span style='font-size:15pt; font-weight:600; color:{colour}'>"
            f"RMS {result.rms_px:.3f} px — {VERDICTS[result.quality]}</span>"
        ]
        if result.recommend_recalibration:
            lines.append(
                f"<b style='color:{colour}'>Recalibrate.</b> Worst views: "
                f"{', '.join(result.worst_views())}"
            )
        if result.rms_before_correction_px is not None:
            rounds = max(len(result.refine_rms_history_px) - 1, 0)
            lines.append(
                f"Centre correction ({CENTRE_LABELS.get(result.centre_method, '')}): RMS "
                f"{result.rms_before_correction_px:.3f} px before, {result.rms_px:.3f} px after "
                f"({rounds} rounds)"
            )
        skipped = len(result.skipped_views)
        lines.append(
            f"Views used: <b>{result.views_used}</b> of {result.views_total}"
            + (f" ({skipped} without the pattern skipped)" if skipped else "")
        )
        lines.append(
            f"Image: {result.image_width} x {result.image_height} px; {result.pattern.describe()}"
        )
        rows = "".join(
            f"<tr><td>{k}</td><td align='right'>{v:.2f} px</td><td>± {s.get(k, 0):.2f} px</td></tr>"
            for k, v in (("fx", result.fx), ("fy", result.fy), ("cx", result.cx), ("cy", result.cy))
        )
        lines.append(f"<table cellspacing='0' cellpadding='1'>{rows}</table>")
        d = result.distortion_coefficients.ravel()
        lines.append("Distortion k1 k2 p1 p2 k3: " + ", ".join(f"{v:.4f}" for v in d[:5]))
        lines.append("Field of view: {:.1f}° x {:.1f}°".format(*result.to_camera_model().fov_deg()))
        advice = "".join(f"<li>{a}</li>" for a in result.advice())
        lines.append(f"<ul style='margin-left:-20px'>{advice}</ul>")
        return "<br>".join(lines)

    def _fill_table(self, result: CalibrationResult) -> None:
        bad = set(result.bad_views())
        limit = result.bad_view_threshold_px()
        reasons = result.skip_reasons()
        names = list(result.view_names) + [n for n in reasons if n not in result.view_names]
        self.table.setRowCount(len(names))
        for row, name in enumerate(names):
            name_item = QTableWidgetItem(name)
            if name in result.view_names:
                err = float(result.per_view_rms_px[result.view_names.index(name)])
                err_item = QTableWidgetItem(f"{err:.3f}")
                err_item.setTextAlignment(
                    Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter
                )
                note = ""
                tip = f"{name}: RMS {err:.3f} px"
                if name in bad:
                    note = result.view_reasons.get(name, "detection")
                    tip += f" (above {limit:.2f} px: a bad view; {note})"
            else:
                found = any(d.name == name and d.found for d in result.detections)
                err_item = QTableWidgetItem("left out" if found else "no pattern")
                note = reasons[name]
                tip = f"{name}: {note}"
            note_item = QTableWidgetItem(note)
            remove = QTableWidgetItem("✕ Remove")
            remove.setForeground(QColor(tone("error")))
            for item in (name_item, err_item, note_item):
                item.setToolTip(tip)
            remove.setToolTip(f"Remove {name} and recalibrate")
            for item in (name_item, err_item, note_item, remove):
                if name in bad or name not in result.view_names:
                    item.setBackground(bad_row_background())
            self.table.setItem(row, 0, name_item)
            self.table.setItem(row, 1, err_item)
            self.table.setItem(row, NOTE_COLUMN, note_item)
            self.table.setItem(row, REMOVE_COLUMN, remove)
        # the notes wrap: a flagged view's reason is read in full, not cut off
        self.table.setWordWrap(True)
        self.table.resizeRowsToContents()
