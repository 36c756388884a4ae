"""The camera calibration form: collect views of a pattern, calibrate, judge and save the result.

Views come from a live camera (Start, then Grab Frame), a video file (play it and grab frames, or
let the form pick frames with the pattern) or image files. Calibrate runs the core's
`calibration_job` in a `GeneratorWorker`; each view's thumbnail shows the detected pattern. The
results panel shows the RMS error and its verdict, the intrinsics with their standard deviations,
the per-view errors (bad views in red, each removable with one click, which recalibrates), a
coverage map and the advice. Save writes an OpenCV YAML file to `calibration_files/`.
"""

from __future__ import annotations

import datetime as _dt
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QSize, Qt
from PySide6.QtGui import QColor, QIcon
from PySide6.QtWidgets import (
    QApplication,
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QProgressBar,
    QPushButton,
    QScrollArea,
    QSpinBox,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

from app.core.calibration import (
    CENTRE_LABELS,
    PATTERN_KINDS,
    PATTERN_LABELS,
    CalibrationError,
    CalibrationOptions,
    CalibrationProgress,
    CalibrationResult,
    Detection,
    PatternSpec,
    View,
    calibrate_detections,
    calibration_job,
    find_pattern,
    load_views,
    preprocess,
    read_image,
    save_calibration,
    save_features_csv,
    to_grey,
    video_views,
)
from app.core.camera import CameraModel, load_camera
from app.core.errors import RollerPathError
from app.core.paths import calibration_dir, install_root
from app.gui.calibration.results import ResultsPanel, qpixmap
from app.gui.context import AppContext
from app.gui.errors import show_error, show_exception
from app.gui.worker import GeneratorWorker

log = logging.getLogger(__name__)

THUMB_WIDTH = 132


def draw_detection(
    display_grey: np.ndarray, pattern: PatternSpec, det: Detection | None
) -> np.ndarray:
    """BGR image with the detected pattern drawn (OpenCV's coloured corner rows)."""
    bgr = cv2.cvtColor(display_grey, cv2.COLOR_GRAY2BGR)
    if det is not None and det.found and det.points is not None:
        cv2.drawChessboardCorners(bgr, pattern.size, det.points.reshape(-1, 1, 2), True)
    elif det is not None:
        h, w = bgr.shape[:2]
        cv2.line(bgr, (0, 0), (w - 1, h - 1), (40, 40, 220), max(2, w // 160))
        cv2.line(bgr, (w - 1, 0), (0, h - 1), (40, 40, 220), max(2, w // 160))
        cv2.putText(
            bgr,
            "no pattern",
            (w // 20, h // 6),
            cv2.FONT_HERSHEY_SIMPLEX,
            w / 420.0,
            (40, 40, 230),
            max(1, w // 200),
            cv2.LINE_AA,
        )
    return bgr


@dataclass(frozen=True)
class LiveFrame:
    index: int
    image: np.ndarray  # grey uint8, as captured
    points: np.ndarray | None  # the pattern found in this frame (searched a few times a second)
    searched: bool


def live_frames(
    source: int | str,
    backend: str = "auto",
    search=None,
    fps: float = 20.0,
    search_interval_s: float = 0.4,
):
    """LiveFrames from a camera index or a video file, throttled to `fps`.

    `search()` returns the (pattern, options) to look for, or None; the search runs here, in
    the worker thread, a few times a second so the live view shows whether the pattern is seen.
    """
    from app.core.frames.sources import open_camera_capture

    if isinstance(source, int):
        cap = open_camera_capture(source, backend)
        what = f"camera {source}"
    else:
        cap = cv2.VideoCapture(str(source))
        what = f"the video {source}"
    if not cap.isOpened():
        raise CalibrationError(f"Could not open {what}. Check the device or file and try again.")
    video_fps = cap.get(cv2.CAP_PROP_FPS) or fps
    period = 1.0 / max(1.0, min(fps, video_fps if not isinstance(source, int) else fps))
    index = 0
    last_search = -1e9
    try:
        while True:
            t0 = time.monotonic()
            ok, frame = cap.read()
            if not ok or frame is None:
                if isinstance(source, int):
                    raise CalibrationError(f"{what} stopped sending frames.")
                return index
            grey = to_grey(frame)
            points, searched = None, False
            wanted = search() if search else None
            if wanted is not None and t0 - last_search >= search_interval_s:
                pattern, options = wanted
                # a quick look is enough for the live view: search big frames at 640 px
                scale = min(1.0, 640.0 / max(grey.shape))
                small = grey
                if scale < 1.0:
                    small = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
                found = find_pattern(preprocess(small, options), pattern)
                points = None if found is None else (found.points + 0.5) / scale - 0.5
                searched, last_search = True, time.monotonic()
            yield LiveFrame(index, grey, points, searched)
            index += 1
            wait = period - (time.monotonic() - t0)
            if wait > 0:
                time.sleep(wait)
    finally:
        cap.release()


class CalibrationForm(QWidget):
    def __init__(self, ctx: AppContext) -> None:
        super().__init__()
        self.ctx = ctx
        self.setObjectName("calibration")
        self.setWindowTitle("Calibrate the Camera")
        self.views: list[View] = []
        self.detections: dict[str, Detection] = {}
        self.result: CalibrationResult | None = None
        self.loaded_camera: CameraModel | None = None
        self.live_worker: GeneratorWorker | None = None
        self.calib_worker: GeneratorWorker | None = None
        self.live_frame: np.ndarray | None = None
        self.live_name = ""
        self.video_path: Path | None = None
        self.current_view: int = -1
        self._detect_pattern = None
        self._live_search: tuple[PatternSpec, CalibrationOptions] | None = None
        self._live_points: np.ndarray | None = None
        self._live_points_index = -(10**9)
        self._build()
        self._update_live_search()
        for w in (self.cols, self.rows):
            w.valueChanged.connect(self._update_live_search)
        self.spacing.valueChanged.connect(self._update_live_search)
        self.pattern_type.currentIndexChanged.connect(self._update_live_search)
        for box in (self.equalize, self.invert):
            box.toggled.connect(self._update_live_search)
        self.equalize_level.valueChanged.connect(self._update_live_search)
        self._update_buttons()
        self.resize(1320, 860)

    # ================================================================= layout
    def _build(self) -> None:
        outer = QHBoxLayout(self)
        outer.setContentsMargins(8, 8, 8, 8)
        split = QSplitter(Qt.Orientation.Horizontal)
        outer.addWidget(split)

        # ---- left: controls
        controls = QWidget()
        cl = QVBoxLayout(controls)
        cl.setContentsMargins(0, 0, 4, 0)

        src = QGroupBox("Views")
        sl = QVBoxLayout(src)
        row = QHBoxLayout()
        self.camera_index = QSpinBox()
        self.camera_index.setRange(0, 16)
        self.camera_index.setPrefix("camera ")
        self.camera_index.setToolTip("Index of the camera (0 = the first one)")
        self.start_button = QPushButton("Start Camera")
        self.start_button.setCheckable(True)
        self.start_button.setObjectName("start_camera")
        self.start_button.toggled.connect(self._toggle_camera)
        row.addWidget(self.camera_index)
        row.addWidget(self.start_button, 1)
        sl.addLayout(row)
        row = QHBoxLayout()
        self.video_button = QPushButton("Open Video…")
        self.video_button.clicked.connect(self._open_video)
        self.pick_button = QPushButton("Pick Frames")
        self.pick_button.setToolTip(
            "Add frames of the open video that show the pattern, spread over the video"
        )
        self.pick_button.clicked.connect(self._pick_video_frames)
        row.addWidget(self.video_button)
        row.addWidget(self.pick_button)
        sl.addLayout(row)
        row = QHBoxLayout()
        self.images_button = QPushButton("Add Images…")
        self.images_button.setObjectName("add_images")
        self.images_button.clicked.connect(self._add_images_dialog)
        self.folder_button = QPushButton("Add Folder…")
        self.folder_button.clicked.connect(self._add_folder_dialog)
        row.addWidget(self.images_button)
        row.addWidget(self.folder_button)
        sl.addLayout(row)
        row = QHBoxLayout()
        self.grab_button = QPushButton("Grab Frame")
        self.grab_button.setObjectName("grab_frame")
        self.grab_button.setToolTip("Add the frame in the live view as a calibration view")
        self.grab_button.clicked.connect(self.grab_frame)
        self.clear_button = QPushButton("Clear Views")
        self.clear_button.clicked.connect(self.clear_views)
        row.addWidget(self.grab_button)
        row.addWidget(self.clear_button)
        sl.addLayout(row)
        self.total_label = QLabel("Total views: 0")
        sl.addWidget(self.total_label)
        cl.addWidget(src)

        pat = QGroupBox("Pattern")
        pf = QFormLayout(pat)
        self.pattern_type = QComboBox()
        for kind in PATTERN_KINDS:
            self.pattern_type.addItem(PATTERN_LABELS[kind], kind)
        self.pattern_type.currentIndexChanged.connect(self._pattern_changed)
        self.cols = QSpinBox()
        self.cols.setRange(2, 40)
        self.cols.setValue(9)
        self.rows = QSpinBox()
        self.rows.setRange(2, 40)
        self.rows.setValue(6)
        self.spacing = QDoubleSpinBox()
        self.spacing.setRange(0.1, 1000.0)
        self.spacing.setDecimals(1)
        self.spacing.setValue(25.0)
        self.spacing.setSuffix(" mm")
        self.cols_label = QLabel("Corners per row")
        self.rows_label = QLabel("Rows of corners")
        self.spacing_label = QLabel("Square size")
        pf.addRow("Type", self.pattern_type)
        pf.addRow(self.cols_label, self.cols)
        pf.addRow(self.rows_label, self.rows)
        pf.addRow(self.spacing_label, self.spacing)
        cl.addWidget(pat)

        opt = QGroupBox("Options")
        ol = QVBoxLayout(opt)
        row = QHBoxLayout()
        self.equalize = QCheckBox("Histogram equalization")
        self.equalize_level = QDoubleSpinBox()
        self.equalize_level.setRange(0.5, 20.0)
        self.equalize_level.setSingleStep(0.5)
        self.equalize_level.setValue(2.0)
        self.equalize_level.setPrefix("level ")
        self.equalize_level.setToolTip("CLAHE clip limit: 1 = mild, 8 = strong")
        row.addWidget(self.equalize)
        row.addWidget(self.equalize_level)
        ol.addLayout(row)
        self.invert = QCheckBox("Infra-Red Camera (swap dark and bright)")
        self.fix_aspect = QCheckBox("Fixed aspect ratio (fx = fy)")
        self.tangential = QCheckBox("Tangential distortion")
        self.tangential.setChecked(True)
        self.ellipse = QCheckBox("Unbiased centres (circle grids):")
        self.ellipse.setToolTip(
            "Circle centres corrected for perspective and lens distortion: without it, big "
            "circles in a distorted corner pull the calibration"
        )
        self.centre_method = QComboBox()
        self.centre_method.setObjectName("centre_method")
        for key in ("conic", "rectify"):
            self.centre_method.addItem(CENTRE_LABELS[key], key)
        self.centre_method.setToolTip(
            "Distorted-conic centroid: the calibration fits where each circle's distorted image "
            "has its centroid (fast).\nRectify and re-measure: the dots are measured again in "
            "fronto-parallel views after each calibration (slower; best on big, blurred dots)."
        )
        self.ellipse.toggled.connect(self.centre_method.setEnabled)
        self.save_features = QCheckBox("Save detected features")
        self.save_features.setToolTip(
            "Also write the detected points (a .features.csv beside the file)"
        )
        for box in (
            self.invert,
            self.fix_aspect,
            self.tangential,
        ):
            ol.addWidget(box)
        row = QHBoxLayout()
        row.addWidget(self.ellipse)
        row.addWidget(self.centre_method, 1)
        ol.addLayout(row)
        ol.addWidget(self.save_features)
        for box in (self.equalize, self.invert):
            box.toggled.connect(self._refresh_display)
        self.equalize_level.valueChanged.connect(self._refresh_display)
        cl.addWidget(opt)

        self.calibrate_button = QPushButton("Calibrate")
        self.calibrate_button.setObjectName("calibrate")
        self.calibrate_button.setMinimumHeight(34)
        self.calibrate_button.clicked.connect(self.start_calibration)
        cl.addWidget(self.calibrate_button)
        self.progress = QProgressBar()
        self.progress.setTextVisible(True)
        self.progress.setFormat("")
        cl.addWidget(self.progress)
        self.status = QLabel("Add at least 10 views of the pattern, then Calibrate.")
        self.status.setWordWrap(True)
        cl.addWidget(self.status)

        self.undistort = QCheckBox("Display Calibrated Image")
        self.undistort.setObjectName("display_calibrated")
        self.undistort.setToolTip("Show the views corrected for lens distortion")
        self.undistort.toggled.connect(self._refresh_display)
        cl.addWidget(self.undistort)
        name_row = QHBoxLayout()
        name_row.addWidget(QLabel("Camera name"))
        self.camera_name = QLineEdit()
        self.camera_name.setPlaceholderText("e.g. FLIR PathFindIR #2")
        name_row.addWidget(self.camera_name)
        cl.addLayout(name_row)
        row = QHBoxLayout()
        self.save_button = QPushButton("Save Calibration…")
        self.save_button.setObjectName("save_calibration")
        self.save_button.clicked.connect(self._save_dialog)
        self.load_button = QPushButton("Load…")
        self.load_button.clicked.connect(self._load_dialog)
        row.addWidget(self.save_button, 2)
        row.addWidget(self.load_button, 1)
        cl.addLayout(row)
        self.ground_button = QPushButton("Ground Plane (homography) →")
        self.ground_button.setObjectName("open_homography")
        self.ground_button.clicked.connect(self._open_ground_form)
        cl.addWidget(self.ground_button)
        cl.addStretch(1)
        scroll = QScrollArea()
        scroll.setWidget(controls)
        scroll.setWidgetResizable(True)
        # wide enough for its controls (their captions grow with large controls and
        # translations), so no button is cut off behind a horizontal scroll bar
        needed = controls.sizeHint().width() + scroll.verticalScrollBar().sizeHint().width() + 4
        scroll.setMinimumWidth(max(300, needed))
        scroll.setMaximumWidth(max(480, needed))
        split.addWidget(scroll)

        # ---- centre: live view and thumbnails
        centre = QWidget()
        vl = QVBoxLayout(centre)
        vl.setContentsMargins(4, 0, 4, 0)
        self.view_title = QLabel("No view")
        vl.addWidget(self.view_title)
        self.graphics = pg.GraphicsLayoutWidget()
        self.graphics.setBackground("#202020")
        self.viewbox = self.graphics.addViewBox(lockAspect=True, invertY=True)
        self.viewbox.setMenuEnabled(False)
        self.image_item = pg.ImageItem()
        self.viewbox.addItem(self.image_item)
        vl.addWidget(self.graphics, 1)
        self.thumbs = QListWidget()
        self.thumbs.setViewMode(QListWidget.ViewMode.IconMode)
        self.thumbs.setFlow(QListWidget.Flow.LeftToRight)
        self.thumbs.setWrapping(False)
        self.thumbs.setIconSize(QSize(THUMB_WIDTH, THUMB_WIDTH * 3 // 4))
        self.thumbs.setFixedHeight(THUMB_WIDTH * 3 // 4 + 44)
        self.thumbs.setMovement(QListWidget.Movement.Static)
        self.thumbs.setSpacing(3)
        self.thumbs.currentRowChanged.connect(self.show_view)
        vl.addWidget(self.thumbs)
        split.addWidget(centre)

        # ---- right: results
        self.results = ResultsPanel()
        self.results.remove_requested.connect(self.remove_view)
        self.results.view_requested.connect(self._select_view_by_name)
        right = self.results
        split.addWidget(right)
        split.setStretchFactor(0, 0)
        split.setStretchFactor(1, 3)
        split.setStretchFactor(2, 2)
        split.setSizes([scroll.minimumWidth(), 600, 400])
        self._pattern_changed()

    # ================================================================= settings from the form
    def pattern(self) -> PatternSpec:
        return PatternSpec(
            self.pattern_type.currentData(),
            self.cols.value(),
            self.rows.value(),
            self.spacing.value(),
        )

    def options(self) -> CalibrationOptions:
        return CalibrationOptions(
            equalize=self.equalize.isChecked(),
            equalize_level=self.equalize_level.value(),
            invert=self.invert.isChecked(),
            fix_aspect_ratio=self.fix_aspect.isChecked(),
            tangential=self.tangential.isChecked(),
            ellipse_correction=self.ellipse.isChecked(),
            save_features=self.save_features.isChecked(),
            centre_method=self.centre_method.currentData() if self.ellipse.isChecked() else "none",
        )

    def set_pattern(self, kind: str, cols: int, rows: int, spacing_mm: float) -> None:
        self.pattern_type.setCurrentIndex(PATTERN_KINDS.index(kind))
        self.cols.setValue(cols)
        self.rows.setValue(rows)
        self.spacing.setValue(spacing_mm)

    def _pattern_changed(self, *_args) -> None:
        kind = self.pattern_type.currentData()
        board = kind == "chessboard"
        self.cols_label.setText("Corners per row" if board else "Circles per row")
        self.rows_label.setText("Rows of corners" if board else "Rows of circles")
        self.spacing_label.setText("Square size" if board else "Circle spacing")
        if kind == "acircles":
            self.spacing.setToolTip(
                "OpenCV's convention: circles of one row are 2 x this apart, and the rows are "
                "offset by this distance"
            )
        else:
            self.spacing.setToolTip("Distance between neighbouring corners / circle centres")
        if not board and not self.ellipse.isEnabled():
            self.ellipse.setChecked(True)  # the better choice for heated circle grids
        self.ellipse.setEnabled(not board)
        self.centre_method.setEnabled(not board and self.ellipse.isChecked())

    def _update_buttons(self) -> None:
        busy = self.calib_worker is not None
        n = len(self.views)
        self.total_label.setText(
            f"Total views: {n}" + ("  (10 or more recommended)" if 0 < n < 10 else "")
        )
        self.calibrate_button.setEnabled(n >= 3 and not busy)
        self.calibrate_button.setText("Calibrating…" if busy else "Calibrate")
        self.grab_button.setEnabled(self.live_frame is not None and not busy)
        self.pick_button.setEnabled(self.video_path is not None and not busy)
        self.clear_button.setEnabled(n > 0 and not busy)
        self.save_button.setEnabled(self.result is not None and not busy)
        self.undistort.setEnabled(self.result is not None or self.loaded_camera is not None)
        self.ground_button.setEnabled(self.ctx.open_form is not None)

    # ================================================================= views
    def add_views(self, views: list[View]) -> None:
        if self.views and views:
            h0, w0 = self.views[0].image.shape[:2]
            for v in views:
                h, w = v.image.shape[:2]
                if (w, h) != (w0, h0):
                    show_error(
                        self,
                        "Different image size",
                        f"{v.name} is {w}x{h} pixels but the views so far are {w0}x{h0}. All views "
                        "must come from the same camera at the same resolution; it was not added.",
                    )
                    views = [x for x in views if x.image.shape[:2] == (h0, w0)]
                    break
        names = {v.name for v in self.views}
        for v in views:
            base, n = v.name, 2
            while v.name in names:
                v.name = f"{base} ({n})"
                n += 1
            names.add(v.name)
            self.views.append(v)
            item = QListWidgetItem(self._thumb_icon(v, None), v.name)
            item.setToolTip(v.name)
            self.thumbs.addItem(item)
        if views and self.current_view < 0:
            self.thumbs.setCurrentRow(0)
        self._update_buttons()

    def add_image_files(self, paths: list[str | Path]) -> None:
        try:
            views = load_views([Path(p) for p in paths])
        except RollerPathError as exc:
            show_exception(self, "Could not add the images", exc)
            return
        self.add_views(views)
        self.status.setText(f"Added {len(views)} image(s).")

    def _add_images_dialog(self) -> None:
        files, _ = QFileDialog.getOpenFileNames(
            self,
            "Add calibration images",
            str(Path.home()),
            "Images (*.png *.jpg *.jpeg *.bmp *.tif *.tiff *.pgm);;All files (*)",
        )
        if files:
            self.add_image_files(files)

    def _add_folder_dialog(self) -> None:
        folder = QFileDialog.getExistingDirectory(
            self, "Add a folder of calibration images", str(Path.home())
        )
        if folder:
            self.add_image_files([folder])

    def clear_views(self) -> None:
        self.views.clear()
        self.detections.clear()
        self.thumbs.clear()
        self.current_view = -1
        self.result = None
        self._show_result(None)
        self.image_item.clear()
        self.view_title.setText("No view")
        self._update_buttons()

    def _thumb_icon(self, view: View, det: Detection | None) -> QIcon:
        opts = self.options()
        grey = preprocess(view.image, opts)
        h, w = grey.shape[:2]
        scale = THUMB_WIDTH / float(w)
        small = cv2.resize(
            grey, (THUMB_WIDTH, max(1, int(round(h * scale)))), interpolation=cv2.INTER_AREA
        )
        sdet = None
        if det is not None:
            pts = None if det.points is None else det.points * scale
            sdet = Detection(det.name, det.found, pts)
        bgr = draw_detection(small, self._detect_pattern or self.pattern(), sdet)
        return QIcon(qpixmap(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)))

    def _refresh_thumb(self, index: int) -> None:
        if 0 <= index < len(self.views):
            v = self.views[index]
            item = self.thumbs.item(index)
            det = self.detections.get(v.name)
            item.setIcon(self._thumb_icon(v, det))
            if det is not None and not det.found:
                item.setForeground(QColor("#c0392b"))
                item.setToolTip(f"{v.name}: {det.message}")

    # ================================================================= display
    def show_view(self, index: int) -> None:
        self.current_view = index
        if self.live_worker is not None:
            return  # the live view has the screen
        if not 0 <= index < len(self.views):
            return
        v = self.views[index]
        det = self.detections.get(v.name)
        grey = preprocess(v.image, self.options())
        camera = self._display_camera()
        if (
            camera is not None
            and self.undistort.isChecked()
            and camera.image_size == (grey.shape[1], grey.shape[0])
        ):
            grey = camera.undistort_image(grey)
            if det is not None and det.found:
                det = Detection(
                    det.name, True, camera.undistort_points(det.points).astype(np.float32)
                )
            title = f"{v.name} — calibrated (undistorted)"
        elif camera is not None and self.undistort.isChecked():
            title = (
                f"{v.name} — shown uncorrected: the calibration is for "
                f"{camera.image_width}x{camera.image_height} px"
            )
        else:
            title = v.name
        if det is not None and not det.found:
            title += " — no pattern found, skipped"
        elif self.result is not None and v.name in self.result.view_names:
            i = self.result.view_names.index(v.name)
            title += f" — RMS {self.result.per_view_rms_px[i]:.3f} px"
        self.view_title.setText(title)
        rgb = cv2.cvtColor(
            draw_detection(grey, self._detect_pattern or self.pattern(), det), cv2.COLOR_BGR2RGB
        )
        self.image_item.setImage(rgb, autoLevels=False, levels=(0, 255))
        self.viewbox.autoRange(padding=0.01)

    def _display_camera(self) -> CameraModel | None:
        if self.result is not None:
            # one model per result, so its undistortion maps are computed once
            if getattr(self, "_camera_for", None) is not self.result:
                self._camera_for = self.result
                self._camera_cache = self.result.to_camera_model()
            return self._camera_cache
        return self.loaded_camera

    def _refresh_display(self, *_args) -> None:
        if self.live_worker is None:
            self.show_view(self.current_view)
        for i in range(len(self.views)):
            self._refresh_thumb(i)

    # ================================================================= live camera / video
    def _update_live_search(self, *_args) -> None:
        """What the live view looks for; read by the worker thread (an immutable pair)."""
        try:
            self._live_search = (self.pattern(), self.options())
        except RollerPathError:
            pass

    def _toggle_camera(self, on: bool) -> None:
        if on:
            self._start_live(int(self.camera_index.value()), f"camera {self.camera_index.value()}")
        else:
            self._stop_live()

    def _open_video(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self,
            "Open a video of the calibration pattern",
            str(Path.home()),
            "Videos (*.avi *.mp4 *.mov *.mkv *.mpg *.wmv *.m4v);;All files (*)",
        )
        if path:
            self.open_video(path)

    def open_video(self, path: str | Path) -> None:
        self.video_path = Path(path)
        self.start_button.setChecked(False)
        self._start_live(str(self.video_path), self.video_path.name)
        self._update_buttons()

    def _start_live(self, source: int | str, name: str) -> None:
        self._stop_live()
        self.live_name = name
        self._update_live_search()
        worker = GeneratorWorker(
            live_frames, source, self.ctx.settings.camera_backend, lambda: self._live_search
        )
        # the worker stops between frames and closes the generator, which releases the capture
        worker.yielded.connect(self._on_live_frame)
        worker.errored.connect(lambda exc: show_exception(self, "Live view", exc))
        worker.done.connect(self._on_live_done)
        self.live_worker = worker
        self.status.setText(f"Live view: {name}. Grab Frame adds the frame shown.")
        worker.start()

    def _on_live_frame(self, item: LiveFrame) -> None:
        grey, index = item.image, item.index
        self.live_frame = grey
        self.live_index = index
        if item.searched:
            self._live_points = item.points
            self._live_points_index = index
        shown = preprocess(grey, self.options())
        camera = self._display_camera()
        if (
            camera is not None
            and self.undistort.isChecked()
            and camera.image_size == (grey.shape[1], grey.shape[0])
        ):
            shown = camera.undistort_image(shown)
            undistorted = camera
        else:
            undistorted = None
        # the last search result, while it is recent (the board may have moved since)
        pts = self._live_points if index - self._live_points_index <= 12 else None
        seen = pts is not None
        if seen and undistorted is not None:
            pts = undistorted.undistort_points(pts).astype(np.float32)
        det = Detection("live", True, pts) if seen else None
        rgb = cv2.cvtColor(draw_detection(shown, self._live_search[0], det), cv2.COLOR_BGR2RGB)
        self.image_item.setImage(rgb, autoLevels=False, levels=(0, 255))
        state = "pattern seen" if seen else "pattern not seen"
        self.view_title.setText(f"Live: {self.live_name} frame {index} — {state}")
        if not self.grab_button.isEnabled():
            self._update_buttons()

    def _on_live_done(self) -> None:
        worker = self.live_worker
        self.live_worker = None
        if worker is not None:
            worker.wait(2000)
            worker.deleteLater()
        self.start_button.blockSignals(True)
        self.start_button.setChecked(False)
        self.start_button.blockSignals(False)
        self._update_buttons()

    def _stop_live(self) -> None:
        if self.live_worker is not None:
            worker = self.live_worker
            worker.stop_and_wait(3000)
            self._on_live_done()

    def grab_frame(self) -> None:
        if self.live_frame is None:
            return
        name = f"{self.live_name} frame {getattr(self, 'live_index', len(self.views))}"
        self.add_views([View(name, self.live_frame.copy())])
        self.status.setText(f"Grabbed {name}.")

    def _pick_video_frames(self) -> None:
        if self.video_path is None or self.calib_worker is not None:
            return
        self._stop_live()
        pattern, options = self.pattern(), self.options()
        worker = GeneratorWorker(video_views, self.video_path, pattern, options, 20)
        worker.returned.connect(lambda views: self.add_views(list(views or [])))
        worker.errored.connect(lambda exc: show_exception(self, "Pick frames", exc))
        worker.done.connect(self._on_worker_done)
        self.calib_worker = worker
        self.progress.setRange(0, 0)
        self.status.setText(f"Looking for the pattern in {self.video_path.name}…")
        self._update_buttons()
        worker.start()

    # ================================================================= calibration
    def start_calibration(self) -> None:
        """Calibrate in a worker thread; the form stays responsive."""
        if self.calib_worker is not None or len(self.views) < 3:
            return
        try:
            pattern, options = self.pattern(), self.options()
        except RollerPathError as exc:
            show_exception(self, "Calibration", exc)
            return
        self._stop_live()
        self._detect_pattern = pattern
        self.detections.clear()
        worker = GeneratorWorker(calibration_job, list(self.views), pattern, options)
        worker.yielded.connect(self._on_progress)
        worker.returned.connect(self._on_result)
        worker.errored.connect(self._on_error)
        worker.done.connect(self._on_worker_done)
        self.calib_worker = worker
        self.progress.setRange(0, len(self.views))
        self.progress.setValue(0)
        self.status.setText("Searching the views for the pattern…")
        self._update_buttons()
        worker.start()

    def calibrate_now(self) -> CalibrationResult | None:
        """Calibrate synchronously (screenshots, tests)."""
        pattern, options = self.pattern(), self.options()
        self._detect_pattern = pattern
        self.detections.clear()
        gen = calibration_job(list(self.views), pattern, options)
        try:
            while True:
                self._on_progress(next(gen))
        except StopIteration as stop:
            self._on_result(stop.value)
        except RollerPathError as exc:
            self._on_error(exc)
        return self.result

    def _on_progress(self, prog: CalibrationProgress) -> None:
        if prog.stage == "detect" and prog.detection is not None:
            self.detections[prog.detection.name] = prog.detection
            self._refresh_thumb(prog.index)
            self.progress.setRange(0, prog.total)
            self.progress.setValue(prog.done)
            self.progress.setFormat("views %v of %m")
            if prog.index == self.current_view:
                self.show_view(self.current_view)
        elif prog.stage == "calibrate":
            self.progress.setRange(0, 0)
        elif prog.stage == "refine":
            self.progress.setRange(0, prog.total)
            self.progress.setValue(prog.done)
            self.progress.setFormat("centre correction %v of %m")
        self.status.setText(prog.message)

    def _on_result(self, result: CalibrationResult | None) -> None:
        if result is None:
            self.status.setText("Calibration stopped.")
            return
        self.result = result
        self.loaded_camera = None
        self.progress.setRange(0, 1)
        self.progress.setValue(1)
        self.progress.setFormat("calibrated")
        self._show_result(result)
        self.status.setText(
            f"Calibrated from {result.views_used} of {result.views_total} views: RMS {result.rms_px:.3f} px."
        )
        self.show_view(self.current_view)

    def _on_error(self, exc: BaseException) -> None:
        self.status.setText(str(exc) if isinstance(exc, RollerPathError) else "Calibration failed.")
        show_exception(self, "Calibration", exc)

    def _on_worker_done(self) -> None:
        worker = self.calib_worker
        self.calib_worker = None
        if worker is not None:
            worker.wait(2000)
            worker.deleteLater()
        if self.progress.maximum() == 0:
            self.progress.setRange(0, 1)
            self.progress.setValue(0)
            self.progress.setFormat("")
        self._update_buttons()

    def remove_view(self, name: str) -> None:
        """Drop a view and recalibrate from the stored detections (no new search)."""
        if self.calib_worker is not None:
            return
        index = next((i for i, v in enumerate(self.views) if v.name == name), -1)
        if index < 0:
            return
        del self.views[index]
        self.detections.pop(name, None)
        self.thumbs.blockSignals(True)
        self.thumbs.takeItem(index)
        self.thumbs.blockSignals(False)
        self.current_view = self.thumbs.currentRow()
        self._update_buttons()
        if self.result is None:
            return
        dets = [self.detections[v.name] for v in self.views if v.name in self.detections]
        if sum(d.found for d in dets) < 3:
            self.result = None
            self._show_result(None)
            self.status.setText(
                f"Removed {name}. Fewer than 3 views with the pattern are left: add views and "
                "calibrate again."
            )
            self.show_view(self.current_view)
            return
        pattern, options = self.result.pattern, self.result.options
        size = (self.result.image_width, self.result.image_height)
        worker = GeneratorWorker(
            calibrate_detections, dets, pattern, options, size, (), list(self.views)
        )
        worker.returned.connect(self._on_result)
        worker.errored.connect(self._on_error)
        worker.done.connect(self._on_worker_done)
        self.calib_worker = worker
        self.progress.setRange(0, 0)
        self.status.setText(f"Removed {name}; recalibrating…")
        self._update_buttons()
        worker.start()

    def _select_view_by_name(self, name: str) -> None:
        index = next((i for i, v in enumerate(self.views) if v.name == name), -1)
        if index >= 0:
            self.thumbs.setCurrentRow(index)

    # ================================================================= results
    def _show_result(self, result: CalibrationResult | None) -> None:
        base = None
        if result is not None and self.views:
            base = preprocess(self.views[0].image, result.options)
        self.results.show_result(result, base)
        self._update_buttons()

    # ================================================================= files
    def _default_file_name(self) -> str:
        name = self.camera_name.text().strip() or "camera"
        safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in name).strip("_") or "camera"
        w = self.result.image_width if self.result else 0
        h = self.result.image_height if self.result else 0
        return f"{safe}_{w}x{h}_{_dt.date.today():%Y%m%d}.yaml"

    def _save_dialog(self) -> None:
        if self.result is None:
            return
        folder = calibration_dir()
        path, _ = QFileDialog.getSaveFileName(
            self,
            "Save the calibration",
            str(folder / self._default_file_name()),
            "OpenCV calibration (*.yaml *.yml *.xml)",
        )
        if path:
            self.save_to(path)

    def save_to(self, path: str | Path) -> Path | None:
        if self.result is None:
            return None
        try:
            out = save_calibration(self.result, path, camera_name=self.camera_name.text().strip())
            if self.result.options.save_features:
                save_features_csv(self.result, out.with_suffix(".features.csv"))
        except RollerPathError as exc:
            show_exception(self, "Could not save the calibration", exc)
            return None
        self.ctx.settings.last_calibration = str(out)
        problem = self.ctx.save_settings()
        self.status.setText(f"Saved {out}." + (f" ({problem})" if problem else ""))
        return out

    def _load_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self,
            "Load a calibration",
            str(calibration_dir()),
            "OpenCV calibration (*.yaml *.yml *.xml);;All files (*)",
        )
        if path:
            self.load_from(path)

    def load_from(self, path: str | Path) -> CameraModel | None:
        try:
            cam = load_camera(path)
        except RollerPathError as exc:
            show_exception(self, "Could not load the calibration", exc)
            return None
        self.loaded_camera = cam
        self.result = None
        self.camera_name.setText(cam.camera_name)
        self.results.show_loaded(cam, Path(path))
        self.status.setText(
            f"Loaded {path}. Display Calibrated Image shows views corrected with it."
        )
        self._update_buttons()
        self._refresh_display()
        return cam

    def _open_ground_form(self) -> None:
        if self.ctx.open_form is None:
            return
        if self.result is not None and not self.ctx.settings.last_calibration:
            self.status.setText("Save the calibration first so the ground-plane form can use it.")
        self.ctx.open_form("homography")

    # ================================================================= closing
    def closeEvent(self, event) -> None:  # noqa: N802 (Qt name)
        self.shutdown()
        super().closeEvent(event)

    def shutdown(self) -> None:
        self._stop_live()
        if self.calib_worker is not None:
            self.calib_worker.stop_and_wait(10000)
            self._on_worker_done()


def create(ctx: AppContext, **_kwargs) -> CalibrationForm:
    return CalibrationForm(ctx)


def _screenshot_views() -> tuple[list[View], tuple[str, int, int, float], str]:
    folder = install_root().parent / "shared" / "data" / "ir_chessboard_11x8_20mm"
    if folder.is_dir():
        files = sorted(folder.glob("*.png"))
        return (
            [View(p.name, read_image(p)) for p in files],
            ("chessboard", 11, 8, 20.0),
            "IR camera (test images)",
        )
    from app.core.simulate.targets import TargetScene, render_views

    synth = render_views(PatternSpec("circles", 7, 6, 30.0), 12, TargetScene(seed=1), seed=1)
    return (
        [View(n, img) for n, img in zip(synth.names, synth.images)],
        ("circles", 7, 6, 30.0),
        "synthetic thermal camera",
    )


def prepare_for_screenshot(widget: CalibrationForm) -> None:
    """Load the real IR chessboard views (or synthetic ones) and calibrate them."""
    views, (kind, cols, rows, spacing), name = _screenshot_views()
    widget.set_pattern(kind, cols, rows, spacing)
    widget.camera_name.setText(name)
    widget.add_views(views)
    widget.calibrate_now()
    widget.thumbs.setCurrentRow(min(2, len(views) - 1))
    deadline = time.monotonic() + 0.5
    while time.monotonic() < deadline:
        QApplication.processEvents()
        time.sleep(0.02)
    # the coverage pixmap is scaled to the label, which has its size only now
    widget.results.refresh_coverage()
