"""Camera calibration: pattern detection, ellipse correction, calibration, quality figures.

patterns  PatternSpec, CalibrationOptions, CalibrationError, the quality thresholds
detect    finding a chessboard or circle grid in one view (adaptive, sub-pixel)
refine    the ellipse correction's fronto-parallel refinement of circle centres
solve     calibration from views, the result and its advice, the calibration file
inputs    views from images, folders, globs, videos and cameras
"""

from app.core.calibration.detect import find_pattern, preprocess, to_grey
from app.core.calibration.inputs import (
    camera_views,
    expand_inputs,
    load_views,
    read_image,
    video_views,
)
from app.core.calibration.patterns import (
    GOOD_RMS_PX,
    MIN_VIEWS,
    PATTERN_KINDS,
    PATTERN_LABELS,
    RECALIBRATE_RMS_PX,
    RECOMMENDED_VIEWS,
    CalibrationError,
    CalibrationOptions,
    PatternSpec,
)
from app.core.calibration.solve import (
    CalibrationProgress,
    CalibrationResult,
    Detection,
    View,
    calibrate_detections,
    calibrate_views,
    calibration_job,
    check_same_size,
    coverage,
    detect_view,
    detect_views,
    save_calibration,
    save_features_csv,
)
from app.core.camera import CameraModel, load_camera


def load_calibration(path) -> CameraModel:
    """Read a calibration file (the extras: pattern, date, per-view errors ... in `.extra`)."""
    return load_camera(path)


__all__ = [
    "GOOD_RMS_PX",
    "MIN_VIEWS",
    "PATTERN_KINDS",
    "PATTERN_LABELS",
    "RECALIBRATE_RMS_PX",
    "RECOMMENDED_VIEWS",
    "CalibrationError",
    "CalibrationOptions",
    "CalibrationProgress",
    "CalibrationResult",
    "Detection",
    "PatternSpec",
    "View",
    "calibrate_detections",
    "calibrate_views",
    "calibration_job",
    "camera_views",
    "check_same_size",
    "coverage",
    "detect_view",
    "detect_views",
    "expand_inputs",
    "find_pattern",
    "load_calibration",
    "load_views",
    "preprocess",
    "read_image",
    "save_calibration",
    "save_features_csv",
    "to_grey",
    "video_views",
]
