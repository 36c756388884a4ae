"""Circle-grid finding and ordering: lattice growth, board symmetries, one orientation per set."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from app.core.calibration import CalibrationError, CalibrationOptions, PatternSpec, View
from app.core.calibration.bench import BENCH_SETS, render_set, turned, wrongly_ordered
from app.core.calibration.order import (
    GridProblem,
    board_relabelings,
    board_symmetries,
    find_grid,
    grid_coordinates,
)
from app.core.calibration.quality import Detection
from app.core.calibration.solve import calibrate_detections, detect_view


def test_board_symmetries():
    assert len(board_symmetries(PatternSpec("circles", 4, 3, 1.0))) == 2  # 180 degrees
    assert len(board_symmetries(PatternSpec("circles", 10, 10, 1.0))) == 4  # 90 degrees
    assert len(board_symmetries(PatternSpec("acircles", 5, 7, 1.0))) == 1  # odd rows: none
    assert len(board_symmetries(PatternSpec("acircles", 4, 6, 1.0))) == 2
    # with the mirrors (the board seen from behind)
    assert len(board_relabelings(PatternSpec("circles", 4, 3, 1.0))) == 4
    assert len(board_relabelings(PatternSpec("circles", 10, 10, 1.0))) == 8
    # every symmetry maps the grid onto itself
    pattern = PatternSpec("circles", 4, 3, 1.0)
    g = grid_coordinates(pattern)
    for perm in board_symmetries(pattern):
        assert sorted(map(tuple, g[perm])) == sorted(map(tuple, g))


def _projected(pattern, rvec, tvec, k=None, dist=None):
    k = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]) if k is None else k
    dist = np.array([-0.4, 0.1, 0, 0, 0]) if dist is None else dist
    pts, _ = cv2.projectPoints(pattern.object_points().astype(np.float64), rvec, tvec, k, dist)
    return pts.reshape(-1, 2)


@pytest.mark.parametrize(
    "pattern",
    [
        PatternSpec("circles", 4, 3, 40.0),
        PatternSpec("acircles", 5, 7, 20.0),
        PatternSpec("circles", 10, 10, 25.0),
    ],
)
def test_lattice_growth_orders_a_distorted_grid_among_clutter(pattern):
    rvec, tvec = np.array([0.5, -0.3, 0.2]), np.array([-60.0, -50.0, 420.0])
    true = _projected(pattern, rvec, tvec)
    rng = np.random.default_rng(3)
    clutter = rng.uniform([0, 0], [640, 480], (25, 2))
    clutter = clutter[np.min(np.linalg.norm(clutter[:, None] - true[None], axis=2), axis=1) > 20]
    pts = np.vstack([clutter[:10], true, clutter[10:]])
    d = np.linalg.norm(true[:, None] - true[None], axis=2)
    np.fill_diagonal(d, np.inf)
    sizes = np.full(len(pts), 0.5 * d.min())
    shuffle = rng.permutation(len(pts))
    match = find_grid(pts[shuffle], sizes[shuffle], pattern)
    assert match is not None
    order = shuffle[match.order] - 10  # index into `true`
    found = true[order]
    assert not wrongly_ordered(found, true, pattern)
    # the board is rolled ~11 degrees: the chosen order is the true one, not a turned one
    assert not turned(found, true, pattern)


def test_a_grid_of_another_size_is_named():
    big = PatternSpec("circles", 6, 5, 30.0)
    pts = _projected(big, np.array([0.2, 0.1, 0.0]), np.array([-75.0, -60.0, 500.0]))
    with pytest.raises(GridProblem, match=r"6x5 circles was found, not 4x3"):
        find_grid(pts, np.full(len(pts), 10.0), PatternSpec("circles", 4, 3, 30.0))


def test_partial_grid_is_skipped_with_the_reason():
    bench = BENCH_SETS[1]  # 5x7 small dark dots
    synth = render_set(bench, 3)
    img = synth.images[0].copy()
    x = int(np.median(synth.true_points[0][:, 0]))
    img[:, x:] = int(np.median(img))  # half the board gone
    det = detect_view(View("half.png", img), bench.pattern, CalibrationOptions())
    assert not det.found
    assert "no full asymmetric circle grid 5x7" in det.message
    det = detect_view(View("whole.png", synth.images[1]), bench.pattern, CalibrationOptions())
    assert det.found and not wrongly_ordered(det.points, synth.true_points[1], bench.pattern)


def test_turned_views_are_ordered_like_the_others():
    """A 4x3 board rolled by 180 degrees in some views: every view gets the same orientation."""
    pattern = PatternSpec("circles", 4, 3, 40.0)
    k = np.array([[520.0, 0, 322], [0, 518.0, 258], [0, 0, 1]])
    dist = np.array([-0.3, 0.1, 0, 0, 0])
    rng = np.random.default_rng(5)
    dets, truths = [], []
    for i in range(8):
        rvec = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3)])
        tvec = np.array([-60.0 + rng.uniform(-30, 30), -40.0 + rng.uniform(-30, 30), 450.0])
        true = _projected(pattern, rvec, tvec, k, dist)
        noisy = true + rng.normal(0, 0.03, true.shape)
        sym = board_symmetries(pattern)[1]
        # the detection's own choice is turned by 180 degrees in every other view
        first, other = (noisy[sym], noisy) if i % 2 else (noisy, noisy[sym])
        dets.append(Detection(f"v{i}.png", True, first.astype(np.float32), alternatives=[other]))
        truths.append(true)
    result = calibrate_detections(dets, pattern, CalibrationOptions(), (640, 512))
    assert result.views_used == 8 and not result.left_out
    flags = [turned(p, t, pattern) for p, t in zip(result.image_points, truths)]
    assert len(set(flags)) == 1  # all the same way
    assert result.rms_px < 0.1


def test_a_board_turned_90_degrees_in_one_view_is_left_out():
    pattern = PatternSpec("circles", 5, 5, 30.0)
    k = np.array([[520.0, 0, 322], [0, 518.0, 258], [0, 0, 1]])
    dist = np.zeros(5)
    rng = np.random.default_rng(7)
    dets = []
    syms = board_symmetries(pattern)
    for i in range(7):
        roll = np.radians(45.0) if i == 6 else rng.uniform(-0.2, 0.2)
        rvec = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), roll])
        tvec = np.array([-60.0, -60.0, 450.0])
        p = _projected(pattern, rvec, tvec, k, dist) + rng.normal(0, 0.03, (25, 2))
        dets.append(
            Detection(
                f"v{i}.png", True, p.astype(np.float32), alternatives=[p[s] for s in syms[1:]]
            )
        )
    # turning a square board by 45 degrees leaves two orders equally close to the others
    result = calibrate_detections(dets, pattern, CalibrationOptions(), (640, 512))
    assert list(result.left_out) == ["v6.png"]
    assert result.left_out["v6.png"].startswith("orientation")
    assert "v6.png" in result.skip_reasons()


def test_wrongly_ordered_view_never_reaches_the_solver():
    pattern = PatternSpec("circles", 7, 6, 30.0)
    k = np.array([[520.0, 0, 322], [0, 518.0, 258], [0, 0, 1]])
    dist = np.array([-0.3, 0.1, 0, 0, 0])
    rng = np.random.default_rng(11)
    dets = []
    for i in range(9):
        rvec = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.2, 0.2)])
        p = _projected(pattern, rvec, np.array([-90.0, -75.0, 600.0]), k, dist)
        p = p + rng.normal(0, 0.03, p.shape)
        if i == 4:
            p = p.reshape(6, 7, 2)[:, ::-1].reshape(-1, 2)  # a mirrored order
        dets.append(Detection(f"v{i}.png", True, p.astype(np.float32)))
    result = calibrate_detections(dets, pattern, CalibrationOptions(), (640, 512))
    assert "v4.png" not in result.view_names
    assert "ordering" in result.left_out["v4.png"]
    assert result.rms_px < 0.1


def test_views_of_two_cameras_are_refused():
    pattern = PatternSpec("circles", 7, 6, 30.0)
    rng = np.random.default_rng(2)
    dets = []
    for i in range(9):
        f = 450.0 if i % 2 else 700.0  # two lenses on the same sensor size
        k = np.array([[f, 0, 320], [0, f, 240], [0, 0, 1]])
        rvec = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 0.1])
        p = _projected(pattern, rvec, np.array([-90.0, -75.0, f * 1.1]), k, np.zeros(5))
        dets.append(Detection(f"v{i}.png", True, p.astype(np.float32)))
    with pytest.raises(CalibrationError, match="The views disagree.*two cameras"):
        calibrate_detections(dets, pattern, CalibrationOptions(), (640, 480))
