"""The solver: OpenCV's calibration on sets of points, with our flags, and the coverage map."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from app.core.calibration.patterns import CalibrationError, CalibrationOptions, PatternSpec

COVERAGE_STEP_PX = 4  # the coverage map is 1/4 of the image resolution


@dataclass
class Solution:
    rms: float
    camera_matrix: np.ndarray
    dist: np.ndarray
    rvecs: list
    tvecs: list
    std_intrinsics: np.ndarray
    per_view: np.ndarray


def _flags(options: CalibrationOptions, views: int) -> int:
    flags = 0
    if options.fix_aspect_ratio:
        flags |= cv2.CALIB_FIX_ASPECT_RATIO
    if not options.tangential:
        flags |= cv2.CALIB_ZERO_TANGENT_DIST
    if views < 6:
        # a few views cannot pin down the sixth-order radial term; keep it at zero
        flags |= cv2.CALIB_FIX_K3
    return flags


def solve_points(
    points: Sequence[np.ndarray],
    pattern: PatternSpec,
    size: tuple[int, int],
    options: CalibrationOptions,
) -> Solution:
    obj = pattern.object_points()
    objs = [obj] * len(points)
    imgs = [np.asarray(p, np.float32).reshape(-1, 1, 2) for p in points]
    k0 = np.eye(3) if options.fix_aspect_ratio else None
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-9)
    try:
        rms, k, dist, rvecs, tvecs, std_in, _std_ex, per_view = cv2.calibrateCameraExtended(
            objs, imgs, size, k0, None, flags=_flags(options, len(points)), criteria=crit
        )  # type: ignore[call-overload]
    except cv2.error as exc:
        raise CalibrationError(
            f"OpenCV could not calibrate from these {len(points)} views ({exc.err}). Use views "
            "that show the pattern at different angles, not all face-on."
        ) from exc
    if not np.isfinite(rms) or not np.all(np.isfinite(k)):
        raise CalibrationError(
            "The calibration did not converge. Use more views, at different angles."
        )
    return Solution(
        float(rms),
        k,
        dist.reshape(1, -1),
        list(rvecs),
        list(tvecs),
        std_in.ravel(),
        per_view.ravel(),
    )


def coverage(
    points: Sequence[np.ndarray], size: tuple[int, int], step: int = COVERAGE_STEP_PX
) -> tuple[np.ndarray, float]:
    """How many views' patterns cover each step x step block, and the % of the image covered."""
    w, h = size
    cw, ch = max(1, w // step), max(1, h // step)
    heat = np.zeros((ch, cw), np.float32)
    for pts in points:
        hull = cv2.convexHull(
            (np.asarray(pts, np.float32).reshape(-1, 2) / step).astype(np.float32)
        )
        mask = np.zeros((ch, cw), np.uint8)
        cv2.fillConvexPoly(mask, np.round(hull).astype(np.int32), 1)
        heat += mask
    pct = 100.0 * float(np.count_nonzero(heat)) / heat.size
    return heat, pct
