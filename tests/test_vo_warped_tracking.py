"""Ground features at a car's pace are tracked from the previous image warped by the road
plane's predicted motion: a translation-only Lucas-Kanade window settles short of the true
shift on a patch that a metre of travel has magnified and sheared."""

from __future__ import annotations

import cv2
import numpy as np

from app.core.camera import CameraModel
from app.core.ground import ground_from_height_tilt
from app.core.vo.features import PRESETS, REGION_GROUND, FeatureTracker
from app.core.vo.geometry import ViewGeometry
from app.core.vo.predict import motion_predictor

M_PER_TEX_PX = 0.01  # the road texture's resolution
X0 = -10.0  # texture column 0 at x = -10 m


def _road_texture(seed: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    tex = rng.normal(0.0, 1.0, (4000, 2000)).astype(np.float32)
    tex = cv2.GaussianBlur(tex, (0, 0), 2.5)  # grain of a few centimetres
    tex = cv2.normalize(tex, None, 0, 255, cv2.NORM_MINMAX)
    return tex.astype(np.uint8)


def _render(tex: np.ndarray, geo: ViewGeometry, forward_m: float, size: tuple[int, int]):
    """The road seen after `forward_m` of travel: image px -> ground m (H) -> texture px."""
    shift = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, forward_m], [0.0, 0.0, 1.0]])
    to_tex = np.array(
        [[1 / M_PER_TEX_PX, 0.0, -X0 / M_PER_TEX_PX], [0.0, 1 / M_PER_TEX_PX, 0.0], [0, 0, 1]]
    )
    m = to_tex @ shift @ geo.H
    return cv2.warpPerspective(
        tex, m, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderValue=128
    )


def _forward_read(warped: bool) -> np.ndarray:
    w, h = 640, 200
    cam = CameraModel.nominal(w, h, 80.0, 27.0)
    plane = ground_from_height_tilt(cam, 1.65, 9.0)
    geo = ViewGeometry(cam, plane.homography)
    tex = _road_texture()
    img0 = _render(tex, geo, 0.0, (w, h))
    img1 = _render(tex, geo, 1.0, (w, h))
    ft = FeatureTracker(w, h, 0, 60, PRESETS["high"], undistort=cam.undistort_points)
    ft.step(img0)
    prediction = motion_predictor(geo, geo.H, np.array([0.0, 1.0]), 0.0)
    # the same prediction without the plane's map: the features' flow alone
    plain = lambda und, region: prediction(und, region)  # noqa: E731
    step = ft.step(img1, prediction if warped else plain)
    gnd = step.region == REGION_GROUND
    g0 = geo.to_ground(geo.undistort(step.prev_px[gnd].astype(np.float64)))
    g1 = geo.to_ground(geo.undistort(step.cur_px[gnd].astype(np.float64)))
    near = g1[:, 1] < 10.0  # where the scale change of a metre's travel is largest
    return (g0[near, 1] - g1[near, 1]) / 1.0


def test_warped_tracking_reads_a_metre_as_a_metre():
    warped = _forward_read(True)
    plain = _forward_read(False)
    assert len(warped) >= 20 and len(plain) >= 20
    assert abs(float(np.median(warped)) - 1.0) < 0.005
    assert abs(float(np.median(warped)) - 1.0) < abs(float(np.median(plain)) - 1.0)
