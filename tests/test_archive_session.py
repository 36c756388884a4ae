"""ArchiveRecorder as the Recorder of a JobRun: frames, zones, events, pass maps, final status."""

from __future__ import annotations

import types

import numpy as np
import pytest

from app.core.archive.store import Archive
from app.core.camera import CameraModel
from app.core.frames.sources import Frame, FrameSource, SourceEvent
from app.core.ground import ground_from_height_tilt
from app.core.jobs.session import JobRun
from app.core.passmap import PassMapConfig

W, H = 64, 48


class Scripted(FrameSource):
    def __init__(self, script):
        super().__init__()
        self.items, n = [], 0
        for entry in script:
            if isinstance(entry, int):
                for _ in range(entry):
                    self.items.append(Frame(n, n / 15.0, np.zeros((H, W), np.uint8)))
                    n += 1
            else:
                self.items.append(entry)
        self.size, self.fps, self.frame_count, self.description = (W, H), 15.0, n, "scripted"

    def _read(self, timeout_s):
        return self.items.pop(0) if self.items else None


class Straight:
    """0.1 m forward a frame with a slow left drift."""

    def __init__(self, cam, ground, config):
        self.n = 0

    def process(self, image, time_s=None):
        self.n += 1
        return types.SimpleNamespace(
            index=self.n - 1,
            time_s=time_s,
            x_m=-0.01 * self.n,
            y_m=0.1 * self.n,
            heading_deg=0.0,
            speed_m_s=1.5,
            distance_m=0.1 * self.n,
            n_features=50,
            confidence=0.9,
            low_confidence=False,
            status="ok",
            frame=image,
        )

    def set_preset(self, name):
        pass


def test_jobrun_records_zones_events_and_maps(tmp_path):
    cam = CameraModel.nominal(W, H, 36.0, 27.0)
    db = tmp_path / "jobs.sqlite"
    with Archive.open(db) as archive:
        rec = archive.start_job("run", roller_width_m=2.0, required_passes=4, cell_size_m=0.1)
    job = JobRun(
        Scripted([15, SourceEvent("lost", "cable"), SourceEvent("reconnected", "ok"), 25]),
        cam,
        ground_from_height_tilt(cam, 2.5, 20.0),
        None,
        PassMapConfig(),
        recorder=rec,
        tracker_factory=Straight,
    )
    for u in job.updates():
        if u.result is not None and u.frames_done == 20:
            job.new_zone()
    final_grid = job.passmap.grid()

    with Archive.open(db) as archive:
        info = archive.get_job("run")
        assert info.status == "complete" and info.frames == 40
        assert info.distance_m == 4.0
        s = archive.load_samples(info)
        np.testing.assert_array_equal(s.frame, np.arange(40))
        # the zone request after the 20th frame is applied before the next: 20 frames in each zone
        np.testing.assert_array_equal(s.zone, [1] * 20 + [2] * 20)
        kinds = [e.kind for e in archive.load_events(info)]
        assert kinds == ["start", "camera_lost", "camera_back", "new_zone", "stop"]
        grids = archive.load_grids(info)
        assert set(grids) == {1, 2}
        np.testing.assert_array_equal(grids[2].counts, final_grid.counts)
        assert grids[1].counts.max() == 1  # one forward pass
        stats = archive.load_stats(info)
        assert stats[2]["cells_rolled"] == int(np.count_nonzero(final_grid.counts))


class CtrlC(Scripted):
    """Ctrl-C arrives while the 11th frame is read (or a realtime run waits for it)."""

    def _read(self, timeout_s):
        if len(self.items) == self.frame_count - 10:
            raise KeyboardInterrupt
        return super()._read(timeout_s)


def test_ctrl_c_in_a_run_records_the_job_as_stopped_not_failed(tmp_path):
    cam = CameraModel.nominal(W, H, 36.0, 27.0)
    db = tmp_path / "jobs.sqlite"
    with Archive.open(db) as archive:
        rec = archive.start_job("run")
    job = JobRun(
        CtrlC([30]),
        cam,
        ground_from_height_tilt(cam, 2.5, 20.0),
        None,
        PassMapConfig(),
        recorder=rec,
        tracker_factory=Straight,
    )
    with pytest.raises(KeyboardInterrupt):
        for _u in job.updates():
            pass
    assert job.summary.status == "stopped"
    with Archive.open(db) as archive:
        info = archive.get_job("run")
        assert info.status == "stopped" and info.frames == 10
        assert [e.kind for e in archive.load_events(info)][-1] == "stop"
