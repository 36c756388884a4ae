"""The Qt-free progressive replay: the pass map at any replay time equals the map built from the
trajectory up to that sample; the end of a zone is the stored map; the playback clock."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.archive.records import Samples
from app.core.archive.replay import CHEAP_FORWARD_POSES, Replay
from app.core.archive.trajectories import synthetic_pattern
from app.core.passmap import PassMapConfig, passmap_from_trajectory


def _replay(zone_split: int | None = None) -> tuple[Replay, dict]:
    p = synthetic_pattern(pass_length_m=8.0, lanes=2, passes_per_lane=3)
    n = len(p["time_s"])
    zone = np.ones(n, dtype=np.int64)
    if zone_split is not None:
        zone[zone_split:] = 2
    samples = Samples(
        frame=np.arange(n),
        zone=zone,
        time_s=p["time_s"],
        x_m=p["x_m"],
        y_m=p["y_m"],
        heading_deg=p["heading_deg"],
        speed_m_s=np.full(n, 1.4),
        distance_m=np.zeros(n),
        n_features=np.full(n, 80),
        confidence=np.full(n, 0.9),
        low_confidence=np.zeros(n, dtype=bool),
    )
    config = PassMapConfig(cell_size_m=0.2)
    grids = {}
    for z in sorted(set(zone.tolist())):
        sel = zone == z
        grids[z] = passmap_from_trajectory(
            p["x_m"][sel], p["y_m"][sel], p["heading_deg"][sel], config
        ).grid()
    return Replay(samples, grids, config), p


def _so_far(p: dict, a: int, i: int) -> np.ndarray:
    pm = passmap_from_trajectory(
        p["x_m"][a : i + 1], p["y_m"][a : i + 1], p["heading_deg"][a : i + 1], PassMapConfig(0.2)
    )
    return pm.grid().counts


def test_progressive_map_matches_the_trajectory_so_far_forward_and_back():
    replay, p = _replay()
    n = len(replay)
    for i in (40, 41, 90, 200, 60, 10):  # forward, forward, forward, back, back
        np.testing.assert_array_equal(replay.grid_at(i).counts, _so_far(p, 0, i))
    # at the last sample: the stored final map itself
    assert replay.grid_at(n - 1) is replay.grids[1]
    # not progressive: the final map at any time
    assert replay.grid_at(50, progressive=False) is replay.grids[1]


def test_second_zone_starts_from_an_empty_map():
    replay, p = _replay(zone_split=150)
    assert replay.zone_first(2) == 150
    assert replay.at_zone_end(149) and not replay.at_zone_end(148)
    np.testing.assert_array_equal(replay.grid_at(200).counts, _so_far(p, 150, 200))
    assert replay.grid_at(149) is replay.grids[1]
    pose = replay.pose(200)
    assert (pose.zone, pose.zone_first, pose.frame) == (2, 150, 200)
    assert pose.x_m == pytest.approx(p["x_m"][200]) and pose.has_position
    assert pose.elapsed_s == pytest.approx(p["time_s"][200] - p["time_s"][0])


def test_which_moves_are_cheap():
    replay, _p = _replay()
    assert not replay.is_cheap(100)  # nothing built yet
    replay.grid_at(100)
    assert replay.is_cheap(101) and replay.is_cheap(100)
    assert not replay.is_cheap(99)  # back: the zone is rebuilt from its start
    assert (
        not replay.is_cheap(100 + CHEAP_FORWARD_POSES) or len(replay) <= 100 + CHEAP_FORWARD_POSES
    )
    assert replay.is_cheap(5, progressive=False)


def test_playback_clock():
    replay, p = _replay()
    t = p["time_s"]
    assert replay.index_after(10, 0.0) == 10
    # 2 s of wall time at x4: 8 s of recording later
    i = replay.index_after(10, 2.0, speed=4)
    assert t[i] <= t[10] + 8.0 < t[i + 1]
    assert replay.index_after(10, 1e6, speed=64) == len(replay) - 1
    assert replay.index_after(10, -5.0) == 10  # never before the start
