"""Ground features that are not on the road plane, found from their own motion.

The homography maps every ground feature as if it lay on the road. A point raised by h_p
(a sidewalk behind a kerb, a parked car's bumper, a kerb stone's top) is seen along the
same ray, so it maps to k = h / (h - h_p) times its true distance from the camera's foot
point, and its mapped motion is k times the camera's: p_prev - (R p_cur + d) = (k - 1) d.
At a roller's pace that is well inside the tracking noise of one frame, but it is the same
every frame; at a car's pace (a metre a frame, a 12 cm kerb seen from 1.65 m: k - 1 = 0.08)
it is 8 cm a frame, about a pixel at 10 m, which no per-frame outlier test sees, and
sidewalks on one side bend every step into a turn.

So each ground feature keeps a running weighted fit of its k - 1 (`learn`): the residual of
its mapped motion along the frame's fitted shift, over the shift's length, weighted by the
shift over the point's noise (the metres one pixel covers there). Its standard error is the
noise model's or, where larger, the readings' own scatter. `drop_off_plane` leaves
out of the motion fit the features whose fit stands clear of the road's own (the median of
the features, so a homography a little off in scale moves them all and flags none).
"""

from __future__ import annotations

import math

import numpy as np

from app.core.vo.features import FeatureTracker
from app.core.vo.odometry import JointMotion

# a feature is off the plane from this relative lift on: 5 cm under a car's camera at
# 1.65 m, 9 cm under a roller's at 3 m
LIFT_MIN = 0.03
LIFT_SIGMAS = 4.0  # ... and this many standard errors of its own fit clear of the road's
LIFT_NOISE_PX = 0.3  # tracking noise of one feature along its motion (px, with margin)
LIFT_MAX_FRAME = 0.5  # a frame's reading beyond this is a bad track or a moving object
LIFT_MIN_SHIFT_M = 0.02  # steps shorter than this teach nothing (standing, creeping)
REF_MAX_SE = 0.02  # features whose fit is this good define the road's own value
MIN_REF = 5
MIN_FRAMES = 3  # readings before a feature can be judged


def learn(
    features: FeatureTracker,
    idx: np.ndarray,
    g0: np.ndarray,
    g1: np.ndarray,
    px_m: np.ndarray,
    joint: JointMotion,
) -> None:
    """Add this frame to the lift fits of features `idx`, seen at ground points g0 (previous
    frame) and g1 (this frame) with `px_m` metres per pixel along the road, for the frame's
    motion `joint` (p_prev = R(dh) p_cur + d)."""
    d = np.asarray(joint.shift_m, np.float64)
    length = float(math.hypot(d[0], d[1]))
    if not math.isfinite(length) or length < LIFT_MIN_SHIFT_M or not len(idx):
        return
    if not math.isfinite(joint.dheading_rad):
        return
    c, s = math.cos(joint.dheading_rad), math.sin(joint.dheading_rad)
    pred_x = c * g1[:, 0] - s * g1[:, 1] + d[0]
    pred_y = s * g1[:, 0] + c * g1[:, 1] + d[1]
    along = ((g0[:, 0] - pred_x) * d[0] + (g0[:, 1] - pred_y) * d[1]) / length
    k1 = along / length  # this frame's k - 1
    sigma = np.maximum(px_m, 1e-4) * LIFT_NOISE_PX / length
    ok = np.isfinite(k1) & (np.abs(k1) < LIFT_MAX_FRAME)
    w = 1.0 / sigma[ok] ** 2
    fit = features.lift
    i, k = idx[ok], k1[ok]
    fit[i, 0] += w * k
    fit[i, 1] += w
    fit[i, 2] += w * k * k
    fit[i, 3] += 1.0


def off_plane(features: FeatureTracker, idx: np.ndarray) -> np.ndarray:
    """Which of features `idx` stand clear of the road plane (bool mask over idx)."""
    fit = features.lift[idx]
    den, n = fit[:, 1], fit[:, 3]
    have = (den > 0) & (n >= MIN_FRAMES)
    out = np.zeros(len(idx), bool)
    if not np.any(have):
        return out
    k = np.zeros(len(idx))
    se = np.full(len(idx), np.inf)
    kh = fit[have, 0] / den[have]
    k[have] = kh
    # the standard error the noise model gives, or the readings' own scatter where that is
    # the larger (fast image motion tracks worse than the model says)
    scatter = np.maximum(fit[have, 2] / den[have] - kh * kh, 0.0) * den[have] / n[have]
    se[have] = np.sqrt(np.maximum(scatter, 1.0) / den[have])
    good = se < REF_MAX_SE
    ref = float(np.median(k[good])) if np.count_nonzero(good) >= MIN_REF else 0.0
    gap = np.abs(k - ref)
    out = have & (gap > LIFT_MIN) & (gap > LIFT_SIGMAS * se)
    return out
