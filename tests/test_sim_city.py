"""The car-like street scenes: the stated camera and motion, the truth where the image shows it."""

from __future__ import annotations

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


def _lane_line_columns(img: np.ndarray, row: int, u_guess: float, half: int = 25) -> float:
    seg = img[row, max(0, int(u_guess) - half) : int(u_guess) + half + 1].astype(float)
    seg = cv2.GaussianBlur(seg.reshape(1, -1), (1, 5), 1.0).ravel()
    return max(0, int(u_guess) - half) + float(np.argmax(seg))


def test_lane_edge_line_is_where_the_truth_projects_it(car):
    img = car.render_frame(0)
    assert img.shape == (370, 1226) and img.dtype == np.uint8
    # the lane's solid edge line (x = +1.75 m in the homography frame) at 8-16 m ahead
    errs = []
    for y in (8.0, 11.0, 14.0, 16.0):
        uv = car.project(0, np.array([[LANE_HALF_M, y, 0.0]]))[0]
        found = _lane_line_columns(img, int(round(uv[1])), uv[0])
        errs.append(found - uv[0])
    assert np.max(np.abs(errs)) <= 2.0, errs


def test_setup_picks_are_the_lane_and_give_its_frame(car):
    ground = ground_from_setup(car.camera, car.setup)
    pts = np.array([[x, y, 0.0] for x in (-LANE_HALF_M, LANE_HALF_M) for y in (7.0, 12.0, 25.0)])
    back = ground.to_ground(car.project(0, pts))
    assert np.max(np.abs(back - pts[:, :2])) < 0.01
    assert car.setup["lane_width_m"] == 2 * LANE_HALF_M and car.setup["d1_m"] == LANE_HALF_M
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
