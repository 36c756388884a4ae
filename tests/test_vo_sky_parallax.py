"""Sky features that are not far away: each one's distance is learnt from its parallax.

In a street every "sky" feature is a tree or a facade 10-60 m away, and at a car's pace it
drifts outwards by milliradians a frame. The learnt distances must not take an error of the
frame's rotation for parallax (features right of the travel would look farther, those on
the left closer, and the rotation would stay wrong), and large drifts are the signal, not
outliers."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from app.core.vo.heading import SkyRotation, sky_rotation
from app.core.vo.measure import SkyParallax

# trees on both sides of a street: (x right, y ahead, z up of the camera), metres
TREES = np.array(
    [[-5.0, 40.0, 5.0], [-6.0, 55.0, 7.0], [-5.5, 30.0, 4.0], [6.0, 45.0, 6.0], [7.0, 35.0, 5.5]]
)


def _angles(points: np.ndarray, camera_y: float) -> tuple[np.ndarray, np.ndarray]:
    x, y, z = points[:, 0], points[:, 1] - camera_y, points[:, 2]
    return np.arctan2(x, y), np.arctan2(z, np.hypot(x, y))


def _learn(rotation_error: float, with_elevations: bool, step_m: float = 0.9) -> np.ndarray:
    """Learnt 1 / distance of each tree after 10 frames of driving straight at `step_m` a
    frame, while the rotation fit reads `rotation_error` (rad) instead of none."""
    par = SkyParallax()
    feats = SimpleNamespace(parallax=np.zeros((len(TREES), 2)))
    idx = np.arange(len(TREES))
    par.last_forward = step_m
    for k in range(10):
        az0, el0 = _angles(TREES, k * step_m)
        az1, el1 = _angles(TREES, (k + 1) * step_m)
        rot = SkyRotation(rotation_error, az1 - az0, 1e-4, 0.0, 0.0, len(TREES))
        inv_d = par.inverse_distances(feats, idx)  # type: ignore[arg-type]
        elevations = (el0, el1, 1.0) if with_elevations else None
        par.learn(feats, idx, az0, az1, rot, inv_d, elevations)  # type: ignore[arg-type]
    return par.inverse_distances(feats, idx)  # type: ignore[arg-type]


def _true_inverse_distances(step_m: float = 0.9) -> np.ndarray:
    """The horizontal 1 / distance over the learning frames (their mean)."""
    ys = np.arange(10) * step_m
    rho = np.hypot(TREES[:, 0][:, None], TREES[:, 1][:, None] - ys[None, :])
    return (1.0 / rho).mean(axis=1)


def test_large_drifts_are_learnt_not_dropped():
    # a tree 30 m away, 0.18 rad off the travel, drifts by 5e-3 rad a frame at 0.9 m a frame
    learnt = _learn(0.0, with_elevations=False)
    truth = _true_inverse_distances()
    assert np.all(np.abs(learnt - truth) < 0.15 * truth)


def test_rise_keeps_a_rotation_error_out_of_the_distances():
    truth = _true_inverse_distances()
    err = math.radians(0.05)  # the rotation fit 0.05 degrees off, every frame
    azimuth_only = np.abs(_learn(err, with_elevations=False) - truth) / truth
    both = np.abs(_learn(err, with_elevations=True) - truth) / truth
    # from the azimuth drift alone the distances take the error (one side farther, the
    # other closer); with the rise as well, far less of it
    assert azimuth_only.max() > 0.2
    assert both.max() < 0.6 * azimuth_only.max()
    assert both.mean() < 0.6 * azimuth_only.mean()


# a street whose near side is the kerb: trees and facades 6-8 m to the right, 13-16 m to
# the left (x right, y ahead, z up of the camera), metres
STREET = np.array(
    [
        [6.0, 30.0, 5.0],
        [7.0, 42.0, 6.0],
        [6.5, 55.0, 7.0],
        [8.0, 36.0, 4.0],
        [7.5, 48.0, 8.0],
        [6.0, 62.0, 6.0],
        [-14.0, 35.0, 6.0],
        [-15.0, 50.0, 8.0],
        [-13.0, 65.0, 5.0],
        [-16.0, 44.0, 7.0],
    ]
)


def _drive(with_rise: bool, over_read: float, frames: int = 25, step_m: float = 1.0) -> float:
    """Heading (degrees) the sky reads over a straight drive at `step_m` a frame, in a
    closed loop (each frame's rotation is the one the learnt distances are taught with),
    after the first five frames' rotation was read `over_read` rad a frame too large (the
    end of a turn); the truth is no rotation at all."""
    par = SkyParallax()
    par.last_forward = step_m
    feats = SimpleNamespace(parallax=np.zeros((len(STREET), 2)))
    idx = np.arange(len(STREET))
    total = 0.0
    for k in range(frames):
        az0, el0 = _angles(STREET, k * step_m)
        az1, el1 = _angles(STREET, (k + 1) * step_m)
        inv_d = par.inverse_distances(feats, idx)  # type: ignore[arg-type]
        rot = sky_rotation(
            az0, el0, az1 - par.drift(inv_d, az0), el1, el_parallax=par.rise(inv_d, az0, el0)
        )
        if k < 5:
            rot = SkyRotation(
                rot.dheading_rad + over_read,
                rot.per_feature_rad,
                rot.sigma_rad,
                rot.dpitch_rad,
                rot.droll_rad,
                rot.n,
            )
        else:
            total += rot.dheading_rad
        elevations = (el0, el1, 1.0) if with_rise else None
        par.learn(feats, idx, az0, az1, rot, inv_d, elevations)  # type: ignore[arg-type]
    return math.degrees(total)


def test_a_passing_rotation_error_is_not_kept_in_the_learnt_distances():
    # with free distances, the azimuth drift explains any rotation error away (distances
    # off by -error / (step sin azimuth)): taught from the azimuth, five frames read 1e-3
    # rad too large stay in the distances, and the next 20 frames read 4 degrees more turn
    kept = _drive(False, 1e-3) - _drive(False, 0.0)
    assert kept > 2.0
    # taught from the rise, the distances know nothing of the rotation: the error passes
    forgotten = _drive(True, 1e-3) - _drive(True, 0.0)
    assert abs(forgotten) < 0.1 * kept
    # and the sky's own reading of the straight stays within 0.1 degrees a frame
    assert abs(_drive(True, 1e-3)) < 0.1 * 20
