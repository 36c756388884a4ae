"""The tracking engine on short simulated drives with known truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from app.core.ground import ground_from_picks
from app.core.simulate.render import Pose
from app.core.simulate.scenarios import make_scenario
from app.core.vo.tracker import FrameResult, Tracker, TrackerConfig, TrackerError

FPS = 15.0


def _make_scene():
    # the scenario supplies camera, world and renderer; the poses below are our own
    sc = make_scenario("freeway-day-a", seconds=1)
    s = sc.setup
    ground = ground_from_picks(
        sc.camera, s["points_px"], s["lane_width_m"], s["d1_m"], s["d2_m"], s["d3_m"]
    )
    return sc, ground


@pytest.fixture(scope="module")
def scene():
    return _make_scene()


def _drive(x, y, heading_deg):
    """Poses along a path; heading in degrees."""
    return [Pose(float(a), float(b), float(c)) for a, b, c in zip(x, y, heading_deg)]


def _run(scene, poses, preset="auto", frames=None):
    sc, ground = scene
    tracker = Tracker(sc.camera, ground, TrackerConfig(preset=preset))
    results: list[FrameResult] = []
    for i, pose in enumerate(poses):
        t = i / FPS
        # the sensor noise comes from OpenCV's global generator: seed it per frame, as
        # Scenario.render_frame does, so that no test depends on the ones run before it
        cv2.setRNGSeed(7919 * i + 17)
        img = sc.renderer.render(pose, t, None) if frames is None else frames(i, pose, t)
        results.append(tracker.process(img, t))
    return tracker, results


def _straight(seconds=8.0, speed=1.2, y0=0.0, direction=1):
    n = int(seconds * FPS)
    t = np.arange(n) / FPS
    # smooth start: 1 s ramp
    v = speed * np.clip(t / 1.0, 0, 1)
    y = y0 + direction * np.concatenate([[0.0], np.cumsum(v[1:] / FPS)])
    return np.zeros(n), y, np.zeros(n)


def _path_length(x, y):
    return float(np.sum(np.hypot(np.diff(x), np.diff(y))))


def test_straight_forward_distance_and_heading(scene):
    x, y, h = _straight()
    _, res = _run(scene, _drive(x, y, h))
    est = res[-1]
    true_len = _path_length(x, y)
    assert est.distance_m == pytest.approx(true_len, rel=0.03)
    assert est.y_m == pytest.approx(y[-1], rel=0.03)
    assert abs(est.x_m) < 0.1
    assert abs(est.heading_deg) < 0.3
    assert est.status in ("ok", "warming up")
    assert est.n_green_ground >= 10
    assert len(est.points) == len(est.region) == len(est.maturity) == est.n_features
    assert est.frame is not None and est.frame.shape == (240, 320)


def test_left_turn_gives_positive_heading(scene):
    n = int(7 * FPS)
    t = np.arange(n) / FPS
    heading = 4.0 * np.clip((t - 1.0) / 5.0, 0, 1)  # degrees, turning left
    v = 1.2 * np.clip(t / 1.0, 0, 1)
    hr = np.radians(heading)
    x = np.concatenate([[0.0], np.cumsum(-np.sin(hr[1:]) * v[1:] / FPS)])
    y = np.concatenate([[0.0], np.cumsum(np.cos(hr[1:]) * v[1:] / FPS)])
    _, res = _run(scene, _drive(x, y, heading))
    est = res[-1]
    assert est.heading_deg == pytest.approx(4.0, abs=0.5)
    assert est.x_m < 0  # turning left moves the camera to the left
    assert est.x_m == pytest.approx(x[-1], abs=0.15)


def test_reverse_drive(scene):
    x, y, h = _straight(seconds=7.0, speed=1.0, direction=-1)
    _, res = _run(scene, _drive(x, y, h))
    est = res[-1]
    assert est.y_m == pytest.approx(y[-1], rel=0.04)  # negative: backwards
    assert est.y_m < 0
    assert abs(est.heading_deg) < 0.3  # reversing keeps the heading
    assert est.distance_m == pytest.approx(_path_length(x, y), rel=0.04)


@pytest.fixture
def fresh_scene():
    """A scene of its own: the shared renderer's sensor noise runs on from the tests before,
    so a result that depends on the noise would depend on the test order."""
    return _make_scene()


def test_standing_still_adds_no_drift(fresh_scene):
    scene = fresh_scene
    x, y, h = _straight(seconds=3.0)
    still = 50
    x = np.concatenate([x, np.full(still, x[-1])])
    h = np.concatenate([h, np.full(still, h[-1])])
    y = np.concatenate([y, np.full(still, y[-1])])
    _, res = _run(scene, _drive(x, y, h))
    # The keyframe settles the last metres as the roller stops; from then on the pose may
    # only take a last small correction towards the truth (its size depends on the noise of
    # the rendered frames), never drift away, sideways, or add path beyond that correction.
    stop = next(i for i in range(len(res) - still, len(res)) if res[i].status == "standstill")
    assert stop <= len(res) - still + 3  # the stop is seen within a few frames
    stopped, end = res[stop], res[-1]
    moved = abs(end.y_m - stopped.y_m)
    assert moved < 0.015 and abs(end.x_m - stopped.x_m) < 0.005
    assert abs(end.y_m - y[-1]) <= abs(stopped.y_m - y[-1]) + 0.002  # towards the truth only
    assert end.distance_m - stopped.distance_m <= moved + 0.005
    assert abs(end.y_m - y[-1]) < 0.03  # and where it stands is right
    assert sum(r.status == "standstill" for r in res[-still:]) > still * 0.7


def test_black_and_frozen_frames_are_flagged_and_hold_the_pose(scene):
    sc, _ = scene
    x, y, h = _straight(seconds=6.0)
    poses = _drive(x, y, h)
    last = {}

    def frames(i, pose, t):
        if 40 <= i < 43:
            return np.zeros((240, 320), np.uint8)
        if 44 <= i < 47:  # the camera repeats frame 43
            return last["img"]
        img = sc.renderer.render(pose, t, None)
        last["img"] = img
        return img

    _, res = _run(scene, poses, frames=frames)
    for r in res[40:43]:
        assert r.status == "black" and r.low_confidence
    for r in res[44:47]:
        assert r.status == "frozen" and r.low_confidence
    held = [(r.x_m, r.y_m) for r in res[39:43]] + [(r.x_m, r.y_m) for r in res[44:47]]
    assert max(abs(a[1] - held[0][1]) for a in held[:4]) < 1e-9
    assert max(abs(a[1] - held[4][1]) for a in held[4:]) < 1e-9
    # it recovers and keeps measuring afterwards (the first real frame after the repeats
    # carries the motion the repeats hid)
    assert res[-1].y_m - res[43].y_m == pytest.approx(y[-1] - y[43], rel=0.05)
    assert not res[-1].low_confidence


def test_sudden_jump_is_held(scene):
    sc, _ = scene
    x, y, h = _straight(seconds=4.0)
    poses = _drive(x, y, h)

    def frames(i, pose, t):
        if i == 40:  # one frame from 6 m further on and turned: a glitch
            return sc.renderer.render(Pose(0.5, pose.y_m + 6.0, 8.0), t, None)
        return sc.renderer.render(pose, t, None)

    tracker, res = _run(scene, poses, frames=frames)
    steps = np.hypot(np.diff([r.x_m for r in res]), np.diff([r.y_m for r in res]))
    assert steps.max() < 0.3
    assert any(r.low_confidence for r in res[40:42])
    assert max(abs(r.heading_deg - res[0].heading_deg) for r in res) < 1.0
    # held and flagged, never a frozen pose: it moves on with the frames after
    st = tracker.stats()
    assert 1 <= st["held_frames"] <= 3 and st["longest_hold_s"] <= 2.5 / FPS
    assert any("jump" in w for w in st["warnings"])
    # (the glitch costs the frames around it, a few tenths of a metre at most)
    assert res[-1].y_m - res[45].y_m == pytest.approx(y[-1] - y[45], rel=0.05)
    assert abs(res[-1].y_m - y[-1]) < 0.3


@pytest.mark.parametrize("preset", ["low", "medium", "high"])
def test_every_preset_measures_distance(scene, preset):
    x, y, h = _straight(seconds=6.0)
    tracker, res = _run(scene, _drive(x, y, h), preset=preset)
    assert tracker.preset.name == preset
    assert res[-1].preset == preset
    assert res[-1].distance_m == pytest.approx(_path_length(x, y), rel=0.05)


def test_bad_inputs_are_refused_clearly(scene):
    sc, ground = scene
    with pytest.raises(TrackerError, match="Unknown preset 'fast'"):
        Tracker(sc.camera, ground, TrackerConfig(preset="fast"))
    tracker = Tracker(sc.camera, ground)
    with pytest.raises(TrackerError, match="640x480 pixels but the calibration is for 320x240"):
        tracker.process(np.zeros((480, 640), np.uint8))
    # colour frames are accepted
    r = tracker.process(np.zeros((240, 320, 3), np.uint8), 0.0)
    assert r.status == "black" and r.low_confidence


def test_large_frames_are_processed_at_a_reduced_size_with_full_size_results():
    sc = make_scenario("freeway-day-a", seconds=1, width=800, height=600)
    s = sc.setup
    ground = ground_from_picks(
        sc.camera, s["points_px"], s["lane_width_m"], s["d1_m"], s["d2_m"], s["d3_m"]
    )
    tracker = Tracker(sc.camera, ground)
    assert (tracker.width, tracker.height) == (400, 300)
    x, y, h = _straight(seconds=2.5)
    res = [
        tracker.process(sc.renderer.render(p, i / FPS, None), i / FPS)
        for i, p in enumerate(_drive(x, y, h))
    ]
    est = res[-1]
    assert est.distance_m == pytest.approx(_path_length(x, y), rel=0.05)
    assert est.points[:, 0].max() > 450  # full-size pixel coordinates
    assert est.frame.shape == (600, 800)
    assert (est.sky_row, est.ground_row) == (int(ground.sky_row), int(ground.ground_row))
    tracker.set_regions(150, 400)
    r = tracker.process(sc.renderer.render(_drive(x, y, h)[-1], 2.5, None), 2.5)
    assert (r.sky_row, r.ground_row) == (150, 400)
    assert np.all((r.points[:, 1] < 150) | (r.points[:, 1] >= 400))


@pytest.mark.parametrize("profile_speed", [15.0, 5.0])
def test_sustained_fast_motion_is_tracked_not_frozen(scene, profile_speed):
    # 8 m/s (0.53 m a frame): faster than any roller; with a 5 m/s profile the motion is
    # beyond it for most frames, yet consistent: tracked, flagged, never held
    sc, ground = scene
    n = 60
    t = np.arange(n) / FPS
    v = 8.0 * np.clip(t / 1.5, 0, 1)
    y = np.concatenate([[0.0], np.cumsum(v[1:] / FPS)])
    tracker = Tracker(sc.camera, ground, TrackerConfig(preset="high", max_speed_mps=profile_speed))
    res = [
        tracker.process(sc.renderer.render(Pose(0.0, float(b), 0.0), float(a), None), float(a))
        for a, b in zip(t, y)
    ]
    st = tracker.stats()
    assert st["held_frames"] == 0
    assert res[-1].y_m == pytest.approx(y[-1], rel=0.02)
    if profile_speed < 8.0:
        assert st["beyond_profile_speed_frames"] > 20 and res[-1].low_confidence
        assert any("maximum speed (5 m/s" in w for w in st["warnings"])
    else:
        assert st["warnings"] == [] and not res[-1].low_confidence
