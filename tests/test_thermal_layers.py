"""Pass times, map layers and statistics on hand-made numbers."""

import numpy as np
import pytest

from app.core.passmap import PassMapConfig
from app.core.thermal.passes import pass_table_from_trajectory
from app.core.thermal.recorder import PassTemperatures, cell_layers, temperature_statistics


def test_pass_times_forward_and_back():
    # 1 m/s up y = 0..4 m, then back: a cell at y = 1 m is passed at t = 1 s and t = 7 s
    t = np.arange(0, 9.01, 0.25)
    y = np.where(t <= 4, t, 8 - t)
    table = pass_table_from_trajectory(
        t,
        np.zeros_like(t),
        y,
        np.zeros_like(t),
        PassMapConfig(cell_size_m=0.5, roller_width_m=1.0, jitter_m=0.0),
    )
    sel = (table.ix == 0) & (table.iy == 2)  # the cell centred at (0, 1 m)
    assert list(table.number[sel]) == [1, 2]
    assert table.time_s[sel] == pytest.approx([1.0, 7.0], abs=0.26)


def test_layers_and_statistics():
    # cell A: 3 passes 120, 95, 78 C; cell B: 2 passes 85, 82 C; cell C: no temperature
    res = PassTemperatures(
        x_m=np.array([0.0, 0.0, 0.0, 0.1, 0.1, 0.2]),
        y_m=np.zeros(6),
        number=np.array([1, 2, 3, 1, 2, 1]),
        time_s=np.arange(6.0),
        temp_c=np.array([120.0, 95.0, 78.0, 85.0, 82.0, np.nan]),
        flag=np.array(["ok"] * 5 + ["no_reading"], dtype=object),
        cessation_c=80.0,
        cell_size_m=0.1,
    )
    lay = cell_layers(res)
    assert list(lay.passes) == [3, 2, 1]
    assert lay.first_c[:2] == pytest.approx([120.0, 85.0])
    assert lay.last_c[:2] == pytest.approx([78.0, 82.0])
    assert list(lay.below_count) == [1, 0, 0]
    assert np.isnan(lay.first_c[2]) and lay.flag[2] == "no_reading"
    stats = temperature_statistics(res, required_passes=2)
    # A and B made 2 passes above 80 C; C none: 2 of 3 cells compacted above cessation
    assert stats["pct_area_compacted_above_cessation"] == pytest.approx(66.67)
    assert stats["pct_area_all_passes_above_cessation"] == pytest.approx(33.33)
    assert stats["passes_below_cessation"] == 1
    assert sum(b["passes"] for b in stats["histogram"]) == 5
