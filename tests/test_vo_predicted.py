"""The ground fit starts from the predicted motion when the majority reads a motion no vehicle
can change to within a frame (a car whose textured road has just left the image, leaving kerb
lines that read "standing"), and never when every point moved (a real jump stays the motion
gate's to hold)."""

from __future__ import annotations

import numpy as np

from app.core.vo.gate import MotionGate, Step
from app.core.vo.odometry import ground_motion


def _points(seed: int = 1):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-4, 4, 14), rng.uniform(6, 12, 14)])


def _scale(p: np.ndarray) -> np.ndarray:
    # one pixel's ground size along the road (f = 353 px, camera 1.65 m high)
    return ((p**2).sum(1) + 1.65**2) / (353.0 * 1.65)


def test_kerb_majority_reading_standing_is_overruled_by_the_prediction():
    p_cur = _points()
    true_step = np.array([0.03, 0.83])
    p_prev = p_cur + true_step
    # ten of fourteen points sit on kerb lines along the travel: they read 0-0.2 m
    stuck = np.arange(10)
    p_prev[stuck, 1] = p_cur[stuck, 1] + np.linspace(0.03, 0.2, 10)
    p_prev[stuck, 0] = p_cur[stuck, 0]
    plain = ground_motion(p_prev, p_cur, _scale(p_cur))
    assert plain.shift_m[1] < 0.4  # the median follows the kerbs
    predicted = (np.array([0.03, 0.83]), 0.28)
    fit = ground_motion(p_prev, p_cur, _scale(p_cur), predicted=predicted)
    assert abs(fit.shift_m[1] - 0.83) < 0.02
    assert fit.n_inliers == 4


def test_a_real_change_of_motion_keeps_the_median():
    p_cur = _points(2)
    # every point moved by the new motion (a bumped camera, or the vehicle really changed):
    # none supports the prediction, so the fit measures what the image shows
    p_prev = p_cur + np.array([0.0, 0.2])
    fit = ground_motion(p_prev, p_cur, _scale(p_cur), predicted=(np.array([0.0, 0.83]), 0.28))
    assert abs(fit.shift_m[1] - 0.2) < 0.01
    # and a majority reading *more* motion than predicted is never overruled
    p_prev = p_cur + np.array([0.0, 1.4])
    p_prev[:4] = p_cur[:4] + np.array([0.0, 0.83])
    fit = ground_motion(p_prev, p_cur, _scale(p_cur), predicted=(np.array([0.0, 0.83]), 0.28))
    assert fit.shift_m[1] > 1.3


def test_gate_prediction_is_the_last_step_with_a_one_g_bound():
    gate = MotionGate()
    assert gate.predicted(0.1) is None
    gate.judge(Step(np.array([0.0, 0.8]), 0.0, 0.1), 0.0)
    shift, bound = gate.predicted(0.05)
    assert np.allclose(shift, [0.0, 0.4])
    # 10 m/s^2 over the longer of the two frames (0.1 s), for 0.05 s: 5 cm (no noise yet)
    assert abs(bound - 0.05) < 1e-9
