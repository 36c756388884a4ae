"""Calibration patterns, the options of a calibration, and the calibration error type.

Pattern sizes follow OpenCV's `patternSize`: `cols` points per row, `rows` rows of points
(inner corners for a chessboard, circle centres for circle grids). `spacing_mm` is the square
size of a chessboard, the centre distance of a symmetric circle grid, and for an asymmetric grid
OpenCV's `squareSize` convention: points of one row are 2 x spacing apart and the rows are offset
by one spacing (so diagonal neighbours are spacing x sqrt(2) apart).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.core.errors import RollerPathError

PATTERN_KINDS = ("chessboard", "circles", "acircles")
PATTERN_LABELS = {
    "chessboard": "Chessboard",
    "circles": "Symmetric circle grid",
    "acircles": "Asymmetric circle grid",
}
# how circle centres are made unbiased under perspective and lens distortion (see refine.py and
# conic.py): none = the blob centroids as measured; rectify = re-measured in fronto-parallel
# views after each calibration; conic = the calibration fits the centroid of each circle's
# distorted image (its predicted bias removed), Discocal's idea
CENTRE_METHODS = ("none", "rectify", "conic")
BEST_CENTRE_METHOD = "conic"
CENTRE_LABELS = {
    "none": "None (blob centroids)",
    "rectify": "Rectify and re-measure",
    "conic": "Distorted-conic centroid",
}
MIN_VIEWS = 3
RECOMMENDED_VIEWS = 10
RECALIBRATE_RMS_PX = 1.0  # the dissertation's rule
GOOD_RMS_PX = 0.5


class CalibrationError(RollerPathError):
    """The views cannot be calibrated (no pattern, too few views, mixed sizes, bad files)."""


@dataclass(frozen=True)
class PatternSpec:
    kind: str = "chessboard"
    cols: int = 9
    rows: int = 6
    spacing_mm: float = 25.0

    def __post_init__(self) -> None:
        if self.kind not in PATTERN_KINDS:
            raise CalibrationError(
                f"Unknown pattern type {self.kind!r}; use one of {', '.join(PATTERN_KINDS)}."
            )
        if int(self.cols) < 2 or int(self.rows) < 2:
            raise CalibrationError(
                f"The pattern size {self.cols}x{self.rows} is too small: it needs at least 2 "
                "points per row and 2 rows."
            )
        if self.kind == "chessboard" and int(self.cols) == int(self.rows):
            # OpenCV cannot tell the orientation of a square chessboard, but it still works;
            # nothing to refuse here.
            pass
        if not np.isfinite(self.spacing_mm) or self.spacing_mm <= 0:
            raise CalibrationError(
                f"The pattern spacing must be a positive number of millimetres, not {self.spacing_mm}."
            )

    @property
    def size(self) -> tuple[int, int]:
        """OpenCV's patternSize (points per row, rows)."""
        return (int(self.cols), int(self.rows))

    @property
    def point_count(self) -> int:
        return int(self.cols) * int(self.rows)

    @property
    def is_circles(self) -> bool:
        return self.kind in ("circles", "acircles")

    def describe(self) -> str:
        what = {"chessboard": "inner corners", "circles": "circles", "acircles": "circles"}[
            self.kind
        ]
        return (
            f"{PATTERN_LABELS[self.kind].lower()} {self.cols}x{self.rows} {what}, "
            f"{self.spacing_mm:g} mm"
        )

    def object_points(self) -> np.ndarray:
        """(N,3) float32 board coordinates in mm, in OpenCV's detection order."""
        s = float(self.spacing_mm)
        pts = []
        for i in range(int(self.rows)):
            for j in range(int(self.cols)):
                if self.kind == "acircles":
                    pts.append(((2 * j + i % 2) * s, i * s, 0.0))
                else:
                    pts.append((j * s, i * s, 0.0))
        return np.array(pts, dtype=np.float32)

    def nearest_spacing_mm(self) -> float:
        """Distance between neighbouring points on the board."""
        return float(self.spacing_mm * (np.sqrt(2.0) if self.kind == "acircles" else 1.0))


@dataclass(frozen=True)
class CalibrationOptions:
    equalize: bool = False
    equalize_level: float = 2.0  # CLAHE clip limit (1 = none ... 8 = strong)
    invert: bool = False  # Infra-Red Camera: hot = dark for display and detection
    fix_aspect_ratio: bool = False
    tangential: bool = True
    ellipse_correction: bool = False
    save_features: bool = False
    max_refine_iterations: int = 6
    centre_method: str = (
        ""  # one of CENTRE_METHODS; "" = BEST_CENTRE_METHOD with ellipse_correction
    )

    @property
    def centres(self) -> str:
        """The centre method in effect."""
        if self.centre_method:
            if self.centre_method not in CENTRE_METHODS:
                raise CalibrationError(
                    f"Unknown centre method {self.centre_method!r}; use one of "
                    f"{', '.join(CENTRE_METHODS)}."
                )
            return self.centre_method
        return BEST_CENTRE_METHOD if self.ellipse_correction else "none"
