"""Pass counting against hand-made trajectories with answers worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.passmap import (
    OVER_ROLLED,
    WHITE,
    PassGrid,
    PassMap,
    PassMapConfig,
    PassMapError,
    compare_grids,
    grid_statistics,
    grid_to_rgb,
    load_passmap_csv,
    pass_colour,
    passmap_from_trajectory,
    save_passmap_csv,
    save_passmap_png,
)

CFG = PassMapConfig(cell_size_m=0.1, roller_width_m=2.0, required_passes=4)


def line(y0: float, y1: float, step: float, x: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    n = int(round(abs(y1 - y0) / step))
    ys = np.linspace(y0, y1, n + 1)
    return np.full_like(ys, x), ys


def strip_cells(x_centre: float, y0: float, y1: float) -> set[tuple[int, int]]:
    """Cells (ix, iy) whose centres lie in [x-1, x+1) across and (y0, y1] along (hand rule)."""
    cells = set()
    for ix in range(-100, 100):
        for iy in range(-300, 300):
            cx, cy = ix * 0.1, iy * 0.1
            if x_centre - 1.0 <= cx + 1e-9 < x_centre + 1.0 and y0 < cy - 1e-9 <= y1 - 2e-9:
                cells.add((ix, iy))
    return cells


def nonzero_cells(grid: PassGrid) -> dict[tuple[int, int], int]:
    ix0, iy0 = grid.index_origin()
    rr, cc = np.nonzero(grid.counts)
    return {(ix0 + c, iy0 + r): int(grid.counts[r, c]) for r, c in zip(rr, cc)}


def test_straight_pass_counts_each_cell_once_however_small_the_steps():
    xs, ys = line(0.05, 10.05, 0.013)  # steps much smaller than a cell and not aligned to it
    pm = passmap_from_trajectory(xs, ys, np.zeros_like(xs), CFG)
    cells = nonzero_cells(pm.grid())
    assert set(cells) == strip_cells(0.05, 0.05, 10.05)
    assert len(cells) == 20 * 100  # 2 m / 0.1 across, 10 m / 0.1 along
    assert set(cells.values()) == {1}
    stats = pm.statistics()
    assert stats.area_rolled_m2 == pytest.approx(20.0)
    assert stats.histogram == {1: 2000}
    assert stats.pct_below == pytest.approx(100.0)
    g = pm.grid()
    assert g.x0_m == pytest.approx(-0.9) and g.y0_m == pytest.approx(0.1)
    assert g.counts.shape == (100, 20)


def test_reference_offset_moves_the_counted_band_ahead():
    cfg = PassMapConfig(roller_width_m=2.0, reference_offset_m=1.5)
    xs, ys = line(0.05, 10.05, 0.2)
    cells = nonzero_cells(passmap_from_trajectory(xs, ys, np.zeros_like(xs), cfg).grid())
    assert set(cells) == strip_cells(0.05, 1.55, 11.55)
    # heading 90 deg (facing -x): "ahead" is -x
    pm = PassMap(cfg)
    pm.update(0.0, 0.0, 90.0)
    assert pm.grid().counts.size == 0  # one pose is no pass
    pm.update(-0.3, 0.0, 90.0)
    g = pm.grid()
    assert g.extent_m()[0] == pytest.approx(-1.85) and g.extent_m()[2] == pytest.approx(-1.55)


def test_reversal_over_the_same_cells_is_a_second_pass():
    xs, ys = line(0.05, 10.05, 0.07)
    back_x, back_y = line(10.05, 0.05, 0.11)
    pm = passmap_from_trajectory(
        np.r_[xs, back_x[1:]], np.r_[ys, back_y[1:]], np.zeros(xs.size + back_x.size - 1), CFG
    )
    cells = nonzero_cells(pm.grid())
    assert set(cells) == strip_cells(0.05, 0.05, 10.05)
    assert set(cells.values()) == {2}
    # forward halfway again: the first half gets its third pass
    pm.update_many(*line(0.05, 5.05, 0.1), np.zeros(51))
    assert pm.count_at(0.0, 2.0) == 3 and pm.count_at(0.0, 8.0) == 2


def test_standstill_adds_no_pass():
    x1, y1 = line(0.05, 5.05, 0.1)
    x2, y2 = line(5.05, 10.05, 0.1)
    xs = np.r_[x1, np.full(200, 0.05), x2]
    ys = np.r_[y1, np.full(200, 5.05), y2]
    pm = passmap_from_trajectory(xs, ys, np.zeros_like(xs), CFG)
    cells = nonzero_cells(pm.grid())
    assert set(cells) == strip_cells(0.05, 0.05, 10.05)
    assert set(cells.values()) == {1}


def test_strip_shift_overlap_counts_two_and_the_rest_one():
    fx, fy = line(0.05, 10.05, 0.1, x=0.05)  # strip 1 forward, x in [-0.95, 1.05)
    bx, by = line(10.05, 0.05, 0.1, x=1.05)  # shift 1 m right (a pure sideways step), reverse
    xs, ys = np.r_[fx, bx], np.r_[fy, by]
    pm = passmap_from_trajectory(xs, ys, np.zeros_like(xs), CFG)
    cells = nonzero_cells(pm.grid())
    s1, s2 = strip_cells(0.05, 0.05, 10.05), strip_cells(1.05, 0.05, 10.05)
    assert set(cells) == s1 | s2
    for cell, count in cells.items():
        assert count == (2 if cell in s1 & s2 else 1), cell
    stats = pm.statistics()
    assert stats.histogram == {1: 2000, 2: 1000}
    assert stats.area_rolled_m2 == pytest.approx(30.0)


@pytest.mark.parametrize("step_deg", [0.5, 30.0])
def test_left_turn_sweeps_a_quarter_annulus_once(step_deg):
    # reference point on a 5 m circle around C, turning left from heading 0 to 90 deg:
    # the 2 m line sweeps radii 4..6 m, angles 0..90 deg, once.
    cx, cy, radius = -5.03, 0.02, 5.0
    theta = np.arange(0.0, 90.0 + 1e-9, step_deg)
    xs = cx + radius * np.cos(np.radians(theta))
    ys = cy + radius * np.sin(np.radians(theta))
    pm = passmap_from_trajectory(xs, ys, theta, CFG)
    cells = nonzero_cells(pm.grid())
    assert set(cells.values()) == {1}
    for (ix, iy), _count in cells.items():
        r = math.hypot(ix * 0.1 - cx, iy * 0.1 - cy)
        assert 3.95 < r < 6.05
    # every cell clearly inside the sector is counted
    for ix in range(-120, 20):
        for iy in range(-10, 70):
            px, py = ix * 0.1 - cx, iy * 0.1 - cy
            r, a = math.hypot(px, py), math.degrees(math.atan2(py, px))
            if 4.05 < r < 5.95 and 0.5 < a < 89.5:
                assert cells.get((ix, iy)) == 1, (ix, iy)
    area = pm.statistics().area_rolled_m2
    assert area == pytest.approx(math.pi * (6**2 - 4**2) / 4, rel=0.02)


def test_pivot_in_place_sweeps_the_disk_once_and_wraps_heading():
    pm = PassMap(CFG)
    pm.update_many([0.03] * 7, [0.02] * 7, [170, -170, -150, -120, -90, -60, -10])  # 180 deg
    cells = nonzero_cells(pm.grid())
    assert set(cells.values()) == {1}
    for ix, iy in cells:
        assert math.hypot(ix * 0.1 - 0.03, iy * 0.1 - 0.02) <= 1.0 + 1e-6
    assert pm.statistics().area_rolled_m2 == pytest.approx(math.pi, rel=0.05)


def test_tiles_negative_coordinates_and_reset():
    xs, ys = line(-20.05, 20.05, 0.3, x=-13.0)  # crosses tile borders (12.8 m) in y
    pm = passmap_from_trajectory(xs, ys, np.zeros_like(xs), CFG)
    g = pm.grid()
    assert g.counts.shape == (401, 20)
    assert set(np.unique(g.counts)) == {1}
    assert g.count_at(-13.5, -19.0) == 1 and g.count_at(-11.9, 0.0) == 0
    pm.reset()
    assert pm.grid().counts.shape == (0, 0)
    assert pm.statistics().cells_rolled == 0
    pm.update(0.05, 0.05, 0.0)
    pm.update(0.05, 1.05, 0.0)
    assert pm.statistics().cells_rolled == 200  # the old last pose did not leak in


def test_bad_poses_and_jumps_paint_nothing():
    pm = PassMap(CFG)
    pm.update(0.05, 0.05, 0.0)
    pm.update(float("nan"), 1.0, 0.0)
    pm.update(0.05, 2.05, 0.0)  # chain restarted: no line from 0.05 to 2.05
    assert pm.statistics().cells_rolled == 0
    pm.update(0.05, 500.0, 0.0)  # impossible jump in one frame
    assert pm.statistics().cells_rolled == 0 and pm.skipped_steps == 2
    with pytest.raises(PassMapError, match="equally long"):
        pm.update_many([0, 1], [0], [0, 0])


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"cell_size_m": 0}, "cell size"),
        ({"roller_width_m": -1}, "roller width"),
        ({"required_passes": 0}, "required passes"),
        ({"over_margin": -1}, "margin"),
    ],
)
def test_invalid_config_is_refused_with_a_clear_message(kwargs, word):
    with pytest.raises(PassMapError, match=word):
        PassMap(PassMapConfig(**kwargs))


def _grid(counts, x0=-0.3, y0=1.2) -> PassGrid:
    return PassGrid(np.array(counts, dtype=np.int32), x0, y0, 0.1)


def test_statistics_shares_and_histogram():
    grid = _grid([[0, 1, 2, 3], [4, 5, 6, 7], [0, 0, 4, 4]])
    s = grid_statistics(grid, required_passes=4, over_margin=2)
    assert s.cells_rolled == 9
    assert s.histogram == {1: 1, 2: 1, 3: 1, 4: 3, 5: 1, 6: 1, 7: 1}
    assert s.pct_below == pytest.approx(100 * 3 / 9)  # 1, 2, 3
    assert s.pct_at == pytest.approx(100 * 5 / 9)  # 4, 5, 6, 4, 4
    assert s.pct_above == pytest.approx(100 * 1 / 9)  # 7 > 4 + 2
    assert s.area_rolled_m2 == pytest.approx(0.09)


def test_colours_ramp_red_to_green_then_over_rolled():
    assert pass_colour(0, 4) == WHITE
    r, g, b = pass_colour(1, 4)
    assert r > 200 and g < 60 and b < 60  # red
    r2, g2, _ = pass_colour(3, 4)
    assert g2 > 150 and r2 > 200  # yellow-ish
    assert pass_colour(4, 4) == pass_colour(6, 4, over_margin=2)
    gr = pass_colour(4, 4)
    assert gr[1] > gr[0] and gr[1] > gr[2]  # green
    assert pass_colour(7, 4, over_margin=2) == OVER_ROLLED
    rgb = grid_to_rgb(_grid([[1, 0], [4, 9]]), 4)
    assert rgb.shape == (2, 2, 3) and rgb.dtype == np.uint8
    # row 0 of the picture is the LARGEST y: counts row 1 ([4, 9])
    assert tuple(rgb[0, 0]) == pass_colour(4, 4) and tuple(rgb[0, 1]) == OVER_ROLLED
    assert tuple(rgb[1, 1]) == WHITE and tuple(rgb[1, 0]) == pass_colour(1, 4)


def test_csv_round_trip_and_png(tmp_path):
    xs, ys = line(-3.05, 4.05, 0.1, x=-7.35)
    back_x, back_y = line(4.05, 1.05, 0.1, x=-6.55)
    pm = passmap_from_trajectory(
        np.r_[xs, back_x], np.r_[ys, back_y], np.zeros(xs.size + back_x.size), CFG
    )
    grid = pm.grid()
    path = save_passmap_csv(grid, tmp_path / "map.csv")
    text = path.read_text()
    assert text.startswith("# rollerpath-passmap 1\n# cell_size_m=0.1\n")
    assert "x_m,y_m,pass_count" in text
    back = load_passmap_csv(path)
    assert back.counts.shape == grid.counts.shape
    assert np.array_equal(back.counts, grid.counts)
    assert back.x0_m == pytest.approx(grid.x0_m) and back.y0_m == pytest.approx(grid.y0_m)
    assert compare_grids(grid, back) == (100.0, 100.0)
    png = save_passmap_png(grid, tmp_path / "map.png", 4, scale=2)
    import cv2

    img = cv2.imread(str(png))
    assert img.shape == (grid.counts.shape[0] * 2, grid.counts.shape[1] * 2, 3)
    assert not list(tmp_path.glob(".*tmp*"))  # atomic write leaves no temp file


def test_csv_errors_name_the_problem(tmp_path):
    with pytest.raises(PassMapError, match="does not exist"):
        load_passmap_csv(tmp_path / "missing.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("frame,x\n1,2\n")
    with pytest.raises(PassMapError, match="not a RollerPath pass-map"):
        load_passmap_csv(bad)
    good = save_passmap_csv(_grid([[1, 2]]), tmp_path / "g.csv")
    good.write_text(good.read_text() + "5.0,5.0,3\n")
    with pytest.raises(PassMapError, match="outside the grid"):
        load_passmap_csv(good)
    good.write_text(good.read_text().replace("5.0,5.0,3", "-0.3,1.2,x"))
    with pytest.raises(PassMapError, match="line 10"):
        load_passmap_csv(good)


def test_compare_grids_aligns_by_position():
    truth = _grid([[1, 2, 3], [1, 2, 3]], x0=0.0, y0=0.0)
    same_but_bigger = _grid([[0, 0, 0, 0], [0, 1, 2, 3], [0, 1, 2, 3]], x0=-0.1, y0=-0.1)
    assert compare_grids(truth, same_but_bigger) == (100.0, 100.0)
    off_by_one = _grid([[2, 2, 4], [1, 2, 3]], x0=0.0, y0=0.0)
    exact, within = compare_grids(truth, off_by_one)
    assert exact == pytest.approx(400 / 6) and within == pytest.approx(100.0)
    shifted = _grid([[1, 2, 3], [1, 2, 3]], x0=0.1, y0=0.0)  # one cell to the right
    exact, within = compare_grids(truth, shifted)
    # truth (0,0)=1 vs est 0; (1,0)=2 vs 1; (2,0)=3 vs 2 -> 0 exact, all within 1
    assert exact == pytest.approx(0.0) and within == pytest.approx(100.0)
    assert compare_grids(_grid(np.zeros((0, 0))), _grid(np.zeros((0, 0)))) == (100.0, 100.0)
    with pytest.raises(PassMapError, match="cell sizes"):
        compare_grids(truth, PassGrid(truth.counts, 0.0, 0.0, 0.2))


def test_pose_jitter_within_the_dead_band_adds_no_pass():
    rng = np.random.default_rng(3)
    # creeping forward 3 cm a frame with +-2 cm noise (some frames step back), then standing
    # still with the same noise for 200 frames
    ys = np.r_[0.05 + 0.03 * np.arange(168), np.full(200, 0.05 + 0.03 * 167)]
    ys = ys + rng.uniform(-0.02, 0.02, ys.size)
    xs = 0.05 + rng.uniform(-0.02, 0.02, ys.size)
    hs = rng.uniform(-0.3, 0.3, ys.size)
    pm = passmap_from_trajectory(xs, ys, hs, CFG)  # default dead band 5 cm
    counts = pm.grid().counts
    assert set(np.unique(counts[counts > 0])) == {1}
    assert pm.count_at(0.0, 2.5) == 1 and pm.count_at(0.0, 4.5) == 1
    # the bare definition (no dead band) counts every back-and-forth of the noise
    raw = passmap_from_trajectory(xs, ys, hs, PassMapConfig(jitter_m=0.0))
    assert raw.grid().counts.max() >= 3
    with pytest.raises(PassMapError, match="dead band"):
        PassMap(PassMapConfig(jitter_m=-0.1))
