"""Camera calibration core: detection, ellipse correction, quality, files, command line."""

from __future__ import annotations

import json
import os

import cv2
import numpy as np
import pytest

from app.cli import main
from app.core.calibration import (
    CalibrationError,
    CalibrationOptions,
    Detection,
    PatternSpec,
    View,
    calibrate_detections,
    calibrate_views,
    find_pattern,
    load_calibration,
    load_views,
    preprocess,
    save_calibration,
    video_views,
)
from app.core.camera import load_camera
from app.core.fileio import WriteError
from app.core.simulate.targets import TargetScene, render_views

CIRCLES = PatternSpec("circles", 7, 6, 30.0)


@pytest.fixture(scope="module")
def heated():
    """15 rendered views of a heated 7x6 circle grid with known intrinsics."""
    return render_views(CIRCLES, 15, TargetScene(seed=0), seed=0)


@pytest.fixture(scope="module")
def heated_results(heated):
    views = [View(n, img) for n, img in zip(heated.names, heated.images)]
    corrected = calibrate_views(views, CIRCLES, CalibrationOptions(ellipse_correction=True))
    # without the correction: the same detections' plain blob centroids
    plain_dets = [
        Detection(d.name, d.found, d.plain_points, d.plain_points) for d in corrected.detections
    ]
    plain = calibrate_detections(plain_dets, CIRCLES, CalibrationOptions(), (640, 480))
    return plain, corrected


def _intrinsic_errors_pct(result, truth_k):
    est = np.array([result.fx, result.fy, result.cx, result.cy])
    true = np.array([truth_k[0, 0], truth_k[1, 1], truth_k[0, 2], truth_k[1, 2]])
    return 100.0 * np.abs(est - true) / true


def _point_error_px(result, heated):
    errs = []
    for pts, true in zip(result.image_points, heated.true_points):
        d = np.linalg.norm(np.asarray(pts)[:, None, :] - true[None, :, :], axis=2)
        errs.append(d.min(axis=1))
    return float(np.mean(np.concatenate(errs)))


# --------------------------------------------------------------------- synthetic heated targets
def test_heated_circle_grid_intrinsics_within_half_percent(heated, heated_results):
    plain, corrected = heated_results
    assert corrected.views_used == 15 and plain.views_used == 15
    err = _intrinsic_errors_pct(corrected, heated.camera_matrix)
    assert np.all(err < 0.5), err
    # the true distortion is recovered too (k1 to within a few percent)
    k1_true = heated.distortion_coefficients[0, 0]
    assert abs(corrected.distortion_coefficients[0, 0] - k1_true) < 0.05 * abs(k1_true)


def test_centre_correction_lowers_rms_and_true_error(heated, heated_results):
    plain, corrected = heated_results
    assert corrected.centre_method == "conic" and plain.centre_method == "none"
    assert corrected.rms_before_correction_px == pytest.approx(plain.rms_px, rel=1e-6)
    assert corrected.rms_px <= plain.rms_px
    # not only the RMS but the truth: the points move towards their true positions
    assert _point_error_px(corrected, heated) < 0.8 * _point_error_px(plain, heated)
    assert len(corrected.refine_rms_history_px) >= 2
    data = corrected.as_dict()
    assert data["rms_before_ellipse_correction_px"] >= data["rms_after_ellipse_correction_px"]


def test_bright_dots_found_without_and_with_invert(heated):
    img = heated.images[3]
    for invert in (False, True):
        grey = preprocess(img, CalibrationOptions(invert=invert))
        found = find_pattern(grey, CIRCLES)
        assert found is not None
        d = np.linalg.norm(found.points[:, None, :] - heated.true_points[3][None], axis=2).min(1)
        assert d.max() < 1.5  # plain centroids: the uneven heating biases them by ~1 px


def test_small_low_contrast_thermal_views_found():
    """320x240 like the FLIR PathFindIR, small soft dots, no size hints given anywhere."""
    scene = TargetScene(
        image_width=320,
        image_height=240,
        fx=490.0,
        fy=497.0,
        cx=161.0,
        cy=121.0,
        distortion=(-0.1, 0.02, 0, 0, 0),
        dot_level=150.0,
        noise_sigma=2.5,
        seed=3,
    )
    synth = render_views(CIRCLES, 4, scene, seed=3)
    for img, true in zip(synth.images, synth.true_points):
        found = find_pattern(preprocess(img, CalibrationOptions()), CIRCLES)
        assert found is not None
        assert np.linalg.norm(found.points[:, None] - true[None], axis=2).min(1).max() < 1.0


def test_asymmetric_grid_and_chessboard_rendered():
    acircles = PatternSpec("acircles", 4, 11, 15.0)
    synth = render_views(acircles, 2, seed=5)
    for img, true in zip(synth.images, synth.true_points):
        found = find_pattern(img, acircles)
        assert found is not None and len(found.points) == 44
        assert np.linalg.norm(found.points[:, None] - true[None], axis=2).min(1).max() < 1.0
    board = PatternSpec("chessboard", 8, 6, 25.0)
    synth = render_views(board, 1, TargetScene(dot_radius_frac=0.3, heat_blur_mm_frac=0.04), seed=2)
    found = find_pattern(synth.images[0], board)
    assert found is not None
    d = np.linalg.norm(found.points[:, None] - synth.true_points[0][None], axis=2).min(1)
    assert d.max() < 0.5


# --------------------------------------------------------------------- real images
def test_real_ir_chessboard(shared_data):
    views = load_views([shared_data / "ir_chessboard_11x8_20mm"])
    result = calibrate_views(views, PatternSpec("chessboard", 11, 8, 20.0), CalibrationOptions())
    assert result.views_total == 18 and result.views_used == 18
    assert result.rms_px <= 0.5  # plain OpenCV's figure on these images: 0.78 px
    assert result.fx == pytest.approx(473.4, rel=0.03) and result.cx == pytest.approx(324.4, abs=8)


def test_real_dots_grid(shared_data):
    views = load_views([shared_data / "dots_10x10"])
    result = calibrate_views(views, PatternSpec("circles", 10, 10, 25.4), CalibrationOptions())
    assert result.views_used == 15
    # the source project's own calibration: fx 542.3, fy 543.5, cx 320.5, cy 226.0
    assert result.fx == pytest.approx(542.3, abs=4)
    assert result.fy == pytest.approx(543.5, abs=4)
    assert result.cx == pytest.approx(320.5, abs=3)
    assert result.cy == pytest.approx(226.0, abs=3)
    assert result.quality == "good" and result.rms_px <= 0.5
    # a square grid: one orientation in every view, shown by the larger origin dot, which
    # sits at the same board position (the first of the last row) in every view
    for d in result.detections:
        assert int(np.nanargmax(d.areas_px)) == 90


# --------------------------------------------------------------------- bad input
def test_view_without_pattern_is_listed_and_skipped(heated):
    views = [View(n, img) for n, img in zip(heated.names[:4], heated.images[:4])]
    views.insert(1, View("empty.png", np.full_like(heated.images[0], 40)))
    result = calibrate_views(views, CIRCLES, CalibrationOptions())
    assert result.views_total == 5 and result.views_used == 4
    assert result.skipped_views == ["empty.png"]
    assert any("at least 10" in a for a in result.advice())
    assert any("skipped" in a for a in result.advice())


def test_fewer_than_three_views_is_a_clear_error(heated):
    views = [View(n, img) for n, img in zip(heated.names[:2], heated.images[:2])]
    views.append(View("blank.png", np.zeros_like(heated.images[0])))
    with pytest.raises(CalibrationError, match=r"Only 2 usable view.*at least 3"):
        calibrate_views(views, CIRCLES, CalibrationOptions())
    # the wrong pattern size: found nowhere, and the message says what to check
    with pytest.raises(CalibrationError, match="Check the pattern type and size"):
        calibrate_views(views[:2], PatternSpec("circles", 9, 6, 30.0), CalibrationOptions())


def test_unreadable_and_mixed_size_images_name_the_file(tmp_path, heated):
    good = tmp_path / "a.png"
    cv2.imwrite(str(good), heated.images[0])
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(CalibrationError, match="broken.png"):
        load_views([good, bad])
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), cv2.resize(heated.images[1], (320, 240)))
    views = load_views([good, small])
    with pytest.raises(CalibrationError, match=r"small.png is 320x240.*a.png is 640x480"):
        calibrate_views(views, CIRCLES, CalibrationOptions())
    with pytest.raises(CalibrationError, match="No files match"):
        load_views([str(tmp_path / "*.jpg")])
    with pytest.raises(CalibrationError, match="does not exist"):
        load_views([tmp_path / "nope.png"])
    with pytest.raises(CalibrationError, match="spacing"):
        PatternSpec("circles", 7, 6, 0.0)


def test_quality_flags_recalibration_for_noisy_points(heated):
    rng = np.random.default_rng(1)
    dets = [
        Detection(n, True, (p + rng.normal(0, 1.6, p.shape)).astype(np.float32))
        for n, p in zip(heated.names, heated.true_points)
    ]
    result = calibrate_detections(dets, CIRCLES, CalibrationOptions(), (640, 480))
    assert result.rms_px > 1.0
    assert result.recommend_recalibration and result.quality == "recalibrate"
    assert any(a.startswith("Recalibrate") for a in result.advice())
    # removing views recalibrates from the stored detections
    fewer = calibrate_detections(
        dets, CIRCLES, CalibrationOptions(), (640, 480), exclude=[dets[0].name]
    )
    assert fewer.views_used == 14 and fewer.excluded == [dets[0].name]


def test_clean_points_are_good_and_options_apply(heated):
    dets = [
        Detection(n, True, p.astype(np.float32)) for n, p in zip(heated.names, heated.true_points)
    ]
    result = calibrate_detections(dets, CIRCLES, CalibrationOptions(), (640, 480))
    assert result.rms_px < 0.01 and result.quality == "good"
    assert np.all(_intrinsic_errors_pct(result, heated.camera_matrix) < 0.01)
    assert 30 < result.coverage_pct < 100 and result.coverage_map.max() >= 3
    assert set(result.std_intrinsics) >= {"fx", "fy", "cx", "cy", "k1"}
    fixed = calibrate_detections(
        dets, CIRCLES, CalibrationOptions(fix_aspect_ratio=True, tangential=False), (640, 480)
    )
    assert fixed.fx == pytest.approx(fixed.fy, rel=1e-9)
    assert np.all(fixed.distortion_coefficients.ravel()[2:4] == 0)


# --------------------------------------------------------------------- files
def test_save_load_round_trip_and_failed_save_keeps_old_file(tmp_path, heated, monkeypatch):
    dets = [
        Detection(n, True, p.astype(np.float32)) for n, p in zip(heated.names, heated.true_points)
    ]
    result = calibrate_detections(dets, CIRCLES, CalibrationOptions(save_features=True), (640, 480))
    path = save_calibration(result, tmp_path / "cam.yaml", camera_name="FLIR test")
    cam = load_calibration(path)
    assert cam.camera_name == "FLIR test"
    assert cam.image_size == (640, 480)
    assert np.allclose(cam.camera_matrix, result.camera_matrix)
    assert np.allclose(cam.distortion_coefficients, result.distortion_coefficients)
    assert cam.avg_reprojection_error == pytest.approx(result.rms_px)
    assert np.allclose(np.ravel(cam.extra["per_view_errors"]), result.per_view_rms_px)
    assert cam.extra["pattern_type"] == "circles" and cam.extra["pattern_cols"] == 7
    assert cam.extra["calibration_date"] == result.date
    assert np.asarray(cam.extra["image_points"]).shape == (15 * 42, 2)
    before = path.read_bytes()

    import app.core.camera as camera_module

    def fail(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(camera_module, "write_extra", fail)
    with pytest.raises(WriteError, match="disk is full"):
        save_calibration(result, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["cam.yaml"]


# --------------------------------------------------------------------- video and command line
def test_video_input_keeps_frames_with_the_pattern(tmp_path, heated):
    path = tmp_path / "board.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (640, 480), False)
    if not writer.isOpened():
        pytest.skip("no MJPG writer in this OpenCV build")
    blank = np.full((480, 640), 40, np.uint8)
    for img in (heated.images[0], blank, heated.images[1], blank, heated.images[2]):
        writer.write(img)
    writer.release()
    views = video_views(path, CIRCLES, CalibrationOptions(), max_views=10, every=1)
    assert [v.name for v in views] == [
        "board.avi frame 0",
        "board.avi frame 2",
        "board.avi frame 4",
    ]


def test_cli_json(tmp_path, heated, capsys):
    folder = tmp_path / "views"
    folder.mkdir()
    for name, img in zip(heated.names[:5], heated.images[:5]):
        cv2.imwrite(str(folder / name), img)
    cv2.imwrite(str(folder / "zz_empty.png"), np.full((480, 640), 50, np.uint8))
    out = tmp_path / "cal" / "flir.yaml"
    circles_7x6 = ("--pattern", "circles", "--cols", "7", "--rows", "6", "--spacing", "30")
    code = main(
        [
            "calibrate",
            *circles_7x6,
            str(folder),
            "--out",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert data["views_total"] == 6 and data["views_used"] == 5
    assert len(data["per_view_rms_px"]) == 5
    assert np.array(data["camera_matrix"]).shape == (3, 3)
    assert len(data["distortion_coefficients"]) == 5
    assert data["recommend_recalibration"] is False
    assert load_camera(out).image_width == 640
    # too few views: exit 2 and a message, no file
    code = main(
        [
            "calibrate",
            *circles_7x6,
            str(folder / "zz_empty.png"),
            str(folder / heated.names[0]),
            "--out",
            str(tmp_path / "x.yaml"),
        ]
    )
    assert code == 2
    assert "at least 3" in capsys.readouterr().err
    assert not os.path.exists(tmp_path / "x.yaml")


def test_preprocess_equalize_and_invert(heated):
    img = (heated.images[0] // 3 + 60).astype(np.uint8)  # dim, low contrast
    plain = preprocess(img, CalibrationOptions())
    eq = preprocess(img, CalibrationOptions(equalize=True, equalize_level=4.0))
    strong = preprocess(img, CalibrationOptions(equalize=True, equalize_level=12.0))
    assert np.array_equal(plain, img)
    assert np.ptp(eq) > np.ptp(img) and strong.std() > eq.std()
    assert np.array_equal(preprocess(img, CalibrationOptions(invert=True)), 255 - img)
    assert find_pattern(eq, CIRCLES) is not None
    # colour and 16-bit inputs become grey uint8
    colour = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    assert preprocess(colour, CalibrationOptions()).shape == img.shape
    deep = preprocess(img.astype(np.uint16) * 200, CalibrationOptions())
    assert deep.dtype == np.uint8 and np.ptp(deep) > 200
