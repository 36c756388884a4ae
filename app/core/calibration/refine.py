"""Iterative refinement of circle centres in fronto-parallel views (the ellipse correction).

The centre of the ellipse a tilted circle projects to is not the projection of the circle's
centre, and lens distortion bends the ellipse further; both bias the control points of a circle
grid. After a first calibration every view is resampled into a fronto-parallel, distortion-free
image of the board (each pixel of the rectified image is a known board position, projected into
the raw image with the current intrinsics, distortion and the view's pose). There the dots are
circles again, so their centres can be measured without that bias. Each measured centre is a
board position, which is projected back into the raw image with the same model; the views are
recalibrated and the cycle repeats until the RMS stops improving (after Datta, Kim and Kanade,
"Accurate camera calibration using iterative refinement of control points", 2009, and the
heated-bulb board of Ellmauthaler et al., 2013, that the dissertation wanted to follow).
"""

from __future__ import annotations

import cv2
import numpy as np

from app.core.calibration.centres import measure_centroids
from app.core.calibration.patterns import PatternSpec

RECTIFIED_PX_PER_SPACING = 40.0


def rectify_view(
    grey_dark: np.ndarray,
    pattern: PatternSpec,
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
    rvec: np.ndarray,
    tvec: np.ndarray,
    px_per_spacing: float = RECTIFIED_PX_PER_SPACING,
) -> tuple[np.ndarray, float, np.ndarray]:
    """Fronto-parallel image of the board: (image, px per mm, board mm of pixel (0,0))."""
    obj = pattern.object_points().astype(np.float64)
    step = pattern.nearest_spacing_mm()
    ppm = px_per_spacing / step
    margin = step
    x0, y0 = obj[:, 0].min() - margin, obj[:, 1].min() - margin
    x1, y1 = obj[:, 0].max() + margin, obj[:, 1].max() + margin
    w = int(np.ceil((x1 - x0) * ppm)) + 1
    h = int(np.ceil((y1 - y0) * ppm)) + 1
    xs = x0 + np.arange(w) / ppm
    ys = y0 + np.arange(h) / ppm
    gx, gy = np.meshgrid(xs, ys)
    board = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    raw, _ = cv2.projectPoints(board, rvec, tvec, camera_matrix, distortion)
    raw = raw.reshape(h, w, 2).astype(np.float32)
    rect = cv2.remap(
        grey_dark.astype(np.float32),
        raw[..., 0],
        raw[..., 1],
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    return rect, ppm, np.array([x0, y0])


def _dot_radius(rect: np.ndarray, nodes_px: np.ndarray, half: float) -> float:
    """Typical dot radius in the rectified image, from the half-contrast area around each node."""
    radii = []
    h, w = rect.shape
    r = int(half)
    for x, y in nodes_px[:: max(1, len(nodes_px) // 12)]:
        xi, yi = int(round(x)), int(round(y))
        if xi - r < 0 or yi - r < 0 or xi + r + 1 > w or yi + r + 1 > h:
            continue
        win = rect[yi - r : yi + r + 1, xi - r : xi + r + 1]
        bg = float(np.median(np.concatenate([win[0], win[-1], win[:, 0], win[:, -1]])))
        fg = float(np.percentile(win, 3))
        if bg - fg < 3:
            continue
        area = float(np.count_nonzero(win < 0.5 * (bg + fg)))
        radii.append(np.sqrt(area / np.pi))
    return float(np.median(radii)) if radii else 0.3 * 2 * half


def refine_view_points(
    grey_dark: np.ndarray,
    pattern: PatternSpec,
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
    rvec: np.ndarray,
    tvec: np.ndarray,
    previous: np.ndarray,
) -> np.ndarray:
    """New raw-image centres (N,2) for one view; a dot that cannot be measured keeps `previous`.

    The rectified image is sampled at about the view's own finest resolution (so a big dot
    close to the camera loses no detail), and each dot's coverage centroid is measured there
    (`centres.coverage_centroid`): face-on and undistorted, a dot blurred on the board or by the
    lens is symmetric about its centre, so that centroid is unbiased.
    """
    prev = np.asarray(previous, np.float64).reshape(-1, 2)
    d = np.linalg.norm(prev[:, None] - prev[None], axis=2)
    np.fill_diagonal(d, np.inf)
    image_step = float(np.max(d.min(axis=1)))
    px_per_spacing = float(np.clip(image_step, RECTIFIED_PX_PER_SPACING, 70.0))
    rect, ppm, origin = rectify_view(
        grey_dark, pattern, camera_matrix, distortion, rvec, tvec, px_per_spacing
    )
    obj = pattern.object_points().astype(np.float64)
    nodes = (obj[:, :2] - origin) * ppm - 0.0
    half = 0.5 * px_per_spacing
    radius = _dot_radius(rect, nodes, half)
    axes = np.full((len(nodes), 2), 2.0 * radius)
    centres, _areas, _blur, ok = measure_centroids(rect, nodes, axes, np.zeros(len(nodes)), True)
    board = obj.copy()
    board[ok, :2] = centres[ok] / ppm + origin
    raw, _ = cv2.projectPoints(board, rvec, tvec, camera_matrix, distortion)
    raw = raw.reshape(-1, 2)
    out = prev.copy()
    out[ok] = raw[ok]
    return out.astype(np.float32)
