"""Ground features at a car's pace are tracked from the previous image warped by the road
plane's predicted motion: a translation-only Lucas-Kanade window settles short of the true
shift on a patch that a metre of travel has magnified and sheared. And at a standstill, the
road's image settling over several frames tells standing from creeping."""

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


def _headlights(img: np.ndarray) -> np.ndarray:
    """A pool of light that moves with the camera: bright ahead, fading out to the sides."""
    h, w = img.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    pool = 0.25 + 1.5 * np.exp(-(((u - w / 2) / (0.25 * w)) ** 2 + ((v - h) / (0.6 * h)) ** 2))
    return np.clip(img.astype(np.float32) * pool * 0.6, 0, 255).astype(np.uint8)


def _forward_read(warped: bool, night: bool = False) -> np.ndarray:
    w, h = 640, 200
    cam = CameraModel.nominal(w, h, 80.0, 27.0)
    plane = ground_from_height_tilt(cam, 1.65, 9.0)
    geo = ViewGeometry(cam, plane.homography)
    tex = _road_texture()
    img0 = _render(tex, geo, 0.0, (w, h))
    img1 = _render(tex, geo, 1.0, (w, h))
    if night:
        img0, img1 = _headlights(img0), _headlights(img1)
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


def test_headlights_moving_with_the_camera_do_not_hold_the_road_back(monkeypatch):
    import app.core.vo.features as features

    lit = _forward_read(True, night=True)
    assert len(lit) >= 20
    assert abs(float(np.median(lit)) - 1.0) < 0.005
    # without taking the local mean off, the pool's fixed gradient pulls the matches back
    monkeypatch.setattr(features, "_local_contrast", lambda img, sigma=6.0: img)
    raw = _forward_read(True, night=True)
    assert abs(float(np.median(raw)) - 1.0) > abs(float(np.median(lit)) - 1.0)


def test_a_standing_road_settles_and_a_creeping_one_does_not():
    """`settled` compares the features' common displacement over several frames, which the
    features' own tracking noise does not build up and a real creep does."""
    w, h = 640, 200
    cam = CameraModel.nominal(w, h, 80.0, 27.0)
    geo = ViewGeometry(cam, ground_from_height_tilt(cam, 1.65, 9.0).homography)
    tex = _road_texture()
    rng = np.random.default_rng(5)

    def run(step_m: float) -> list[bool]:
        ft = FeatureTracker(w, h, 0, 60, PRESETS["high"], undistort=cam.undistort_points)
        out = []
        for k in range(8):
            img = _render(tex, geo, k * step_m, (w, h)).astype(np.float32)
            img += rng.normal(0.0, 3.0, img.shape).astype(np.float32)  # sensor noise
            ft.step(np.clip(img, 0, 255).astype(np.uint8))
            out.append(ft.settled())
        return out

    standing = run(0.0)
    assert not any(standing[:4]) and all(standing[5:])
    assert not any(run(0.02))  # 2 cm a frame: 0.3 m/s, a roller starting off


def test_a_settled_road_that_drifts_slowly_stays_settled_and_a_start_does_not():
    """The codec and the sensor pattern pull standing features by a tenth of a pixel over a
    dozen frames; that drift must not open a window in which step noise reads as motion. A
    real start, even a slow one, moves the road by more within a frame or two."""
    w, h = 640, 200
    cam = CameraModel.nominal(w, h, 80.0, 27.0)
    geo = ViewGeometry(cam, ground_from_height_tilt(cam, 1.65, 9.0).homography)
    tex = _road_texture()
    rng = np.random.default_rng(6)

    def run(moves_m: list[float]) -> list[bool]:
        ft = FeatureTracker(w, h, 0, 60, PRESETS["high"], undistort=cam.undistort_points)
        out, y = [], 0.0
        for dy in moves_m:
            y += dy
            img = _render(tex, geo, y, (w, h)).astype(np.float32)
            img += rng.normal(0.0, 3.0, img.shape).astype(np.float32)
            ft.step(np.clip(img, 0, 255).astype(np.uint8))
            out.append(ft.settled())
        return out

    # standing, then a drift of 1 mm a frame (about 0.005 px a frame: 0.1 px in 20 frames,
    # twice the still image's noise here): settled throughout
    drift = run([0.0] * 6 + [0.001] * 40)
    assert all(drift[5:])
    # standing, then a start at 1 cm a frame (0.15 m/s) and 2 cm: unsettled within a few
    # frames, and kept so
    slow = run([0.0] * 20 + [0.01] * 12)
    assert all(slow[5:20]) and not any(slow[26:])
    start = run([0.0] * 20 + [0.02] * 8)
    assert all(start[5:20]) and not any(start[23:])


def test_a_settled_image_makes_a_shaky_step_a_standstill():
    from app.core.vo.gate import MotionGate

    gate = MotionGate()
    shaky = np.array([0.002, 0.009])  # 9 mm: the far rows' noise on a standing roller
    assert not gate.standstill(shaky, 0.1, 0.0, 1 / 15)
    assert gate.standstill(shaky, 0.1, 0.0, 1 / 15, settled=True)
    # a real step is never taken for standing, nor a shaken camera's (vibration decides alone)
    assert not MotionGate().standstill(np.array([0.0, 0.05]), 0.1, 0.0, 1 / 15, settled=True)
    assert not MotionGate().standstill(shaky, 0.1, 0.8, 1 / 15, settled=True)
