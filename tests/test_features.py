"""Feature detection and tracking: presets, bucketing, LK accuracy, maturity, dead zone."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from app.core.errors import SettingsError
from app.core.vo.features import (
    MATURITY_GREEN,
    MATURITY_RED,
    MATURITY_YELLOW,
    PRESETS,
    REGION_GROUND,
    REGION_SKY,
    FeatureTracker,
    maturity_of,
)

W, H = 320, 240
SKY_ROW, GROUND_ROW = 70, 110


def _texture(seed: int = 0, size=(H + 40, W + 40)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.zeros(size, np.float32)
    for scale, amp in ((3, 25.0), (9, 30.0), (27, 25.0)):
        n = rng.standard_normal((size[0] // scale + 2, size[1] // scale + 2)).astype(np.float32)
        img += amp * cv2.resize(n, (size[1], size[0]), interpolation=cv2.INTER_CUBIC)
    # band-limited, so that a sub-pixel warp of it is an exact shift
    img = cv2.GaussianBlur(img, (0, 0), 1.2)
    return np.clip(img * 1.8 + 120, 0, 255).astype(np.uint8)


def _shifted(base: np.ndarray, dx: float, dy: float) -> np.ndarray:
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    out = cv2.warpAffine(base, m, (base.shape[1], base.shape[0]), flags=cv2.INTER_CUBIC)
    return out[20 : 20 + H, 20 : 20 + W].copy()


def test_presets_are_the_dissertation_table_4():
    low, med, high = PRESETS["low"], PRESETS["medium"], PRESETS["high"]
    assert (low.max_corners, low.block_size, low.quality_level, low.min_distance) == (
        50,
        20,
        0.1,
        10,
    )
    assert (low.hough_max_lines, low.hough_max_gap, low.hough_min_length) == (10, 40, 5)
    assert (med.max_corners, med.block_size, med.quality_level, med.min_distance) == (
        100,
        10,
        0.01,
        5,
    )
    assert (med.hough_max_lines, med.hough_max_gap, med.hough_min_length) == (20, 40, 10)
    assert (high.max_corners, high.block_size, high.quality_level, high.min_distance) == (
        200,
        5,
        0.001,
        1,
    )
    assert (high.hough_max_lines, high.hough_max_gap, high.hough_min_length) == (40, 40, 15)


def test_unknown_override_is_refused_with_the_known_names():
    with pytest.raises(SettingsError, match="Unknown tracker override.*lk_windw"):
        PRESETS["high"].with_overrides({"lk_windw": 5})
    assert PRESETS["high"].with_overrides({"lk_window": 11}).lk_window == 11


def test_maturity_thresholds():
    m = maturity_of(np.array([0, 1, 2, 3, 4, 5, 40]))
    assert list(m) == [MATURITY_RED] * 3 + [MATURITY_YELLOW] * 2 + [MATURITY_GREEN] * 2


@pytest.mark.parametrize("name", ["low", "medium", "high"])
def test_budget_is_spread_over_both_regions_and_the_grid(name):
    preset = PRESETS[name]
    ft = FeatureTracker(W, H, SKY_ROW, GROUND_ROW, preset)
    ft.step(_shifted(_texture(), 0, 0))
    n = len(ft.pts)
    assert 0.6 * preset.max_corners <= n <= preset.max_corners + 4
    sky = ft.region == REGION_SKY
    assert np.all(ft.pts[sky, 1] < SKY_ROW)
    assert np.all(ft.pts[~sky, 1] >= GROUND_ROW)
    assert sky.sum() >= 0.15 * n and (~sky).sum() >= 0.5 * n
    # bucketing: every column quarter of the ground has corners
    cols = np.floor(ft.pts[~sky, 0] / (W / 4)).astype(int)
    assert set(cols) == {0, 1, 2, 3}


def test_lk_tracks_a_known_shift_and_features_mature():
    base = _texture(1)
    ft = FeatureTracker(W, H, SKY_ROW, GROUND_ROW, PRESETS["high"])
    step = ft.step(_shifted(base, 0, 0))
    assert len(step.cur_px) == 0  # nothing to track on the first frame
    for k in range(1, 7):
        step = ft.step(_shifted(base, 1.0 * k, 0.5 * k))
        d = step.cur_px - step.prev_px
        assert len(d) > 100
        assert np.median(d[:, 0]) == pytest.approx(1.0, abs=0.03)
        assert np.median(d[:, 1]) == pytest.approx(0.5, abs=0.05)
    mat = ft.maturity()
    assert np.count_nonzero(mat == MATURITY_GREEN) > 80  # tracked 6 frames


def test_features_drifting_into_the_dead_zone_are_dropped():
    base = _texture(2)
    ft = FeatureTracker(W, H, SKY_ROW, GROUND_ROW, PRESETS["high"])
    ft.step(_shifted(base, 0, 0))
    ground_before = ft.pts[ft.region == REGION_GROUND].copy()
    # the scene moves up by 15 px: ground corners near GROUND_ROW enter the dead zone
    ft.step(_shifted(base, 0, -15))
    ground = ft.pts[ft.region == REGION_GROUND]
    sky = ft.pts[ft.region == REGION_SKY]
    assert np.all(ground[:, 1] >= GROUND_ROW) and np.all(sky[:, 1] < SKY_ROW)
    lost = np.count_nonzero(ground_before[:, 1] < GROUND_ROW + 15)
    assert lost > 0


def test_flat_noisy_sky_gives_no_corners():
    rng = np.random.default_rng(3)
    img = _shifted(_texture(4), 0, 0)
    img[:SKY_ROW] = np.clip(60 + rng.normal(0, 1.5, (SKY_ROW, W)), 0, 255).astype(np.uint8)
    ft = FeatureTracker(W, H, SKY_ROW, GROUND_ROW, PRESETS["high"])
    ft.step(img)
    assert np.count_nonzero(ft.region == REGION_SKY) == 0
    # the sky's unused share went to the ground
    assert ft.budgets()[1] > PRESETS["high"].max_corners * 0.9


def test_low_preset_finds_the_faint_night_road_texture():
    """Low's 20 px Harris block averages the night road's grain away; the small-block retry
    in starved ground cells finds it (simulated night frames, the preset's own budget)."""
    from app.core.simulate.scenarios import make_scenario

    sc = make_scenario("freeway-night", seconds=2, start_yaw_deg=0.0)  # the view it was tuned on
    frames = sc.iter_frames()
    frames = [next(frames) for _ in range(4)]
    sky, gr = sc.setup["sky_row"], sc.setup["ground_row"]
    counts = {}
    for small in (0, 5):
        preset = PRESETS["low"].with_overrides({"starved_block_size": small})
        ft = FeatureTracker(320, 240, sky, gr, preset)
        for f in frames:
            ft.step(f)
        counts[small] = int(np.count_nonzero(ft.region == REGION_GROUND))
    assert PRESETS["low"].starved_block_size == 5
    assert counts[0] < 0.35 * ft.budgets()[1]  # the dissertation's block alone: starved
    assert counts[5] > 2 * counts[0]
