"""The ground fit keeps the road when points above it join the fit, and a frame whose fit has
too few points to show an outlier is dead-reckoned.

Both come from the car-like dusk scene, where one frame had five points on a parked car's side
(x = 4-5 m, 8-10 m ahead): seen from 1.65 m up and mapped to the road plane, points above the
road read more motion the higher they are, 1.9-2.6 m for the road's 1.0 m, and being the
nearest they outweighed the road's five points. The step read 1.87 m."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.jobs.output import ground_from_setup
from app.core.vo import odometry
from app.core.vo.heading import SkyRotation
from app.core.vo.measure import GroundMeasurement
from app.core.vo.odometry import GroundMotion, JointMotion, ground_motion, rot
from app.core.vo.status import FrameStatus
from app.core.vo.tracker import FEW_GROUND_INLIERS, Tracker

H = 1.65
F = 707.0


def _scale(p: np.ndarray) -> np.ndarray:
    # one pixel's ground size along the road (f = 707 px, camera 1.65 m high)
    return (p[:, 1] ** 2 + H * H) / (F * H)


def _parked_car_frame(dh: float = 0.0, seed: int = 0):
    """(previous, current) ground points: five road points that moved by 1.0 m (and `dh`),
    five on a car's side that read 1.9-2.6 m, scattered by their heights."""
    rng = np.random.default_rng(seed)
    road = np.array([[-1.8, 10.6], [2.0, 10.8], [3.8, 10.8], [1.8, 10.8], [-2.1, 11.4]])
    car = np.array([[3.8, 8.6], [4.1, 9.2], [4.9, 9.3], [4.4, 10.0], [4.6, 10.4]])
    step = np.array([-0.03, 1.0])
    prev_road = road @ rot(dh).T + step
    # 0.1 px of tracking noise: across the road a pixel is r / f, along it (y^2 + h^2) / (f h)
    px = np.column_stack([np.hypot(road[:, 0], road[:, 1]) / F, _scale(road)])
    prev_road += rng.normal(0, 0.1, prev_road.shape) * px
    # the height above the road scales the apparent motion by H / (H - z)
    z = np.array([0.76, 0.86, 1.0, 0.92, 0.92])
    prev_car = car + step * (H / (H - z))[:, None]
    p_cur = np.vstack([road, car])
    p_prev = np.vstack([prev_road, prev_car])
    return p_prev, p_cur


def test_points_above_the_road_do_not_carry_the_fit():
    p_prev, p_cur = _parked_car_frame()
    fit = ground_motion(p_prev, p_cur, _scale(p_cur))
    assert abs(fit.shift_m[1] - 1.0) < 0.01
    # (five road points at one distance fix the rotation, and with it the sideways shift,
    # only to a few tenths of a degree: that is the distant features' part)
    assert abs(math.degrees(fit.dheading_rad)) < 0.5
    assert fit.inliers[:5].all() and not fit.inliers[5:].any()
    assert fit.residual_px < 0.5


def test_without_the_group_check_the_car_carries_the_fit(monkeypatch):
    # the failure this guards against: the fit follows the nearest points
    monkeypatch.setattr(odometry, "SPLIT_RMS_PX", float("inf"))
    p_prev, p_cur = _parked_car_frame()
    fit = ground_motion(p_prev, p_cur, _scale(p_cur))
    assert abs(fit.shift_m[1] - 1.0) > 0.3


def test_the_groups_are_found_at_the_distant_features_rotation_while_turning():
    # turning at 30 deg/s (3 deg a frame): the mixed fit reads the car's extra motion on the
    # right as a far larger turn; at the sky's rotation the road's five agree again
    dh = math.radians(3.0)
    p_prev, p_cur = _parked_car_frame(dh, seed=1)
    fit = ground_motion(p_prev, p_cur, _scale(p_cur), prior_dheading=dh)
    assert abs(fit.shift_m[1] - 1.0) < 0.02
    assert abs(math.degrees(fit.dheading_rad) - 3.0) < 0.2
    assert not fit.inliers[5:].any()


def test_a_consistent_road_is_fitted_as_before():
    # one rigid plane, noise of 0.2 px: no second group, the fit keeps every point
    rng = np.random.default_rng(3)
    p_cur = np.column_stack([rng.uniform(-5, 5, 40), rng.uniform(7, 25, 40)])
    dh = math.radians(-2.5)
    p_prev = p_cur @ rot(dh).T + np.array([0.05, 0.8])
    p_prev += rng.normal(0, 0.2, p_prev.shape) * _scale(p_cur)[:, None]
    fit = ground_motion(p_prev, p_cur, _scale(p_cur))  # no rotation prior
    assert fit.n_inliers >= 38
    assert abs(fit.shift_m[1] - 0.8) < 0.01
    assert abs(math.degrees(fit.dheading_rad) + 2.5) < 0.05


# ------------------------------------------------------------ too few ground points
@pytest.fixture(scope="module")
def tracker():
    from app.core.simulate.scenarios import make_scenario

    sc = make_scenario("freeway-day-a", seconds=1)
    ground = ground_from_setup(sc.camera, sc.setup)
    return lambda: Tracker(sc.camera, ground)


def _ground(shift, dh: float, n_inliers: int) -> GroundMeasurement:
    m = GroundMotion(dh, 1e-3, np.asarray(shift, float), np.ones(n_inliers, bool), n_inliers, 0.2)
    return GroundMeasurement(motion=m, joint=JointMotion(dh, np.asarray(shift, float), 1e-3))


def _sky(dh: float) -> SkyRotation:
    return SkyRotation(dh, np.full(30, dh), 1e-4, 0.0, 0.0, 30)


def test_a_fit_on_too_few_points_is_dead_reckoned_with_the_sky_rotation(tracker):
    tr = tracker()
    dt = 0.1
    for _ in range(3):
        shift, dh, status, _ = tr._decide(_ground([0.0, 0.5], 0.0, 20), _sky(0.0), False, dt)
        assert status is FrameStatus.OK
    # turn onset with three points left, on kerb lines that read "standing"
    turn = math.radians(-2.8)
    shift, dh, status, conf = tr._decide(
        _ground([-0.26, 0.01], turn, FEW_GROUND_INLIERS - 2), _sky(turn), False, dt
    )
    assert status is FrameStatus.NO_GROUND
    assert np.allclose(shift, [0.0, 0.5])  # the last step's speed
    assert dh == pytest.approx(turn)  # the distant features' rotation
    assert conf < 0.5
    # with enough points the measurement is taken as it is
    shift, dh, status, _ = tr._decide(
        _ground([0.0, 0.5], turn, FEW_GROUND_INLIERS), _sky(turn), False, dt
    )
    assert status is FrameStatus.OK and np.allclose(shift, [0.0, 0.5])


def test_too_few_points_without_distant_features_are_still_measured(tracker):
    tr = tracker()
    dt = 0.1
    tr._decide(_ground([0.0, 0.5], 0.0, 20), None, False, dt)
    shift, _, status, _ = tr._decide(_ground([0.0, 0.52], 0.0, 3), None, False, dt)
    assert status is FrameStatus.OK and np.allclose(shift, [0.0, 0.52])
