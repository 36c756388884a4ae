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

from app.core.vo.robust import inverse_small, median, trimmed_lstsq

WEIGHT_POWER = 2.0
# points within this many pixels of the predicted motion support it (`ground_motion`)
PREDICTED_START_PX = 2.0
PREDICTED_SUPPORT = 0.2  # ... and this share of the points at least
# The road is one rigid plane: its points agree on the motion to within the tracking noise
# (a few tenths of a pixel; the roller sites' fits end at 0.2-0.6 px RMS). A fit that ends
# far beyond it has taken in a second group: points above the road (a parked car's side, a
# kerb) read more motion the higher they are, so they scatter among themselves as well. The
# fit is then taken again from the tightest group (`_tightest_group`).
SPLIT_RMS_PX = 1.0
GROUP_PX = 1.0  # points within this many pixels of one point's motion agree with it
GROUP_SHARE = 0.3  # ... and the tightest group must hold this share of the points


def rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def rigid_fit(
    sx: np.ndarray, sy: np.ndarray, dx: np.ndarray, dy: np.ndarray, w: np.ndarray
) -> tuple[float, float, float]:
    """Weighted least-squares dst ~ R(a) src + t (2-D Procrustes) on coordinate vectors;
    returns (a, tx, ty). The weighted cross-covariance of the centred sets comes from raw
    sums (a handful of dot products, no temporaries)."""
    sw = float(w.sum())
    wsx, wsy = w * sx, w * sy
    msx, msy = float(wsx.sum()) / sw, float(wsy.sum()) / sw
    mdx, mdy = float(w @ dx) / sw, float(w @ dy) / sw
    m00 = float(wsx @ dx) - sw * msx * mdx
    m01 = float(wsx @ dy) - sw * msx * mdy
    m10 = float(wsy @ dx) - sw * msy * mdx
    m11 = float(wsy @ dy) - sw * msy * mdy
    a = math.atan2(m01 - m10, m00 + m11)
    c, s = math.cos(a), math.sin(a)
    return a, mdx - (c * msx - s * msy), mdy - (s * msx + c * msy)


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
    predicted: tuple[np.ndarray, float] | None = None,
) -> GroundMotion:
    """Robust rigid motion between matched ground points (metres, camera ground frame).

    `px_scale_m` is each point's ground size of one pixel: residuals are judged in pixels, so
    distant points (coarse) and near ones (fine) get fair thresholds and weights.

    `predicted` is (the shift the last step predicts, the most a vehicle's step can differ
    from it in one frame, m). When the points' median shift lies beyond that bound, the
    majority is not the road moving: on a car the textured road can leave the image within a
    frame (a zebra crossing passing below), and what is left are kerb and shadow lines along
    the travel, where Lucas-Kanade sees no motion along the edge and returns "standing". The
    fit then starts from the prediction instead, and keeps the points that move as it says
    (`PREDICTED_START_PX`; at least a fifth of them). Only a majority reading *less* motion
    is overruled: a real change of motion (braking, a bumped camera) moves every road point,
    none stays with the old motion, and the median stands for the motion gate to judge."""
    n = len(p_prev)
    nan = float("nan")
    if n < min_pairs:
        return GroundMotion(nan, nan, np.zeros(2), np.zeros(n, bool), 0, nan)
    w = 1.0 / np.maximum(px_scale_m, 1e-4) ** WEIGHT_POWER
    # coordinate vectors (contiguous: the sums below are dot products)
    qx, qy = np.ascontiguousarray(np.asarray(p_prev, np.float64).T)
    cx, cy = np.ascontiguousarray(np.asarray(p_cur, np.float64).T)

    def residual_px(a: float, tx: float, ty: float) -> np.ndarray:
        c, s = math.cos(a), math.sin(a)
        return np.hypot(qx - (c * cx - s * cy) - tx, qy - (s * cx + c * cy) - ty) / px_scale_m

    c0, s0 = math.cos(prior_dheading), math.sin(prior_dheading)
    tx = median(qx - (c0 * cx - s0 * cy))
    ty = median(qy - (s0 * cx + c0 * cy))
    a = prior_dheading
    from_prediction = False
    if predicted is not None:
        pred, bound = predicted
        px_, py_ = float(pred[0]), float(pred[1])
        # only a majority reading less motion than the prediction (edges read "standing",
        # never faster); a real change of motion moves every road point, and none stays
        # with the old motion
        slower = math.hypot(tx, ty) < math.hypot(px_, py_)
        if slower and math.hypot(tx - px_, ty - py_) > bound:
            res = residual_px(a, px_, py_)
            support = int(np.count_nonzero(res < PREDICTED_START_PX))
            if support >= max(min_pairs, PREDICTED_SUPPORT * n):
                tx, ty, from_prediction = px_, py_, True
    inl = np.ones(n, bool)
    for it in range(3):
        res = residual_px(a, tx, ty)
        if it == 0 and from_prediction:
            thr = PREDICTED_START_PX
        elif it == 0:
            thr = max(inlier_px, 3.0 * float(median(res)) * 1.4826)
        else:
            ri = res[inl]
            thr = max(inlier_px * 0.6, 3.0 * math.sqrt(float(ri @ ri) / len(ri)))
        inl = res < thr
        n_in = int(np.count_nonzero(inl))
        if n_in < min_pairs:
            return GroundMotion(nan, nan, np.array([tx, ty]), inl, n_in, nan)
        a, tx, ty = rigid_fit(cx[inl], cy[inl], qx[inl], qy[inl], w[inl])
    ri = residual_px(a, tx, ty)[inl]
    rms = math.sqrt(float(ri @ ri) / len(ri))
    if rms > SPLIT_RMS_PX:
        # a second group also bends the fit's rotation (points that read more motion on
        # one side look like a turn): the groups are looked for at the prior's rotation too
        group = _tightest_group(residual_px, (a, prior_dheading), qx, qy, cx, cy, min_pairs)
        if group is not None:
            a2, tx2, ty2 = rigid_fit(cx[group], cy[group], qx[group], qy[group], w[group])
            r2 = residual_px(a2, tx2, ty2)[group]
            rms2 = math.sqrt(float(r2 @ r2) / len(r2))
            if rms2 < 0.5 * rms:
                a, tx, ty, inl, rms = a2, tx2, ty2, group, rms2
                n_in = int(np.count_nonzero(inl))
    t = np.array([tx, ty])
    # standard error of the angle: residual noise over the spread of the points
    ws = w[inl]
    sw = float(ws.sum())
    sx, sy = cx[inl], cy[inl]
    ex, ey = sx - float(ws @ sx) / sw, sy - float(ws @ sy) / sw
    spread2 = float(ws @ (ex * ex + ey * ey)) / sw
    pk = px_scale_m[inl]
    noise_m = max(rms, 0.05) * math.sqrt(float(ws @ (pk * pk)) / sw)
    sigma = noise_m / math.sqrt(max(spread2, 1e-6) * max(n_in - 2, 1))
    return GroundMotion(a, sigma, t, inl, n_in, rms)


def _tightest_group(
    residual_px, angles: tuple[float, ...], qx, qy, cx, cy, min_pairs: int
) -> np.ndarray | None:
    """The largest set of points that move as one of them does (within `GROUP_PX`, for one
    of the rotations `angles`), or None when no group holds `GROUP_SHARE` of the points (or
    `min_pairs`). Each point's own translation is a candidate; ties go to the group whose
    residuals are the smallest."""
    best, best_key = None, (0, 0.0)
    for a in angles:
        c, s = math.cos(a), math.sin(a)
        tx_all = qx - (c * cx - s * cy)
        ty_all = qy - (s * cx + c * cy)
        for j in range(len(qx)):
            res = residual_px(a, float(tx_all[j]), float(ty_all[j]))
            member = res < GROUP_PX
            key = (int(np.count_nonzero(member)), -float(res[member].sum()))
            if key > best_key:
                best, best_key = member, key
    if best is None or best_key[0] < max(min_pairs, GROUP_SHARE * len(qx)):
        return None
    return best


class PoseIntegrator:
    """World pose of the camera foot point (set-up frame)."""

    def __init__(self) -> None:
        self.x = 0.0
        self.y = 0.0
        self.heading = 0.0  # radians, + = left
        # the camera's rotation as measured frame by frame (the edges' absolute nudges left
        # out): what the images themselves turned by between two frames
        self.turned = 0.0

    def apply(self, shift_cam: np.ndarray, dheading: float) -> tuple[float, float]:
        """Move by `shift_cam` (previous camera frame) and turn; returns the world (dx, dy)."""
        dw = rot(self.heading) @ np.asarray(shift_cam, np.float64)
        self.x += float(dw[0])
        self.y += float(dw[1])
        self.heading += dheading
        self.turned += dheading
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
    axis_rad: float = 0.0,
    lever_m: float = 0.0,
) -> JointMotion:
    """Rotation and shift from ground points, the sky's rotation and the roller's motion model.

    Seen from the road alone, a small turn and a sideways shift look alike (the points are all
    ~10 m ahead), so the ground pins the rotation poorly. Two more measurements fix it: the
    distant features' rotation (`sky`: value and standard error), and the motion model of a
    roller: it cannot move sideways, so the camera's displacement is along its mean heading
    over the frame, d ~ s (-sin(axis + dh/2), cos(axis + dh/2)), up to `slip_sigma_m` (an
    articulated frame lets the cab slip a little while steering). `axis_rad` is the roller's
    forward axis in the camera's ground frame (the camera's pan against the set-up's +y less
    its mount yaw): a roller started 1.7 degrees off the mat moves 3 cm sideways per metre in
    that frame, and a model along +y instead reads that as a turn (0.02 degrees a frame at
    walking pace, which the mat edges then have to pull back). Weighted Gauss-Newton on
    p_prev = R(dh) p_cur + d with each point's own along- and across-road precision.

    `lever_m` is how far the camera rides ahead of the axle the vehicle turns about: the
    wheels do not slip sideways, so the axle moves along the axis and the camera swings by
    -lever * dh across it (`TrackerConfig.camera_lever_m`); the model's sideways shift is
    that, not zero."""
    a, d = float(start[0]), np.asarray(start[1], np.float64).copy()
    wx = 1.0 / np.maximum(sigma_x_m, 1e-5) ** 2
    wy = 1.0 / np.maximum(sigma_y_m, 1e-5) ** 2
    # coordinate vectors (contiguous: the normal equations' sums are dot products)
    x, y = np.ascontiguousarray(np.asarray(p_cur, np.float64).T)
    px, py = np.ascontiguousarray(np.asarray(p_prev, np.float64).T)
    sum_wx, sum_wy = float(wx.sum()), float(wy.sum())
    use_sky = sky is not None and math.isfinite(sky[0]) and sky[1] > 0
    info = 0.0
    for _ in range(iterations):
        c, s = math.cos(a), math.sin(a)
        # d(residual)/d(a, dx, dy): x residual (jax, -1, 0), y residual (jay, 0, -1)
        jax = s * x + c * y
        jay = s * y - c * x
        rx = px + jay - d[0]
        ry = py - jax - d[1]
        wjx, wjy = wx * jax, wy * jay
        n01, n02 = -float(wjx.sum()), -float(wjy.sum())
        n = np.array(
            [
                [float(wjx @ jax) + float(wjy @ jay), n01, n02],
                [n01, sum_wx, 0.0],
                [n02, 0.0, sum_wy],
            ]
        )
        g = np.array([float(wjx @ rx) + float(wjy @ ry), -float(wx @ rx), -float(wy @ ry)])
        if use_sky:
            assert sky is not None
            w = 1.0 / sky[1] ** 2
            n[0, 0] += w
            g[0] += w * (sky[0] - a)
        if slip_sigma_m > 0:
            h2c, h2s = math.cos(axis_rad + a / 2), math.sin(axis_rad + a / 2)
            cval = d[0] * h2c + d[1] * h2s + lever_m * a
            jc = np.array([0.5 * (-d[0] * h2s + d[1] * h2c) + lever_m, h2c, h2s])
            w = 1.0 / slip_sigma_m**2
            n += w * np.outer(jc, jc)
            g -= w * jc * cval
        cov = inverse_small(n)
        if cov is None:
            break
        step = cov @ g
        a += float(step[0])
        d += step[1:]
        # the information on the angle with the shift free: 1 / (N^-1)[0, 0]
        info = 1.0 / cov[0, 0] if cov[0, 0] > 0 else 0.0
    sigma = 1.0 / math.sqrt(info) if info > 0 else float("nan")
    return JointMotion(a, d, sigma)
