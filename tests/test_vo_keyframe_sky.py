"""The keyframe's pitch and roll change, from the sky features seen at the keyframe and now;
and how far its re-tracking may move a feature from where the frame-to-frame chain put it.

While the camera vibrates, the level at the keyframe is otherwise the sum of eight or so
frames' measured changes, whose errors add up; the distant features show the change between
the two frames at once."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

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


# ------------------------------------------------------------------ the re-tracking's reach
def _textured(seed: int = 3, size: tuple[int, int] = (240, 320)) -> np.ndarray:
    import cv2

    rng = np.random.default_rng(seed)
    img = rng.normal(128, 40, size).astype(np.float32)
    return np.clip(cv2.GaussianBlur(img, (0, 0), 1.5), 0, 255).astype(np.uint8)


def _retrack(shift_px: float, chain_px: float):
    """The keyframe's features matched in an image moved `shift_px` down, starting where a
    chain that read `chain_px` put them, and the matches a re-measurement keeps."""
    key_img = _textured()
    now_img = np.roll(key_img, int(shift_px), axis=0)
    rng = np.random.default_rng(5)
    pk = np.column_stack([rng.uniform(40, 280, 30), rng.uniform(30, 150, 30)]).astype(np.float32)
    pc = (pk + [0.0, chain_px]).astype(np.float64)
    kc = KeyframeCorrector(_geometry())
    found = kc._match(key_img, pk.astype(np.float64), pc, now_img, 15)
    assert found is not None
    pn, st = found
    return kc._keep_close((pk.astype(np.float64), pn), st, pk, pc, now_img, 15), pk


def test_a_chain_short_by_a_few_percent_of_a_long_travel_is_re_measured():
    # 60 px of travel that the chain read 3 % short: 1.8 px to correct, beyond a fixed
    # 1.5 px reach, but within the share a chain can fall short of the feature's own motion
    pairs, pk = _retrack(60, 58.2)
    assert pairs is not None
    key_px, now_px = pairs
    assert len(key_px) >= 20
    assert np.median(now_px[:, 1] - key_px[:, 1]) == pytest.approx(60.0, abs=0.05)


def test_a_match_far_from_a_short_travel_is_not_taken():
    # 5 px of travel that the chain read as 2: a correction of 3 px is beyond any shortfall
    # of the chain (1.5 px + 8 % of 2 px); the keyframe keeps out of it
    pairs, _ = _retrack(5, 2.0)
    assert pairs is None
