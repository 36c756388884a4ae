"""Benchmark helpers: the to-and-fro memory source, upscaled inputs, the table."""

from __future__ import annotations

import json

import cv2
import numpy as np

from app.core.camera import CameraModel, load_camera, save_camera
from app.core.evaluation.bench import (
    CaseResult,
    PingPongSource,
    _scaled_inputs,
    format_table,
    meets_target,
    rss_mb,
)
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
        "pass_length_error_pct_mean": 0.5,
        "pass_length_error_pct_max": 0.9,
        "cumulative_error_pct": 0.7,
        "max_lateral_error_m": 0.12,
        "passmap_exact_pct": 93.0,
        "passmap_within1_pct": 99.5,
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
    row = "| county-day | base | high | 0.50 | 0.90 | 0.70 | 0.120 | 93.0 | 99.5 | 512 | yes |"
    assert row in table
    assert "failed: tracker lost" in table[3]


def test_target_verdicts():
    metrics = {
        "pass_length_error_pct_mean": 1.2,
        "pass_length_error_pct_max": 1.8,
        "cumulative_error_pct": 2.0,
        "max_lateral_error_m": 0.3,
        "passmap_exact_pct": 85.0,
        "passmap_within1_pct": 99.0,
    }
    assert meets_target(CaseResult("county-day", "base", "auto", metrics=metrics)) is False
    # the same figures are within twice the margin for a vibration or moving-object variant
    assert meets_target(CaseResult("county-day", "vibration", "high", metrics=metrics)) is True
    assert meets_target(CaseResult("county-day", "base", "low", metrics=metrics)) is None
    assert meets_target(CaseResult("county-day", "base", "auto", error="x")) is False


def test_rss_is_measured():
    mb = rss_mb()
    assert 10 < mb < 10_000  # plausible for a Python process with numpy and OpenCV (NaN fails)
