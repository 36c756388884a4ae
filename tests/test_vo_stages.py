"""The tracker's stages on their own: frame check, jitter, motion gate, keyframes, mat edges."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math

import numpy as np
import pytest

from app.core.ground import ground_from_picks
from app.core.vo.edgefix import EdgeFixer, reference_edges
from app.core.vo.features import PRESETS, PresetName
from app.core.vo.frame import FrameChecker, preset_for
from app.core.vo.gate import MotionGate
from app.core.vo.geometry import ViewGeometry
from app.core.vo.heading import SkyRotation
from app.core.vo.jitter import JitterEstimator
from app.core.vo.keyframe import Keyframe
from app.core.vo.odometry import PoseIntegrator
from app.core.vo.status import FrameStatus
from app.core.vo.tracker import Tracker, TrackerConfig, TrackerError

FPS = 15.0
HIGH = PRESETS[PresetName.HIGH]


@pytest.fixture(scope="module")
def scene():
    from app.core.simulate.scenarios import make_scenario

    sc = make_scenario("freeway-day-a", seconds=1)
    s = sc.setup
    ground = ground_from_picks(
        sc.camera, s["points_px"], s["lane_width_m"], s["d1_m"], s["d2_m"], s["d3_m"]
    )
    return sc, ground


def _geometry(scene) -> ViewGeometry:
    sc, ground = scene
    return ViewGeometry(sc.camera, ground.homography)


# ------------------------------------------------------------------ enums
def test_statuses_and_presets_read_as_their_old_strings():
    assert FrameStatus.JUMP_HELD == "jump held" and FrameStatus.WARMING_UP == "warming up"
    assert {s.value for s in FrameStatus} == {
        "ok",
        "warming up",
        "standstill",
        "no ground features",
        "jump held",
        "black",
        "featureless",
        "frozen",
    }
    # what CSV, JSON and f-strings write is the plain string
    buf = io.StringIO()
    csv.writer(buf).writerow([FrameStatus.NO_GROUND, PresetName.HIGH])
    assert buf.getvalue().strip() == "no ground features,high"
    assert json.dumps({"s": FrameStatus.STANDSTILL}) == '{"s": "standstill"}'
    assert f"{FrameStatus.OK}/{PresetName.AUTO}" == "ok/auto"
    assert list(PRESETS) == ["low", "medium", "high"] and PRESETS["high"] is HIGH
    assert preset_for(" High ") == ("high", HIGH)
    assert preset_for("auto") == ("auto", HIGH)
    with pytest.raises(TrackerError, match="auto, low, medium, high"):
        preset_for("ultra")


# ------------------------------------------------------------------ frame check
def test_frame_checker_flags_black_featureless_and_frozen_frames():
    rng = np.random.default_rng(1)
    check = FrameChecker()
    assert check.status(np.zeros((240, 320), np.uint8)) is FrameStatus.BLACK
    assert check.status(np.full((240, 320), 120, np.uint8)) is FrameStatus.FEATURELESS
    img = rng.integers(0, 255, (240, 320), dtype=np.uint8)
    assert check.status(img) is FrameStatus.OK
    assert check.status(img.copy()) is FrameStatus.FROZEN
    img2 = img.copy()
    img2[0, 0] ^= 1
    assert check.status(img2) is FrameStatus.OK


# ------------------------------------------------------------------ jitter
def _sky(dpitch: float, n: int = 20, sigma: float = 2e-5) -> SkyRotation:
    return SkyRotation(0.0, np.zeros(n), 1e-5, dpitch, 0.0, n, sigma, sigma)


def test_jitter_stays_off_on_a_steady_camera(scene):
    jit = JitterEstimator(_geometry(scene), 0.1 / scene[0].camera.fx)
    rng = np.random.default_rng(0)
    for _ in range(60):  # measurement noise of 0.002 deg: far below the 0.08 deg threshold
        jit.update(_sky(math.radians(rng.normal(0, 0.002))), None, None, HIGH)
    assert jit.gain == 0.0 and jit.pitch == 0.0 and not jit.active


def test_jitter_follows_a_shaking_camera_and_leaks_to_rest(scene):
    jit = JitterEstimator(_geometry(scene), 0.1 / scene[0].camera.fx)
    rng = np.random.default_rng(0)
    true = 0.0
    errs = []
    for i in range(90):
        new = math.radians(rng.normal(0, 0.3))  # 0.3 deg RMS about the rest position
        jit.update(_sky(new - true), None, None, HIGH)
        true = new
        if i > 10:
            errs.append(jit.pitch - true)
    assert jit.active
    # the level tracks the true pitch (the leak pulls it a little towards rest)
    assert math.sqrt(np.mean(np.square(errs))) < 0.5 * math.radians(0.3)
    # without measurements it leaks back to the rest position
    for _ in range(60):
        jit.update(None, None, None, HIGH)
    assert abs(jit.pitch) < 0.01 * abs(true) + 1e-9


def test_jitter_step_is_the_measured_change(scene):
    jit = JitterEstimator(_geometry(scene), 0.1 / scene[0].camera.fx)
    for k in range(40):
        jit.update(_sky(math.radians(0.3 if k % 2 else -0.3)), None, None, HIGH)
    assert jit.active
    jit.update(_sky(math.radians(0.2)), None, None, HIGH)
    assert jit.pitch - jit.prev_pitch == pytest.approx(math.radians(0.2), rel=1e-9)


def test_vanishing_point_fix_pulls_the_level_and_ignores_outliers(scene):
    jit = JitterEstimator(_geometry(scene), 0.1 / scene[0].camera.fx)
    for k in range(40):
        jit.update(_sky(math.radians(0.3 if k % 2 else -0.3)), None, None, HIGH)
    before = jit.pitch
    target = before + 0.5 * math.sqrt(jit.pitch_var)
    jit.fix_pitch(target, math.sqrt(jit.pitch_var))  # equal errors: halfway
    assert jit.pitch == pytest.approx(0.5 * (before + target), rel=1e-6)
    level = jit.pitch
    jit.fix_pitch(level + 1.0, 1e-4)  # far beyond 4 standard errors: skipped
    assert jit.pitch == level


def test_jitter_snapshot_measures_the_change_since(scene):
    jit = JitterEstimator(_geometry(scene), 0.1 / scene[0].camera.fx)
    for k in range(40):
        jit.update(_sky(math.radians(0.3 if k % 2 else -0.3)), None, None, HIGH)
    snap = jit.snapshot()
    with pytest.raises(dataclasses.FrozenInstanceError):
        snap.pitch = 0.0  # type: ignore[misc]
    p0 = jit.pitch
    for d in (0.1, 0.05, -0.02):
        jit.update(_sky(math.radians(d)), None, None, HIGH)
    key_pitch, _ = jit.level_at(snap)
    # the change since the keyframe: the summed changes and the levels' difference, weighted
    rel = jit.pitch - key_pitch
    by_sum, by_level = math.radians(0.13), jit.pitch - p0
    assert min(by_sum, by_level) - 1e-12 <= rel <= max(by_sum, by_level) + 1e-12
    assert abs(by_sum - by_level) > 1e-4  # (the two differ: the leak moved the level)


# ------------------------------------------------------------------ motion gate
def test_gate_standstill_and_moving():
    gate = MotionGate()
    dt = 1 / FPS
    assert gate.standstill(np.array([0.001, 0.002]), 0.01, 0.0, dt)
    assert not gate.standstill(np.array([0.0, 0.08]), 1.5, 0.0, dt)  # 1.2 m/s
    assert not gate.standstill(np.array([0.0, 0.002]), 0.3, 0.0, dt)  # the image flows
    # under vibration one near-zero step while moving is noise, not a stop
    gate.smooth(np.array([0.0, 0.08]), False, 1.0, HIGH.vibration_smoothing)
    assert not gate.standstill(np.array([0.0, 0.002]), 0.3, 1.0, dt)


def test_gate_smooths_only_while_vibrating():
    gate = MotionGate()
    s = gate.smooth(np.array([0.0, 0.1]), False, 0.0, 0.35)
    assert s.tolist() == [0.0, 0.1]
    s = gate.smooth(np.array([0.0, 0.2]), False, 1.0, 0.35)
    assert s[1] == pytest.approx(0.65 * 0.1 + 0.35 * 0.2)
    assert gate.smooth(np.array([0.0, 0.2]), True, 1.0, 0.35).tolist() == [0.0, 0.0]


# ------------------------------------------------------------------ keyframes
def test_keyframe_is_frozen_and_corrects_a_short_chain(scene):
    from app.core.simulate.render import Pose

    sc, ground = scene
    tracker = Tracker(sc.camera, ground, TrackerConfig(preset="high"))
    tracker.process(sc.renderer.render(Pose(0.0, 0.0, 0.0), 0.0, None), 0.0)
    key = tracker.keyframes.key
    assert isinstance(key, Keyframe) and (key.x, key.y, key.heading) == (0.0, 0.0, 0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        key.x = 1.0  # type: ignore[misc]
    # the next frame 0.5 m on, tracked frame to frame; the chain says 0.46 m
    img = tracker._work_image(sc.renderer.render(Pose(0.0, 0.5, 0.0), 1 / FPS, None))
    lk = tracker._tracking_image(img)
    tracker.features.step(lk)
    pose = PoseIntegrator()
    pose.y = 0.46
    corr = tracker.keyframes.correction(
        lk, key, pose, tracker.features, tracker.jitter, tracker.preset
    )
    assert corr is not None
    assert corr[1] == pytest.approx(0.04, abs=0.01) and abs(corr[0]) < 1e-3
    # a bad frame starts a new keyframe where the pose is
    tracker.keyframes.step(lk, FrameStatus.JUMP_HELD, pose, tracker.features, tracker.jitter, HIGH)
    assert tracker.keyframes.key.y == 0.46 and tracker.keyframes.frames == 0


def test_a_keyframe_puts_back_the_start_the_chain_snapped_to_a_standstill(scene):
    """A slow start's first frames read as standing: the chain counts none of their travel,
    and the keyframe's correction is larger than a tenth of the travel. It is taken when the
    frames since the key were snapped to a standstill, and refused otherwise."""
    from app.core.simulate.render import Pose

    sc, ground = scene
    tracker = Tracker(sc.camera, ground, TrackerConfig(preset="high"))
    tracker.process(sc.renderer.render(Pose(0.0, 0.0, 0.0), 0.0, None), 0.0)
    kf = tracker.keyframes
    key = kf.key
    img = tracker._work_image(sc.renderer.render(Pose(0.0, 0.5, 0.0), 1 / FPS, None))
    lk = tracker._tracking_image(img)
    tracker.features.step(lk)

    def correction(standing: int):
        pose = PoseIntegrator()
        pose.y = 0.38  # the chain: 12 cm short of the true 0.5 m
        kf.frames, kf.standing = 10, standing
        return kf.correction(lk, key, pose, tracker.features, tracker.jitter, tracker.preset)

    assert correction(standing=0) is None  # 24 % short with every frame moving: implausible
    corr = correction(standing=4)
    assert corr is not None and corr[1] == pytest.approx(0.12, abs=0.01)


def test_an_edge_nudge_of_the_heading_is_no_rotation_for_the_keyframe(scene):
    """The mat edges nudge the heading absolutely; the images between the keyframe and now
    did not turn by it, so the re-measured travel must not change with it."""
    from app.core.simulate.render import Pose

    sc, ground = scene
    tracker = Tracker(sc.camera, ground, TrackerConfig(preset="high"))
    tracker.process(sc.renderer.render(Pose(0.0, 0.0, 0.0), 0.0, None), 0.0)
    key = tracker.keyframes.key
    img = tracker._work_image(sc.renderer.render(Pose(0.0, 0.5, 0.0), 1 / FPS, None))
    lk = tracker._tracking_image(img)
    tracker.features.step(lk)

    def corrected(nudge_deg: float) -> float:
        pose = PoseIntegrator()
        pose.apply(np.array([0.0, 0.46]), 0.0)  # the chain: 0.46 m on
        pose.nudge(math.radians(nudge_deg), 0.0)  # an edge fix of the heading
        assert pose.turned == 0.0  # measured rotation only
        corr = tracker.keyframes.correction(
            lk, key, pose, tracker.features, tracker.jitter, tracker.preset
        )
        assert corr is not None
        return pose.y + corr[1]

    straight = corrected(0.0)
    assert straight == pytest.approx(0.5, abs=0.01)
    assert corrected(0.4) == pytest.approx(straight, abs=0.001)
    assert corrected(-0.4) == pytest.approx(straight, abs=0.001)


def test_a_roller_that_stood_since_the_keyframe_is_not_re_measured(scene, monkeypatch):
    """Standing since before the keyframe (the road has not moved in the image), a due
    re-measurement could only add its own noise: the pose stays. Once the image has moved
    since the keyframe, the re-measurement corrects the pose again."""
    from app.core.vo.keyframe import MAX_KEY_FRAMES, KeyframeCorrector

    sc, ground = scene
    tracker = Tracker(sc.camera, ground, TrackerConfig(preset="high"))
    kf, ft = tracker.keyframes, tracker.features
    img = np.zeros((ft.height, ft.width), np.uint8)
    monkeypatch.setattr(KeyframeCorrector, "correction", lambda *a: (0.0, 0.012))

    def stand(still_frames: int) -> float:
        pose = PoseIntegrator()
        kf.key = None
        kf.step(img, FrameStatus.STANDSTILL, pose, ft, tracker.jitter, HIGH)  # the key
        monkeypatch.setattr(type(ft), "still_frames", property(lambda self: still_frames))
        for _ in range(MAX_KEY_FRAMES):  # a second standing: the re-measurement is due
            kf.step(img, FrameStatus.STANDSTILL, pose, ft, tracker.jitter, HIGH)
        return pose.y

    assert stand(still_frames=MAX_KEY_FRAMES + 5) == 0.0
    assert stand(still_frames=3) == pytest.approx(0.012)  # moved since: corrected


# ------------------------------------------------------------------ mat edges
def test_reference_edges_from_dict_or_object():
    class Plane:
        inputs = {"lane_width_m": 3.66, "d1_m": 1.2}

    assert reference_edges(Plane()) == pytest.approx([-1.2, 2.46])

    class Typed:
        lane_width_m, d1_m = 4.0, 1.0

    class Plane2:
        inputs = Typed()

    assert reference_edges(Plane2()) == pytest.approx([-1.0, 3.0])
    assert reference_edges(object()) == []


def test_edge_fixer_finds_both_edges_and_pulls_the_pose(scene):
    sc, ground = scene
    geo = _geometry(scene)
    edges = reference_edges(ground)
    fixer = EdgeFixer(geo, edges, sc.camera.image_width, sc.camera.image_height, ground.ground_row)
    img = sc.renderer.render(sc.pose(0), 0.0, None)  # the frame the picks were made on
    grey = img if img.ndim == 2 else img[..., 0]
    pose = PoseIntegrator()
    pose.x, pose.heading = 0.1, math.radians(0.5)  # a drifted pose
    jit = JitterEstimator(geo, 0.1 / sc.camera.fx)
    fixes, segments = fixer.measure(grey, 0, 1 / FPS, ground.ground_row, pose, jit, HIGH, False)
    assert len(fixes) == 2 and len(segments) >= 2
    for f in fixes:
        assert abs(f.camera_x_m) < 0.03 and abs(math.degrees(f.heading_rad)) < 0.2
    fixer.correct(pose, fixes, moving=True)
    assert 0.07 < pose.x < 0.1 and 0.0 < pose.heading < math.radians(0.5)


def test_a_keyframe_is_re_measured_on_the_road_warped_by_its_motion():
    """The keyframe's patches are warped by the road plane's motion (as the chain measured
    it) and both images lose their local mean before re-tracking: over 0.6 m forward and
    back, from four start points on two sites and three draws of the sensor noise, the
    re-measured travel is within 0.6 % of the truth on average (0.53 % measured; the chain
    it corrects is 3 % short). The noise is drawn from OpenCV's global generator, seeded
    here: left to the tests run before, single draws gave 0.38-0.67 %."""
    import cv2

    from app.core.simulate.render import Pose
    from app.core.simulate.scenarios import make_scenario

    errors = []
    for name, seed in [(n, k) for k in range(3) for n in ("freeway-day-a", "county-day")]:
        cv2.setRNGSeed(seed)
        sc = make_scenario(name, seconds=1)
        s = sc.setup
        ground = ground_from_picks(
            sc.camera, s["points_px"], s["lane_width_m"], s["d1_m"], s["d2_m"], s["d3_m"]
        )
        for y0 in (0.0, 3.0, 7.0, 12.0):
            for travel in (0.6, -0.6):
                tracker = Tracker(sc.camera, ground, TrackerConfig(preset="high"))
                tracker.process(sc.renderer.render(Pose(0.0, y0, 0.0), 0.0, None), 0.0)
                key = tracker.keyframes.key
                img = sc.renderer.render(Pose(0.0, y0 + travel, 0.0), 1 / FPS, None)
                lk = tracker._tracking_image(tracker._work_image(img))
                tracker.features.step(lk)
                pose = PoseIntegrator()
                pose.y = 0.97 * travel  # the chain, 3 % short
                corr = tracker.keyframes.correction(
                    lk, key, pose, tracker.features, tracker.jitter, tracker.preset
                )
                assert corr is not None
                errors.append(abs(pose.y + corr[1] - travel) / abs(travel))
    assert float(np.mean(errors)) < 0.006


def test_the_path_takes_the_sideways_velocity_smoothed():
    """Sideways steps that go back and forth (the fit's own error, a cab's sway) add no
    length to the path, the steps along the axis are kept as measured, and a steady sideways
    drift (a camera yawed on its mount) is kept (less its smoothing's lag)."""
    dt = 1 / FPS
    axis = math.radians(1.5)
    fwd = np.array([-math.sin(axis), math.cos(axis)])
    side = np.array([math.cos(axis), math.sin(axis)])
    gate = MotionGate()
    zig = [
        gate.smooth_lateral(0.06 * fwd + (-1) ** i * 0.005 * side, axis, 0.0, dt, False)
        for i in range(60)
    ]
    assert sum(abs(float(s @ side)) for s in zig) < 0.2 * 60 * 0.005
    assert [float(s @ fwd) for s in zig] == pytest.approx([0.06] * 60, abs=1e-9)
    gate = MotionGate()
    drift = [
        gate.smooth_lateral(0.06 * fwd + 0.002 * side, axis, 0.0, dt, False) for _ in range(60)
    ]
    assert float(drift[-1] @ side) == pytest.approx(0.002, rel=0.01)
    lag_frames = 0.3 * FPS
    assert sum(float(s @ side) for s in drift) == pytest.approx((60 - lag_frames) * 0.002, rel=0.02)
    # standing: no sideways motion, and none carried over into the next start
    assert gate.smooth_lateral(np.zeros(2), axis, 0.0, dt, True).tolist() == [0.0, 0.0]
    first = gate.smooth_lateral(0.06 * fwd + 0.002 * side, axis, 0.0, dt, False)
    assert float(first @ side) == pytest.approx(0.002 * dt / 0.3)
