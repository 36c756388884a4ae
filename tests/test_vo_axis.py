"""The roller's motion model follows its own axis, not the set-up's +y.

A roller that starts a little off the mat direction drives along its axis, which in the
camera's ground frame (the homography's) is the camera's pan against the picked rectangle.
The joint solve's no-sideways-slip model must point along that axis: along +y it reads the
roller's sideways component as a turn, and the heading drifts by a few hundredths of a degree
every frame (the mat edges then have to pull it back, and the pose zig-zags)."""

from __future__ import annotations

import math

import numpy as np

from app.core.vo.odometry import ground_motion, rot, solve_motion


def _scene(axis_deg: float, step_m: float, dh_rad: float, seed: int = 3):
    """Ground points seen before and after a step along the axis, with LK-like noise."""
    rng = np.random.default_rng(seed)
    p_cur = np.column_stack([rng.uniform(-3, 3, 80), rng.uniform(4, 15, 80)])
    a = math.radians(axis_deg)
    d = step_m * np.array([-math.sin(a + dh_rad / 2), math.cos(a + dh_rad / 2)])
    p_prev = (rot(dh_rad) @ p_cur.T).T + d
    r2 = (p_cur**2).sum(1) + 2.0**2
    sig_x = np.sqrt(r2) / 500.0 * 0.15
    sig_y = r2 / (500.0 * 2.0) * 0.15
    noise = 0.05 * rng.standard_normal(p_prev.shape)  # little noise: the bias shows
    noisy = p_prev + noise * np.column_stack([sig_x, sig_y])
    return noisy, p_cur, sig_x, sig_y, d


def _start(p_prev, p_cur):
    """The tracker's start: the robust rigid fit (measure.measure_ground)."""
    r2 = (p_cur**2).sum(1) + 2.0**2
    m = ground_motion(p_prev, p_cur, r2 / (500.0 * 2.0))
    return m.dheading_rad, m.shift_m


def test_motion_model_along_the_roller_axis_measures_no_turn():
    axis_deg = -1.75  # the freeway-night roller's start yaw
    errs_axis, errs_plus_y, sides = [], [], []
    for seed in range(30):
        p_prev, p_cur, sx, sy, d = _scene(axis_deg, 0.08, 0.0, seed)
        start = _start(p_prev, p_cur)
        on_axis = solve_motion(p_prev, p_cur, sx, sy, start, axis_rad=math.radians(axis_deg))
        plus_y = solve_motion(p_prev, p_cur, sx, sy, start)
        errs_axis.append(on_axis.dheading_rad)
        errs_plus_y.append(plus_y.dheading_rad)
        a = math.radians(axis_deg)
        sides.append(on_axis.shift_m @ np.array([math.cos(a), math.sin(a)]))
    # the step itself comes out along the axis, to a fraction of a millimetre sideways
    assert abs(float(np.mean(sides))) < 5e-4
    bias_axis = abs(float(np.mean(errs_axis)))
    bias_plus_y = abs(float(np.mean(errs_plus_y)))
    # along +y the sideways 2.4 mm per frame become a turn of ~1e-4 rad per frame
    assert bias_plus_y > 5e-5
    assert bias_axis < 0.35 * bias_plus_y
    assert bias_axis < 3e-5


def test_motion_model_axis_keeps_a_real_turn():
    axis = math.radians(2.0)
    dh = math.radians(0.5)
    p_prev, p_cur, sx, sy, d = _scene(2.0, 0.1, dh, seed=7)
    out = solve_motion(p_prev, p_cur, sx, sy, _start(p_prev, p_cur), axis_rad=axis)
    assert abs(out.dheading_rad - dh) < math.radians(0.02)
    assert np.linalg.norm(out.shift_m - d) < 5e-3
