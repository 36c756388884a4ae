"""The ground plane: picks and geometry against a pinhole camera of known pose, bad input,
files, and the `homography` command."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.core.camera import CameraModel, save_camera
from app.core.ground import (
    FileInputs,
    GeometricInputs,
    GroundPlane,
    GroundPlaneError,
    PickInputs,
    ground_from_height_tilt,
    ground_from_picks,
    ground_points,
    load_ground,
    plane_warnings,
    save_ground,
)

HEIGHT_M = 2.8
TILT_DEG = 9.0
LANE = (3.6, 1.2, 9.0, 10.0)  # W, d1, d2, d3


def project(camera: CameraModel, ground_xy: np.ndarray, height: float, tilt_deg: float):
    """Independent pinhole projection (rotation + translation + K + distortion) of ground
    points, written with cv2.projectPoints rather than the module's own formula."""
    t = math.radians(tilt_deg)
    # world (x right, y forward, z up) -> camera (x right, y down, z forward)
    rot = np.array([[1, 0, 0], [0, -math.sin(t), -math.cos(t)], [0, math.cos(t), -math.sin(t)]])
    centre = np.array([0.0, 0.0, height])
    obj = np.column_stack([ground_xy, np.zeros(len(ground_xy))]).astype(np.float64)
    rvec, _ = cv2.Rodrigues(rot)
    tvec = -rot @ centre
    img, _ = cv2.projectPoints(
        obj, rvec, tvec, camera.camera_matrix, camera.distortion_coefficients
    )
    return img.reshape(-1, 2)


def true_horizon_row(camera: CameraModel, tilt_deg: float) -> float:
    return camera.cy - camera.fy * math.tan(math.radians(tilt_deg))


@pytest.fixture
def camera() -> CameraModel:
    return CameraModel.nominal(320, 240, 36, 27, camera_name="test")


@pytest.fixture
def distorted_camera() -> CameraModel:
    cam = CameraModel.nominal(320, 240, 36, 27)
    cam.distortion_coefficients = np.array([[-0.25, 0.08, 0.001, -0.001, 0.0]])
    return CameraModel(320, 240, cam.camera_matrix, cam.distortion_coefficients)


def picks_for(camera, height=HEIGHT_M, tilt=TILT_DEG, lane=LANE):
    return project(camera, ground_points(*lane), height, tilt)


# ------------------------------------------------------------------ known pose
@pytest.mark.parametrize("cam_name", ["camera", "distorted_camera"])
def test_picks_map_to_ground_points_and_horizon(cam_name, request):
    camera = request.getfixturevalue(cam_name)
    raw = picks_for(camera)
    plane = ground_from_picks(camera, raw, *LANE)
    mapped = plane.to_ground(camera.undistort_points(raw))
    err = np.hypot(*(mapped - ground_points(*LANE)).T)
    assert err.max() < 0.01
    assert abs(plane.horizon_row - true_horizon_row(camera, TILT_DEG)) < 1.0
    # the implied pose recovers the camera
    assert plane.inputs.implied_height_m == pytest.approx(HEIGHT_M, abs=0.02)
    assert plane.inputs.implied_tilt_deg == pytest.approx(TILT_DEG, abs=0.1)
    # other road points, not just the picks, land where they are
    others = np.array([[0.0, 12.0], [-1.0, 25.0], [2.0, 7.5]])
    est = plane.to_ground(camera.undistort_points(project(camera, others, HEIGHT_M, TILT_DEG)))
    assert np.abs(est - others).max() < 0.01


def test_geometric_mode_matches_pinhole(camera):
    plane = ground_from_height_tilt(camera, HEIGHT_M, TILT_DEG)
    assert abs(plane.horizon_row - true_horizon_row(camera, TILT_DEG)) < 1e-6
    pts = np.array([[0.0, 7.0], [1.5, 10.0], [-2.0, 20.0], [3.0, 40.0]])
    img = project(camera, pts, HEIGHT_M, TILT_DEG)
    assert np.abs(plane.to_ground(img) - pts).max() < 1e-6
    assert np.abs(plane.to_image(pts) - img).max() < 1e-6
    # the dissertation's form along the centre column: y = H / tan(tilt + angle)
    row = 180.0
    angle = math.atan((row - camera.cy) / camera.fy)
    y = HEIGHT_M / math.tan(math.radians(TILT_DEG) + angle)
    assert plane.to_ground([[camera.cx, row]])[0, 1] == pytest.approx(y, rel=1e-9)


def test_height_and_distance_equals_tilt(camera):
    d = 15.0
    a = ground_from_height_tilt(camera, HEIGHT_M, distance_m=d)
    b = ground_from_height_tilt(camera, HEIGHT_M, math.degrees(math.atan(HEIGHT_M / d)))
    assert np.allclose(a.homography, b.homography)
    assert a.inputs.tilt_deg == pytest.approx(math.degrees(math.atan(HEIGHT_M / d)))


def test_modes_agree(distorted_camera):
    camera = distorted_camera
    picks = ground_from_picks(camera, picks_for(camera), *LANE)
    geo = ground_from_height_tilt(camera, HEIGHT_M, TILT_DEG)
    # over the whole suggested ground region
    rows = np.arange(geo.ground_row, camera.image_height, 5)
    cols = np.arange(0, camera.image_width, 20)
    grid = np.array([[u, v] for v in rows for u in cols], dtype=float)
    diff = np.hypot(*(picks.to_ground(grid) - geo.to_ground(grid)).T)
    assert diff.max() < 0.02
    assert abs(picks.horizon_row - geo.horizon_row) < 1.0


def test_noisy_picks_still_close(camera):
    rng = np.random.default_rng(1)
    raw = picks_for(camera) + rng.normal(0, 0.3, (4, 2))
    plane = ground_from_picks(camera, raw, *LANE)
    geo = ground_from_height_tilt(camera, HEIGHT_M, TILT_DEG)
    pt = np.array([[160.0, 200.0]])
    assert np.hypot(*(plane.to_ground(pt) - geo.to_ground(pt))[0]) < 0.1


def test_rows_and_metres_per_pixel(camera):
    plane = ground_from_height_tilt(camera, HEIGHT_M, TILT_DEG)
    hz = plane.horizon_row
    assert plane.sky_row < hz < plane.ground_row
    assert plane.sky_row >= 8
    assert plane.ground_row <= camera.image_height - 16
    # a pixel covers less road nearer the camera, infinite road above the horizon
    assert math.isinf(plane.metres_per_pixel(hz - 5))
    assert plane.metres_per_pixel(100) > plane.metres_per_pixel(200) > 0
    # analytic along-road footprint at row 200: H * fy_angle / sin^2(tilt + angle)
    a = math.radians(TILT_DEG) + math.atan((200 - camera.cy) / camera.fy)
    expected = HEIGHT_M / math.sin(a) ** 2 / camera.fy * math.cos(a - math.radians(TILT_DEG)) ** 2
    assert plane.metres_per_pixel(200) == pytest.approx(expected, rel=0.02)
    assert plane.metres_per_pixel(plane.ground_row) <= 0.15
    # sky pixels have no ground point
    assert np.all(np.isnan(plane.to_ground([[160, hz - 3]])))


def test_rows_clamped_for_steep_camera(camera):
    plane = ground_from_height_tilt(camera, 3.0, 60.0)
    assert plane.horizon_row < 0
    assert 8 <= plane.sky_row < plane.ground_row <= camera.image_height - 16


def test_rows_hold_for_the_raw_frame_with_distortion(distorted_camera):
    """Far road points (the horizon) projected through the real lens lie in the dead zone."""
    camera = distorted_camera
    plane = ground_from_picks(camera, picks_for(camera), *LANE)
    far = np.column_stack([np.linspace(-2000, 2000, 41), np.full(41, 5000.0)])
    raw = project(camera, far, HEIGHT_M, TILT_DEG)
    raw = raw[(raw[:, 0] >= 0) & (raw[:, 0] < camera.image_width)]
    assert len(raw) > 5
    assert np.ptp(raw[:, 1]) > 1.0  # the horizon really is curved in the raw frame
    assert plane.sky_row < raw[:, 1].min() and raw[:, 1].max() < plane.ground_row
    margin = 7  # 3 % of 240 rows
    assert plane.sky_row <= raw[:, 1].min() - margin + 1


def test_top_down_view_is_metric(camera):
    from app.core.ground import top_down_view

    plane = ground_from_picks(camera, picks_for(camera), *LANE)
    frame = np.zeros((240, 320), np.uint8)
    # paint the picked rectangle's corners into the frame and find them in the view
    for u, v in picks_for(camera):
        frame[int(round(v)), int(round(u))] = 255
    view = top_down_view(plane, frame, extent=(-3.0, 4.0, 8.0, 20.0), px_per_m=20.0)
    assert view.image.shape == (240, 140)
    expect = view.to_view(ground_points(*LANE))
    for x, y in expect:
        patch = view.image[int(y) - 8 : int(y) + 9, int(x) - 8 : int(x) + 9]
        assert patch.max() > 0, "a corner is missing from the top-down view"
    # one metre is px_per_m view pixels in both directions: square cells
    a, b, c = view.to_view(np.array([[0.0, 10.0], [1.0, 10.0], [0.0, 11.0]]))
    assert np.hypot(*(b - a)) == pytest.approx(20.0) and np.hypot(*(c - a)) == pytest.approx(20.0)


@pytest.mark.parametrize(
    "lane, words",
    [
        (LANE, None),
        ((3.6, 1.2, 7.0, 10.0), "Check d1 and d2"),
        ((3.6, 1.2, 9.0, 12.5), "Check W and d3"),
    ],
)
def test_warnings_for_distances_that_do_not_fit(camera, lane, words):
    plane = ground_from_picks(camera, picks_for(camera), *lane)
    warnings = plane_warnings(plane)
    if words is None:
        assert warnings == []
    else:
        assert any(words in w for w in warnings), warnings


# ------------------------------------------------------------------ simulated scenes
def _scenario(name):
    sim = pytest.importorskip("app.core.simulate")
    if not hasattr(sim, "make_scenario"):
        pytest.skip("the simulator is not complete yet")
    # start_yaw_deg=0: the camera parallel to the mat, as the height+tilt model assumes
    return sim.make_scenario(name, seconds=1, start_yaw_deg=0.0)


@pytest.mark.parametrize("name", ["freeway-day-a", "county-day"])
def test_simulated_scene(name):
    from app.core.simulate.render import Pose, project_world

    scene = _scenario(name)
    setup, camera = scene.setup, scene.camera
    lane = (setup["lane_width_m"], setup["d1_m"], setup["d2_m"], setup["d3_m"])
    plane = ground_from_picks(camera, setup["points_px"], *lane)
    # the picks land on their ground points within 1 cm, the horizon within 1 px
    mapped = plane.to_ground(camera.undistort_points(setup["points_px"]))
    assert np.hypot(*(mapped - ground_points(*lane)).T).max() < 0.01
    assert abs(plane.horizon_row - setup["horizon_row"]) < 1.0
    # other road points, projected by the simulator's own camera, come back within 1 cm
    road = np.array([[x, y] for x in (-1.0, 0.0, 1.5) for y in (9.0, 10.0, 14.0, 20.0)])
    raw, _ = project_world(
        camera,
        Pose(0.0, 0.0, 0.0),
        setup["camera_height_m"],
        setup["tilt_deg"],
        np.column_stack([road, np.zeros(len(road))]),
    )
    est = plane.to_ground(camera.undistort_points(raw))
    assert np.hypot(*(est - road).T).max() < 0.01
    # the geometric mode from the scene's known height and tilt agrees with the picks
    geo = ground_from_height_tilt(camera, setup["camera_height_m"], setup["tilt_deg"])
    assert abs(geo.horizon_row - setup["horizon_row"]) < 1.0
    rows = np.arange(plane.ground_row, camera.image_height, 4)
    grid = np.array([[u, v] for v in rows for u in range(0, camera.image_width, 16)], float)
    assert np.hypot(*(plane.to_ground(grid) - geo.to_ground(grid)).T).max() < 0.01
    at_10m = plane.to_image(np.array([[0.0, 10.0], [1.5, 10.0]]))
    assert np.hypot(*(plane.to_ground(at_10m) - geo.to_ground(at_10m)).T).max() < 0.01
    # the suggested regions: sky above the horizon, ground below, inside the image
    assert 8 <= plane.sky_row < setup["horizon_row"] < plane.ground_row < camera.image_height


def test_snap_picks_to_simulated_mat_edges():
    from app.core.ground import snap_picks_to_edges

    scene = _scenario("freeway-day-a")
    setup, camera = scene.setup, scene.camera
    frame = next(iter(scene.iter_frames()))
    true = np.asarray(setup["points_px"], dtype=float)
    und_true = camera.undistort_points(true)

    def off_edge(raw):
        """Perpendicular distance (undistorted px) of each pick from its true edge line."""
        und = camera.undistort_points(raw)
        out = []
        for i, (a, b) in enumerate([(0, 3), (1, 2), (1, 2), (0, 3)]):
            p, q = und_true[a], und_true[b]
            d = (q - p) / np.hypot(*(q - p))
            out.append(abs((und[i] - p) @ np.array([-d[1], d[0]])))
        return np.array(out)

    rng = np.random.default_rng(5)
    shifted = true + rng.choice([-1.5, 1.5], size=(4, 1)) * np.array([[1.0, 0.0]])
    assert off_edge(shifted).min() > 1.0
    snapped = snap_picks_to_edges(camera, frame, shifted)
    assert off_edge(snapped).max() < 0.3
    # along the edges the picks stay where they were put (within a pixel)
    assert np.abs(snapped[:, 1] - shifted[:, 1]).max() < 1.0
    # a featureless frame: a clear refusal
    with pytest.raises(GroundPlaneError, match="No clear mat edge"):
        snap_picks_to_edges(camera, np.full_like(frame, 90), true)
    noise = np.random.default_rng(0).integers(60, 120, frame.shape).astype(np.uint8)
    with pytest.raises(GroundPlaneError, match="by hand"):
        snap_picks_to_edges(camera, noise, true)


# ------------------------------------------------------------------ bad input
def _good(camera):
    return picks_for(camera)


@pytest.mark.parametrize(
    "mutate, words",
    [
        (lambda p: p[[0, 0, 2, 3]], "same point"),
        (lambda p: np.array([[50, 200], [150, 200], [250, 200], [120, 100]]), "one line"),
        (lambda p: p[[0, 1, 3, 2]], "cross"),
        (lambda p: p[[1, 0, 3, 2]], "swapped"),
        (lambda p: p[[3, 2, 1, 0]], "near picks"),
        (lambda p: p[:3], "four"),
        (lambda p: np.array([[90, 200], [230, 200], [300, 20], [10, 20]]), "horizon"),
        (lambda p: p + np.array([400, 0]), "another image size"),
    ],
)
def test_bad_picks_refused(camera, tmp_path, mutate, words):
    with pytest.raises(GroundPlaneError, match=words):
        ground_from_picks(camera, mutate(_good(camera)), *LANE)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "lane, words",
    [
        ((0.0, 1.2, 9.0, 10.0), "lane width"),
        ((-3.0, 1.2, 9.0, 10.0), "lane width"),
        ((3.6, 1.2, -1.0, 10.0), "d2"),
        ((3.6, 1.2, 9.0, 0.0), "d3"),
        ((3.6, float("nan"), 9.0, 10.0), "d1"),
        ((3.6, 1.2, 9.0, "ten"), "d3"),
    ],
)
def test_bad_distances_refused(camera, lane, words):
    with pytest.raises(GroundPlaneError, match=words):
        ground_from_picks(camera, _good(camera), *lane)


def test_wrong_image_size_refused(camera):
    with pytest.raises(GroundPlaneError, match="640x480"):
        ground_from_picks(camera, _good(camera), *LANE, image_size=(640, 480))
    with pytest.raises(GroundPlaneError, match="640x480"):
        ground_from_height_tilt(camera, 2.0, 10.0, image_size=(640, 480))
    plane = ground_from_height_tilt(camera, 2.0, 10.0)
    with pytest.raises(GroundPlaneError, match="set up on 320x240"):
        plane.check_image_size(640, 480)
    with pytest.raises(GroundPlaneError, match="calibration is for 640x480"):
        plane.check_camera(CameraModel.nominal(640, 480, 36, 27))


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"height_m": 0.0, "tilt_deg": 10.0}, "height"),
        ({"height_m": -2.0, "tilt_deg": 10.0}, "height"),
        ({"height_m": 2.0, "tilt_deg": -5.0}, "between 0 and 89"),
        ({"height_m": 2.0, "tilt_deg": 95.0}, "between 0 and 89"),
        ({"height_m": 2.0, "tilt_deg": None}, "tilt"),
        ({"height_m": 2.0, "tilt_deg": None, "distance_m": 0.0}, "distance"),
        ({"height_m": 2.0, "tilt_deg": 30.0, "distance_m": 10.0}, "not both"),
    ],
)
def test_bad_geometry_refused(camera, kwargs, words):
    with pytest.raises(GroundPlaneError, match=words):
        ground_from_height_tilt(camera, **kwargs)


# ------------------------------------------------------------------ files
def test_save_load_round_trip(distorted_camera, tmp_path):
    plane = ground_from_picks(
        distorted_camera, picks_for(distorted_camera), *LANE, calibration_file="cam.yaml"
    )
    path = save_ground(plane, tmp_path / "h.yaml")
    assert [p.name for p in tmp_path.iterdir()] == ["h.yaml"]  # no temp file left
    back = load_ground(path)
    assert np.allclose(back.homography, plane.homography)
    assert (back.image_width, back.image_height) == (320, 240)
    assert back.inputs.mode == "picks"
    assert back.inputs.calibration_file == "cam.yaml"
    assert np.allclose(back.inputs.points_px, plane.inputs.points_px)
    for key in ("lane_width_m", "d1_m", "d2_m", "d3_m"):
        assert getattr(back.inputs, key) == pytest.approx(getattr(plane.inputs, key))
    assert back.horizon_row == pytest.approx(plane.horizon_row)
    assert (back.sky_row, back.ground_row) == (plane.sky_row, plane.ground_row)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.getNode("horizon_row").real() == pytest.approx(plane.horizon_row)
    assert fs.getNode("homography").mat().shape == (3, 3)
    fs.release()


def test_geometric_round_trip(camera, tmp_path):
    plane = ground_from_height_tilt(camera, HEIGHT_M, TILT_DEG)
    back = load_ground(save_ground(plane, tmp_path / "g"))
    assert back.inputs.mode == "geometric"
    assert back.inputs.height_m == pytest.approx(HEIGHT_M)
    assert np.allclose(back.to_ground([[160, 200]]), plane.to_ground([[160, 200]]))


def test_load_errors(tmp_path, camera):
    with pytest.raises(GroundPlaneError, match="does not exist"):
        load_ground(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("this: [is not: yaml {{{")
    with pytest.raises(GroundPlaneError, match="corrupt|could not be opened|no `homography`"):
        load_ground(bad)
    calib = save_camera(camera, tmp_path / "cam.yaml")
    with pytest.raises(GroundPlaneError, match="not a ground-plane file"):
        load_ground(calib)


def test_sign_of_foreign_homography_normalised(camera):
    geo = ground_from_height_tilt(camera, HEIGHT_M, TILT_DEG)
    flipped = GroundPlane(-5.0 * geo.homography, 320, 240)
    assert np.allclose(flipped.to_ground([[100, 200]]), geo.to_ground([[100, 200]]))
    assert flipped.horizon_row == pytest.approx(geo.horizon_row)


# ------------------------------------------------------------------ command line
def _run_cli(args):
    from app.cli import main

    return main(args)


def test_cli_picks_json(camera, tmp_path, capsys):
    calib = save_camera(camera, tmp_path / "cam.yaml")
    raw = picks_for(camera)
    points = " ".join(f"{u:.4f},{v:.4f}" for u, v in raw)
    out = tmp_path / "h.yaml"
    W, d1, d2, d3 = LANE
    code = _run_cli(
        ["homography", "--calibration", str(calib), "--points", points, "--lane-width", str(W),
         "--d1", str(d1), "--d2", str(d2), "--d3", str(d3), "--out", str(out), "--json"]
    )  # fmt: skip
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert np.array(data["homography"]).shape == (3, 3)
    assert abs(data["horizon_row"] - true_horizon_row(camera, TILT_DEG)) < 1.0
    assert data["sky_row"] < data["horizon_row"] < data["ground_row"]
    mapped = np.array(data["picks_m"])
    assert np.abs(mapped - ground_points(*LANE)).max() < 0.01
    assert load_ground(out).inputs.mode == "picks"


def test_cli_geometric_and_errors(camera, tmp_path, capsys):
    calib = save_camera(camera, tmp_path / "cam.yaml")
    out = tmp_path / "g.yaml"
    code = _run_cli(
        ["homography", "--calibration", str(calib), "--height", "2.8", "--tilt", "9",
         "--out", str(out), "--json"]
    )  # fmt: skip
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert data["horizon_row"] == pytest.approx(true_horizon_row(camera, 9.0), abs=1e-6)
    # bad picks: a clear error, exit 2, nothing written
    bad_out = tmp_path / "bad.yaml"
    code = _run_cli(
        ["homography", "--calibration", str(calib), "--points", "10,200 10,200 200,100 100,100",
         "--lane-width", "3.6", "--d1", "1", "--d2", "8", "--d3", "10", "--out", str(bad_out)]
    )  # fmt: skip
    assert code == 2
    assert "same point" in capsys.readouterr().err
    assert not bad_out.exists()
    code = _run_cli(
        ["homography", "--calibration", str(calib), "--points", "1,2 3", "--lane-width", "3",
         "--d1", "1", "--d2", "8", "--d3", "10", "--out", str(bad_out)]
    )  # fmt: skip
    assert code == 2
    assert "--points" in capsys.readouterr().err
    assert not bad_out.exists()


def test_cli_frame_and_snap(tmp_path, capsys):
    scene = _scenario("freeway-day-a")
    setup, camera = scene.setup, scene.camera
    calib = save_camera(camera, tmp_path / "cam.yaml")
    frame_path = tmp_path / "frame.png"
    cv2.imwrite(str(frame_path), next(iter(scene.iter_frames())))
    true = np.asarray(setup["points_px"])
    off = true + np.array([[1.5, 0], [-1.5, 0], [-1.5, 0], [1.5, 0]])
    points = " ".join(f"{u:.3f},{v:.3f}" for u, v in off)
    lane = [str(setup[k]) for k in ("lane_width_m", "d1_m", "d2_m", "d3_m")]
    base = ["homography", "--calibration", str(calib), "--points", points,
            "--lane-width", lane[0], "--d1", lane[1], "--d2", lane[2], "--d3", lane[3]]  # fmt: skip
    out = tmp_path / "h.yaml"
    assert _run_cli([*base, "--frame", str(frame_path), "--snap", "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    assert "snapped" in captured.err
    data = json.loads(captured.out)
    assert np.abs(np.array(data["points_px"]) - true).max() < 1.0
    # --snap without a frame, and a frame of another size: refused, nothing written
    bad = tmp_path / "bad.yaml"
    assert _run_cli([*base, "--snap", "--out", str(bad)]) == 2
    assert "--frame" in capsys.readouterr().err
    cv2.imwrite(str(tmp_path / "big.png"), np.zeros((480, 640), np.uint8))
    assert _run_cli([*base, "--frame", str(tmp_path / "big.png"), "--out", str(bad)]) == 2
    assert "640x480" in capsys.readouterr().err
    assert not bad.exists()


# ------------------------------------------------------------------ typed inputs and the file format
DATA = Path(__file__).parent / "data" / "ground"


def _file_values(path: Path) -> dict:
    """Every key of a FileStorage file with its value, as read back."""
    from app.core.camera import read_node

    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        return {k: read_node(fs.getNode(k)) for k in fs.root().keys()}
    finally:
        fs.release()


@pytest.mark.parametrize("name", ["picks_distorted", "geometric", "geometric_distorted"])
def test_files_saved_before_typed_inputs_round_trip_unchanged(name, tmp_path):
    """Files written before the inputs became typed (tests/data/ground) load into typed inputs
    and save back with the same keys, in the same order, and the same values."""
    ref = DATA / f"{name}.yaml"
    plane = load_ground(ref)
    expected = PickInputs if name.startswith("picks") else GeometricInputs
    assert type(plane.inputs) is expected
    out = save_ground(plane, tmp_path / "again.yaml")
    before, after = _file_values(ref), _file_values(out)
    assert list(after) == list(before)
    for key, value in before.items():
        if isinstance(value, np.ndarray):
            assert np.allclose(after[key], value, rtol=1e-12, atol=0), key
        else:
            assert after[key] == value and type(after[key]) is type(value), key
    assert out.read_text().splitlines()[12:] == ref.read_text().splitlines()[12:]


def test_typed_inputs_carry_the_file_values():
    picks = load_ground(DATA / "picks_distorted.yaml").inputs
    assert isinstance(picks, PickInputs) and picks.mode == "picks"
    assert (picks.lane_width_m, picks.d1_m, picks.d2_m, picks.d3_m) == LANE
    assert picks.points_px.shape == (4, 2) and picks.calibration_file == "cam.yaml"
    assert picks.implied_height_m == pytest.approx(HEIGHT_M, abs=1e-6)
    assert picks.created == "2026-12-15T20:45:00"
    assert picks.extra == {}
    with pytest.raises(ValueError):
        picks.points_px[0, 0] = 1.0  # frozen inputs: the arrays are read-only too
    geo = load_ground(DATA / "geometric.yaml").inputs
    assert isinstance(geo, GeometricInputs) and geo.mode == "geometric"
    assert geo.height_m == HEIGHT_M and geo.distance_m == 12.0
    assert geo.tilt_deg == pytest.approx(math.degrees(math.atan2(HEIGHT_M, 12.0)))
    assert geo.horizon_raw_rows is None  # no lens distortion


def test_incomplete_or_foreign_inputs_load_as_file_inputs_and_keep_their_keys(tmp_path):
    """A picks file missing d3_m, or a file with keys of its own and no mode, loads as
    FileInputs and saves back every key it had."""
    text = (DATA / "picks_distorted.yaml").read_text()
    damaged = tmp_path / "damaged.yaml"
    damaged.write_text(
        text.replace("d3_m: 10.\n", "").replace("lane_width_m", 'site_note: "lane 2"\nlane_width_m')
    )
    plane = load_ground(damaged)
    assert isinstance(plane.inputs, FileInputs) and plane.inputs.mode == "file"
    assert plane.inputs.saved_mode == "picks"
    assert plane.inputs.extra["site_note"] == "lane 2"
    assert plane.inputs.implied_height_m == pytest.approx(HEIGHT_M, abs=1e-6)
    assert plane_warnings(plane) == []  # not a complete picks plane: nothing to check
    before = _file_values(damaged)
    after = _file_values(save_ground(plane, tmp_path / "again.yaml"))
    assert sorted(after) == sorted(before)
    for key, value in before.items():
        if isinstance(value, np.ndarray):
            assert np.allclose(after[key], value), key
        else:
            assert after[key] == value, key
    bare = GroundPlane(plane.homography, 320, 240)
    assert isinstance(bare.inputs, FileInputs)
    saved = _file_values(save_ground(bare, tmp_path / "bare.yaml"))
    assert saved["mode"] == "file" and "points_px" not in saved
