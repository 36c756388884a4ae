"""Unbiased circle centres: the distorted-conic centroid, the coverage centroid, the bench sets."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from app.cli import main
from app.core.calibration import CalibrationOptions, PatternSpec, View
from app.core.calibration.bench import BENCH_SETS, render_set, wrongly_ordered
from app.core.calibration.conic import distorted_centroids, estimate_radius
from app.core.calibration.quality import Detection
from app.core.calibration.solve import calibrate_detections, detect_views
from app.core.simulate.targets import dot_radius_mm

K = np.array([[520.0, 0.0, 322.0], [0.0, 518.0, 258.0], [0.0, 0.0, 1.0]])
DIST = np.array([-0.45, 0.12, 0.0005, -0.0003, 0.0])


def _raster_centroid(poly: np.ndarray, scale: int = 16) -> np.ndarray:
    """Centroid of a polygon by filling it on a fine raster (an independent check)."""
    lo = np.floor(poly.min(axis=0)) - 2
    pts = np.round((poly - lo) * scale).astype(np.int32)
    size = pts.max(axis=0) + 4
    mask = np.zeros((size[1], size[0]), np.uint8)
    cv2.fillPoly(mask, [pts], 1)
    m = cv2.moments(mask, binaryImage=True)
    return np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]]) / scale + lo


def test_distorted_centroid_is_the_region_centroid_not_the_projected_centre():
    obj = np.array([[0.0, 0.0, 0.0], [120.0, 80.0, 0.0]])
    rvec, tvec = np.array([0.6, -0.4, 0.1]), np.array([-150.0, -120.0, 260.0])
    cen, proj, area = distorted_centroids(obj, 16.0, rvec, tvec, K, DIST)
    t = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    for i, (x, y, _z) in enumerate(obj):
        rim = np.column_stack([x + 16 * np.cos(t), y + 16 * np.sin(t), np.zeros_like(t)])
        poly, _ = cv2.projectPoints(rim, rvec, tvec, K, DIST)
        assert np.linalg.norm(cen[i] - _raster_centroid(poly.reshape(-1, 2))) < 0.03
    # a big tilted circle in a distorted corner: the bias is large, so correcting it matters
    assert np.linalg.norm(cen - proj, axis=1).max() > 0.5
    # face-on without distortion the centroid is the centre
    c0, p0, a0 = distorted_centroids(obj, 16.0, np.zeros(3), np.array([0, 0, 400.0]), K, None)
    assert np.allclose(c0, p0, atol=1e-6)
    assert a0[0] == pytest.approx(np.pi * (16 * 520 / 400) * (16 * 518 / 400), rel=1e-3)


def test_radius_from_the_measured_areas():
    obj = PatternSpec("circles", 4, 3, 40.0).object_points().astype(np.float64)
    poses = [(np.array([0.3, 0.2, 0.1]), np.array([-60, -40, 380.0]))] * 2
    areas = [distorted_centroids(obj, 14.0, r, t, K, DIST)[2] for r, t in poses]
    r = estimate_radius(obj, areas, [p[0] for p in poses], [p[1] for p in poses], K, DIST)
    assert r == pytest.approx(14.0, rel=1e-3)


@pytest.fixture(scope="module")
def large_set():
    """The bench's 4x3 set of large circles under k1 = -0.45 (fewer views)."""
    bench = BENCH_SETS[0]
    synth = render_set(bench, 8)
    views = [View(n, img) for n, img in zip(synth.names, synth.images)]
    dets = [p.detection for p in detect_views(views, bench.pattern, CalibrationOptions())]
    return bench, synth, views, dets


def _point_error(result, synth):
    truth = dict(zip(synth.names, synth.true_points))
    return float(
        np.mean(
            [
                np.linalg.norm(np.asarray(p) - truth[n], axis=1).mean()
                for n, p in zip(result.view_names, result.image_points)
            ]
        )
    )


def test_large_circles_every_view_found_and_ordered(large_set):
    bench, synth, _views, dets = large_set
    assert all(d.found for d in dets)
    for d, true in zip(dets, synth.true_points):
        assert not wrongly_ordered(d.points, true, bench.pattern)
    # the dots are measured where their regions' centroids are (not where the centres are)
    obj = bench.pattern.object_points()
    r = dot_radius_mm(bench.pattern, synth.scene)
    errs = []
    for d, rv, tv in zip(dets, synth.rvecs, synth.tvecs):
        cen, _p, _a = distorted_centroids(
            obj, r, rv, tv, synth.camera_matrix, synth.distortion_coefficients
        )
        errs.append(np.linalg.norm(d.points - cen, axis=1))
    assert np.mean(np.concatenate(errs)) < 0.25


def test_conic_correction_beats_none_on_large_distorted_circles(large_set):
    bench, synth, views, dets = large_set
    size = (synth.scene.image_width, synth.scene.image_height)
    plain = calibrate_detections(dets, bench.pattern, CalibrationOptions(), size)
    conic = calibrate_detections(
        dets, bench.pattern, CalibrationOptions(centre_method="conic"), size
    )
    assert conic.centre_method == "conic" and plain.centre_method == "none"
    assert conic.rms_px < plain.rms_px and conic.rms_px <= 0.12
    assert _point_error(conic, synth) < 0.3 * _point_error(plain, synth)
    k = synth.camera_matrix
    est = np.array([conic.fx, conic.fy, conic.cx, conic.cy])
    true = np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2]])
    assert np.all(100 * np.abs(est - true) / true < 0.5)


def test_small_dark_dots_found_in_every_view():
    bench = BENCH_SETS[1]  # 5x7 asymmetric, ~12 px dark dots, hot pixels, JPEG q = 80
    synth = render_set(bench, 5)
    views = [View(n, img) for n, img in zip(synth.names, synth.images)]
    dets = [p.detection for p in detect_views(views, bench.pattern, CalibrationOptions())]
    assert all(d.found and d.dark for d in dets)
    for d, true in zip(dets, synth.true_points):
        assert not wrongly_ordered(d.points, true, bench.pattern)
        assert np.linalg.norm(d.points - true, axis=1).mean() < 0.15


def test_recalibrate_names_the_worst_views():
    pattern = PatternSpec("circles", 7, 6, 30.0)
    rng = np.random.default_rng(4)
    dets = []
    for i in range(6):
        rvec = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 0.1])
        p, _ = cv2.projectPoints(
            pattern.object_points(), rvec, np.array([-90.0, -75.0, 600.0]), K, DIST
        )
        noise = 2.5 if i == 2 else 1.2
        p = p.reshape(-1, 2) + rng.normal(0, noise, (42, 2))
        dets.append(Detection(f"v{i}.png", True, p.astype(np.float32)))
    result = calibrate_detections(dets, pattern, CalibrationOptions(), (640, 512))
    data = result.as_dict()
    assert data["quality"] == "recalibrate" and data["recommend_recalibration"]
    assert data["worst_views"][0] == "v2.png"
    assert data["advice"][0].startswith("Recalibrate") and "v2.png" in data["advice"][0]


def test_cli_bench_json_and_range_messages(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", "--bench-views", "2", "--bench"])
    assert exc.value.code == 2
    assert "--bench-views must be a whole number between 3 and 60" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["calibrate", "--max-rounds", "99", "x"])
    assert "--max-rounds must be a whole number between 0 and 20" in capsys.readouterr().err


def test_cli_json_on_large_circles(tmp_path, capsys, large_set):
    _bench, synth, _views, _dets = large_set
    for i, img in enumerate(synth.images[:6]):
        cv2.imwrite(str(tmp_path / f"v{i}.png"), img)
    cv2.imwrite(str(tmp_path / "empty.png"), np.full_like(synth.images[0], 60))
    out = tmp_path / "cam.yaml"
    args = ["calibrate", "--pattern", "circles", "--cols", "4", "--rows", "3"]
    args += ["--spacing", "40", str(tmp_path), "--out", str(out), "--json"]
    assert main(args) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert out.exists() and data["out"] == str(out)
    assert data["quality"] == "good" and not data["recommend_recalibration"]
    assert data["centre_method"] == "conic" and data["views_used"] == 6
    assert "no full symmetric circle grid 4x3" in data["skip_reasons"]["empty.png"]
    assert data["rms_after_ellipse_correction_px"] < data["rms_before_ellipse_correction_px"]
    # stderr is no terminal here: no progress bar, only the skipped view's line
    assert "skipped empty.png" in captured.err and "%|" not in captured.err
