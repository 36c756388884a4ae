"""The car-like street scenes: the stated camera and motion, the truth where the image shows it."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from app import cli
from app.core.jobs.output import ground_from_setup
from app.core.simulate import SCENARIOS, SimulationError, make_scenario
from app.core.simulate.city import LANE_HALF_M, LOOKS


@pytest.fixture(scope="module")
def car():
    return make_scenario("city-car")


def test_camera_and_motion_as_stated(car):
    cam = car.camera
    assert (cam.image_width, cam.image_height) == (1226, 370)
    assert cam.fx == pytest.approx(707.0) and cam.fy == pytest.approx(707.0)
    assert car.height_m == 1.65 and car.fps == 10.0
    assert abs(car.tilt_deg) <= 2.0  # nearly level
    tr = car.truth
    speed = tr.extra["speed_m_s"]
    assert 9.5 <= speed.max() <= 10.0 + 1e-9
    # two 90-degree turns, right then left, at 30 deg/s
    assert tr.heading_deg.min() == pytest.approx(-90.0, abs=1e-6)
    assert abs(tr.heading_deg[-1]) < 1e-6
    assert np.max(np.abs(tr.extra["yaw_rate_deg_s"])) == pytest.approx(30.0, abs=0.5)
    assert 330.0 < tr.path_length_m() < 380.0
    # the speed never jumps: consecutive steps agree (no held frame is justified)
    steps = np.hypot(np.diff(tr.x_m), np.diff(tr.y_m))
    assert np.max(np.abs(np.diff(steps))) < 0.35  # 2.5 m/s2 at 10 frames/s
    # heading in the homography frame: the car starts off the lane direction
    assert tr.heading_deg[0] == pytest.approx(car.start_yaw_deg) and car.start_yaw_deg != 0.0
    roller = make_scenario("city-roller", seconds=1)
    assert roller.camera.image_width == 1226
    # the same street: the same world raster, buildings and trees as city-car
    assert np.array_equal(roller.world.raster[0], car.world.raster[0])
    assert len(roller.world.solids) == len(car.world.solids)
    # seen from the same world point and pose, the same picture (but for the sensor noise)
    from app.core.simulate.render import Pose

    pose = Pose(0.0, -30.0, 0.0)
    a = roller.renderer.render(pose, 0.0, [])
    b = car.renderer.render(pose, 0.0, [])
    assert np.array_equal(a, b)
    assert (
        3.0 / 3.6 - 1e-6 <= roller.spec.turn_speed_m_s and max(roller.spec.speeds_m_s) <= 12.0 / 3.6
    )


def _line_offset_px(img: np.ndarray, row: int, u_guess: float, half: int = 15) -> float:
    """Where a bright painted line crosses `row`, from `u_guess` (px): the centroid of what
    stands above the window's 60th percentile (an argmax jumps between worn paint specks)."""
    u0 = int(u_guess)
    seg = img[row, u0 - half : u0 + half + 1]
    w = np.clip(seg - np.percentile(seg, 60), 0, None)
    return float((np.arange(-half, half + 1) * w).sum() / w.sum()) + u0 - u_guess


def _line_offsets_m(car, img: np.ndarray, x_m: float) -> list[float]:
    """How far (m, across) the painted line seen 7-12 m ahead of frame 0 is from x = x_m."""
    out = []
    for y in np.arange(7.0, 12.0, 0.5):
        uv = car.project(0, np.array([[x_m, y, 0.0]]))[0]
        out.append(_line_offset_px(img, int(round(uv[1])), uv[0]) * y / car.camera.fx)
    return out


def test_lane_edge_line_is_where_the_truth_projects_it(car):
    img = car.render_frame(0)
    assert img.shape == (370, 1226) and img.dtype == np.uint8
    smooth = cv2.GaussianBlur(img.astype(float), (5, 5), 1.0)
    # the lane's solid edge line (x = W - d1 in the homography frame: the rear axle starts on
    # the lane's centre; a camera ahead of it is off the centre by its lever times the start
    # yaw, test_camera_ahead_of_its_axle_swings_and_keeps_the_lane)
    errs = _line_offsets_m(car, smooth, 2 * LANE_HALF_M - car.d1_m)
    assert abs(float(np.median(errs))) <= 0.012, errs  # a pixel at 8.5 m


def test_setup_picks_are_the_lane_and_give_its_frame(car):
    ground = ground_from_setup(car.camera, car.setup)
    d1 = car.d1_m
    pts = np.array([[x, y, 0.0] for x in (-d1, 2 * LANE_HALF_M - d1) for y in (7.0, 12.0, 25.0)])
    back = ground.to_ground(car.project(0, pts))
    assert np.max(np.abs(back - pts[:, :2])) < 0.01
    assert car.setup["camera_lever_m"] == 0.0 and car.setup["reference_offset_m"] == 0.0
    assert car.setup["lane_width_m"] == 2 * LANE_HALF_M and d1 == LANE_HALF_M
    assert car.setup["start_yaw_deg"] == pytest.approx(car.start_yaw_deg, abs=1e-6)


def test_buildings_and_trees_close_by_and_frames_differ(car):
    # something stands within 10-60 m of the road ahead: its image is not sky
    img = car.render_frame(0).astype(float)
    sky_value = LOOKS["sunny"].sky_horizon
    top = img[:120]
    assert np.mean(np.abs(top - sky_value) > 25) > 0.3  # mostly facades and crowns, not sky
    near = [s for s in car.world.solids if s.kind == "box" and s.textures is not None]
    sx, sy = car.start_world
    d = [s.nearest_distance(sx, sy + 30.0) for s in near]
    assert min(d) < 15.0 and sum(1 for v in d if 10.0 <= v <= 60.0) >= 5
    # turning: frames are different and deterministic
    i = int(np.argmin(np.abs(car.truth.heading_deg + 45.0)))
    a, b = car.render_frame(i), car.render_frame(i)
    assert np.array_equal(a, b)
    assert np.mean(np.abs(a.astype(int) - img.astype(int))) > 10


def test_looks_and_surfaces_vary():
    names = [n for n in SCENARIOS if n.startswith("city-")]
    assert len(names) >= 4
    looks = {SCENARIOS[n].look for n in names}
    surfaces = {s for n in names for s in SCENARIOS[n].surfaces}
    assert len(looks) >= 3 and len(surfaces) >= 3
    night = make_scenario("city-car-night", seconds=0.3, width=613, height=185)
    day = make_scenario("city-car-overcast", seconds=0.3, width=613, height=185)
    n_img, d_img = night.render_frame(0), day.render_frame(0)
    assert n_img.shape == (185, 613)
    assert night.camera.fx == pytest.approx(353.5)
    # the night is darker above the horizon (no sky light) than the overcast day
    assert n_img[:60].mean() < d_img[:60].mean() - 30


def test_bad_street_options_are_refused(capsys):
    with pytest.raises(SimulationError, match="street scene"):
        make_scenario("city-car", pass_length_m=40.0)
    with pytest.raises(SimulationError, match="mount yaw"):
        make_scenario("city-car", mount_yaw_deg=20.0)
    rc = cli.main(["simulate", "city-car", "--out", "/tmp/never", "--passes", "3"])
    assert rc == 2
    assert "street scene" in capsys.readouterr().err


def test_camera_ahead_of_its_axle_swings_and_keeps_the_lane():
    """A roof camera 1.6 m ahead of the rear axle: it swings sideways by 1.6 m times each turn,
    the axle (not the camera) starts on the lane's centre, and the drum line is behind it."""
    lever = 1.6
    car = make_scenario("city-car", seconds=30, camera_lever_m=lever)
    tr = car.truth
    assert car.setup["camera_lever_m"] == lever and car.setup["reference_offset_m"] == -lever
    h = np.radians(tr.heading_deg)
    mid = 0.5 * (h[1:] + h[:-1])
    across = np.diff(tr.x_m) * np.cos(mid) + np.diff(tr.y_m) * np.sin(mid)  # right of heading
    dh = np.diff(h)
    turning = np.abs(dh) > math.radians(2.0)
    assert np.count_nonzero(turning) > 10
    assert np.allclose(across[turning], -lever * dh[turning], atol=0.004)
    over = make_scenario("city-car", seconds=30).truth  # over the axle: along the heading
    h0 = np.radians(over.heading_deg)
    m0 = 0.5 * (h0[1:] + h0[:-1])
    assert np.max(np.abs(np.diff(over.x_m) * np.cos(m0) + np.diff(over.y_m) * np.sin(m0))) < 0.004
    yaw = math.radians(car.start_yaw_deg)
    assert car.d1_m == pytest.approx(LANE_HALF_M - lever * math.sin(yaw))
    # the rendered lane edge is where that puts it, not where a camera over the axle sees it
    img = cv2.GaussianBlur(car.render_frame(0).astype(float), (5, 5), 1.0)
    right = 2 * LANE_HALF_M - car.d1_m
    found = _line_offsets_m(car, img, right)
    assert abs(float(np.median(found))) <= 0.012, found
    # 4 cm off where a camera over the axle would see it
    off = LANE_HALF_M - right
    assert abs(off) > 0.02
    shifted = _line_offsets_m(car, img, LANE_HALF_M)
    assert float(np.median(shifted)) == pytest.approx(-off, abs=0.015)
