"""Unbiased circle centres: the centroid of each circle's distorted image, predicted by the model.

A circle on the board projects, through the pinhole, to an ellipse whose centre is not the image
of the circle's centre; lens distortion then bends the ellipse into a curve that is no conic at
all. What the detector measures is the centroid of that distorted region (`centres.py`). The
anchor (Song et al., "Unbiased Estimator for Distorted Conics in Camera Calibration", CVPR 2024)
makes the calibration predict that centroid, from the region's moments, instead of the projected
centre. This module does the same numerically, in our own way:

- the circle's rim (radius r on the board) is sampled at 96 points, projected with the current
  intrinsics, distortion and the view's pose, and the centroid of the resulting polygon is
  taken by Green's theorem (the first moments of the distorted region, exact to the polygon's
  sampling);
- the bias of each dot is that centroid minus the projection of the circle's centre;
- the calibration is solved again with the measured centroids minus their biases (which makes
  its residuals those of the measured against the predicted centroids), and the biases are
  predicted again with the new solution, until they stop changing (2-4 rounds).

The board radius r is not asked of the user: the measured areas of the dots against the
predicted areas of a unit circle give it (area grows as r^2).
"""

from __future__ import annotations

import cv2
import numpy as np

RIM_SAMPLES = 96


def _rim(obj: np.ndarray, radius: float) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * np.pi, RIM_SAMPLES, endpoint=False)
    ring = np.column_stack([np.cos(t), np.sin(t), np.zeros_like(t)]) * radius
    return (obj[:, None, :] + ring[None, :, :]).reshape(-1, 3)


def _polygon_moments(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(areas (N,), centroids (N,2)) of N closed polygons (N, M, 2) by Green's theorem."""
    x, y = poly[..., 0], poly[..., 1]
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum(axis=1)
    safe = np.where(np.abs(area) > 1e-12, area, 1e-12)
    cx = ((x + xn) * cross).sum(axis=1) / (6.0 * safe)
    cy = ((y + yn) * cross).sum(axis=1) / (6.0 * safe)
    return np.abs(area), np.column_stack([cx, cy])


def distorted_centroids(
    obj: np.ndarray,
    radius: float,
    rvec: np.ndarray,
    tvec: np.ndarray,
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centroids (N,2), projected centres (N,2), areas (N,)) of the board's circles in a view."""
    obj = np.asarray(obj, np.float64).reshape(-1, 3)
    rim = _rim(obj, radius)
    pts = np.vstack([obj, rim])
    proj, _ = cv2.projectPoints(pts, rvec, tvec, camera_matrix, distortion)
    proj = proj.reshape(-1, 2)
    n = len(obj)
    centres = proj[:n]
    poly = proj[n:].reshape(n, RIM_SAMPLES, 2)
    areas, centroids = _polygon_moments(poly)
    return centroids, centres, areas


def estimate_radius(
    obj: np.ndarray,
    measured_areas: list[np.ndarray],
    rvecs: list[np.ndarray],
    tvecs: list[np.ndarray],
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
) -> float | None:
    """The circles' board radius (board units) from their measured image areas, or None."""
    ratios = []
    for areas, r, t in zip(measured_areas, rvecs, tvecs):
        _c, _p, unit = distorted_centroids(obj, 1.0, r, t, camera_matrix, distortion)
        good = np.isfinite(areas) & (unit > 0)
        ratios.extend(np.asarray(areas)[good] / unit[good])
    if not ratios:
        return None
    return float(np.sqrt(np.median(ratios)))


def centroid_bias(
    obj: np.ndarray,
    radius: float,
    rvec: np.ndarray,
    tvec: np.ndarray,
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
) -> np.ndarray:
    """(N,2) centroid of each distorted circle image minus the image of its centre."""
    cen, proj, _ = distorted_centroids(obj, radius, rvec, tvec, camera_matrix, distortion)
    return cen - proj
