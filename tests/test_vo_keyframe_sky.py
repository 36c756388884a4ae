"""The keyframe's pitch and roll change, from the sky features seen at the keyframe and now.

While the camera vibrates, the level at the keyframe is otherwise the sum of eight or so
frames' measured changes, whose errors add up; the distant features show the change between
the two frames at once."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from app.core.camera import CameraModel
from app.core.ground import ground_from_height_tilt
from app.core.vo.features import REGION_SKY
from app.core.vo.geometry import ViewGeometry, small_rotation
from app.core.vo.heading import sky_rotation
from app.core.vo.keyframe import Keyframe, KeyframeCorrector
from app.core.vo.odometry import PoseIntegrator


def _geometry() -> ViewGeometry:
    cam = CameraModel.nominal(320, 240, 36, 27)
    return ViewGeometry(cam, ground_from_height_tilt(cam, 2.8, 4.6).homography)


def _pixels(geo: ViewGeometry, dirs: np.ndarray, pitch: float, roll: float) -> np.ndarray:
    """Where level-frame directions appear with the camera pitched and rolled on its mount."""
    rays = (small_rotation(pitch, roll) @ geo.R @ dirs.T).T
    px = (geo.K @ rays.T).T
    return px[:, :2] / px[:, 2:3]


def test_sky_level_change_is_the_pitch_and_roll_between_the_two_frames():
    geo = _geometry()
    rng = np.random.default_rng(4)
    az = rng.uniform(-0.25, 0.25, 20)
    el = rng.uniform(0.04, 0.12, 20)  # distant features just above the horizon
    dirs = np.column_stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])
    key_pitch, key_roll = math.radians(0.25), math.radians(-0.1)
    now_pitch, now_roll = math.radians(-0.2), math.radians(0.15)
    key_px = _pixels(geo, dirs, key_pitch, key_roll)
    now_px = _pixels(geo, dirs, now_pitch, now_roll)
    features = SimpleNamespace(
        region=np.full(20, REGION_SKY),
        key_px=key_px.astype(np.float32),
        pts=now_px.astype(np.float32),
    )
    kc = KeyframeCorrector(geo)
    key = Keyframe(np.zeros((2, 2), np.uint8), 0.0, 0.0, 0.0, None)  # type: ignore[arg-type]
    change = kc.sky_level_change(key, PoseIntegrator(), features)  # type: ignore[arg-type]
    assert change is not None
    # the same convention as the frame-to-frame sky fit (which the jitter estimator sums)
    a0, e0 = geo.azimuth_elevation(key_px)
    a1, e1 = geo.azimuth_elevation(now_px)
    fit = sky_rotation(a0, e0, a1, e1, cos_tilt=geo.cos_tilt)
    assert abs(change[0] - fit.dpitch_rad) < math.radians(0.005)
    assert abs(change[1] - fit.droll_rad) < math.radians(0.02)
    assert abs(abs(change[0]) - abs(now_pitch - key_pitch)) < math.radians(0.01)


def test_too_few_sky_features_give_no_change():
    geo = _geometry()
    features = SimpleNamespace(
        region=np.full(5, REGION_SKY),
        key_px=np.full((5, 2), 100.0, np.float32),
        pts=np.full((5, 2), 100.0, np.float32),
    )
    kc = KeyframeCorrector(geo)
    key = Keyframe(np.zeros((2, 2), np.uint8), 0.0, 0.0, 0.0, None)  # type: ignore[arg-type]
    assert kc.sky_level_change(key, PoseIntegrator(), features) is None  # type: ignore[arg-type]
