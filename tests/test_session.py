"""JobRun: source -> tracker -> pass map -> recorder, with requests and events."""

from __future__ import annotations

import threading
import types

import numpy as np
import pytest

from app.core.camera import CameraModel
from app.core.errors import CameraError
from app.core.frames.sources import Frame, FrameSource, SourceEvent
from app.core.ground import ground_from_height_tilt
from app.core.jobs.session import JobRun, check_sizes
from app.core.passmap import PassMapConfig

W, H = 64, 48


def camera(w=W, h=H):
    return CameraModel.nominal(w, h, 36.0, 27.0)


def ground_for(cam):
    return ground_from_height_tilt(cam, 2.5, 20.0)


class ScriptedSource(FrameSource):
    """Frames and events in a given order; an int in the script means that many frames."""

    def __init__(self, script, size=(W, H), live=False):
        super().__init__()
        self.items = []
        n = 0
        for entry in script:
            if isinstance(entry, int):
                for _ in range(entry):
                    self.items.append(
                        Frame(n, n / 15.0, np.full((size[1], size[0]), n % 255, np.uint8))
                    )
                    n += 1
            else:
                self.items.append(entry)
        self.size = size
        self.fps = 15.0
        self.frame_count = n
        self.is_live = live
        self.description = "scripted"

    def _read(self, timeout_s):
        return self.items.pop(0) if self.items else None


class FakeTracker:
    """Drives straight ahead 0.1 m per frame; records preset changes."""

    def __init__(self, cam, ground, config):
        self.presets = []
        self.n = 0

    def process(self, image, time_s=None):
        self.n += 1
        y = 0.1 * self.n
        return types.SimpleNamespace(
            index=self.n - 1,
            time_s=time_s,
            x_m=0.0,
            y_m=y,
            heading_deg=0.0,
            distance_m=y,
            low_confidence=self.n % 10 == 0,
            frame=image,
        )

    def set_preset(self, name):
        self.presets.append(name)


class FakeRecorder:
    def __init__(self):
        self.frames = 0
        self.events = []
        self.grids = {}
        self.status = None

    def on_frame(self, result):
        self.frames += 1

    def on_event(self, kind, message=""):
        self.events.append(kind)

    def on_passmap(self, zone, grid, stats):
        self.grids[zone] = stats

    def close(self, status):
        self.status = status


def make_job(script, recorder=None, **kw):
    cam = camera()
    return JobRun(
        ScriptedSource(script),
        cam,
        ground_for(cam),
        None,
        PassMapConfig(),
        recorder=recorder,
        tracker_factory=FakeTracker,
        **kw,
    )


def test_frames_events_and_grid_reach_recorder():
    rec = FakeRecorder()
    script = [
        5,
        SourceEvent("lost", "gone"),
        SourceEvent("reconnected", "back"),
        5,
        SourceEvent("stalled", "quiet"),
        10,
    ]
    job = make_job(script, rec, grid_interval_s=0.0)
    updates = list(job.updates())
    assert rec.frames == 20
    assert rec.events == ["start", "camera_lost", "camera_back", "stalled", "stop"]
    assert rec.status == "complete"
    events = [u.event.kind for u in updates if u.event is not None]
    assert events == ["lost", "reconnected", "stalled"]
    final = updates[-1]
    assert final.final and final.grid is not None and final.frames_done == 20
    # 20 frames x 0.1 m straight: about 1.9 m x 2 m rolled once
    assert final.stats.area_rolled_m2 == pytest.approx(1.9 * 2.0, rel=0.15)
    assert job.summary.low_confidence_frames == 2
    assert job.summary.distance_m == pytest.approx(2.0)
    assert job.source.closed


def test_new_zone_pause_resume_and_preset_are_recorded():
    rec = FakeRecorder()
    job = make_job([40], rec)
    for u in job.updates():
        if u.result is not None and u.frames_done == 10:
            job.new_zone()
            job.set_preset("low")
        if u.result is not None and u.frames_done == 20:
            job.pause()
        if u.paused:
            job.resume()
    assert rec.events == ["start", "new_zone", "preset", "pause", "resume", "stop"]
    assert job.tracker.presets == ["low"]
    assert job.zone == 2 and u.zone == 2
    # zone 1 was stored with its 10 frames' map; zone 2 holds only the frames after the reset
    assert set(rec.grids) == {1, 2}
    assert rec.grids[2].area_rolled_m2 > 2 * rec.grids[1].area_rolled_m2
    assert u.stats.area_rolled_m2 == pytest.approx(rec.grids[2].area_rolled_m2)
    assert rec.frames == 40


def test_requests_from_another_thread():
    rec = FakeRecorder()
    job = make_job([200], rec)
    done = threading.Event()

    def poke():
        job.new_zone()
        done.set()

    t = threading.Thread(target=poke)
    t.start()
    t.join()
    list(job.updates())
    assert done.is_set() and rec.events.count("new_zone") == 1


def test_stop_and_consumer_close_give_stopped():
    rec = FakeRecorder()
    job = make_job([50], rec)
    for u in job.updates():
        if u.frames_done == 5:
            job.stop()
    assert rec.status == "stopped" and rec.frames == 5
    rec2 = FakeRecorder()
    job2 = make_job([50], rec2)
    gen = job2.updates()
    for _ in range(3):
        next(gen)
    gen.close()
    assert rec2.status == "stopped" and rec2.events[-1] == "stop"
    assert job2.source.closed


def test_tracker_failure_closes_recorder_failed():
    rec = FakeRecorder()

    class Broken(FakeTracker):
        def process(self, image, time_s=None):
            if self.n == 3:
                raise RuntimeError("boom")
            return super().process(image, time_s)

    cam = camera()
    job = JobRun(ScriptedSource([10]), cam, ground_for(cam), recorder=rec, tracker_factory=Broken)
    with pytest.raises(RuntimeError, match="boom"):
        list(job.updates())
    assert rec.status == "failed" and rec.frames == 3


def test_size_mismatch_is_clear_before_tracking():
    cam = camera(320, 240)
    rec = FakeRecorder()
    with pytest.raises(CameraError) as info:
        JobRun(
            ScriptedSource([3], size=(64, 48)),
            cam,
            ground_for(cam),
            recorder=rec,
            tracker_factory=FakeTracker,
        )
    assert "64x48" in str(info.value) and "320x240" in str(info.value)
    assert rec.status == "failed" and rec.frames == 0
    with pytest.raises(CameraError) as info:
        check_sizes(camera(640, 480), ground_for(cam), None)
    assert "640x480" in str(info.value) and "320x240" in str(info.value)


def test_size_checked_on_first_frame_of_a_source_of_unknown_size():
    cam = camera(320, 240)
    src = ScriptedSource([3], size=(64, 48))
    src.size = None  # a camera does not know before its first frame
    rec = FakeRecorder()
    job = JobRun(src, cam, ground_for(cam), recorder=rec, tracker_factory=FakeTracker)
    with pytest.raises(CameraError, match="64x48"):
        list(job.updates())
    assert rec.frames == 0 and rec.status == "failed"


def test_live_source_idle_gives_heartbeats():
    class Quiet(ScriptedSource):
        def _read(self, timeout_s):
            item = super()._read(timeout_s)
            return item

    src = Quiet([2, SourceEvent("idle", ""), SourceEvent("idle", ""), 2], live=True)
    cam = camera()
    rec = FakeRecorder()
    job = JobRun(src, cam, ground_for(cam), recorder=rec, tracker_factory=FakeTracker)
    updates = list(job.updates())
    heartbeats = [u for u in updates if u.result is None and u.event is None and not u.final]
    assert len(heartbeats) == 2
    assert "idle" not in rec.events


def test_keep_results_drops_images():
    job = make_job([5], keep_results=True)
    job.run()
    assert len(job.results) == 5 and all(r.frame is None for r in job.results)


# ----------------------------------------------------------------- the real engine
def test_real_tracker_on_a_short_simulated_clip(tmp_path):
    from app.core import simulate
    from app.core.evaluation.bench import load_job_inputs
    from app.core.evaluation.metrics import load_trajectory
    from app.core.frames.sources import open_source

    scenario = simulate.make_scenario("demo-night", seconds=6)
    folder = simulate.write_scenario(scenario, tmp_path / "clip")
    cam, ground, _setup, pm_config = load_job_inputs(folder)
    truth = load_trajectory(folder / "truth.csv")
    rec = FakeRecorder()
    from app.core.vo.tracker import TrackerConfig

    config = TrackerConfig(sky_row=ground.sky_row, ground_row=ground.ground_row)
    job = JobRun(
        open_source(folder / "video.avi"),
        cam,
        ground,
        config,
        pm_config,
        recorder=rec,
        keep_results=True,
    )
    last = None
    for u in job.updates():
        last = u
    assert rec.status == "complete" and rec.frames == len(truth)
    assert last.frames_done == len(truth)
    est = np.array([[r.x_m, r.y_m] for r in job.results])
    true_len = float(np.sum(np.hypot(np.diff(truth.x_m), np.diff(truth.y_m))))
    est_len = float(np.sum(np.hypot(*np.diff(est, axis=0).T)))
    assert true_len > 1.0
    # the engine's accuracy is tested (and benchmarked) on its own; here: the run is sane
    assert est_len == pytest.approx(true_len, rel=0.25)
    assert est[-1, 1] == pytest.approx(truth.y_m[-1], rel=0.25)
    assert np.max(np.abs(est[:, 0] - truth.x_m)) < 1.0
