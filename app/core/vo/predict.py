"""Where the features should be in the next frame, and how deep Lucas-Kanade must search.

At a roller's speed the image moves a few pixels a frame; between sections, or on a car, up
to a metre of travel a frame moves the near road by tens of pixels, beyond the reach of a
plain pyramidal search. The last measured step predicts each feature's position
(`motion_predictor`: a ground point moves rigidly on the ground plane, a distant one turns
with the heading) and Lucas-Kanade starts there; without a step to go by (the start, after a
gap) the pyramid is made deep enough for the fastest motion of the profile (`pyramid_levels`).
"""

from __future__ import annotations

import math

import numpy as np

from app.core.vo.features import REGION_SKY, FeatureTracker
from app.core.vo.geometry import ViewGeometry

MAX_LEVELS = 5


def motion_predictor(
    geo: ViewGeometry, ground_h: np.ndarray, shift_m: np.ndarray, dheading_rad: float
) -> MotionPrediction:
    """Where each feature should appear after a step (shift, turn) of the camera: a ground
    point moves rigidly on the ground plane (p_cur = R(dh)^T (p_prev - d)), a distant one
    only turns with the heading (its azimuth grows by dh). Both are one 3x3 map of
    undistorted pixels; the result is the predicted flow in undistorted pixels, which the
    feature tracker adds to the raw positions (the lens distortion changes little over a
    frame's flow: Lucas-Kanade's search absorbs the difference)."""
    c, s = math.cos(dheading_rad), math.sin(dheading_rad)
    d0, d1 = float(shift_m[0]), float(shift_m[1])
    rigid = np.array([[c, s, -(c * d0 + s * d1)], [-s, c, s * d0 - c * d1], [0.0, 0.0, 1.0]])
    h_ground = np.linalg.inv(ground_h) @ rigid @ ground_h
    turn = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    h_sky = geo.K @ geo.R @ turn @ geo.R.T @ geo.Kinv

    return MotionPrediction(geo, h_ground, h_sky)


class MotionPrediction:
    """The predicted flow of each feature (`__call__`), and the road plane's predicted map
    from the previous image to this one (`ground_h`, undistorted px), by which the feature
    tracker warps the previous image before tracking the ground features in it."""

    def __init__(self, geo: ViewGeometry, ground_h: np.ndarray, sky_h: np.ndarray) -> None:
        self.geo = geo
        self.ground_h = ground_h
        self.sky_h = sky_h

    def __call__(self, und: np.ndarray, region: np.ndarray) -> np.ndarray | None:
        if not len(und):
            return None
        sky = region == REGION_SKY
        out = np.empty((len(und), 2))
        out[sky] = self.geo.apply(self.sky_h, und[sky])
        out[~sky] = self.geo.apply(self.ground_h, und[~sky])
        out -= und
        out[~np.isfinite(out).all(axis=1)] = 0.0
        return out


def bottom_px_per_m(geo: ViewGeometry, features: FeatureTracker) -> float:
    """Image shift (px) per metre of forward travel at the bottom row (the largest)."""
    w, h = features.width, features.height
    g = geo.to_ground(geo.undistort(np.array([[w / 2.0, h - 1.0]])))
    y = float(g[0, 1]) if np.isfinite(g[0, 1]) and g[0, 1] > 0 else 3.0
    return geo.fy * geo.height_m / (y * y)


def pyramid_levels(geo: ViewGeometry, features: FeatureTracker, travel_m: float) -> int:
    """Pyramid levels for `travel_m` of forward travel in one frame. The largest image shift
    is at the bottom row: f h travel / (y (y - travel)) pixels for a ground point y ahead;
    each level doubles the reach of the window's half-width."""
    w, h = features.width, features.height
    g = geo.to_ground(geo.undistort(np.array([[w / 2.0, h - 1.0]])))
    y = float(g[0, 1]) if np.isfinite(g[0, 1]) and g[0, 1] > 0 else 3.0
    travel = min(travel_m, 0.5 * y)
    shift_px = geo.fy * geo.height_m * travel / (y * (y - travel))
    half = max(features.lk_window // 2, 1)
    need = math.ceil(math.log2(max(shift_px / half, 1.0)))
    return int(min(max(need, features.lk_levels), MAX_LEVELS))
