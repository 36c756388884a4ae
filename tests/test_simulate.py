"""The synthetic scenes: the rendered image agrees with the truth, files round-trip."""

from __future__ import annotations

import copy
import json
import math

import cv2
import numpy as np
import pytest

from app import cli
from app.core.camera import load_camera
from app.core.evaluation.metrics import load_trajectory, split_passes
from app.core.simulate import (
    SCENARIOS,
    Pose,
    Renderer,
    SimulationCancelled,
    SimulationError,
    make_scenario,
    write_scenario,
)


@pytest.fixture(scope="module")
def demo():
    # 20 s of the demo scene: standing, accelerating, the first pass
    return make_scenario("demo-night", seconds=20.0)


def _edge_column(row: np.ndarray, u_guess: float, rising: bool, half: int = 10) -> float:
    """Sub-pixel column where a row profile crosses half-way between its two levels."""
    a = max(0, int(u_guess) - half)
    b = min(len(row), int(u_guess) + half + 1)
    seg = row[a:b].astype(np.float64)
    lo, hi = np.percentile(seg, 10), np.percentile(seg, 90)
    mid = 0.5 * (lo + hi)
    s = seg if rising else seg[::-1]
    above = np.nonzero(s >= mid)[0]
    i = int(above[0])
    assert i > 0, "no edge crossing in the window"
    frac = (mid - s[i - 1]) / (s[i] - s[i - 1])
    pos = i - 1 + frac
    return a + (pos if rising else (len(seg) - 1 - pos))


def _plain_renderer(scenario) -> Renderer:
    """The scene's renderer without the edge raggedness and the 2-D detail (cracks, the mat's
    cooler edge zone...), so that the mat edges lie exactly on their nominal lines."""
    world = copy.copy(scenario.world)
    world.ragged = np.zeros_like(world.ragged)
    world.macro = np.zeros_like(world.macro)
    world._levels = {}
    return Renderer(scenario.camera, world, scenario.height_m, scenario.tilt_deg)


def _mat_edges_in_frame(scenario, i: int, pose: Pose | None = None, rows=(150, 175, 200, 225)):
    """(truth-predicted, found) columns of both mat edges on a few image rows of frame i."""
    renderer = _plain_renderer(scenario)
    # noiseless radiance: the edge position is what is tested
    frame = renderer.render_radiance(scenario.pose(i), float(scenario.truth.time_s[i]))
    pose = pose or scenario.pose(i)
    xl, xr = scenario.mat_edges_x()
    out = []
    for x_edge, rising in ((xl, True), (xr, False)):
        ys = np.linspace(pose.y_m + 8.0, pose.y_m + 60.0, 400)
        pts = np.stack([np.full_like(ys, x_edge), ys, np.zeros_like(ys)], axis=1)
        from app.core.simulate import project_world

        raw, _ = project_world(scenario.camera, pose, scenario.height_m, scenario.tilt_deg, pts)
        for r in rows:
            # the truth's edge position on this row, interpolated along the projected edge
            order = np.argsort(raw[:, 1])
            u = float(np.interp(r, raw[order, 1], raw[order, 0]))
            if not 12 <= u < scenario.camera.image_width - 12:
                continue  # the edge is out of view on this row
            found = _edge_column(frame[r], u, rising)
            out.append((u, found))
    return np.array(out)


def test_mat_edges_appear_where_the_truth_projects_them(demo):
    # frame in motion on the first pass, and the first frame
    moving = int(np.argmax(demo.truth.y_m > 5.0))
    for i in (0, moving):
        pairs = _mat_edges_in_frame(demo, i)
        err = np.abs(pairs[:, 0] - pairs[:, 1])
        assert err.max() < 0.6, (i, pairs)


def test_steering_frame_with_heading_and_vibration():
    sc = make_scenario("demo-night", seconds=40.0, vibration_deg=0.5)
    # the steer to strip 2 happens on pass 3: the frame with the largest |heading|
    i = int(np.argmax(np.abs(sc.truth.heading_deg)))
    assert abs(sc.truth.heading_deg[i]) > 3.0
    assert abs(sc.truth.extra["pitch_jitter_deg"][i]) > 0.0
    pairs = _mat_edges_in_frame(sc, i)
    assert len(pairs) >= 3
    assert np.abs(pairs[:, 0] - pairs[:, 1]).max() < 0.6
    # a pose 10 cm off to the side or 0.3 degrees off in heading is visibly wrong
    p = sc.pose(i)
    off = Pose(p.x_m + 0.10, p.y_m, p.heading_deg, p.pitch_jitter_deg, p.roll_jitter_deg)
    wrong = _mat_edges_in_frame(sc, i, pose=off)
    assert np.abs(wrong[:, 0] - wrong[:, 1]).max() > 1.5


def test_mat_end_row_matches_projection(demo):
    # the transverse end of the mat (where the paver is) fixes the longitudinal position
    pose = demo.pose(0)
    y_end = 24.0
    img = _plain_renderer(demo).render_radiance(pose, 0.0, mat_end_y=y_end)
    xl, xr = demo.mat_edges_x()
    pt = np.array([[0.5 * (xl + xr), y_end, 0.0]])
    from app.core.simulate import project_world

    raw, _ = project_world(demo.camera, pose, demo.height_m, demo.tilt_deg, pt)
    u, v = raw[0]
    col = img[:, int(round(u))].astype(np.float64)
    found = _edge_column(col, v, rising=True, half=12)
    assert abs(found - v) < 0.8


def test_setup_picks_give_the_true_homography(demo):
    ground = pytest.importorskip("app.core.ground")
    s = demo.setup
    plane = ground.ground_from_picks(
        demo.camera, s["points_px"], s["lane_width_m"], s["d1_m"], s["d2_m"], s["d3_m"]
    )
    # ground points seen in frame 0 map back through the user's homography
    pts = np.array([[-2.0, 15.0, 0.0], [1.0, 30.0, 0.0], [3.0, 50.0, 0.0], [0.0, 10.0, 0.0]])
    raw = demo.project(0, pts)
    back = plane.to_ground(demo.camera.undistort_points(raw))
    np.testing.assert_allclose(back, pts[:, :2], atol=0.01 * 50)
    assert np.abs(back - pts[:, :2])[:, 0].max() < 0.02
    assert s["sky_row"] < s["horizon_row"] < s["ground_row"]
    assert abs(s["horizon_row"] - demo.camera.image_height / 3) < 2


def test_scenarios_match_the_dissertation_sites():
    expected = {
        "freeway-day-a": (63.0, 631.5),
        "freeway-day-b": (88.0, 968.0),
        "county-day": (140.0, 699.0),
        "freeway-night": (198.0, 1779.0),
    }
    for name, (pass_len, coverage) in expected.items():
        spec = SCENARIOS[name]
        assert spec.pass_length_m == pass_len
        assert spec.coverage_length_m == coverage
    sc = make_scenario("freeway-day-a")
    tr = sc.truth
    assert tr.path_length_m() == pytest.approx(631.5, abs=0.05)
    passes = split_passes(tr)
    assert len(passes) == 10
    speed = tr.extra["speed_m_s"] * 3.6
    assert speed.max() <= 6.0 + 1e-6
    moving = speed[speed > 0.5]
    assert np.median(moving) > 3.0
    # the roller stays on the lane (two strips) and faces forward within a steering angle
    assert -0.2 < tr.x_m.min() and tr.x_m.max() < sc.spec.lane_width_m - sc.d1_m
    assert np.abs(tr.heading_deg).max() < 20.0
    acc = np.diff(tr.extra["speed_m_s"]) * sc.fps
    assert np.abs(acc).max() < 0.6


def test_frames_are_deterministic_and_seed_dependent(demo):
    a = demo.render_frame(3)
    b = demo.render_frame(3)
    assert a.dtype == np.uint8 and a.shape == (240, 320)
    np.testing.assert_array_equal(a, b)
    other = make_scenario("demo-night", seconds=1.0, seed=5)
    assert np.mean(np.abs(other.render_frame(0).astype(int) - a.astype(int))) > 0.5
    frames = list(make_scenario("demo-night", seconds=0.2).iter_frames())
    assert len(frames) == 4


def test_bad_options_are_refused():
    with pytest.raises(SimulationError, match="Unknown scenario"):
        make_scenario("moon-base")
    with pytest.raises(SimulationError, match="Vibration"):
        make_scenario("demo-night", vibration_deg=-1)
    with pytest.raises(SimulationError, match="pass length"):
        make_scenario("demo-night", pass_length_m=0.5)


def test_write_and_read_back(tmp_path, demo):
    sc = make_scenario("demo-night", seconds=2.0, moving_objects=True)
    out = write_scenario(sc, tmp_path / "scene")
    cap = cv2.VideoCapture(str(out / "video.avi"))
    assert cap.isOpened()
    n = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        assert frame.shape[:2] == (240, 320)
        if n == 0:
            grey = frame[..., 0] if frame.ndim == 3 else frame
            diff = np.abs(grey.astype(int) - sc.render_frame(0).astype(int))
            assert diff.mean() < 2.0  # MJPG at high quality
        n += 1
    cap.release()
    assert n == sc.frame_count == 31
    truth = load_trajectory(out / "truth.csv")
    np.testing.assert_allclose(truth.y_m, sc.truth.y_m, atol=1e-6)
    assert list(truth.frame) == list(range(31))
    cam = load_camera(out / "calibration.yaml")
    np.testing.assert_allclose(cam.camera_matrix, sc.camera.camera_matrix)
    np.testing.assert_allclose(cam.distortion_coefficients, sc.camera.distortion_coefficients)
    setup = json.loads((out / "setup.json").read_text())
    for key in (
        "scenario image_width image_height fps points_px lane_width_m d1_m d2_m d3_m "
        "camera_height_m tilt_deg horizon_row sky_row ground_row roller_width_m "
        "required_passes cell_size_m reference_offset_m pass_length_m coverage_length_m"
    ).split():
        assert key in setup, key
    assert len(setup["points_px"]) == 4
    assert (out / "truth_passmap.csv").is_file() and (out / "truth_passmap.png").is_file()


def test_stop_request_leaves_no_video(tmp_path):
    sc = make_scenario("demo-night", seconds=2.0)
    calls = []

    def stop():
        calls.append(1)
        return len(calls) > 5

    with pytest.raises(SimulationCancelled):
        write_scenario(sc, tmp_path / "s", should_stop=stop)
    assert not any(p.suffix == ".avi" for p in (tmp_path / "s").iterdir())


def test_cli_simulate_and_evaluate(tmp_path, capsys):
    out = tmp_path / "cli"
    rc = cli.main(["simulate", "demo-night", "--out", str(out), "--seconds", "2", "--seed", "3"])
    assert rc == 0
    cap = cv2.VideoCapture(str(out / "video.avi"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 31
    assert int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) == 320
    assert int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == 240
    cap.release()
    capsys.readouterr()
    rc = cli.main(["evaluate", str(out / "truth.csv"), "--truth", str(out), "--json"])
    assert rc == 0
    result = json.loads(capsys.readouterr().out)
    assert result["ate_m"] == 0.0 and result["passmap_exact_pct"] == 100.0
    rc = cli.main(["simulate", "nowhere", "--out", str(out)])
    assert rc == 2
    assert "Unknown scenario" in capsys.readouterr().err


def test_cli_benchmark(capsys):
    rc = cli.main(["simulate", "demo-night", "--benchmark", "--frames", "10", "--json"])
    assert rc == 0
    result = json.loads(capsys.readouterr().out)
    assert result["frames"] == 10 and result["render_fps"] > 0


def test_demo_job_is_cached(tmp_path, monkeypatch):
    import app.core.simulate as sim
    from app.core.frames import demo as demo_mod

    # a one-second demo keeps the test quick

    orig = sim.make_scenario
    monkeypatch.setattr(sim, "make_scenario", lambda name, **kw: orig(name, seconds=1.0, **kw))
    stale = demo_mod.demo_folder().parent / "demo-night-seed0-r0"
    stale.mkdir(parents=True)
    seen = []
    folder = demo_mod.demo_job(lambda f, m: seen.append(f))
    assert not stale.exists()  # an older renderer's demo is removed
    assert (folder / "video.avi").is_file() and seen and seen[-1] == 1.0
    assert folder.parent.name == "demo" and "r" in folder.name
    assert not [p for p in folder.parent.iterdir() if p.name.startswith(".")]
    seen.clear()
    again = demo_mod.demo_job(lambda f, m: seen.append(f))
    assert again == folder and not seen  # cached: nothing rendered


def test_edges_are_ragged_but_world_fixed(demo):
    # with the raggedness on, the edge wanders by about a centimetre; the same world point
    # seen from two poses 0.5 m apart renders at the same place (texture is world-fixed)
    a = demo.renderer.render_radiance(Pose(0.0, 5.0, 0.0))
    b = demo.renderer.render_radiance(Pose(0.0, 5.5, 0.0))
    gx, gy, _, _ = demo.renderer.ground_xy(Pose(0.0, 5.5, 0.0))
    pts = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
    from app.core.simulate import project_world

    raw, _ = project_world(demo.camera, Pose(0.0, 5.0, 0.0), demo.height_m, demo.tilt_deg, pts)
    warped = cv2.remap(
        a,
        raw[:, 0].reshape(gx.shape).astype(np.float32),
        raw[:, 1].reshape(gx.shape).astype(np.float32),
        cv2.INTER_LINEAR,
    )
    near = slice(170, 235)
    resid = np.abs(warped[near, 20:300] - b[near, 20:300])
    assert np.median(resid) < 1.0
    # and a pose error of 5 cm along the road shows up clearly
    raw2, _ = project_world(demo.camera, Pose(0.0, 5.05, 0.0), demo.height_m, demo.tilt_deg, pts)
    warped2 = cv2.remap(
        a,
        raw2[:, 0].reshape(gx.shape).astype(np.float32),
        raw2[:, 1].reshape(gx.shape).astype(np.float32),
        cv2.INTER_LINEAR,
    )
    resid2 = np.abs(warped2[near, 20:300] - b[near, 20:300])
    assert resid2.mean() > 1.3 * resid.mean()


def test_far_field_does_not_alias(demo):
    # the mean brightness of the far ground must not flicker as the roller moves a few cm
    r = demo.renderer
    rows = slice(r.first_ground_row + 3, r.first_ground_row + 15)
    means = []
    for k in range(8):
        img = r.render_radiance(Pose(0.0, 5.0 + 0.037 * k, 0.0))
        means.append(img[rows, 100:220].mean())
    assert np.std(means) < 0.5
    # while the near field shows texture (the cold pavement beside the mat)
    img = r.render_radiance(Pose(0.0, 5.0, 0.0))
    assert img[200:240, 0:40].std() > 1.0
    assert math.isfinite(float(img.mean()))


def test_texture_sharpness_changes_smoothly_down_the_image(demo):
    # the rip-map levels are blended per row: no row where the fine texture of the cold
    # pavement suddenly turns sharper (a seam a corner detector could lock on to)
    r = demo.renderer
    rows = np.arange(130, 236)
    acc = []
    for k in range(10):
        img = r.render_radiance(Pose(0.0, 5.0 + 1.37 * k, 0.0))
        hp = img - cv2.GaussianBlur(img, (0, 0), 1.5)
        acc.append(hp[:, 5:100].std(axis=1))
    s = np.mean(acc, axis=0)
    ratio = s[rows + 1] / s[rows]
    assert np.all(ratio < 1.35) and np.all(ratio > 1 / 1.35), ratio


def test_objects_stand_on_the_ground_where_the_truth_puts_them(demo):
    # a box standing on the road: its bottom edge meets the ray-cast ground at its near face
    from app.core.simulate import Box

    r = _plain_renderer(demo)
    pose = Pose(0.0, 0.0, 0.0)
    box = Box(-0.5, 0.5, 20.0, 21.0, 0.0, 1.0, 250.0)
    img = r.render_radiance(pose, boxes=(box,))
    gx, gy, _, _ = r.ground_xy(pose)
    col = int(np.argmin(np.abs(gx[200] - 0.0)))  # the column of x = 0 near the bottom
    inside = np.nonzero(img[:, col] > 240)[0]
    assert inside.size > 3
    bottom = int(inside.max())
    assert abs(gy[bottom, col] - 20.0) < 0.35  # one pixel is about 0.2 m here
    # and the moving objects of a scene: the worker is drawn where the truth puts it
    sc = make_scenario("demo-night", seconds=3.0, moving_objects=True)
    t = float(sc.truth.time_s[30])
    worker = sc.boxes(t)[4:8]
    head = worker[-1]
    p = np.array([[(head.x0 + head.x1) / 2, (head.y0 + head.y1) / 2, (head.z0 + head.z1) / 2]])
    u, v = sc.project(30, p)[0]
    frame = sc.renderer.render_radiance(sc.pose(30), t, boxes=sc.boxes(t))
    assert abs(frame[int(round(v)), int(round(u))] - head.value) < 15


def test_vibration_and_backgrounds_as_specified():
    sc = make_scenario("demo-night", seconds=20.0, vibration_deg=0.4)
    for key in ("pitch_jitter_deg", "roll_jitter_deg"):
        jitter = sc.truth.extra[key]
        assert jitter[0] == 0.0
        assert np.sqrt(np.mean(jitter**2)) == pytest.approx(0.4, rel=0.05)
    # above the horizon: a rich tree line by day on the county road, almost uniform at night
    spread = {}
    for name in ("county-day", "freeway-night"):
        scene = make_scenario(name, seconds=1.0)
        sky = scene.renderer.render_radiance(Pose(0.0, 0.0, 0.0))[: scene.setup["sky_row"]]
        spread[name] = float(np.percentile(sky, 98) - np.percentile(sky, 2))
    assert spread["county-day"] > 25.0
    assert spread["freeway-night"] < 15.0


def test_simulate_log_to_a_file_has_no_carriage_returns(tmp_path):
    # `python -m app simulate ... > log 2>&1`: progress as plain lines, never '\r'
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    log = tmp_path / "log.txt"
    out = tmp_path / "scene"
    with open(log, "wb") as fh:
        rc = subprocess.call(
            [sys.executable, "-m", "app", "simulate", "freeway-day-a", "--seconds", "1"]
            + ["--out", str(out)],
            stdout=fh,
            stderr=subprocess.STDOUT,
            cwd=root,
            env={**os.environ, "QT_QPA_PLATFORM": "offscreen"},
        )
    text = log.read_bytes()
    assert rc == 0, text
    assert b"\r" not in text
    assert b"wrote " in text and (out / "video.avi").is_file()
    assert len(load_trajectory(out / "truth.csv")) == 16


def test_a_short_video_from_a_full_disk_is_refused_and_replaces_nothing(tmp_path, monkeypatch):
    """OpenCV's video writer says nothing when the disk fills: the frame count read back
    catches it, and an earlier scene's video.avi stays as it was."""
    from app.core.fileio import WriteError
    from app.core.simulate import writer as writer_mod

    sc = make_scenario("demo-night", seconds=1.0)
    out = tmp_path / "scene"
    out.mkdir()
    (out / "video.avi").write_bytes(b"the earlier scene")
    real_open = writer_mod._open_writer

    class DiskFillsAfterFive:
        def __init__(self, *args):
            self.w = real_open(*args)
            self.n = 0

        def write(self, frame):
            self.n += 1
            if self.n <= 5:
                self.w.write(frame)

        def release(self):
            self.w.release()

    monkeypatch.setattr(writer_mod, "_open_writer", DiskFillsAfterFive)
    with pytest.raises(WriteError, match=rf"5 of {sc.frame_count} frames"):
        writer_mod.write_scenario(sc, out)
    assert (out / "video.avi").read_bytes() == b"the earlier scene"
