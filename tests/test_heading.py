"""Heading: sky rotation, pooled median, mat edges in the top-down view, the fusion filter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.camera import CameraModel
from app.core.ground import ground_from_height_tilt
from app.core.vo.features import PRESETS
from app.core.vo.geometry import ViewGeometry
from app.core.vo.heading import (
    EdgeFix,
    EdgeTrace,
    PoseFilter,
    edge_band_mask,
    measure_edges,
    sky_rotation,
    trace_edges,
    vanishing_pitch,
    weighted_median,
)
from app.core.vo.odometry import ground_jitter, ground_motion, rot


@pytest.fixture(scope="module")
def geometry():
    cam = CameraModel.nominal(320, 240, 36, 27)
    plane = ground_from_height_tilt(cam, 2.8, 4.6)
    return ViewGeometry(cam, plane.homography)


def test_weighted_median():
    assert weighted_median(np.array([3.0, 1.0, 2.0]), np.ones(3)) == 2.0
    # one heavy measurement outvotes many light ones
    assert weighted_median(np.array([0.0, 0.0, 5.0]), np.array([1.0, 1.0, 10.0])) == 5.0
    assert math.isnan(weighted_median(np.zeros(0), np.zeros(0)))


def test_sky_rotation_removes_forward_parallax_and_outliers():
    rng = np.random.default_rng(0)
    az0 = rng.uniform(-0.3, 0.3, 60)
    el0 = rng.uniform(0.0, 0.08, 60)
    turn = math.radians(0.2)
    # forward motion: distant features drift outwards ~ sin(az) / r, plus tracking noise
    daz = turn + 4e-4 * np.sin(az0) + rng.normal(0, 2e-5, 60)
    daz[:5] += 0.01  # a few bad tracks (a moving object)
    pitch = math.radians(0.1)
    el1 = el0 + pitch
    res = sky_rotation(az0, el0, az0 + daz, el1)
    assert res.dheading_rad == pytest.approx(turn, abs=math.radians(0.003))
    assert res.dpitch_rad == pytest.approx(pitch, abs=math.radians(0.003))
    assert math.isnan(sky_rotation(az0[:3], el0[:3], az0[:3], el0[:3]).dheading_rad)


def test_level_frame_azimuth_of_a_distant_point(geometry):
    # a point far away, 5 deg to the right at the horizon: azimuth 5 deg, elevation ~0
    d = 1000.0
    ground = np.array([[d * math.sin(math.radians(5)), d * math.cos(math.radians(5))]])
    px = geometry.to_image(ground)
    az, el = geometry.azimuth_elevation(px)
    assert math.degrees(az[0]) == pytest.approx(5.0, abs=0.01)
    assert math.degrees(el[0]) == pytest.approx(-math.degrees(math.atan(2.8 / d)), abs=0.01)


def _edge_segments(geometry, heading_rad, cam_x, edges_x, ys=(9.0, 12.0, 16.0)):
    """Image segments of world lines x = edge (set-up frame) seen from a pose."""
    r = rot(-heading_rad)
    segs = []
    for ex in edges_x:
        world = np.array([[ex, ys[0]], [ex, ys[-1]]]) - [cam_x, 0.0]
        cam = world @ r.T
        px = geometry.to_image(cam)
        segs.append(px.ravel())
    return np.array(segs, np.float32)


def test_mat_edges_give_absolute_heading_and_lateral_position(geometry):
    heading = math.radians(1.5)
    cam_x = 0.3
    edges = [-1.0, 2.66]
    segs = _edge_segments(geometry, heading, cam_x, edges)
    fixes = measure_edges(segs, geometry, geometry.H, math.radians(1.0), 0.2, edges)
    assert len(fixes) == 2
    for f in fixes:
        assert math.degrees(f.heading_rad) == pytest.approx(1.5, abs=0.05)
        assert f.camera_x_m == pytest.approx(cam_x, abs=0.02)
    # a line far from where an edge should be (a paint line 1 m off) is not taken for one
    fixes = measure_edges(segs, geometry, geometry.H, heading, 1.3, edges)
    assert fixes == []


def test_edge_band_mask_covers_the_predicted_edges(geometry):
    edges = [-1.0, 2.66]
    ground_row = 150
    mask = edge_band_mask(geometry, geometry.H, ground_row, edges, 0.0, 0.0, 0.3)
    assert mask is not None and mask.shape == (90, 320)
    for ex in edges:
        px = geometry.to_image(np.array([[ex, 11.0]]))[0]
        assert mask[int(px[1]) - ground_row, int(px[0])] == 255
    centre = geometry.to_image(np.array([[0.8, 11.0]]))[0]
    assert mask[int(centre[1]) - ground_row, int(centre[0])] == 0


def test_pose_filter_pulls_towards_the_edges_in_small_steps():
    f = PoseFilter(heading_gain=0.05, lateral_gain=0.05)
    fix = EdgeFix(-1.0, math.radians(2.0), 0.5, 8.0, 3, 0.005)
    dh, dx = f.correction(0.0, 0.0, [fix], moving=True)
    assert 0 < dh <= math.radians(0.2) and 0 < dx <= 0.02
    # standing still: heading may be corrected, position not (no creeping distance)
    dh2, dx2 = f.correction(0.0, 0.0, [fix], moving=False)
    assert dh2 > 0 and dx2 == 0.0
    assert f.correction(0.0, 0.0, [], moving=True) == (0.0, 0.0)


def test_ground_motion_is_robust_to_a_moving_object():
    rng = np.random.default_rng(1)
    p_cur = np.column_stack([rng.uniform(-3, 3, 80), rng.uniform(8, 15, 80)])
    turn = math.radians(0.3)
    shift = np.array([0.01, 0.09])
    p_prev = p_cur @ rot(turn).T + shift
    p_prev += rng.normal(0, 0.002, p_prev.shape)
    p_prev[:12] += [0.0, 0.08]  # a worker walking: 12 points that moved
    scale = np.full(80, 0.05)
    m = ground_motion(p_prev, p_cur, scale)
    assert m.dheading_rad == pytest.approx(turn, abs=math.radians(0.02))
    assert m.shift_m == pytest.approx(shift, abs=0.003)
    assert not m.inliers[:12].any()


def _seen(geometry, pts_level, pitch=0.0, roll=0.0):
    """Pixels of level-frame points (x right, y forward, z up; camera at the origin) seen by
    the set-up camera jittered by (pitch, roll), as the tracker would measure them."""
    from app.core.vo.geometry import small_rotation

    cam = geometry.R @ np.asarray(pts_level, np.float64).T
    cam = small_rotation(pitch, roll) @ cam
    px = geometry.K @ cam
    return (px[:2] / px[2]).T


def test_ground_jitter_separates_pitch_and_roll_from_forward_motion(geometry):
    rng = np.random.default_rng(2)
    h = geometry.height_m
    g0 = np.column_stack([rng.uniform(-3, 3, 120), rng.uniform(9, 16, 120), np.full(120, -h)])
    g1 = g0 - [0.0, 0.1, 0.0]  # the camera advanced by 0.1 m
    pitch, roll = math.radians(0.2), math.radians(0.15)
    u0 = _seen(geometry, g0)
    u1 = _seen(geometry, g1, pitch, roll)
    az0, el0 = geometry.azimuth_elevation(u0)
    az1, el1 = geometry.azimuth_elevation(u1)
    dpitch, droll, sp, sr = ground_jitter(az0, el0, az1, el1, geometry.cos_tilt)
    assert dpitch == pytest.approx(pitch, abs=math.radians(0.003))
    assert droll == pytest.approx(roll, abs=math.radians(0.005))
    assert 0 <= sp < math.radians(0.01) and 0 <= sr < math.radians(0.01)
    # correcting with the estimate maps the points back onto the ground where they are
    back = geometry.to_ground(u1, geometry.jitter_homography(dpitch, droll))
    assert np.abs(back - g1[:, :2]).max() < 0.03


def test_sky_pitch_is_free_of_the_parallax_of_coming_closer(geometry):
    rng = np.random.default_rng(4)
    n = 40
    dist = rng.uniform(60, 150, n)
    az = rng.uniform(-0.35, 0.35, n)
    z = rng.uniform(1.0, 12.0, n)
    p0 = np.column_stack([dist * np.sin(az), dist * np.cos(az), z])
    step, turn = 0.12, math.radians(0.2)
    p1 = p0 - [0.0, step, 0.0]
    c, s = math.cos(turn), math.sin(turn)
    p1 = p1 @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T  # the roller turned
    pitch, roll = math.radians(0.1), math.radians(0.05)
    az0, el0 = geometry.azimuth_elevation(_seen(geometry, p0))
    az1, el1 = geometry.azimuth_elevation(_seen(geometry, p1, pitch, roll))
    horiz = np.hypot(p0[:, 0], p0[:, 1])
    lift = step / horiz * np.sin(el0) * np.cos(el0) * np.cos(az0)
    exact = sky_rotation(az0, el0, az1, el1, cos_tilt=geometry.cos_tilt, el_parallax=lift)
    common = sky_rotation(az0, el0, az1, el1, cos_tilt=geometry.cos_tilt)
    assert exact.dpitch_rad == pytest.approx(pitch, abs=math.radians(0.0005))
    assert exact.droll_rad == pytest.approx(roll, abs=math.radians(0.003))
    # with only the features' common distance the lift is mostly removed
    naive = float(np.median((el1 - el0) / np.cos(az0)))
    assert abs(common.dpitch_rad - pitch) < 0.6 * abs(naive - pitch)
    assert abs(naive - pitch) > math.radians(0.002)  # the effect is real at this scale


def test_edge_presets_keep_the_longest_lines():
    assert PRESETS["low"].hough_max_lines < PRESETS["high"].hough_max_lines


def test_vanishing_point_of_the_mat_edges_gives_the_pitch(geometry):
    h = geometry.height_m
    ys = np.linspace(5.0, 25.0, 28)
    pitch = math.radians(0.25)

    def traces(p, r=0.0, heading=0.0):
        out = []
        for x_edge in (-0.9, 2.76):
            # a straight edge, the roller turned by `heading` relative to it
            pts = np.column_stack([np.full_like(ys, x_edge), ys, np.full_like(ys, -h)])
            c, s = math.cos(heading), math.sin(heading)
            pts = pts @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
            out.append(EdgeTrace(None, np.zeros(0, np.float32), _seen(geometry, pts, p, r)))
        return out

    got, sigma = vanishing_pitch(traces(pitch), geometry)
    assert got == pytest.approx(pitch, abs=math.radians(0.002))
    assert 0 < sigma < math.radians(0.1)
    # the set-up view: the edges meet on the homography's horizon
    assert vanishing_pitch(traces(0.0), geometry)[0] == pytest.approx(0.0, abs=math.radians(1e-3))
    # neither a small turn nor roll moves it off the pitch by much
    got2, _ = vanishing_pitch(traces(pitch, math.radians(0.2), math.radians(1.0)), geometry)
    assert got2 == pytest.approx(pitch, abs=math.radians(0.01))
    # one edge is not enough
    assert vanishing_pitch(traces(pitch)[:1], geometry) is None


def _mat_image(geometry, heading, cam_x, edges, hot=200.0, cold=60.0, ss=4):
    """The camera's view of a hot mat between two edges on a cold road (4x supersampled)."""
    w, h = geometry.camera.image_width, geometry.camera.image_height
    u, v = np.meshgrid((np.arange(w * ss) + 0.5) / ss - 0.5, (np.arange(h * ss) + 0.5) / ss - 0.5)
    g = geometry.to_ground(np.column_stack([u.ravel(), v.ravel()]))
    world_x = cam_x + g[:, 0] * math.cos(heading) - g[:, 1] * math.sin(heading)
    on_mat = (world_x > edges[0]) & (world_x < edges[1])
    img = np.where(np.isfinite(world_x) & on_mat, hot, cold).reshape(h * ss, w * ss)
    return img.reshape(h, ss, w, ss).mean(axis=(1, 3)).round().astype(np.uint8)


def test_traced_mat_edges_give_heading_and_lateral_position_to_a_centimetre(geometry):
    heading, cam_x, edges = math.radians(1.0), 0.2, [-0.9, 2.76]
    img = _mat_image(geometry, heading, cam_x, edges)
    # predicted a little off, as the tracker's pose would be
    traces = trace_edges(
        img, geometry, geometry.H, edges, math.radians(1.2), 0.25, (6.0, 20.0), 0.3
    )
    assert len(traces) == 2
    for t, x_edge in zip(traces, edges):
        f = t.fix
        assert f is not None and f.edge_x_m == x_edge
        assert math.degrees(f.heading_rad) == pytest.approx(1.0, abs=0.05)
        assert f.camera_x_m == pytest.approx(cam_x, abs=0.01)
        assert f.length_m > 10.0 and len(t.points_und) >= 20
    # an edge predicted where the image has none is not found; the other one still is
    traces = trace_edges(img, geometry, geometry.H, [0.8, 2.76], heading, cam_x, (6.0, 20.0))
    assert traces[0].fix is None and traces[1].fix is not None
