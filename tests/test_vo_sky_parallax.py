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

from app.core.vo.heading import SkyRotation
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
