"""Per-frame ground motion of the camera and the pose it integrates to.

Green ground features of the previous and the current frame are mapped to the ground plane
with the set-up's homography (undistort, then H; with vibration, a de-jitter rotation first).
Both sets are in the camera's own ground frame (x right, y forward of the camera foot point).
A static road point seen at p_prev and p_cur satisfies p_prev = R(dh) p_cur + d, where d is the
camera's displacement in the previous camera frame and dh its change of heading (positive to
the left). The fit is robust (median start, residuals scaled by each point's metres-per-pixel,
outliers such as moving objects dropped, weighted rigid least squares on the rest); the
translation is then taken again for the pooled rotation (DESIGN.md step 6: de-rotate, then a
robust mean of the shifts).

Integration (DESIGN.md step 7): the world pose of the camera foot point is
C_t = C_{t-1} + R(heading_{t-1}) d_t, heading_t = heading_{t-1} + dh_t, with R(a) the
counter-clockwise rotation. Reversing gives a negative forward shift and keeps the heading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .robust import median, median_rows, trimmed_lstsq

WEIGHT_POWER = 2.0


def rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def rigid_fit(src: np.ndarray, dst: np.ndarray, w: np.ndarray) -> tuple[float, np.ndarray]:
    """Weighted least-squares dst ~ R(a) src + t (2-D Procrustes); returns (a, t)."""
    sw = w.sum()
    ms = (w[:, None] * src).sum(0) / sw
    md = (w[:, None] * dst).sum(0) / sw
    s = src - ms
    d = dst - md
    sxx = (w * (s[:, 0] * d[:, 0] + s[:, 1] * d[:, 1])).sum()
    sxy = (w * (s[:, 0] * d[:, 1] - s[:, 1] * d[:, 0])).sum()
    a = math.atan2(sxy, sxx)
    t = md - rot(a) @ ms
    return a, t


@dataclass
class GroundMotion:
    dheading_rad: float  # from the rigid fit (NaN when not measurable)
    sigma_heading_rad: float
    shift_m: np.ndarray  # (2,) displacement for dheading_rad
    inliers: np.ndarray  # bool mask over the input pairs
    n_inliers: int
    residual_px: float  # RMS residual of the inliers in pixels (scaled)


def ground_motion(
    p_prev: np.ndarray,
    p_cur: np.ndarray,
    px_scale_m: np.ndarray,
    prior_dheading: float = 0.0,
    min_pairs: int = 3,
    inlier_px: float = 1.0,
) -> GroundMotion:
    """Robust rigid motion between matched ground points (metres, camera ground frame).

    `px_scale_m` is each point's ground size of one pixel: residuals are judged in pixels, so
    distant points (coarse) and near ones (fine) get fair thresholds and weights."""
    n = len(p_prev)
    nan = float("nan")
    if n < min_pairs:
        return GroundMotion(nan, nan, np.zeros(2), np.zeros(n, bool), 0, nan)
    w = 1.0 / np.maximum(px_scale_m, 1e-4) ** WEIGHT_POWER
    r0 = rot(prior_dheading)
    shifts = p_prev - p_cur @ r0.T
    t = median_rows(shifts)
    a = prior_dheading
    inl = np.ones(n, bool)
    for it in range(3):
        res = np.hypot(*(p_prev - p_cur @ rot(a).T - t).T) / px_scale_m
        if it == 0:
            mad = float(median(res)) * 1.4826
            thr = max(inlier_px, 3.0 * mad)
        else:
            thr = max(inlier_px * 0.6, 3.0 * float(np.sqrt(np.mean(res[inl] ** 2))))
        inl = res < thr
        if np.count_nonzero(inl) < min_pairs:
            return GroundMotion(nan, nan, t, inl, int(np.count_nonzero(inl)), nan)
        a, t = rigid_fit(p_cur[inl], p_prev[inl], w[inl])
    res = np.hypot(*(p_prev - p_cur @ rot(a).T - t).T) / px_scale_m
    rms = float(np.sqrt(np.mean(res[inl] ** 2)))
    # standard error of the angle: residual noise over the spread of the points
    src = p_cur[inl]
    ws = w[inl]
    ms = (ws[:, None] * src).sum(0) / ws.sum()
    spread2 = float((ws * ((src - ms) ** 2).sum(1)).sum() / ws.sum())
    noise_m = max(rms, 0.05) * float(np.sqrt(np.sum(ws * px_scale_m[inl] ** 2) / ws.sum()))
    sigma = noise_m / math.sqrt(max(spread2, 1e-6) * max(np.count_nonzero(inl) - 2, 1))
    return GroundMotion(a, sigma, t, inl, int(np.count_nonzero(inl)), rms)


def shift_for_rotation(
    p_prev: np.ndarray, p_cur: np.ndarray, px_scale_m: np.ndarray, inliers: np.ndarray, a: float
) -> np.ndarray:
    """Camera displacement d for a given rotation: weighted mean of p_prev - R(a) p_cur."""
    if not np.any(inliers):
        return np.zeros(2)
    w = 1.0 / np.maximum(px_scale_m[inliers], 1e-4) ** WEIGHT_POWER
    s = p_prev[inliers] - p_cur[inliers] @ rot(a).T
    return (w[:, None] * s).sum(0) / w.sum()


class PoseIntegrator:
    """World pose of the camera foot point (set-up frame)."""

    def __init__(self) -> None:
        self.x = 0.0
        self.y = 0.0
        self.heading = 0.0  # radians, + = left

    def apply(self, shift_cam: np.ndarray, dheading: float) -> tuple[float, float]:
        """Move by `shift_cam` (previous camera frame) and turn; returns the world (dx, dy)."""
        dw = rot(self.heading) @ np.asarray(shift_cam, np.float64)
        self.x += float(dw[0])
        self.y += float(dw[1])
        self.heading += dheading
        return float(dw[0]), float(dw[1])

    def nudge(self, dheading: float, dx: float) -> None:
        """Absolute corrections (from the mat edges)."""
        self.heading += dheading
        self.x += dx


def ground_jitter(
    az0: np.ndarray, el0: np.ndarray, az1: np.ndarray, el1: np.ndarray, cos_tilt: float = 1.0
) -> tuple[float, float, float, float]:
    """Pitch and roll change of the camera between two frames from ground features alone.

    A ground point seen at depression angle b (= -elevation) moves, when the camera advances by
    dy, by dy cos(az) sin^2(b) / h in depression; a pitch change of the camera (about its x
    axis) lifts every ray by cos(az) times the angle, a roll change (about the optical axis,
    tilted down by t) by -cos(t) sin(az) times it. So the elevation changes fit
    d_el = dpitch cos(az) + k cos(az) sin^2(el) - droll cos(t) sin(az)  (trimmed least
    squares): the three terms have different shapes across the image, and the pitch change is
    measured even while the roller drives. Returns (dpitch, droll, sigma_dpitch, sigma_droll)
    in radians (NaN when the points do not span enough rows or columns)."""
    nan = float("nan")
    n = len(az0)
    if n < 10:
        return nan, nan, nan, nan
    el = 0.5 * (el0 + el1)
    az = 0.5 * (az0 + az1)
    g = np.cos(az) * np.sin(el) ** 2
    if np.ptp(g) < 1e-3:
        return nan, nan, nan, nan
    a = np.column_stack([np.cos(az), g, -cos_tilt * np.sin(az)])
    fit = trimmed_lstsq(a, el1 - el0, min_keep=8)
    if fit is None:
        return nan, nan, nan, nan
    coef, se, keep = fit
    if np.ptp(az[keep]) > 0.1:
        return float(coef[0]), float(coef[2]), float(se[0]), float(se[2])
    return float(coef[0]), nan, float(se[0]), nan


def ground_rotation_samples(
    p_prev: np.ndarray,
    p_cur: np.ndarray,
    shift_m: np.ndarray,
    inliers: np.ndarray,
    px_angle_rad: float,
    shift_sigma_m: float = 0.003,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature rotation measurements from ground features, and their weights.

    The rigid fit weighs points by their along-road precision, which starves the rotation of
    the distant points that measure it best. Seen from the camera, a static point's azimuth
    changes by the rotation plus the parallax of the translation, which the fit has already
    measured: dheading_i = az(p_cur) - az(p_prev - d). Each sample is as good as one pixel
    of azimuth plus the translation's uncertainty over the point's distance, so they pool
    with the sky features' azimuth changes on an equal footing."""
    if not np.any(inliers):
        return np.zeros(0), np.zeros(0)
    a = p_prev[inliers] - shift_m
    b = p_cur[inliers]
    az_a = np.arctan2(a[:, 0], a[:, 1])
    az_b = np.arctan2(b[:, 0], b[:, 1])
    rho2 = (b * b).sum(1)
    var = px_angle_rad**2 + shift_sigma_m**2 / np.maximum(rho2, 1.0)
    return az_b - az_a, (px_angle_rad**2) / var


@dataclass
class JointMotion:
    dheading_rad: float
    shift_m: np.ndarray
    sigma_heading_rad: float


def solve_motion(
    p_prev: np.ndarray,
    p_cur: np.ndarray,
    sigma_x_m: np.ndarray,
    sigma_y_m: np.ndarray,
    start: tuple[float, np.ndarray],
    sky: tuple[float, float] | None = None,
    slip_sigma_m: float = 0.003,
    iterations: int = 2,
) -> JointMotion:
    """Rotation and shift from ground points, the sky's rotation and the roller's motion model.

    Seen from the road alone, a small turn and a sideways shift look alike (the points are all
    ~10 m ahead), so the ground pins the rotation poorly. Two more measurements fix it: the
    distant features' rotation (`sky`: value and standard error), and the motion model of a
    roller: it cannot move sideways, so the camera's displacement is along its mean heading
    over the frame, d ~ s (-sin(dh/2), cos(dh/2)), up to `slip_sigma_m` (an articulated frame
    lets the cab slip a little while steering). Weighted Gauss-Newton on
    p_prev = R(dh) p_cur + d with each point's own along- and across-road precision."""
    a, d = float(start[0]), np.asarray(start[1], np.float64).copy()
    wx = 1.0 / np.maximum(sigma_x_m, 1e-5) ** 2
    wy = 1.0 / np.maximum(sigma_y_m, 1e-5) ** 2
    x, y = p_cur[:, 0], p_cur[:, 1]
    info = 0.0
    for _ in range(iterations):
        c, s = math.cos(a), math.sin(a)
        rx = p_prev[:, 0] - (c * x - s * y) - d[0]
        ry = p_prev[:, 1] - (s * x + c * y) - d[1]
        # d(residual)/d(a, dx, dy)
        jax = s * x + c * y
        jay = -(c * x - s * y)
        n = np.zeros((3, 3))
        g = np.zeros(3)
        n[0, 0] = (wx * jax * jax).sum() + (wy * jay * jay).sum()
        n[0, 1] = n[1, 0] = -(wx * jax).sum()
        n[0, 2] = n[2, 0] = -(wy * jay).sum()
        n[1, 1] = wx.sum()
        n[2, 2] = wy.sum()
        g[0] = (wx * jax * rx).sum() + (wy * jay * ry).sum()
        g[1] = -(wx * rx).sum()
        g[2] = -(wy * ry).sum()
        if sky is not None and math.isfinite(sky[0]) and sky[1] > 0:
            w = 1.0 / sky[1] ** 2
            n[0, 0] += w
            g[0] += w * (sky[0] - a)
        if slip_sigma_m > 0:
            h2c, h2s = math.cos(a / 2), math.sin(a / 2)
            cval = d[0] * h2c + d[1] * h2s
            jc = np.array([0.5 * (-d[0] * h2s + d[1] * h2c), h2c, h2s])
            w = 1.0 / slip_sigma_m**2
            n += w * np.outer(jc, jc)
            g -= w * jc * cval
        try:
            step = np.linalg.solve(n, g)
        except np.linalg.LinAlgError:
            break
        a += float(step[0])
        d += step[1:]
        info = n[0, 0] - n[0, 1:] @ np.linalg.solve(n[1:, 1:], n[1:, 0])
    sigma = 1.0 / math.sqrt(info) if info > 0 else float("nan")
    return JointMotion(a, d, sigma)
