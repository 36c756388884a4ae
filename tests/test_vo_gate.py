"""The motion gate and the heading frame (issue 15): holds are for single spikes, never a cap;
the first frame's heading is the camera's pan against the picked rectangle."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from app.core.camera import CameraModel
from app.core.vo.gate import MotionGate, Step, agree, compose
from app.core.vo.geometry import ViewGeometry
from app.core.vo.status import FrameStatus
from app.core.vo.tracker import Tracker, TrackerConfig, TrackerError

DT = 1 / 15.0


def _step(speed_m_s: float, turn_deg_s: float = 0.0, dt: float = DT) -> Step:
    dh = math.radians(turn_deg_s) * dt
    return Step(np.array([-math.sin(dh / 2), math.cos(dh / 2)]) * speed_m_s * dt, dh, dt)


# ------------------------------------------------------------------ the gate on its own
def test_a_single_spike_is_held_and_dropped():
    gate = MotionGate()
    for _ in range(10):
        assert not gate.judge(_step(1.0), 0.0).held
    d = gate.judge(_step(60.0, 40.0), 0.0)  # 4 m in one frame and a sharp turn: a bump
    # held: no turn, and the frame keeps the last speed (the vehicle did not stop)
    assert d.held and np.allclose(gate.held_applied, _step(1.0).shift)
    d = gate.judge(_step(1.0), 0.0)  # the next frame continues the motion before
    assert not d.held and d.catch_up is None and d.dropped_spike
    st = gate.stats
    assert st.held_frames == 1 and st.spikes_dropped == 1 and st.holds_taken == 0
    assert st.held_seconds == pytest.approx(DT) and st.longest_hold_s == pytest.approx(DT)


def test_a_held_frame_after_a_standstill_or_a_gap_does_not_move():
    gate = MotionGate()
    gate.settle(Step(np.zeros(2), 0.0, DT))  # standing
    assert gate.judge(_step(60.0, 40.0), 0.0).held
    assert gate.held_applied.tolist() == [0.0, 0.0]
    gate.settle(None)  # a frame without any measurement: nothing to go on
    assert gate.judge(_step(1.0), 0.0).held is False


def test_frames_that_measured_only_a_rotation_keep_the_last_speed():
    # a car turning at 5 m/s, 30 deg/s; for two frames the road has no features and only
    # the sky's rotation is measured: the next measured step must not look like a start
    gate = MotionGate()
    for _ in range(5):
        gate.judge(_step(5.0, 30.0), 0.0)
    for _ in range(2):
        d = gate.judge(Step(np.zeros(2), math.radians(30.0) * DT, DT), 0.0, translation=False)
        assert not d.held
    assert gate.last is not None and gate.last.speed == pytest.approx(5.0)
    d = gate.judge(_step(5.0, 30.0), 0.0)
    assert not d.held and gate.stats.held_frames == 0


def test_a_sudden_change_within_the_profile_is_held_only_until_confirmed():
    gate = MotionGate()
    gate.judge(_step(1.0), 0.0)
    # from 1 m/s to 7 m/s within a frame (90 m/s^2): no vehicle does that ...
    assert gate.judge(_step(7.0), 0.0).held
    # ... but when the next frame agrees, the motion is real: the held step is taken
    d = gate.judge(_step(7.1), 0.0)
    assert not d.held and d.catch_up is not None
    # (less what the held frame moved by: the 1 m/s it had)
    assert d.catch_up.shift[1] == pytest.approx((7.0 - 1.0) * DT)
    assert gate.stats.holds_taken == 1


def test_sustained_motion_beyond_the_profile_is_tracked_never_frozen():
    gate = MotionGate(max_speed_m_s=6.0, max_turn_deg_s=15.0)
    held = beyond = 0
    v, true_turn, taken_turn = 3.0, 0.0, 0.0
    for i in range(150):  # accelerating to 10 m/s, then turning at 30 deg/s
        v = min(v + 2.0 * DT, 10.0)
        step = _step(v, 30.0 if i > 100 else 0.0)
        true_turn += step.dh
        d = gate.judge(step, 0.0)
        held += d.held
        beyond += d.beyond_profile
        if not d.held:
            taken_turn += step.dh + (d.catch_up.dh if d.catch_up else 0.0)
    # the speed never holds a frame; the sharp turn's first frame waits for the next one,
    # which confirms it: nothing is lost
    assert held <= 1 and gate.stats.holds_taken == held
    assert taken_turn == pytest.approx(true_turn, rel=1e-9)
    assert beyond > 50
    st = gate.stats
    assert st.beyond_speed_frames > 50 and st.beyond_turn_frames > 40
    assert st.max_speed_m_s == pytest.approx(10.0, rel=1e-6)


def test_a_fast_start_is_confirmed_by_the_next_frames():
    # a video that starts beyond the profile (no motion before to compare with): held for
    # one frame, then taken with everything after it
    gate = MotionGate(max_speed_m_s=6.0)
    assert gate.judge(_step(9.0), 0.0).held
    d = gate.judge(_step(9.0), 0.0)
    assert d.catch_up is not None and d.beyond_profile
    assert all(not gate.judge(_step(9.0), 0.0).held for _ in range(30))


def test_agree_and_compose():
    assert agree(_step(5.0), _step(5.5))
    assert not agree(_step(1.0), _step(4.0))
    assert agree(_step(5.0, 30.0), _step(5.0, 33.0))
    assert not agree(_step(5.0, 0.0), _step(5.0, 40.0))
    a, b = _step(3.0, 20.0), _step(3.0, 20.0)
    c = compose(a, b)
    assert c.dh == pytest.approx(a.dh + b.dh) and c.dt == pytest.approx(2 * DT)
    assert math.hypot(*c.shift) == pytest.approx(2 * 3.0 * DT, rel=1e-3)


def test_a_standstill_or_a_gap_ends_a_hold():
    gate = MotionGate()
    gate.judge(_step(1.0), 0.0)
    assert gate.judge(_step(40.0), 0.0).held
    gate.settle(None)  # nothing measured next: the held step stays dropped
    assert gate.stats.spikes_dropped == 1
    assert not gate.judge(_step(3.0), 0.0).held  # no motion before to disagree with


# ------------------------------------------------------------------ heading frame
def _panned_ground(pan_deg: float, tilt_deg: float = 12.0, height_m: float = 2.8):
    """A 320x240 camera `height_m` above the ground, tilted down and panned (CCW) against
    the ground frame's +y; its exact image -> ground homography."""
    k = np.array([[420.0, 0, 160.0], [0, 420.0, 120.0], [0, 0, 1]])
    cam = CameraModel(320, 240, k, np.zeros(5), 0.1, "synthetic")
    t, p = math.radians(tilt_deg), math.radians(pan_deg)
    fwd = np.array([0.0, math.cos(t), -math.sin(t)])
    right = np.array([1.0, 0.0, 0.0])
    down = np.cross(fwd, right)
    rz = np.array([[math.cos(p), -math.sin(p), 0], [math.sin(p), math.cos(p), 0], [0, 0, 1]])
    r = np.stack([rz @ right, rz @ down, rz @ fwd])  # world -> camera rows
    centre = np.array([0.0, 0.0, height_m])
    h_img = k @ np.column_stack([r[:, 0], r[:, 1], -r @ centre])
    hom = np.linalg.inv(h_img)
    hom /= hom[2, 2]
    ground = SimpleNamespace(
        homography=hom,
        image_width=320,
        image_height=240,
        sky_row=60,
        ground_row=110,
        inputs={},
    )
    return cam, ground


@pytest.mark.parametrize("pan_deg", [-2.0, 0.0, 0.7, 2.0])
def test_first_frame_heading_is_the_cameras_pan(pan_deg):
    cam, ground = _panned_ground(pan_deg)
    geo = ViewGeometry(cam, ground.homography)
    assert math.degrees(geo.pan_rad) == pytest.approx(pan_deg, abs=1e-6)
    rng = np.random.default_rng(3)
    img = (rng.random((240, 320)) * 255).astype(np.uint8)
    r = Tracker(cam, ground, TrackerConfig(preset="high")).process(img, 0.0)
    assert r.heading_deg == pytest.approx(pan_deg, abs=0.1)
    assert abs(r.heading_deg - pan_deg) < 1e-6  # (exact: the homography implies it)
    # a camera yawed on its mount: the roller's heading is the pan less the mount's yaw
    t2 = Tracker(cam, ground, TrackerConfig(preset="high", mount_yaw_deg=1.5))
    assert t2.process(img, 0.0).heading_deg == pytest.approx(pan_deg - 1.5, abs=1e-6)
    assert t2.stats()["start_heading_deg"] == pytest.approx(pan_deg - 1.5, abs=1e-3)


def test_first_frame_heading_on_a_rendered_scene_started_off_the_mat():
    from app.core.ground import ground_from_picks
    from app.core.simulate.scenarios import make_scenario

    # the roller starts 2 deg off the mat; its camera is yawed 1 deg more on the mount
    sc = make_scenario("freeway-day-a", seconds=1, start_yaw_deg=2.0, mount_yaw_deg=1.0)
    s = sc.setup
    ground = ground_from_picks(
        sc.camera, s["points_px"], s["lane_width_m"], s["d1_m"], s["d2_m"], s["d3_m"]
    )
    img = sc.renderer.render(sc.pose(0), 0.0, None)
    r = Tracker(sc.camera, ground, TrackerConfig(preset="high", mount_yaw_deg=1.0)).process(
        img, 0.0
    )
    assert r.heading_deg == pytest.approx(2.0, abs=0.1)
    # not told of the mount's yaw, the tracker reports the camera's pan
    r0 = Tracker(sc.camera, ground, TrackerConfig(preset="high")).process(img, 0.0)
    assert r0.heading_deg == pytest.approx(3.0, abs=0.1)


def test_profile_settings_are_checked():
    with pytest.raises(TrackerError, match="max_speed_mps"):
        TrackerConfig(max_speed_mps=0.0)
    with pytest.raises(TrackerError, match="mount_yaw_deg"):
        TrackerConfig(mount_yaw_deg=90.0)
    with pytest.raises(TrackerError, match="max_turn_rate_dps"):
        TrackerConfig(max_turn_rate_dps="fast")  # type: ignore[arg-type]


def test_stats_report_holds_and_low_confidence():
    cam, ground = _panned_ground(0.0)
    tracker = Tracker(cam, ground, TrackerConfig(preset="high"))
    black = np.zeros((240, 320), np.uint8)
    for i in range(3):
        assert tracker.process(black, i * DT).status is FrameStatus.BLACK
    st = tracker.stats()
    assert st["frames"] == 3 and st["low_confidence_frames"] == 3
    assert st["held_frames"] == 0 and st["held_seconds"] == 0.0 and st["longest_hold_s"] == 0.0
    assert st["warnings"] == []
    assert json.loads(json.dumps(st)) == st  # (it goes into summary.json as it is)
