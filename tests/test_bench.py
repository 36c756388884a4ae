"""Benchmark helpers: the to-and-fro memory source, upscaled inputs, the table."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from app.core.camera import CameraModel, load_camera, save_camera
from app.core.evaluation.bench import (
    CaseResult,
    PingPongSource,
    format_table,
    held_frames,
    meets_target,
    rss_mb,
)
from app.core.evaluation.bench.perf import _scaled_inputs
from app.core.jobs.output import ground_from_setup, load_setup


def test_ping_pong_goes_to_and_fro_without_jumps():
    clip = [np.full((4, 6), i, np.uint8) for i in range(4)]
    src = PingPongSource(clip, 10.0, 11, "clip")
    frames = list(src.frames())
    assert [int(f.image[0, 0]) for f in frames] == [0, 1, 2, 3, 2, 1, 0, 1, 2, 3, 2]
    assert [f.index for f in frames] == list(range(11))
    assert np.allclose([f.time_s for f in frames], np.arange(11) / 10.0)
    assert src.size == (6, 4) and src.frame_count == 11


def test_scaled_inputs_keep_the_ground_geometry(tmp_path):
    folder = tmp_path / "sim"
    folder.mkdir()
    cam = CameraModel.nominal(320, 240, 36.0, 27.0)
    save_camera(cam, folder / "calibration.yaml")
    setup = {
        "points_px": [[100.0, 220.0], [230.0, 220.0], [190.0, 150.0], [135.0, 150.0]],
        "lane_width_m": 3.6,
        "d1_m": 1.6,
        "d2_m": 4.0,
        "d3_m": 10.0,
    }
    (folder / "setup.json").write_text(json.dumps(setup))
    (folder / "truth.csv").write_text("frame,time_s,x_m,y_m,heading_deg\n0,0,0,0,0\n")
    writer = cv2.VideoWriter(
        str(folder / "video.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 15, (320, 240), False
    )
    for i in range(3):
        writer.write(np.full((240, 320), 40 * i, np.uint8))
    writer.release()

    out = _scaled_inputs(folder, 1280, 720, tmp_path / "hd")
    hd_cam = load_camera(out / "calibration.yaml")
    assert hd_cam.image_size == (1280, 720)
    g_small = ground_from_setup(cam, setup)
    g_big = ground_from_setup(hd_cam, load_setup(out / "setup.json"))
    # the same scene point, seen in both image sizes, lands on the same ground point
    px = np.array([[160.0, 200.0], [60.0, 230.0], [250.0, 180.0]])
    px_big = np.column_stack([(px[:, 0] + 0.5) * 4 - 0.5, (px[:, 1] + 0.5) * 3 - 0.5])
    assert np.allclose(g_small.to_ground(px), g_big.to_ground(px_big), atol=1e-3)
    cap = cv2.VideoCapture(str(out / "video.avi"))
    ok, frame = cap.read()
    cap.release()
    assert ok and frame.shape[:2] == (720, 1280)


def test_table_has_a_row_per_case_and_names_failures():
    metrics = {
        "pass_length_error_pct_mean": 0.3,
        "pass_length_error_pct_max": 0.45,
        "cumulative_error_pct": 0.2,
        "max_lateral_error_m": 0.08,
        "passmap_exact_pct": 96.0,
        "passmap_within1_pct": 99.5,
        "first_heading_error_deg": -0.05,
        "final_heading_error_deg": 0.31,
    }
    good = CaseResult(
        "county-day",
        "base",
        "high",
        frames=100,
        frames_per_second=300.0,
        frames_per_cpu_second=512.0,
        metrics=metrics,
    )
    bad = CaseResult("freeway-night", "moving", "low", error="tracker lost")
    table = format_table([good, bad]).splitlines()
    assert len(table) == 4
    assert table[0].count("|") == table[1].count("|") == table[2].count("|")
    assert table[3].count("|") == table[0].count("|")
    row = (
        "| county-day | base | high | 0.30 | 0.45 | 0.20 | 0.080 | 96.0 | 99.5 | -0.050 | 0.31 "
        "| 0 | 512 | yes |"
    )
    assert row in table
    assert "failed: tracker lost" in table[3]


def test_target_verdicts_follow_issue_15():
    roller = {
        "pass_length_error_pct_mean": 0.3,
        "pass_length_error_pct_max": 0.45,
        "cumulative_error_pct": 0.3,
        "max_lateral_error_m": 0.09,
        "passmap_exact_pct": 95.5,
        "passmap_within1_pct": 99.0,
        "first_heading_error_deg": 0.05,
        "final_heading_error_deg": 0.2,
    }
    assert meets_target(CaseResult("county-day", "base", "auto", metrics=roller)) is True
    # the first-frame heading must be within 0.1 degree of the truth (the start yaw)
    off = dict(roller, first_heading_error_deg=-1.2)
    assert meets_target(CaseResult("county-day", "base", "auto", metrics=off)) is False
    # a variant needs lateral <= 0.15 m and map >= 90 %
    shaky = dict(
        roller, max_lateral_error_m=0.14, passmap_exact_pct=91.0, first_heading_error_deg=1
    )
    assert meets_target(CaseResult("county-day", "vibration", "high", metrics=shaky)) is True
    assert meets_target(CaseResult("county-day", "base", "high", metrics=shaky)) is False
    assert meets_target(CaseResult("county-day", "base", "low", metrics=roller)) is None
    assert meets_target(CaseResult("county-day", "base", "auto", error="x")) is False
    # the car: distance <= 5 %, heading after the turns <= 2 degrees, nothing held
    car = dict(roller, cumulative_error_pct=4.0, final_heading_error_deg=-1.5)
    assert meets_target(CaseResult("city-car", "base", "auto", metrics=car)) is True
    held = CaseResult("city-car", "base", "auto", metrics=car, held_frames=3)
    assert meets_target(held) is False
    far = dict(car, final_heading_error_deg=3.6)
    assert meets_target(CaseResult("city-car", "base", "high", metrics=far)) is False


def test_held_frames_from_the_tracker_stats_or_the_statuses():
    class Run:  # a finished run whose tracker reports its statistics
        def __init__(self, stats):
            self.tracker = type("T", (), {"stats": lambda _self: stats})()

    assert held_frames(Run({"held_frames": 7, "longest_hold": 2}), 3) == 7
    assert held_frames(Run(None), 3) == 3
    assert held_frames(object(), 5) == 5  # no tracker stats: the statuses' count


def test_rss_is_measured():
    mb = rss_mb()
    assert 10 < mb < 10_000  # plausible for a Python process with numpy and OpenCV (NaN fails)


def test_mount_variant_renders_a_yawed_camera_and_scores_the_heading():
    from app.core.evaluation.bench import native_size, run_case, scenario_folder

    assert native_size("city-car") == (1226, 370) and native_size("demo-night") == (320, 240)
    folder = scenario_folder("demo-night", "mount", seconds=2.0)
    setup = json.loads((folder / "setup.json").read_text())
    assert setup["mount_yaw_deg"] == 1.5
    assert setup["camera_pan_deg"] == pytest.approx(setup["start_yaw_deg"] + 1.5)
    case = run_case(folder, "demo-night", "mount", "high")
    assert not case.error, case.error
    assert case.frames == setup["frame_count"]
    assert case.start_yaw_deg == pytest.approx(setup["start_yaw_deg"], abs=1e-6)
    m = case.metrics
    for key in ("first_heading_error_deg", "final_heading_error_deg", "max_lateral_error_m"):
        assert m[key] is not None and math.isfinite(m[key]), key
    row = format_table([case]).splitlines()[2]
    assert row.startswith("| demo-night | mount | high |")


def test_a_case_is_set_up_by_the_job_set_up_with_the_scenes_mount_yaw(tmp_path):
    # the bench builds its jobs through app.core.jobs.setup: the simulator folder's calibration,
    # setup.json (ground picks, pass-map figures) and the camera's mount yaw reach the run
    from app.core.evaluation.bench import load_job_inputs, open_case_job
    from app.core.simulate import make_scenario, write_scenario

    scenario = make_scenario("freeway-day-a", seconds=1.0, mount_yaw_deg=1.5)
    folder = write_scenario(scenario, tmp_path / "scene")
    job = open_case_job(folder / "video.avi", "high")
    try:
        inputs = job.inputs
        assert inputs.tracker_config.mount_yaw_deg == 1.5
        assert inputs.preset == "high"
        assert inputs.calibration_file == folder / "calibration.yaml"
        camera, ground, setup, pm_config = load_job_inputs(folder)
        assert inputs.passmap_config == pm_config
        assert pm_config.roller_width_m == setup["roller_width_m"]
        assert np.allclose(inputs.ground.homography, ground.homography)
    finally:
        inputs.source.close()


def test_a_seeded_render_sits_beside_seed_0s_and_differs_from_it():
    from app.core.evaluation.bench import scenario_folder

    # seed 1 first: seed 0's fresh render then sweeps its own stale renders, not seed 1's
    one = scenario_folder("demo-night", "base", seconds=1.0, seed=1)
    zero = scenario_folder("demo-night", "base", seconds=1.0)
    assert one != zero and "seed1" in one.name and "seed" not in zero.name
    assert (zero / "video.avi").is_file() and (one / "video.avi").is_file()  # both kept
    s0 = json.loads((zero / "setup.json").read_text())
    s1 = json.loads((one / "setup.json").read_text())
    assert (s0["seed"], s1["seed"]) == (0, 1)
    assert s0["start_yaw_deg"] != s1["start_yaw_deg"]


def test_bench_refuses_a_negative_seed(capsys):
    from app.cli import main

    assert main(["bench", "--seed", "-1", "--no-speed", "--scenarios", "demo-night"]) != 0
    assert "--seed must be 0 or more" in capsys.readouterr().err
