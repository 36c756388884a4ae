"""Camera calibration: pattern detection, unbiased circle centres, calibration, quality.

Owns everything from a set of views of a chessboard or circle grid to a calibration file: finding
the pattern with no sizes or thresholds to tune, ordering it consistently in every view, making
circle centres unbiased under perspective and lens distortion, solving, and judging the result
(per-view verdicts with reasons, coverage, advice). Knows nothing of tracking or the archive.

patterns  PatternSpec, CalibrationOptions (centre methods), CalibrationError, thresholds
detect    finding a chessboard, or circle-grid candidates in one view (multi-threshold blobs)
order     finding and ordering a circle grid among candidates (lattice growth, symmetries)
centres   sub-pixel dot centroids (coverage centroids with fitted board and dot levels)
conic     the centroid of a circle's distorted image, predicted (Discocal's idea)
refine    the rectify method: re-measuring the dots in fronto-parallel views
fit       the solver (OpenCV's calibration with our flags) and the coverage map
consistency  one board orientation in every view; views that do not fit; disagreeing sets
solve     calibration from detections: the steps, the centre methods, the job, the files
quality   the result, per-view verdicts and reasons, coverage, advice, the calibration file
inputs    views from images, folders, globs, videos and cameras
bench     rendered thermal boards with known intrinsics, every centre method compared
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
    BEST_CENTRE_METHOD,
    CENTRE_LABELS,
    CENTRE_METHODS,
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
from app.core.calibration.quality import CalibrationResult, Detection
from app.core.calibration.solve import (
    CalibrationProgress,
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
    "BEST_CENTRE_METHOD",
    "CENTRE_LABELS",
    "CENTRE_METHODS",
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
