"""The one job set-up (JobPlan -> open_job): what it picks, what it refuses, what it closes."""

from __future__ import annotations

import json
import types

import cv2
import numpy as np
import pytest

from app.core.camera import load_camera
from app.core.errors import CameraError, RollerPathError
from app.core.frames.base import Frame, FrameSource
from app.core.ground import ground_from_height_tilt, save_ground
from app.core.jobs.setup import JobPlan, open_job, resolve_job
from app.core.paths import default_calibration_file
from app.core.settings import Settings


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    from app.core import simulate

    folder = tmp_path_factory.mktemp("scene") / "clip"
    return simulate.write_scenario(simulate.make_scenario("demo-night", seconds=1.5), folder)


def tiny_video(path, size=(320, 240), n=4):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, size, False)
    for i in range(n):
        writer.write(np.full((size[1], size[0]), 30 * i, np.uint8))
    writer.release()
    return path


class Script(FrameSource):
    def __init__(self, n, size=(320, 240)):
        super().__init__()
        self.size, self.frame_count, self.description = size, n, "script"
        self.frames_left = n
        self.i = 0

    def _read(self, timeout_s):
        if self.i >= self.frames_left:
            return None
        self.i += 1
        return Frame(
            self.i - 1, (self.i - 1) / 15, np.zeros((self.size[1], self.size[0]), np.uint8)
        )


class RegionTracker:
    """Moves 0.1 m a frame; records region requests; Ctrl-C on a chosen frame."""

    def __init__(self, cam, ground, config, interrupt_at=None):
        self.config, self.n, self.regions, self.interrupt_at = config, 0, [], interrupt_at

    def process(self, image, time_s=None):
        if self.n == self.interrupt_at:
            raise KeyboardInterrupt
        self.n += 1
        return types.SimpleNamespace(
            index=self.n - 1,
            time_s=time_s,
            x_m=0.0,
            y_m=0.1 * self.n,
            heading_deg=0.0,
            distance_m=0.1 * self.n,
            low_confidence=False,
            frame=image,
        )

    def set_regions(self, sky, ground):
        self.regions.append((sky, ground))

    def set_preset(self, p):
        pass


class Rec:
    def __init__(self):
        self.frames, self.events, self.status = 0, [], None

    def on_frame(self, r):
        self.frames += 1

    def on_event(self, kind, message=""):
        self.events.append((kind, message))

    def on_passmap(self, zone, grid, stats):
        pass

    def close(self, status):
        self.status = status


def test_a_simulator_folder_brings_its_calibration_ground_and_roller(scene):
    setup = json.loads((scene / "setup.json").read_text())
    inputs = resolve_job(JobPlan(source=str(scene), settings=Settings(roller_width_m=1.0)))
    try:
        assert inputs.calibration_file == scene / "calibration.yaml"
        assert inputs.ground_source.startswith("built from")
        assert (
            inputs.passmap_config.roller_width_m == setup["roller_width_m"]
        )  # setup beats settings
        assert inputs.sky_row == int(inputs.ground.sky_row)
        assert inputs.scene_folder == scene
    finally:
        inputs.source.close()
    # what the plan says beats the setup
    inputs = resolve_job(JobPlan(source=str(scene), roller_width_m=1.7, required_passes=6))
    inputs.source.close()
    assert inputs.passmap_config.roller_width_m == 1.7
    assert inputs.passmap_config.required_passes == 6


def test_a_missing_last_calibration_is_said_and_the_default_used(tmp_path):
    cam = load_camera(default_calibration_file())
    hom = save_ground(ground_from_height_tilt(cam, 2.5, 10.0), tmp_path / "h.yaml")
    video = tiny_video(tmp_path / "clip.avi")
    settings = Settings(last_calibration=str(tmp_path / "gone.yaml"))
    inputs = resolve_job(JobPlan(source=str(video), settings=settings, homography=hom))
    inputs.source.close()
    assert inputs.calibration_file == default_calibration_file()
    assert any("gone.yaml no longer exists" in w for w in inputs.warnings)


def test_without_a_ground_plane_the_plan_hint_is_given_and_the_source_closed(tmp_path):
    video = tiny_video(tmp_path / "clip.avi")
    source = Script(3)
    with pytest.raises(RollerPathError, match="make one first"):
        resolve_job(JobPlan(source=source, no_homography_hint="make one first"))
    assert source.closed
    # the forms may fall back to the last homography of the settings
    cam = load_camera(default_calibration_file())
    hom = save_ground(ground_from_height_tilt(cam, 2.5, 10.0), tmp_path / "h.yaml")
    settings = Settings(last_homography=str(hom))
    inputs = resolve_job(JobPlan(source=str(video), settings=settings, use_last_homography=True))
    inputs.source.close()
    assert inputs.homography_file == hom
    with pytest.raises(RollerPathError):
        resolve_job(JobPlan(source=str(video), settings=settings))  # the CLI does not


def test_rows_and_sizes_are_checked_before_anything_is_recorded(tmp_path):
    cam = load_camera(default_calibration_file())
    ground = ground_from_height_tilt(cam, 2.5, 10.0)
    with pytest.raises(RollerPathError, match="0 < sky row <= ground row < 240"):
        resolve_job(
            JobPlan(source=Script(2), camera=cam, ground=ground, sky_row=200, ground_row=100)
        )
    small = Script(2, size=(64, 48))
    with pytest.raises(CameraError, match="64x48"):
        open_job(JobPlan(source=small, camera=cam, ground=ground))
    assert small.closed


def test_the_roller_profile_of_the_settings_reaches_the_tracker():
    cam = load_camera(default_calibration_file())
    ground = ground_from_height_tilt(cam, 2.5, 10.0)
    settings = Settings(roller_max_speed_kmh=18.0, roller_max_turn_rate_dps=25.0)
    inputs = resolve_job(JobPlan(source=Script(1), settings=settings, camera=cam, ground=ground))
    inputs.source.close()
    assert inputs.tracker_config.max_speed_mps == pytest.approx(5.0)
    assert inputs.tracker_config.max_turn_rate_dps == 25.0


@pytest.mark.parametrize("preset", ["auto", "medium"])
def test_tuned_parameters_reach_the_tracker_and_auto_stays_auto(preset):
    cam = load_camera(default_calibration_file())
    ground = ground_from_height_tilt(cam, 2.5, 10.0)
    job = open_job(
        JobPlan(
            source=Script(3),
            camera=cam,
            ground=ground,
            preset=preset,
            overrides={"block_size": 7, "off_plane_check": False},
        )
    )
    for _ in job.updates():
        pass
    assert job.tracker.preset_name == preset  # auto keeps adapting on high's parameters
    assert job.tracker.preset.block_size == 7 and not job.tracker.preset.off_plane_check
    with pytest.raises(RollerPathError, match="lk_windw"):
        open_job(JobPlan(source=Script(3), camera=cam, ground=ground, overrides={"lk_windw": 5}))


def test_set_regions_reaches_the_tracker_between_frames():
    cam = load_camera(default_calibration_file())
    ground = ground_from_height_tilt(cam, 2.5, 10.0)
    trackers = []

    def factory(c, g, cfg):
        trackers.append(RegionTracker(c, g, cfg))
        return trackers[-1]

    rec = Rec()
    job = open_job(
        JobPlan(
            source=Script(6), camera=cam, ground=ground, recorders=[rec], tracker_factory=factory
        )
    )
    for u in job.updates():
        if u.frames_done == 2:
            job.set_regions(50, 120)
    assert trackers[0].regions == [(50, 120)]
    assert ("regions", "sky row 50, ground row 120") in rec.events
    assert rec.status == "complete" and rec.frames == 6


def test_ctrl_c_inside_a_frame_records_stopped_not_failed():
    """Regression (issue 17): Ctrl-C while a frame was tracked recorded the job as failed."""
    cam = load_camera(default_calibration_file())
    ground = ground_from_height_tilt(cam, 2.5, 10.0)
    rec = Rec()
    job = open_job(
        JobPlan(
            source=Script(10),
            camera=cam,
            ground=ground,
            recorders=[rec],
            tracker_factory=lambda c, g, cfg: RegionTracker(c, g, cfg, interrupt_at=4),
        )
    )
    with pytest.raises(KeyboardInterrupt):
        for _ in job.updates():
            pass
    assert rec.status == "stopped" and rec.frames == 4
    assert job.summary.status == "stopped"


def test_an_archive_job_gets_the_set_up_and_the_details(scene, tmp_path):
    from app.core.archive.store import Archive

    db = tmp_path / "jobs.rollerpath"
    plan = JobPlan(
        source=str(scene),
        archive=db,
        job_name="lot 7",
        max_frames=5,
        details={"operator": "Ann", "roller": "CB-2", "project": "A14"},
    )
    job = open_job(plan)
    assert job.recorded_in == "archive job “lot 7”"
    summary = job.run()
    assert summary.status == "complete" and summary.frames == 5
    with Archive.open(db) as arc:
        info = arc.get_job("lot 7")
        assert info.status == "complete" and info.frames == 5
        assert info.operator == "Ann" and info.roller == "CB-2"
        assert "demo-night" in (info.site or "")  # the scenario names the site
        assert "camera_matrix" in info.calibration  # a snapshot of the file, not its name
