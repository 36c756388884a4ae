"""At a car's pace: the rotation from features at any distance, and ground points off the road
plane (sidewalks, parked cars) found from their own motion."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

from app.core.vo import lift
from app.core.vo.heading import epipolar_rotation, sky_rotation
from app.core.vo.odometry import JointMotion


def _rays_after(points: np.ndarray, step: np.ndarray, dh: float) -> tuple[np.ndarray, ...]:
    """Level-frame azimuth / elevation of world points (x right, y forward, z up) from the
    origin, and after moving by `step` and turning left by `dh`."""

    def az_el(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.arctan2(p[:, 0], p[:, 1]), np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1]))

    rel = points - step
    c, s = math.cos(dh), math.sin(dh)
    # the camera turned left by dh: a point's coordinates turn right by dh
    cam = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]], 1)
    return (*az_el(points), *az_el(cam))


def _street(rng: np.random.Generator, n: int = 40) -> np.ndarray:
    """Facades and tree crowns 10-60 m away, 2-15 degrees above the horizon, both sides."""
    dist = rng.uniform(10.0, 60.0, n)
    az = rng.uniform(-0.7, 0.7, n)
    el = rng.uniform(math.radians(2.0), math.radians(15.0), n)
    flat = dist * np.cos(el)
    return np.stack([flat * np.sin(az), flat * np.cos(az), dist * np.sin(el)], 1)


@pytest.mark.parametrize("dh_deg", [0.0, 0.4, -3.0])
def test_the_rotation_needs_no_distances_where_the_parallax_fit_is_off(dh_deg):
    rng = np.random.default_rng(7)
    pts = _street(rng)
    pts = pts[pts[:, 0] > -4.0]  # more facades on the right: the parallax is one-sided
    dh = math.radians(dh_deg)
    travel_az = math.radians(1.5)  # the axis is a little off the camera's +y
    step = 1.0 * np.array([math.sin(travel_az - dh / 2), math.cos(travel_az - dh / 2), 0.0])
    az0, el0, az1, el1 = _rays_after(pts, step, dh)
    # a pixel of noise at fx 707 is 1.4e-3 rad: a fifth of that
    noise = 2.8e-4
    az1 = az1 + rng.normal(0, noise, len(az1))
    el1 = el1 + rng.normal(0, noise, len(el1))
    epi = epipolar_rotation(az0, el0, az1, el1, travel_az - dh / 2)
    assert epi is not None
    dh_epi, se = epi
    assert abs(dh_epi - dh) < math.radians(0.03)
    assert 0 < se < math.radians(0.03)
    # the distant-feature fit reads a metre past facades 10-60 m away as a turn
    distant = sky_rotation(az0, el0, az1, el1, travel_az=travel_az)
    assert abs(distant.dheading_rad - dh) > 5 * abs(dh_epi - dh)


def test_features_on_the_horizon_alone_say_nothing_of_the_heading():
    rng = np.random.default_rng(3)
    pts = _street(rng)
    pts[:, 2] = 0.0  # all on the horizon: their parallax runs along it, like a turn
    az0, el0, az1, el1 = _rays_after(pts, np.array([0.0, 1.0, 0.0]), 0.0)
    epi = epipolar_rotation(az0, el0, az1, el1, 0.0)
    assert epi is None or not epi[1] < math.radians(0.1)
    assert epipolar_rotation(az0[:5], el0[:5], az1[:5], el1[:5], 0.0) is None  # too few


def _ground_frames(height: float = 1.65, raised: float = 0.12, frames: int = 6):
    """Ground points as the homography maps them (a raised point at k = h / (h - h_p) times
    its true distance) over `frames` steps of 1 m forward, with a 2 cm tracking noise."""
    rng = np.random.default_rng(11)
    n_road, n_side = 24, 6
    road = np.stack([rng.uniform(-3, 3, n_road), rng.uniform(6, 12, n_road)], 1)
    side = np.stack([rng.uniform(4.5, 6, n_side), rng.uniform(6, 12, n_side)], 1)
    true = np.concatenate([road, side])
    k = np.r_[np.ones(n_road), np.full(n_side, height / (height - raised))]
    step = np.array([0.0, 1.0])
    out = []
    for _ in range(frames):
        prev = true
        cur = true - step
        g0 = prev * k[:, None] + rng.normal(0, 0.02, prev.shape)
        g1 = cur * k[:, None] + rng.normal(0, 0.02, cur.shape)
        out.append((g0, g1))
        true = cur + step  # the same points again next frame (kept in view)
    return out, n_road, n_side


def test_raised_points_are_found_off_the_plane_and_the_road_is_not():
    frames, n_road, n_side = _ground_frames()
    n = n_road + n_side
    feats = types.SimpleNamespace(lift=np.zeros((n, 4)))
    idx = np.arange(n)
    motion = JointMotion(0.0, np.array([0.0, 1.0]), 1e-4)
    px_m = np.full(n, 0.05)  # metres a pixel covers along the road there
    assert not lift.off_plane(feats, idx).any()  # nothing learnt yet: nothing flagged
    for g0, g1 in frames:
        lift.learn(feats, idx, g0, g1, px_m, motion)
    off = lift.off_plane(feats, idx)
    assert off[n_road:].all()  # the sidewalk behind a 12 cm kerb, seen from 1.65 m
    assert not off[:n_road].any()


def test_standing_still_teaches_the_lift_nothing():
    frames, n_road, n_side = _ground_frames()
    n = n_road + n_side
    feats = types.SimpleNamespace(lift=np.zeros((n, 4)))
    g0, g1 = frames[0]
    lift.learn(feats, np.arange(n), g0, g0, np.full(n, 0.05), JointMotion(0.0, np.zeros(2), 1e-4))
    assert not feats.lift.any()
