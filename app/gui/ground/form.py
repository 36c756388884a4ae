"""The ground-plane (homography) form.

Get a frame (camera, video or image), click the four corners of a rectangle on the mat edges
(near-left, near-right, far-right, far-left), drag the handles to refine them with the magnifier,
enter the lane width and distances, and Compute: the form draws the horizon and the suggested
sky / ground rows on the frame and shows the top-down view with a metric grid, in which the mat
edges must come out parallel and the grid cells square. The alternative tab builds the plane
from the camera height and tilt. Save / Load use `calibration_files/`.

All geometry is in `app.core.ground`; this module only collects input and draws.
"""

from __future__ import annotations

import copy
import datetime as _dt
import functools
import logging
import math
import time
from pathlib import Path

import cv2
import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtGui import QFont
from PySide6.QtWidgets import (
    QApplication,
    QButtonGroup,
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QRadioButton,
    QSpinBox,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from app.core.camera import CameraModel, load_camera
from app.core.errors import RollerPathError
from app.core.ground import (
    GeometricInputs,
    GroundPlane,
    GroundPlaneError,
    PickInputs,
    ground_from_height_tilt,
    ground_from_picks,
    ground_points,
    load_ground,
    plane_warnings,
    save_ground,
    snap_picks_to_edges,
    top_down_view,
)
from app.core.paths import calibration_dir, default_calibration_file
from app.core.units import FEET_PER_METRE
from app.gui import theme
from app.gui.context import AppContext
from app.gui.errors import show_error
from app.gui.ground.diagram import GroundDiagram
from app.gui.ground.pick_view import PICK_LABELS, Magnifier, PickCanvas
from app.gui.ground.top_down_view import TopDownWidget
from app.gui.worker import GeneratorWorker

log = logging.getLogger(__name__)

IMAGE_FILTER = "Images (*.png *.jpg *.jpeg *.bmp *.tif *.tiff *.pgm *.ppm *.webp);;All files (*)"
VIDEO_FILTER = "Videos (*.avi *.mp4 *.mkv *.mov *.m4v *.wmv *.mpg *.mpeg);;All files (*)"
YAML_FILTER = "OpenCV YAML (*.yaml *.yml *.xml);;All files (*)"


# ============================================================================ small widgets
class LengthSpin(QDoubleSpinBox):
    """A length entry that shows metres or feet and always reports metres."""

    def __init__(self, value_m: float, imperial: bool, minimum_m: float = -100.0, maximum_m=200.0):
        super().__init__()
        self.imperial = imperial
        factor = FEET_PER_METRE if imperial else 1.0
        self.setDecimals(2)
        self.setRange(minimum_m * factor, maximum_m * factor)
        self.setSingleStep(0.1 if not imperial else 0.5)
        self.setSuffix(" ft" if imperial else " m")
        self.setKeyboardTracking(False)
        self._exact_m: float | None = None
        self._shown_for_exact = 0.0
        self.set_metres(value_m)

    def metres(self) -> float:
        # a value set in metres and shown rounded (e.g. in feet) keeps its exact metres until
        # the user changes the shown number
        if self._exact_m is not None and self.value() == self._shown_for_exact:
            return self._exact_m
        return self.value() / FEET_PER_METRE if self.imperial else self.value()

    def set_metres(self, value_m: float) -> None:
        self.setValue(value_m * FEET_PER_METRE if self.imperial else value_m)
        self._exact_m = float(value_m)
        self._shown_for_exact = self.value()


# ============================================================================ source reading
def preview_frames(spec: str, backend: str, realtime: bool = True):
    """Frames (grey uint8 arrays) of a camera or video for the live preview; a generator for
    GeneratorWorker. Video files are paced at their frame rate so Grab Frame can aim."""
    from app.core.frames.sources import Frame, open_source

    source = open_source(spec, backend=backend)
    try:
        period = 1.0 / source.fps if source.fps and source.fps > 0 else 1.0 / 15
        while True:
            item = source.read(timeout_s=0.3)
            if item is None:
                return
            if isinstance(item, Frame):
                yield item.image
                if realtime and not source.is_live:
                    time.sleep(period)
            else:
                yield item  # a SourceEvent: shown in the status line
    finally:
        source.close()


# ============================================================================ the form
class HomographyForm(QWidget):
    def __init__(self, ctx: AppContext, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.ctx = ctx
        self.imperial = ctx.settings.units == "imperial"
        self.setWindowTitle("Ground Plane (homography)")
        self.setObjectName("homography_form")
        self.frame: np.ndarray | None = None  # raw grey frame
        self.camera: CameraModel | None = None
        self.camera_label = ""
        self.plane: GroundPlane | None = None
        self.last_error: str | None = None
        self.saved_path: Path | None = None
        self.worker: GeneratorWorker | None = None
        self.interactive_errors = not ctx.screenshot_mode
        self._computed_once = False
        self._loading = False  # set while filling the inputs from a file or a scene
        self._build()
        calib = ctx.settings.last_calibration or str(default_calibration_file())
        self.calibration_edit.setText(calib)
        self._load_calibration(quiet=True)
        self._update_buttons()
        self.resize(1280, 780)

    # ------------------------------------------------------------------ building
    def _build(self) -> None:
        outer = QHBoxLayout(self)
        left = QVBoxLayout()
        outer.addLayout(left, 5)

        # source
        src = QHBoxLayout()
        self.source_kind = QComboBox()
        self.source_kind.addItems(["Camera", "Video", "Image"])
        self.source_kind.setCurrentIndex(2)
        self.source_kind.currentIndexChanged.connect(self._source_kind_changed)
        self.camera_index = QSpinBox()
        self.camera_index.setRange(0, 16)
        self.camera_index.setPrefix("camera ")
        self.source_path = QLineEdit()
        self.source_path.setPlaceholderText("video or image file")
        self.browse_source = QPushButton("Browse…")
        self.browse_source.clicked.connect(self._browse_source)
        self.start_button = QPushButton("Start")
        self.start_button.clicked.connect(self.start_or_stop)
        self.grab_button = QPushButton("Grab Frame")
        self.grab_button.clicked.connect(self.grab_frame)
        self.undistort_box = QCheckBox("Undistort")
        self.undistort_box.setToolTip("Show the frame as an ideal pinhole camera sees it")
        self.undistort_box.toggled.connect(self._refresh_display)
        for w in (self.source_kind, self.camera_index, self.source_path, self.browse_source):
            src.addWidget(w)
        src.setStretchFactor(self.source_path, 1)
        for w in (self.start_button, self.grab_button, self.undistort_box):
            src.addWidget(w)
        left.addLayout(src)

        self.canvas = PickCanvas()
        self.canvas.picks_changed.connect(self._picks_changed)
        self.canvas.picks_edited.connect(self._picks_edited)
        left.addWidget(self.canvas, 1)

        bottom = QHBoxLayout()
        self.magnifier = Magnifier(self.canvas)
        bottom.addWidget(self.magnifier, 0, Qt.AlignmentFlag.AlignTop)
        info = QVBoxLayout()
        self.hint = QLabel()
        self.hint.setWordWrap(True)
        info.addWidget(self.hint)
        self.picks_label = QLabel()
        self.picks_label.setObjectName("picks_label")
        self.picks_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        mono = QFont("monospace")
        mono.setStyleHint(QFont.StyleHint.Monospace)
        self.picks_label.setFont(mono)
        info.addWidget(self.picks_label)
        buttons = QHBoxLayout()
        self.undo_button = QPushButton("Undo Pick")
        self.undo_button.clicked.connect(self.canvas.undo_pick)
        self.clear_button = QPushButton("Clear Picks")
        self.clear_button.clicked.connect(self.canvas.clear_picks)
        self.snap_button = QPushButton("Snap to Edges")
        self.snap_button.setToolTip(
            "Move the picks sideways onto the mat edges (sub-pixel), keeping their places "
            "along the edges"
        )
        self.snap_button.clicked.connect(lambda: self.snap_to_edges())
        buttons.addWidget(self.undo_button)
        buttons.addWidget(self.clear_button)
        buttons.addWidget(self.snap_button)
        buttons.addStretch(1)
        info.addLayout(buttons)
        info.addStretch(1)
        self.status = QLabel()
        self.status.setObjectName("status")
        self.status.setWordWrap(True)
        info.addWidget(self.status)
        bottom.addLayout(info, 1)
        left.addLayout(bottom)

        # top-down preview
        mid = QVBoxLayout()
        title = QLabel("<b>Top-down view</b> (mat edges parallel, grid cells square?)")
        title.setWordWrap(True)
        mid.addWidget(title)
        self.top_down = TopDownWidget(self.imperial)
        mid.addWidget(self.top_down, 1)
        outer.addLayout(mid, 2)

        # inputs
        right = QVBoxLayout()
        outer.addLayout(right, 2)
        calib_box = QGroupBox("Camera calibration")
        cl = QVBoxLayout(calib_box)
        row = QHBoxLayout()
        self.calibration_edit = QLineEdit()
        self.calibration_edit.editingFinished.connect(lambda: self._load_calibration())
        browse_cal = QPushButton("Browse…")
        browse_cal.clicked.connect(self._browse_calibration)
        row.addWidget(self.calibration_edit, 1)
        row.addWidget(browse_cal)
        cl.addLayout(row)
        self.calibration_info = QLabel()
        self.calibration_info.setWordWrap(True)
        cl.addWidget(self.calibration_info)
        right.addWidget(calib_box)

        self.tabs = QTabWidget()
        picks_tab = QWidget()
        pl = QVBoxLayout(picks_tab)
        form = QFormLayout()
        imp = self.imperial
        self.lane_width = LengthSpin(3.6, imp, 0.0, 50.0)
        self.d1 = LengthSpin(1.2, imp, -50.0, 50.0)
        self.d2 = LengthSpin(8.0, imp, 0.0, 200.0)
        self.d3 = LengthSpin(10.0, imp, 0.0, 200.0)
        form.addRow("Lane width W:", self.lane_width)
        form.addRow("d1 (camera → left edge):", self.d1)
        form.addRow("d2 (camera → near side):", self.d2)
        form.addRow("d3 (rectangle length):", self.d3)
        pl.addLayout(form)
        self.diagram = GroundDiagram()
        pl.addWidget(self.diagram, 1)
        self.tabs.addTab(picks_tab, "Four picks")

        geo_tab = QWidget()
        gl = QFormLayout(geo_tab)
        self.height_spin = LengthSpin(2.8, imp, 0.0, 20.0)
        self.tilt = QDoubleSpinBox()
        self.tilt.setRange(0.0, 89.0)
        self.tilt.setDecimals(2)
        self.tilt.setSuffix(" °")
        self.tilt.setValue(9.0)
        self.distance = LengthSpin(17.7, imp, 0.0, 500.0)
        self.use_tilt = QRadioButton("tilt down from horizontal")
        self.use_distance = QRadioButton("distance D where the optical axis meets the road")
        self.use_tilt.setChecked(True)
        group = QButtonGroup(geo_tab)
        group.addButton(self.use_tilt)
        group.addButton(self.use_distance)
        gl.addRow("Camera height H:", self.height_spin)
        gl.addRow(self.use_tilt)
        gl.addRow("Tilt:", self.tilt)
        gl.addRow(self.use_distance)
        gl.addRow("Distance D:", self.distance)
        note = QLabel(
            "A camera with no roll or pan, its foot point (on the road under it) the origin. "
            "Use when the mat edges are not visible; picks are usually more accurate."
        )
        note.setWordWrap(True)
        gl.addRow(note)
        self.tabs.addTab(geo_tab, "Height + tilt")
        right.addWidget(self.tabs, 1)

        self.compute_button = QPushButton("Compute")
        self.compute_button.setObjectName("compute")
        self.compute_button.setMinimumHeight(34)
        self.compute_button.clicked.connect(lambda: self.compute())
        right.addWidget(self.compute_button)
        self.result = QLabel("Not computed yet.")
        self.result.setObjectName("result")
        self.result.setWordWrap(True)
        self.result.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        right.addWidget(self.result)
        files = QHBoxLayout()
        self.save_button = QPushButton("Save…")
        self.save_button.clicked.connect(self._save_dialog)
        self.load_button = QPushButton("Load…")
        self.load_button.clicked.connect(self._load_dialog)
        files.addWidget(self.save_button)
        files.addWidget(self.load_button)
        right.addLayout(files)
        for spin in (self.lane_width, self.d1, self.d2, self.d3, self.height_spin, self.distance):
            spin.valueChanged.connect(self._inputs_changed)
        self.tilt.valueChanged.connect(self._inputs_changed)
        self.use_tilt.toggled.connect(self._inputs_changed)
        self.tabs.currentChanged.connect(self._inputs_changed)
        self._source_kind_changed()
        self._picks_changed()

    # ------------------------------------------------------------------ messages
    def _fail(self, title: str, message: str, modal: bool = True) -> None:
        self.last_error = message
        theme.set_tone(self.status, "error")
        self.status.setText(message)
        if modal and self.interactive_errors:
            show_error(self, title, message)

    def _ok(self, message: str) -> None:
        self.last_error = None
        theme.set_tone(self.status, "ok")
        self.status.setText(message)

    # ------------------------------------------------------------------ calibration
    def _browse_calibration(self) -> None:
        start = str(Path(self.calibration_edit.text()).parent) or str(calibration_dir())
        path, _ = QFileDialog.getOpenFileName(self, "Camera calibration", start, YAML_FILTER)
        if path:
            self.calibration_edit.setText(path)
            self._load_calibration()

    def _load_calibration(self, quiet: bool = False) -> bool:
        text = self.calibration_edit.text().strip()
        try:
            camera = load_camera(text)
        except RollerPathError as exc:
            self.camera = None
            self.calibration_info.setText("No calibration loaded.")
            self._fail("Calibration", str(exc), modal=not quiet)
            return False
        self.set_camera(camera, Path(text).name)
        self.ctx.settings.last_calibration = text
        return True

    def set_camera(self, camera: CameraModel, label: str) -> None:
        self.camera = camera
        self.camera_label = label
        hf, vf = camera.fov_deg()
        dist = "with lens distortion" if camera.has_distortion else "no distortion"
        name = f"{camera.camera_name}: " if camera.camera_name else ""
        self.calibration_info.setText(
            f"{name}{camera.image_width}x{camera.image_height} px, {hf:.1f}°x{vf:.1f}° field of "
            f"view, {dist}."
        )
        self._check_sizes()
        self._refresh_display()
        if self.camera is not None and hasattr(self, "tabs"):
            self._inputs_changed()

    def _check_sizes(self) -> bool:
        if self.camera is None or self.frame is None:
            return True
        h, w = self.frame.shape[:2]
        if (w, h) != self.camera.image_size:
            self._fail(
                "Calibration",
                f"The frame is {w}x{h} pixels but the calibration is for "
                f"{self.camera.image_width}x{self.camera.image_height}. Load the calibration of "
                "this camera.",
                modal=False,
            )
            return False
        return True

    # ------------------------------------------------------------------ sources
    def _source_kind_changed(self) -> None:
        kind = self.source_kind.currentText()
        self.camera_index.setVisible(kind == "Camera")
        self.source_path.setVisible(kind != "Camera")
        self.browse_source.setVisible(kind != "Camera")
        self.start_button.setText("Load" if kind == "Image" else "Start")
        self._update_buttons()

    def _browse_source(self) -> None:
        kind = self.source_kind.currentText()
        flt = IMAGE_FILTER if kind == "Image" else VIDEO_FILTER
        path, _ = QFileDialog.getOpenFileName(self, f"Open {kind.lower()}", "", flt)
        if path:
            self.source_path.setText(path)
            if kind == "Image":
                self.load_image(path)

    def load_image(self, path: str | Path) -> bool:
        from app.core.frames.sources import to_grey_u8

        path = Path(path)
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED) if path.is_file() else None
        if img is None:
            self._fail("Image", f"Could not read the image {path}: missing or not an image file.")
            return False
        try:
            self.set_frame(to_grey_u8(img))
        except RollerPathError as exc:
            self._fail("Image", str(exc))
            return False
        self._ok(f"Loaded {path.name}. Click the four picks: NL, NR, FR, FL.")
        return True

    def start_or_stop(self) -> None:
        if self.worker is not None:
            self.stop_source()
            return
        kind = self.source_kind.currentText()
        if kind == "Image":
            self.load_image(self.source_path.text().strip())
            return
        spec = str(self.camera_index.value()) if kind == "Camera" else self.source_path.text()
        if not spec.strip():
            self._fail("Source", "Choose a video file first (Browse…).")
            return
        self.worker = GeneratorWorker(
            preview_frames, spec.strip(), self.ctx.settings.camera_backend
        )
        self.worker.yielded.connect(self._on_source_item)
        self.worker.errored.connect(lambda exc: self._fail("Source", str(exc)))
        self.worker.done.connect(self._on_source_done)
        self.worker.start()
        self.start_button.setText("Stop")
        self._ok(f"Showing {spec}. Press Grab Frame to pick on the current frame.")
        self._update_buttons()

    def _on_source_item(self, item) -> None:
        if isinstance(item, np.ndarray):
            self.set_frame(item, keep_message=True)
        else:
            kind = getattr(item, "kind", "")
            if kind and kind != "idle":
                self.status.setText(f"Source {kind}: {getattr(item, 'message', '')}")

    def _on_source_done(self) -> None:
        worker, self.worker = self.worker, None
        if worker is not None:
            worker.wait(2000)
            worker.deleteLater()
        self._source_kind_changed()
        self._update_buttons()

    def stop_source(self) -> None:
        if self.worker is not None:
            worker = self.worker
            worker.stop_and_wait(3000)
            self._on_source_done()

    def grab_frame(self) -> None:
        self.stop_source()
        if self.frame is None:
            self._fail("Grab Frame", "No frame to grab: start the camera or video first.")
            return
        self._ok("Frame grabbed. Click the four picks: NL, NR, FR, FL.")

    def closeEvent(self, event) -> None:  # noqa: N802 - Qt's name
        self.stop_source()
        super().closeEvent(event)

    # ------------------------------------------------------------------ frame & display
    def set_frame(self, image: np.ndarray, keep_message: bool = False) -> None:
        self.frame = np.ascontiguousarray(image)
        if not keep_message:
            self._check_sizes()
        self._refresh_display()
        self._update_buttons()

    def _undistorting(self) -> bool:
        return (
            self.undistort_box.isChecked()
            and self.camera is not None
            and self.frame is not None
            and self.frame.shape[1::-1] == self.camera.image_size
        )

    def _refresh_display(self) -> None:
        if self.frame is None:
            self.canvas.set_image(None)
            return
        if self._undistorting():
            cam = self.camera
            self.canvas.set_image(cam.undistort_image(self.frame))
            self.canvas.to_display = cam.undistort_points
            self.canvas.from_display = cam.distort_points
        else:
            self.canvas.set_image(self.frame)
            self.canvas.to_display = lambda p: np.asarray(p, dtype=np.float64).reshape(-1, 2)
            self.canvas.from_display = self.canvas.to_display
        self._update_overlays()

    def _update_overlays(self) -> None:
        plane = self.plane
        if plane is None or self.frame is None:
            self.canvas.set_overlays()
            return
        w, h = plane.image_width, plane.image_height
        us = np.linspace(-0.5, w - 0.5, 33)
        vs = np.array([plane.horizon_row_at(u) for u in us])
        line = None
        if np.all(np.isfinite(vs)) and vs.min() > -h and vs.max() < 2 * h:
            line = np.column_stack([us, vs])
            if not self._undistorting() and self.camera is not None and self.camera.has_distortion:
                line = self.camera.distort_points(line)
        self.canvas.set_overlays(line, plane.sky_row, plane.ground_row)
        self.magnifier.update()

    # ------------------------------------------------------------------ picks
    def set_picks(self, raw_points) -> None:
        """Set the picks (RAW pixels, NL, NR, FR, FL), e.g. from a file or a test."""
        self.canvas.set_picks(raw_points)
        self._picks_edited()

    def picks(self) -> np.ndarray:
        return self.canvas.picks_array()

    def _picks_changed(self) -> None:
        pts = self.canvas.picks
        lines = []
        for i, name in enumerate(PICK_LABELS):
            if i < len(pts):
                lines.append(f"{name}: u {pts[i][0]:7.1f}  v {pts[i][1]:7.1f} px")
            else:
                lines.append(f"{name}: –")
        self.picks_label.setText("\n".join(lines))
        n = len(pts)
        if self.frame is None:
            self.hint.setText(
                "Get a frame: Start a camera or video and Grab Frame, or Load an image."
            )
        elif n < 4:
            self.hint.setText(
                f"Click the <b>{PICK_LABELS[n]}</b> corner ({n + 1} of 4) on the mat edge. "
                "Order: near-left, near-right, far-right, far-left."
            )
        else:
            self.hint.setText(
                "Drag a handle to refine it (the magnifier shows the pixels); arrow keys nudge "
                "the selected handle by 1 px, Shift+arrow by 0.1 px, Tab selects the next."
            )
        self._update_buttons()

    def _picks_edited(self) -> None:
        self._picks_changed()
        self._inputs_changed()

    def _inputs_changed(self, *_args) -> None:
        """After the first Compute, keep the result in step with the handles and the numbers
        (errors then go to the status line only), so what is saved is what is shown."""
        if not self._computed_once or self._loading:
            return
        if self.tabs.currentIndex() == 0 and len(self.canvas.picks) < 4:
            self.set_plane(None)
            return
        self.compute(modal=False)

    def _update_buttons(self) -> None:
        has_frame = self.frame is not None
        self.grab_button.setEnabled(self.worker is not None or has_frame)
        self.undo_button.setEnabled(bool(self.canvas.picks))
        self.clear_button.setEnabled(bool(self.canvas.picks))
        self.save_button.setEnabled(self.plane is not None)
        self.snap_button.setEnabled(has_frame and len(self.canvas.picks) == 4)

    def snap_to_edges(self) -> bool:
        if self.frame is None or self.camera is None or len(self.canvas.picks) < 4:
            self._fail("Snap to Edges", "Load a frame and place all four picks first.")
            return False
        before = self.canvas.picks_array()
        try:
            after = snap_picks_to_edges(self.camera, self.frame, before)
        except RollerPathError as exc:
            self._fail("Snap to Edges", str(exc))
            return False
        self.canvas.set_picks(after)
        self._picks_edited()
        moved = np.hypot(*(after - before).T)
        self._ok(
            "Snapped the picks onto the mat edges (moved "
            + ", ".join(f"{n} {m:.1f}" for n, m in zip(PICK_LABELS, moved))
            + " px)."
        )
        return True

    # ------------------------------------------------------------------ compute
    def compute(self, modal: bool = True) -> GroundPlane | None:
        if self.camera is None and not self._load_calibration():
            return None
        camera = self.camera
        image_size = None if self.frame is None else (self.frame.shape[1], self.frame.shape[0])
        try:
            if self.tabs.currentIndex() == 0:
                picks = self.canvas.picks_array()
                if len(picks) < 4:
                    missing = ", ".join(PICK_LABELS[len(picks) :])
                    raise GroundPlaneError(
                        f"Pick all four points first; still missing: {missing}. Click them on "
                        "the mat edges."
                    )
                plane = ground_from_picks(
                    camera,
                    picks,
                    self.lane_width.metres(),
                    self.d1.metres(),
                    self.d2.metres(),
                    self.d3.metres(),
                    image_size=image_size,
                    calibration_file=self.camera_label,
                )
            else:
                if self.use_tilt.isChecked():
                    plane = ground_from_height_tilt(
                        camera,
                        self.height_spin.metres(),
                        self.tilt.value(),
                        image_size=image_size,
                        calibration_file=self.camera_label,
                    )
                else:
                    plane = ground_from_height_tilt(
                        camera,
                        self.height_spin.metres(),
                        None,
                        distance_m=self.distance.metres(),
                        image_size=image_size,
                        calibration_file=self.camera_label,
                    )
        except RollerPathError as exc:
            # the picks stay as they are, for the user to correct; no stale result to save
            self.set_plane(None)
            self._fail("Compute", str(exc), modal=modal)
            return None
        self._computed_once = True
        self.set_plane(plane)
        self._ok("Computed. Check the top-down view, then Save.")
        return plane

    def set_plane(self, plane: GroundPlane | None) -> None:
        self.plane = plane
        self._update_overlays()
        self._update_preview()
        self._update_result()
        self._update_buttons()

    def _length(self, metres: float) -> str:
        if self.imperial:
            return f"{metres * FEET_PER_METRE:.2f} ft"
        return f"{metres:.3f} m" if abs(metres) < 100 else f"{metres:.1f} m"

    def _update_result(self) -> None:
        plane = self.plane
        if plane is None:
            self.result.setText("Not computed yet.")
            return
        hz = plane.horizon_row
        hz_text = f"row {hz:.1f} px" if math.isfinite(hz) else "at infinity"
        lines = [
            f"<b>Horizon</b> {hz_text}; <b>sky</b> rows &lt; {plane.sky_row} px; "
            f"<b>ground</b> rows ≥ {plane.ground_row} px "
            f"({self._length(plane.metres_per_pixel(plane.ground_row))} per pixel there, "
            f"{self._length(plane.metres_per_pixel(plane.image_height - 1))} at the bottom)."
        ]
        inp = plane.inputs
        if isinstance(inp, PickInputs) and self.camera is not None:
            mapped = plane.to_ground(self.camera.undistort_points(inp.points_px))
            truth = ground_points(inp.lane_width_m, inp.d1_m, inp.d2_m, inp.d3_m)
            err = float(np.nanmax(np.hypot(*(mapped - truth).T)))
            err_text = f"{err * 100:.1f} cm" if not self.imperial else f"{err * 39.37:.2f} in"
            lines.append(f"Picks map back to their ground points within {err_text}.")
            if inp.implied_height_m is not None and inp.implied_tilt_deg is not None:
                lines.append(
                    f"The picks imply a camera {self._length(inp.implied_height_m)} above the "
                    f"road, tilted {inp.implied_tilt_deg:.1f}° down, panned "
                    f"{round(inp.implied_pan_deg or 0.0, 1) + 0.0:.1f}° (check these against the roller)."
                )
            for warning in plane_warnings(plane):
                lines.append(f"<span style='color:{theme.tone('warning')}'>⚠ {warning}</span>")
        elif isinstance(inp, GeometricInputs):
            lines.append(f"Camera {self._length(inp.height_m)} high, tilt {inp.tilt_deg:.2f}°.")
        h = (
            plane.homography / plane.homography[2, 2]
            if abs(plane.homography[2, 2]) > 1e-12
            else plane.homography
        )
        rows = "<br>".join("  ".join(f"{v: .4g}" for v in r) for r in h)
        lines.append(f"<span style='font-family:monospace'>H (px → m):<br>{rows}</span>")
        self.result.setText("<br>".join(lines))

    def _update_preview(self) -> None:
        plane = self.plane
        if plane is None or self.frame is None or self.camera is None:
            self.top_down.set_view(None)
            return
        if self.frame.shape[1::-1] != (plane.image_width, plane.image_height):
            self.top_down.set_view(None)
            return
        undist = (
            self.camera.undistort_image(self.frame) if self.camera.has_distortion else self.frame
        )
        view = top_down_view(plane, undist)
        rect = None
        inp = plane.inputs
        if isinstance(inp, PickInputs):
            rect = ground_points(inp.lane_width_m, inp.d1_m, inp.d2_m, inp.d3_m)
        self.top_down.set_view(view, rect)

    # ------------------------------------------------------------------ files
    def _save_dialog(self) -> None:
        if self.plane is None:
            return
        folder = calibration_dir()
        name = f"homography_{_dt.date.today().isoformat()}.yaml"
        path, _ = QFileDialog.getSaveFileName(
            self, "Save the ground plane", str(folder / name), YAML_FILTER
        )
        if path:
            self.save_to(path)

    def save_to(self, path: str | Path) -> Path | None:
        if self.plane is None:
            self._fail("Save", "Compute the ground plane before saving it.")
            return None
        try:
            out = save_ground(self.plane, path)
        except RollerPathError as exc:
            self._fail("Save", str(exc))
            return None
        self.saved_path = out
        self.ctx.settings.last_homography = str(out)
        problem = self.ctx.save_settings()
        self._ok(f"Saved {out}." + (f" (Settings not saved: {problem})" if problem else ""))
        return out

    def _load_dialog(self) -> None:
        start = self.ctx.settings.last_homography or str(calibration_dir())
        path, _ = QFileDialog.getOpenFileName(self, "Load a ground plane", start, YAML_FILTER)
        if path:
            self.load_from(path)

    def load_from(self, path: str | Path) -> GroundPlane | None:
        path = Path(path)
        try:
            plane = load_ground(path)
        except RollerPathError as exc:
            self._fail("Load", str(exc))
            return None
        self._loading = True
        try:
            self._fill_from_plane(path, plane)
        finally:
            self._loading = False
        self._computed_once = isinstance(plane.inputs, PickInputs | GeometricInputs)
        self.set_plane(plane)
        self._picks_changed()
        self.ctx.settings.last_homography = str(path)
        msg = f"Loaded {path.name}: {plane.describe()}."
        if self.camera is not None and self.camera.image_size != (
            plane.image_width,
            plane.image_height,
        ):
            self._fail(
                "Load",
                f"{msg} But it was set up on {plane.image_width}x{plane.image_height} images and "
                f"the calibration is for {self.camera.image_width}x{self.camera.image_height}.",
            )
        else:
            self._ok(msg)
        return plane

    def _fill_from_plane(self, path: Path, plane: GroundPlane) -> None:
        inp = plane.inputs
        calib_name = str(inp.calibration_file or "")
        for folder in (path.parent, calibration_dir(), default_calibration_file().parent):
            candidate = folder / calib_name if calib_name else None
            if candidate is not None and candidate.is_file():
                self.calibration_edit.setText(str(candidate))
                self._load_calibration(quiet=True)
                break
        if isinstance(inp, PickInputs):
            self.tabs.setCurrentIndex(0)
            for value, spin in (
                (inp.lane_width_m, self.lane_width),
                (inp.d1_m, self.d1),
                (inp.d2_m, self.d2),
                (inp.d3_m, self.d3),
            ):
                spin.set_metres(float(value))
            self.canvas.set_picks(inp.points_px.reshape(-1, 2))
        elif isinstance(inp, GeometricInputs):
            self.tabs.setCurrentIndex(1)
            self.height_spin.set_metres(float(inp.height_m))
            self.tilt.setValue(float(inp.tilt_deg))
            self.use_tilt.setChecked(True)

    # ------------------------------------------------------------------ demo scene
    def load_demo_scene(self) -> None:
        """A simulated frame with its true picks (for the screenshot and for trying the form)."""
        self._loading = True
        try:
            self._fill_demo_scene()
        finally:
            self._loading = False
        self._inputs_changed()

    def _fill_demo_scene(self) -> None:
        frame, camera, setup = demo_frame()
        label = f"simulated camera ({setup.get('scenario', 'scene')})"
        self.set_camera(camera, label)
        self.calibration_edit.setText(label)
        self.source_kind.setCurrentIndex(2)
        self.source_path.setText(str(setup.get("scenario", "simulated scene")))
        self.set_frame(frame)
        for key, spin in (
            ("lane_width_m", self.lane_width),
            ("d1_m", self.d1),
            ("d2_m", self.d2),
            ("d3_m", self.d3),
        ):
            spin.set_metres(float(setup[key]))
        if "camera_height_m" in setup:
            self.height_spin.set_metres(float(setup["camera_height_m"]))
            self.tilt.setValue(float(setup["tilt_deg"]))
        self.tabs.setCurrentIndex(0)
        self.canvas.set_picks(np.asarray(setup["points_px"], dtype=np.float64))
        self._picks_changed()


def demo_frame() -> tuple[np.ndarray, CameraModel, dict]:
    """The first frame of a simulated scene, its camera and setup (picks, distances).

    Uses the simulator when it is part of the build; otherwise draws a simple road with the
    ground-plane model itself, so the form can always be tried. Rendered once per process.
    """
    frame, camera, setup = _demo_frame_cached()
    return frame.copy(), camera, copy.deepcopy(setup)


@functools.lru_cache(maxsize=1)
def _demo_frame_cached() -> tuple[np.ndarray, CameraModel, dict]:
    try:
        from app.core.simulate import make_scenario  # type: ignore[import-not-found]

        scenario = make_scenario("freeway-day-a", seconds=1)
        frame = next(iter(scenario.iter_frames()))
        return np.asarray(frame), scenario.camera, dict(scenario.setup)
    except ImportError:
        pass
    except Exception:  # noqa: BLE001 - a simulator problem must not break the form
        log.exception("simulated scene failed; drawing a simple road instead")
    return synthetic_road_frame()


def synthetic_road_frame(
    height_m: float = 2.8, tilt_deg: float = 9.0
) -> tuple[np.ndarray, CameraModel, dict]:
    camera = load_camera(default_calibration_file())
    plane = ground_from_height_tilt(camera, height_m, tilt_deg)
    lane, d1, d2, d3 = 3.6, 1.2, 8.0, 10.0
    # top-down texture: a dark asphalt lane with bright painted edges on a lighter shoulder
    ppm = 40
    x0, x1, y0, y1 = -8.0, 8.0, 0.0, 120.0
    rng = np.random.default_rng(3)
    tex = np.full((int((y1 - y0) * ppm), int((x1 - x0) * ppm)), 150, np.uint8)
    tex = cv2.add(tex, rng.integers(0, 40, tex.shape, dtype=np.uint8))
    lx0, lx1 = int((-d1 - x0) * ppm), int((lane - d1 - x0) * ppm)
    tex[:, lx0:lx1] = 70 + rng.integers(0, 25, tex[:, lx0:lx1].shape, dtype=np.uint8)
    tex[:, lx0 - 4 : lx0 + 4] = 235
    tex[:, lx1 - 4 : lx1 + 4] = 235
    tex = cv2.GaussianBlur(tex, (3, 3), 0)
    view_to_ground = np.array([[1 / ppm, 0, x0], [0, -1 / ppm, y1], [0, 0, 1]])
    ground_to_image = np.linalg.inv(plane.homography)
    m = ground_to_image @ view_to_ground
    w, h = camera.image_size
    # replicate the border: the lane and its edges carry on to the horizon
    img = cv2.warpPerspective(
        tex, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    rows = np.arange(h)[:, None]
    sky = (60 + 80 * np.clip(rows / max(plane.horizon_row, 1), 0, 1)).astype(np.uint8)
    sky_mask = rows < plane.horizon_row + 1
    img = np.where(sky_mask, np.broadcast_to(sky, (h, w)), img).astype(np.uint8)
    picks = plane.to_image(ground_points(lane, d1, d2, d3))
    setup = {
        "scenario": "synthetic road",
        "points_px": picks.tolist(),
        "lane_width_m": lane,
        "d1_m": d1,
        "d2_m": d2,
        "d3_m": d3,
        "camera_height_m": height_m,
        "tilt_deg": tilt_deg,
    }
    return img, camera, setup


# ============================================================================ form protocol
def create(ctx: AppContext, **kwargs) -> QWidget:
    form = HomographyForm(ctx)
    path = kwargs.get("homography") or kwargs.get("path")
    if path:
        form.load_from(path)
    return form


def prepare_for_screenshot(widget: QWidget) -> None:
    form: HomographyForm = widget  # type: ignore[assignment]
    form.load_demo_scene()
    form.compute(modal=False)
    form.canvas.selected = 2
    picks = form.canvas.display_picks()
    if len(picks) > 2:
        form.canvas.focus = (float(picks[2][0]), float(picks[2][1]))
    deadline = time.monotonic() + 0.3
    while time.monotonic() < deadline:
        QApplication.processEvents()
        time.sleep(0.02)
    form.magnifier.update()
    form.update()
