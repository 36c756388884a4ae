"""Street-scene physics of the tracker's stages: parallax about the direction of travel and
the ground selection at car speeds (issue 15)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.vo.features import REGION_GROUND, REGION_SKY, TrackStep
from app.core.vo.heading import sky_rotation
from app.core.vo.measure import select_features


def _street_sky(travel_az: float, step_m: float = 1.0):
    """Static points 40 m away on both sides, the camera moving step_m along `travel_az`
    (level-frame azimuth, positive right) without turning: their exact azimuth change."""
    rng = np.random.default_rng(3)
    az0 = np.radians(rng.uniform(-30.0, 30.0, 60))
    el0 = np.radians(rng.uniform(2.0, 10.0, 60))
    d = 40.0
    x, y = d * np.sin(az0), d * np.cos(az0)
    x1, y1 = x - step_m * math.sin(travel_az), y - step_m * math.cos(travel_az)
    az1 = np.arctan2(x1, y1)
    el1 = np.arctan2(d * np.tan(el0), np.hypot(x1, y1))
    return az0, el0, az1, el1


def test_parallax_is_taken_about_the_direction_of_travel():
    # a camera panned 2 degrees against its direction of travel (a roller started off the
    # mat direction, a car's camera on a yawed mount): features dead ahead still drift
    travel = math.radians(2.0)
    az0, el0, az1, el1 = _street_sky(travel)
    about_axis = sky_rotation(az0, el0, az1, el1)
    about_travel = sky_rotation(az0, el0, az1, el1, travel_az=travel)
    # no rotation at all: the fit about the travel direction finds next to none (what is
    # left is the common-distance model's second order), the one about the camera's axis
    # reads the drift as a turn of 0.05 degrees a frame
    assert abs(about_travel.dheading_rad) < 1.5e-4
    assert abs(about_axis.dheading_rad) > 5 * abs(about_travel.dheading_rad)
    assert abs(about_axis.dheading_rad) > 7e-4
    # the features' common 1 / distance comes out as the step over 40 m
    assert abs(about_travel.inv_dist - 1.0 / 40.0) < 0.005


def test_travel_along_the_axis_is_unchanged():
    az0, el0, az1, el1 = _street_sky(0.0)
    a = sky_rotation(az0, el0, az1, el1)
    b = sky_rotation(az0, el0, az1, el1, travel_az=0.0)
    assert a.dheading_rad == b.dheading_rad
    assert abs(a.dheading_rad) < 6e-5


def _step(ages: list[int], regions: list[int]) -> TrackStep:
    n = len(ages)
    pts = np.zeros((n, 2), np.float32)
    return TrackStep(pts, pts, np.asarray(ages, np.int32), np.asarray(regions, np.uint8))


def test_few_mature_ground_features_at_speed_take_the_young_tracked_ones_too():
    # at car speed a ground feature crosses the ground region in a few frames: 10 green
    # ones and 40 younger ones tracked for 2-4 frames, and 20 just detected
    ages = [6] * 10 + [2, 3, 4, 2] * 10 + [1] * 20 + [9] * 10
    regions = [REGION_GROUND] * 70 + [REGION_SKY] * 10
    sel = select_features(_step(ages, regions))
    assert int(np.count_nonzero(sel.ground)) == 50  # all but the one-frame tracks
    assert not np.any(sel.ground & (sel.step.age < 2))
    assert not sel.warming
    assert int(np.count_nonzero(sel.sky)) == 10


def test_plenty_of_mature_ground_features_are_used_alone():
    ages = [6] * 30 + [2] * 40
    sel = select_features(_step(ages, [REGION_GROUND] * 70))
    assert int(np.count_nonzero(sel.ground)) == 30
    assert np.all(sel.step.age[sel.ground] >= 5)


def _level_ground():
    """A 320x240 camera 2.8 m above the ground, tilted 12 degrees down: its exact
    image -> ground homography."""
    from types import SimpleNamespace

    from app.core.camera import CameraModel

    k = np.array([[420.0, 0, 160.0], [0, 420.0, 120.0], [0, 0, 1]])
    cam = CameraModel(320, 240, k, np.zeros(5), 0.1, "synthetic")
    t = math.radians(12.0)
    fwd = np.array([0.0, math.cos(t), -math.sin(t)])
    right = np.array([1.0, 0.0, 0.0])
    r = np.stack([right, np.cross(fwd, right), fwd])
    h_img = k @ np.column_stack([r[:, 0], r[:, 1], -r @ np.array([0.0, 0.0, 2.8])])
    hom = np.linalg.inv(h_img)
    ground = SimpleNamespace(
        homography=hom / hom[2, 2],
        image_width=320,
        image_height=240,
        sky_row=60,
        ground_row=110,
        inputs={},
    )
    return cam, ground


def test_lucas_kanade_is_seeded_once_the_step_outruns_the_window():
    from app.core.vo.gate import Step
    from app.core.vo.tracker import Tracker, TrackerConfig

    cam, ground = _level_ground()
    tr = Tracker(cam, ground, TrackerConfig(preset="high"))
    half = tr.features.lk_window // 2
    px_per_m = tr._px_per_m  # the bottom row's shift per metre of travel
    # a roller's creep: the base level finds it alone, no seeding
    tr.gate.settle(Step(np.array([0.0, 0.5 * half / px_per_m]), 0.0, 1 / 15))
    assert tr._prediction(1 / 15)[0] is None
    # beyond the window's half-width (well within the pyramid's reach): seeded, and the
    # seed moves a near ground point by the last step's shift
    tr.gate.settle(Step(np.array([0.0, 1.5 * half / px_per_m]), 0.0, 1 / 15))
    predict, levels = tr._prediction(1 / 15)
    assert predict is not None and levels is None
    assert 1.5 * half < tr._lk_reach_px
    und = np.array([[160.0, 239.0]])
    flow = predict(und, np.array([REGION_GROUND], np.uint8))
    assert flow is not None and flow[0, 1] == pytest.approx(1.5 * half, rel=0.25)


def _edge_and_corner_image():
    """A bright square (corners) and a long straight bright edge on a dark ground, with a
    little sensor noise (so Lucas-Kanade still follows the edge features)."""
    img = np.full((120, 200), 40.0)
    img[20:60, 20:60] = 200  # a square: corners at (20, 20), (59, 20), ...
    img[:, 120:] = 180  # a long straight edge at column 120 (a kerb, a shadow line)
    img += np.random.default_rng(5).normal(0.0, 2.0, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def test_aperture_ratio_tells_an_edge_from_a_corner():
    from app.core.vo.features import aperture_ratio

    img = _edge_and_corner_image()
    pts = np.array([[20.0, 20.0], [59.0, 59.0], [120.0, 90.0], [119.5, 30.0]], np.float32)
    r = aperture_ratio(img, pts, 13)
    assert r[0] > 0.2 and r[1] > 0.2  # corners pin the motion both ways
    assert r[2] < 0.01 and r[3] < 0.01  # on the edge nothing pins it along the edge
    assert len(aperture_ratio(img, np.zeros((0, 2), np.float32), 13)) == 0


def test_edge_features_leave_the_ground_fit_while_enough_others_remain():
    from app.core.vo.measure import Selection, drop_edge_like

    img = _edge_and_corner_image()
    corners = [[20.0, 20.0], [59.0, 20.0], [20.0, 59.0], [59.0, 59.0]] * 3
    edges = [[120.0, 15.0 + 10 * i] for i in range(6)]
    pts = np.array(corners + edges, np.float32)
    n = len(pts)
    step = TrackStep(pts, pts, np.full(n, 6, np.int32), np.full(n, REGION_GROUND, np.uint8))
    sel = Selection(step, np.zeros(n, bool), np.ones(n, bool), False)
    out = drop_edge_like(sel, img, 13)
    assert out.ground[:12].all() and not out.ground[12:].any()
    assert sel.ground.all()  # the input selection is left as it was
    # with too few corners left, the edge features stay (the fit still needs points)
    few = Selection(
        step, np.zeros(n, bool), np.r_[np.ones(4, bool), np.zeros(8, bool), np.ones(6, bool)], False
    )
    assert np.array_equal(drop_edge_like(few, img, 13).ground, few.ground)


def test_keyframe_re_measurement_leaves_out_edge_features():
    from app.core.vo.features import PRESETS, FeatureTracker
    from app.core.vo.keyframe import KeyframeCorrector

    img = _edge_and_corner_image()
    ft = FeatureTracker(200, 120, 5, 10, PRESETS["high"])
    corners = [[20.0, 20.0], [59.0, 20.0], [20.0, 59.0], [59.0, 59.0]] * 3
    edges = [[120.0, 15.0 + 10 * i] for i in range(6)]
    ft.pts = np.array(corners + edges, np.float32)
    ft.key_px = ft.pts.copy()
    pk = ft.pts.astype(np.float64)
    found = KeyframeCorrector._match(img, pk, pk, img, ft.lk_window)
    assert found is not None
    pn, st = found
    pairs = KeyframeCorrector._keep_close((pk, pn), st, pk, pk, img, ft.lk_window)
    assert pairs is not None and len(pairs[0]) == 12  # the corners only
    # with fewer than 10 corners, the edge features stay in
    keep = np.ones(len(pk), bool)
    keep[:4] = False
    pairs = KeyframeCorrector._keep_close(
        (pk[keep], pn[keep]), st[keep], pk[keep], pk[keep], img, ft.lk_window
    )
    assert pairs is not None and len(pairs[0]) == 14
