"""The metrics of DESIGN.md against trajectories with known errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.evaluation.metrics import (
    Trajectory,
    TrajectoryError,
    evaluate,
    load_trajectory,
    save_trajectory,
    split_passes,
)
from app.core.passmap import PassMapConfig, passmap_from_trajectory
from app.core.simulate.trajectory import RollingPattern, rolling_trajectory


@pytest.fixture(scope="module")
def truth() -> Trajectory:
    # four 30 m passes on two strips, about a minute and a half at 15 fps
    pattern = RollingPattern(pass_length_m=30.0, passes=4, speed_kmh=(4.0, 5.0))
    return rolling_trajectory(pattern, 15.0, seed=1)


def _copy(tr: Trajectory, x=None, y=None, h=None) -> Trajectory:
    return Trajectory(
        tr.frame.copy(),
        tr.time_s.copy(),
        tr.x_m if x is None else x,
        tr.y_m if y is None else y,
        tr.heading_deg if h is None else h,
    )


def test_truth_against_itself_is_perfect(truth):
    m = evaluate(truth, truth, PassMapConfig())
    d = m.as_dict()
    for key in (
        "pass_length_error_pct_mean",
        "pass_length_error_pct_max",
        "cumulative_error_pct",
        "ate_m",
        "max_lateral_error_m",
        "final_heading_error_deg",
    ):
        assert d[key] == 0.0, key
    assert d["passmap_exact_pct"] == 100.0 and d["passmap_within1_pct"] == 100.0
    assert len(m.passes) == 4
    assert d["frames_matched"] == len(truth)


def test_scale_bias_gives_its_percentage(truth):
    est = _copy(truth, x=truth.x_m * 1.02, y=truth.y_m * 1.02)
    m = evaluate(est, truth, PassMapConfig())
    assert m.cumulative_error_pct == pytest.approx(2.0, abs=1e-6)
    assert m.pass_length_error_pct_mean == pytest.approx(2.0, abs=1e-6)
    assert m.pass_length_error_pct_max == pytest.approx(2.0, abs=1e-6)
    r = np.hypot(truth.x_m, truth.y_m)
    assert m.ate_m == pytest.approx(0.02 * math.sqrt(np.mean(r**2)), rel=1e-6)
    assert m.max_lateral_error_m == pytest.approx(0.02 * np.abs(truth.x_m).max(), rel=1e-6)
    assert m.final_heading_error_deg == 0.0
    # 60 cm stretch at the far end of 30 m passes: the map agrees only partly
    assert 20.0 < m.passmap_exact_pct < 100.0
    assert m.passmap_within1_pct >= m.passmap_exact_pct


def test_heading_bias_rotates_the_trajectory(truth):
    delta = 2.0
    c, s = math.cos(math.radians(delta)), math.sin(math.radians(delta))
    x = c * truth.x_m - s * truth.y_m
    y = s * truth.x_m + c * truth.y_m
    est = _copy(truth, x=x, y=y, h=truth.heading_deg + delta)
    m = evaluate(est, truth, PassMapConfig())
    assert m.cumulative_error_pct == pytest.approx(0.0, abs=1e-9)
    assert m.pass_length_error_pct_max == pytest.approx(0.0, abs=1e-9)
    assert m.final_heading_error_deg == pytest.approx(delta, abs=1e-9)
    # lateral drift = y sin(delta) at the far end of a pass (~30.5 m): about 1.06 m
    far = truth.y_m.max()
    assert m.max_lateral_error_m == pytest.approx(far * s + truth.x_m.max() * (1 - c), abs=0.05)
    assert m.passmap_exact_pct < 90.0


def test_passes_split_at_reversals(truth):
    passes = split_passes(truth)
    assert len(passes) == 4
    lengths = [
        np.sum(np.hypot(np.diff(truth.x_m[a : b + 1]), np.diff(truth.y_m[a : b + 1])))
        for a, b in passes
    ]
    assert all(29.0 < length < 32.0 for length in lengths)
    # the pass index the simulator wrote agrees
    p = truth.extra["pass"]
    moving = truth.extra["direction"] != 0
    for k, (a, b) in enumerate(passes, start=1):
        assert np.all(p[a + 1 : b][moving[a + 1 : b]] == k)


def test_frames_matched_by_number(truth):
    # the estimate lacks its first 10 and last 5 frames (a tracker starting late)
    est = truth.slice(10, len(truth) - 5)
    m = evaluate(est, truth, PassMapConfig())
    assert m.frames_matched == len(truth) - 15 and m.ate_m == 0.0
    far = truth.slice(0, 5)
    far.frame = far.frame + 10**6
    with pytest.raises(TrajectoryError, match="share 0 frame"):
        evaluate(far, truth, PassMapConfig())


def test_csv_round_trip_and_errors(truth, tmp_path):
    path = save_trajectory(truth, tmp_path / "t.csv")
    back = load_trajectory(path)
    np.testing.assert_allclose(back.x_m, truth.x_m, atol=1e-6)
    np.testing.assert_array_equal(back.frame, truth.frame)
    assert "speed_m_s" in back.extra
    assert path.read_text().splitlines()[0].startswith("frame,time_s,x_m,y_m,heading_deg")
    bad = tmp_path / "bad.csv"
    bad.write_text("frame,time_s,x_m\n0,0,0\n")
    with pytest.raises(TrajectoryError, match="lacks the column"):
        load_trajectory(bad)
    bad.write_text("frame,time_s,x_m,y_m,heading_deg\n0,0,0,0,0\n1,0.1,abc,0,0\n")
    with pytest.raises(TrajectoryError, match="Line 3.*x_m"):
        load_trajectory(bad)
    bad.write_text("frame,time_s,x_m,y_m,heading_deg\n1,0,0,0,0\n1,0.1,0,0,0\n")
    with pytest.raises(TrajectoryError, match="increase"):
        load_trajectory(bad)
    with pytest.raises(TrajectoryError, match="does not exist"):
        load_trajectory(tmp_path / "missing.csv")
    # Values that are numbers but would overflow every distance (an ATE of inf, exit 0 before)
    for row, name in (
        ("1,inf,0,0,0", "time_s"),
        ("1,0.1,1e308,0,0", "x_m"),
        ("1,1e400,0,0,0", "time_s"),
        ("1,0.1,0,-2e6,0", "y_m"),
    ):
        bad.write_text(f"frame,time_s,x_m,y_m,heading_deg\n0,0,0,0,0\n{row}\n")
        with pytest.raises(TrajectoryError, match=f"Line 3.*{name}.*within"):
            load_trajectory(bad)


def _brute_force_counts(xs, ys, hs, centres, width, substeps=8):
    """Independent pass count: how often does a cell centre change sides of the reference line
    (the drum line through the pose, across the heading) while within the drum's width?"""
    t = np.arange(len(xs))
    fine = np.linspace(0, len(xs) - 1, (len(xs) - 1) * substeps + 1)
    xs, ys, hs = np.interp(fine, t, xs), np.interp(fine, t, ys), np.interp(fine, t, hs)
    counts = np.zeros(len(centres), dtype=int)
    prev = None
    for x, y, h in zip(xs, ys, np.radians(hs)):
        rel = centres - [x, y]
        along = rel @ [-math.sin(h), math.cos(h)]
        side = rel @ [math.cos(h), math.sin(h)]
        sign = along > 0
        if prev is not None:
            counts += (sign != prev) & (np.abs(side) < width / 2)
        prev = sign
    return counts


def _map_and_brute_force(tr, config: PassMapConfig):
    """The pass map of `tr`, its cell centres, and the brute-force and the map's counts there."""
    grid = passmap_from_trajectory(tr.x_m, tr.y_m, tr.heading_deg, config).grid()
    rows, cols = grid.counts.shape
    yy, xx = np.mgrid[0:rows, 0:cols]
    centres = np.stack(
        [grid.x0_m + xx.ravel() * grid.cell_size_m, grid.y0_m + yy.ravel() * grid.cell_size_m],
        axis=1,
    )
    brute = _brute_force_counts(tr.x_m, tr.y_m, tr.heading_deg, centres, config.roller_width_m)
    return grid, centres, brute, grid.counts.ravel()


def test_true_pass_map_matches_an_independent_count():
    # a short two-strip pattern with straight passes (wobble off) keeps the brute force small
    pattern = RollingPattern(
        pass_length_m=9.0, passes=4, wobble_m=0.0, stagger_m=0.0, steer_length_m=6.0
    )
    tr = rolling_trajectory(pattern, 15.0, seed=2)
    # a drum width whose ends do not fall on cell centres (no boundary convention involved)
    config = PassMapConfig(cell_size_m=0.1, roller_width_m=1.95)
    grid, centres, brute, mine = _map_and_brute_force(tr, config)
    # away from the drum ends (a cell-size band of ambiguity) both counts agree
    rolled = (brute > 0) | (mine > 0)
    agree = np.mean(brute[rolled] == mine[rolled])
    assert agree > 0.995, agree  # measured: all 3382 cells agree
    # strip 1 (x = 0) centre, mid-pass: forward, back, and the steering pass 3 leaves it
    i = int(np.argmin(np.hypot(centres[:, 0] - 0.0, centres[:, 1] - 4.0)))
    assert brute[i] == mine[i] >= 2


def test_true_pass_map_follows_the_start_yaw():
    # a roller starting 2 degrees off the mat: the drum footprint is oriented by the heading
    # of the homography frame, and the true map agrees with the brute-force count
    pattern = RollingPattern(
        pass_length_m=9.0,
        passes=2,
        strips=1,
        wobble_m=0.0,
        stagger_m=0.0,
        start_yaw_deg=2.0,
        start_yaw_length_m=6.0,
    )
    tr = rolling_trajectory(pattern, 15.0, seed=3)
    assert tr.heading_deg[0] == 2.0
    config = PassMapConfig(cell_size_m=0.1, roller_width_m=1.95)
    grid, centres, brute, mine = _map_and_brute_force(tr, config)
    rolled = (brute > 0) | (mine > 0)
    assert np.mean(brute[rolled] == mine[rolled]) > 0.995
    # the same path with a zero heading paints a different (unrotated) footprint at the start
    flat = passmap_from_trajectory(tr.x_m, tr.y_m, np.zeros(len(tr)), config).grid()
    assert not np.array_equal(flat.counts, grid.counts)
