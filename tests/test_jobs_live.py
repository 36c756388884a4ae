"""LiveRun: the live run's state as the tracking form shows it, applied update by update."""

from __future__ import annotations

import types

import numpy as np

from app.core.jobs.live import LiveRun, PoseTrack
from app.core.passmap import passmap_from_trajectory


def update(
    zone=1, result=None, event=None, grid=None, paused=False, final=False, done=0, total=None
):
    pm = passmap_from_trajectory([0.0, 0.0], [0.0, 1.0], [0.0, 0.0])
    return types.SimpleNamespace(
        zone=zone,
        result=result,
        event=event,
        grid=grid,
        paused=paused,
        final=final,
        frames_done=done,
        frames_total=total,
        fps=15.0,
        stats=pm.statistics(),
    )


def result(i, image=None):
    return types.SimpleNamespace(
        index=i, x_m=0.1 * i, y_m=0.2 * i, heading_deg=1.0 * i, distance_m=0.5 * i, frame=image
    )


def test_results_grow_the_zone_path_and_keep_the_newest_image():
    live = LiveRun()
    img = np.zeros((4, 4), np.uint8)
    for i in range(3):
        change = live.apply(update(result=result(i, img if i == 1 else None), done=i + 1, total=10))
        assert change.result and not change.new_zone
    assert live.frames_done == 3 and live.fraction_done == 0.3
    assert live.last_result.index == 2 and live.last_frame_result.index == 1
    np.testing.assert_allclose(live.trajectory()[:, 1], [0.0, 0.2, 0.4])
    assert live.distance_m == 1.0


def test_a_new_zone_starts_a_fresh_path_and_drops_the_old_grid():
    live = LiveRun()
    grid = object()
    live.apply(update(result=result(0), grid=grid))
    assert live.last_grid is grid
    change = live.apply(update(zone=2, result=result(1)))
    assert change.new_zone and live.zone == 2 and live.last_grid is None
    assert len(live.trajectory(1)) == 1 and len(live.trajectory()) == 1
    assert live.trajectory(3).shape == (0, 3)


def test_pause_resume_events_and_the_final_update():
    live = LiveRun()
    assert live.apply(update(paused=True)).paused is True
    assert live.apply(update(paused=True)).paused is None  # no change
    assert live.apply(update(paused=False)).paused is False
    ev = types.SimpleNamespace(kind="lost", message="unplugged")
    assert live.apply(update(event=ev)).event is ev
    assert live.events == [("lost", "unplugged")]
    last = update(final=True, done=7)
    assert live.apply(last).final and live.final_update is last
    assert live.fraction_done is None  # no total known


def test_pose_track_grows_past_its_buffer():
    track = PoseTrack()
    for i in range(3000):
        track.append(i, -i, 0.5)
    arr = track.array()
    assert len(track) == 3000 and arr.shape == (3000, 3) and arr[-1, 0] == 2999


def test_progress_text_gives_the_fraction_rate_and_time_left():
    live = LiveRun()
    live.apply(update(done=300, total=1200))  # at 15 frames/s: 900 frames are 60 s
    assert live.fraction_done == 0.25
    assert live.seconds_left == 60.0
    assert live.progress_text() == "25 % · 15 frames/s · 1:00 left"
    live.apply(update(done=10, total=None))  # a camera: no end, no time left
    assert live.seconds_left is None
    assert live.progress_text() == "10 frames · 15 frames/s"
    live.apply(update(done=0, total=18000 * 15))
    assert live.progress_text().endswith("5:00:00 left")
