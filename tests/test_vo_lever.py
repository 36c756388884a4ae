"""A camera ahead of the axle its vehicle turns about swings sideways in every turn.

The motion model (`odometry.solve_motion`) holds the camera's sideways step to -L dh, L the
roller profile's `camera_lever_m`; the distant features' rotation at a car's pace takes the
swing into the step's direction (`measure.SkyParallax.chord_az`), and the path's sideways
smoothing leaves it alone (`gate.MotionGate.smooth_lateral`)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_vo_car_pace import _rays_after, _street

from app.core.vo.heading import epipolar_rotation
from app.core.vo.measure import SkyParallax
from app.core.vo.odometry import ground_motion, rot, solve_motion

LEVER = 1.6  # a car's roof camera ahead of its rear axle
STEP = 0.8  # m a frame (8 m/s at 10 frames/s)
TURN = math.radians(3.0)  # a frame at 30 deg/s


def _swing_scene(lever: float, dh: float, seed: int = 3, step: float = STEP):
    """Ground points before and after one frame of a camera `lever` ahead of its axle (axis
    along +y), with LK-like noise: its step is along the axis plus -lever * dh across it."""
    rng = np.random.default_rng(seed)
    p_cur = np.column_stack([rng.uniform(-3, 3, 80), rng.uniform(5, 15, 80)])
    c, s = math.cos(dh / 2), math.sin(dh / 2)
    forward, right = np.array([-s, c]), np.array([c, s])
    d = step * forward - lever * dh * right
    p_prev = (rot(dh) @ p_cur.T).T + d
    r2 = (p_cur**2).sum(1) + 1.65**2
    sig_x = np.sqrt(r2) / 707.0 * 0.15
    sig_y = r2 / (707.0 * 1.65) * 0.15
    noisy = p_prev + 0.3 * rng.standard_normal(p_prev.shape) * np.column_stack([sig_x, sig_y])
    m = ground_motion(noisy, p_cur, r2 / (707.0 * 1.65))
    return noisy, p_cur, sig_x, sig_y, d, (m.dheading_rad, m.shift_m)


def test_the_motion_model_follows_the_swing_it_is_told():
    sky = (TURN, math.radians(0.02))  # the distant features' turn, and its error
    p_prev, p_cur, sx, sy, d, start = _swing_scene(LEVER, TURN)
    told = solve_motion(p_prev, p_cur, sx, sy, start, sky, 0.0015, lever_m=LEVER)
    assert np.linalg.norm(told.shift_m - d) < 0.005
    assert abs(told.dheading_rad - TURN) < math.radians(0.05)
    # the swing is what the fit reads across the axis: -L dh, 84 mm here
    c, s = math.cos(told.dheading_rad / 2), math.sin(told.dheading_rad / 2)
    assert float(told.shift_m @ [c, s]) == pytest.approx(-LEVER * TURN, abs=0.004)
    # a model that wants no swing holds the camera back by most of it and bends the turn
    blind = solve_motion(p_prev, p_cur, sx, sy, start, sky, 0.0015, lever_m=0.0)
    assert np.linalg.norm(blind.shift_m - d) > 0.03
    assert abs(blind.dheading_rad - TURN) > 5 * abs(told.dheading_rad - TURN)


def test_the_sky_rotation_takes_the_swing_into_the_step_direction():
    rng = np.random.default_rng(11)
    pts = _street(rng)
    dh = TURN
    # level-frame azimuths are positive right; the camera turns left (CCW) by dh and swings
    # left by lever * dh
    mid = -dh / 2
    fwd = np.array([math.sin(mid), math.cos(mid), 0.0])
    right = np.array([math.cos(mid), -math.sin(mid), 0.0])
    step = STEP * fwd - LEVER * dh * right
    az0, el0, az1, el1 = _rays_after(pts, step, dh)
    az1 = az1 + rng.normal(0, 2.8e-4, len(az1))
    par = SkyParallax(travel_az=0.0)
    par.last_forward = STEP
    told = epipolar_rotation(az0, el0, az1, el1, par.chord_az(dh))
    par.lever_m = LEVER
    swung = epipolar_rotation(az0, el0, az1, el1, par.chord_az(dh))
    assert told is not None and swung is not None
    # along the axis the 84 mm swing across a 0.8 m step reads as a turn
    assert abs(told[0] - dh) > math.radians(0.1)
    assert abs(swung[0] - dh) < math.radians(0.03)


def test_the_path_keeps_each_frame_s_swing_and_smooths_only_the_rest():
    from app.core.vo.gate import MotionGate

    dt = 0.1
    turns = np.radians(
        np.concatenate([np.linspace(0, 3, 8), np.full(20, 3.0), np.linspace(3, 0, 8)])
    )
    told, blind = MotionGate(), MotionGate()
    lag = []
    for dh in turns:
        c, s = math.cos(dh / 2), math.sin(dh / 2)
        fwd, right = np.array([-s, c]), np.array([c, s])
        shift = STEP * fwd - LEVER * dh * right
        out = told.smooth_lateral(shift, 0.0, dh, dt, False, LEVER)
        assert out == pytest.approx(shift, abs=1e-9)
        lag.append(float((shift - blind.smooth_lateral(shift, 0.0, dh, dt, False)) @ right))
    # smoothed as a sideways velocity, the swing lags the turn (by 22 mm a frame here)
    assert max(abs(v) for v in lag) > 0.015


def test_the_lever_is_a_checked_roller_setting_and_a_scene_s_own_wins(tmp_path):
    from app.core.jobs.setup import JobPlan, resolve_job
    from app.core.settings import Settings
    from app.core.simulate import make_scenario, write_scenario
    from app.core.vo.frame import TrackerConfig, TrackerError

    assert TrackerConfig().camera_lever_m == 0.0
    with pytest.raises(TrackerError, match="camera_lever_m"):
        TrackerConfig(camera_lever_m=7.0)
    bad = Settings(roller_camera_lever_m=9.0)
    with pytest.raises(Exception, match="roller_camera_lever_m"):
        bad.validate()
    Settings(roller_camera_lever_m=1.7).validate()
    # a simulator setup records its camera's lever: the job takes it, as it takes the mount yaw
    scene = tmp_path / "scene"
    write_scenario(make_scenario("demo-night", seconds=0.5, camera_lever_m=1.2), scene)
    plan = JobPlan(source=scene / "video.avi", settings=Settings(roller_camera_lever_m=0.4))
    inputs = resolve_job(plan)
    try:
        assert inputs.tracker_config.camera_lever_m == 1.2
    finally:
        inputs.source.close()
