"""Street-scene physics of the tracker's stages: parallax about the direction of travel and
the ground selection at car speeds (issue 15)."""

from __future__ import annotations

import math

import numpy as np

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
