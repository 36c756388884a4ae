"""The live tracking form: a whole demo job through the GUI, and source faults on the way."""

from __future__ import annotations

import dataclasses
import threading
import time

import cv2
import numpy as np
import pyqtgraph as pg
import pytest
from PySide6.QtCore import Qt

from app.core.camera import CameraModel
from app.core.frames.sources import CameraSource
from app.core.ground import ground_from_height_tilt
from app.core.passmap import PassMapConfig, passmap_from_trajectory
from app.core.settings import Settings
from app.gui.context import AppContext
from app.gui.tracking.job_setup import JobSetup

pg.setConfigOptions(imageAxisOrder="row-major")

W, H = 320, 240


@pytest.fixture
def ctx() -> AppContext:
    return AppContext(settings=Settings(), screenshot_mode=True)


def _texture(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur((rng.random((4000, 420)) * 255).astype(np.uint8), (0, 0), 2.0)
    return cv2.normalize(tex, None, 0, 255, cv2.NORM_MINMAX)


class ScriptedCapture:
    """A fake camera: `frames` views of a texture sliding towards the camera, then a fault.

    fault "unplug": read() fails (the camera is gone); "freeze": read() blocks until `thaw`
    is set, then delivers again (a stalled driver).
    """

    def __init__(self, tex, start, frames, fault, thaw=None):
        self.tex, self.k, self.frames, self.fault, self.thaw = tex, start, frames, fault, thaw
        self.delivered = 0
        self.released = False

    def isOpened(self):  # noqa: N802 - OpenCV's name
        return not self.released

    def read(self):
        if self.delivered >= self.frames:
            if self.fault == "unplug":
                return False, None
            self.thaw.wait(10.0)
            self.fault = "none"
            self.frames += 10**6
        time.sleep(1 / 60)
        self.delivered += 1
        self.k += 1
        y = 3500 - 2 * self.k
        img = self.tex[y : y + H, 40 : 40 + W].copy()
        return True, cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)

    def get(self, prop):
        return 30.0 if prop == cv2.CAP_PROP_FPS else 0.0

    def set(self, prop, value):
        return True

    def release(self):
        self.released = True
        if self.thaw is not None:
            self.thaw.set()


def _setup() -> JobSetup:
    camera = CameraModel.nominal(W, H, 36.0, 27.0)
    return JobSetup(camera, ground_from_height_tilt(camera, 2.5, 20.0))


def _wait_finished(qtbot, form, timeout=120_000):
    qtbot.waitUntil(lambda: not form.running, timeout=timeout)
    assert form.error is None, form.error


def test_camera_lost_then_back_shows_state_and_the_job_continues(qtbot, ctx):
    from app.core.archive.store import Archive
    from app.gui.tracking.form import create

    tex = _texture()
    opened = []

    def factory(index, api):
        # first capture: 25 frames then unplugged; the reconnected one: 25 frames, unplugged
        # for good (the source then gives up and the job ends as complete)
        if len(opened) >= 2:
            return _Dead()
        cap = ScriptedCapture(tex, 30 * len(opened), 25, "unplug")
        opened.append(cap)
        return cap

    def source():
        return CameraSource(
            0,
            capture_factory=factory,
            reconnect_delays_s=(0.05,),
            give_up_after_s=0.5,
            stall_timeout_s=30,
        )

    form = create(ctx, source_factory=source, setup=_setup(), realtime=False)
    qtbot.addWidget(form)
    # the frames tracked when the first loss shows (polling for the state can miss it on a
    # busy machine and see the second, final loss instead)
    first_loss: list[tuple[int, str]] = []
    set_state = form._set_state

    def spy(state: str, text: str) -> None:
        if state == "lost" and not first_loss:
            first_loss.append((form.frames_done, text))
        set_state(state, text)

    form._set_state = spy
    form.show()
    form.start()
    qtbot.waitUntil(lambda: bool(first_loss), timeout=60_000)
    frames_before_loss, banner = first_loss[0]
    assert "Camera lost" in banner and "Reconnecting" in banner
    qtbot.waitUntil(lambda: any(k == "reconnected" for k, _ in form.events), timeout=60_000)
    _wait_finished(qtbot, form)

    kinds = [k for k, _ in form.events]
    assert kinds[:2] == ["lost", "reconnected"] and "ended" in kinds
    states = [s for s, _ in form.state_history]
    assert states.index("lost") < len(states) - 1
    assert any("Camera back" in text for _s, text in form.state_history)
    # frames of both connections were tracked (a live camera may drop stale frames)
    assert 0 < frames_before_loss < form.frames_done <= 50
    assert len(form.trajectory()) == form.frames_done
    assert form.state == "finished"

    # the run is in the archive with its fault events
    archive = Archive.open(ctx.settings.archive_file())
    try:
        (job,) = archive.list_jobs()
        assert job.status == "complete" and job.frames == form.frames_done
        events = [e.kind for e in archive.load_events(job)]
        assert "camera_lost" in events and "camera_back" in events
    finally:
        archive.close()


class _Dead:
    def isOpened(self):  # noqa: N802
        return False

    def read(self):
        return False, None

    def get(self, prop):
        return 0.0

    def set(self, prop, value):
        return False

    def release(self):
        pass


def test_stalled_source_shows_a_message_and_stop_ends_cleanly(qtbot, ctx):
    from app.core.archive.store import Archive
    from app.gui.tracking.form import create

    tex = _texture(1)
    thaw = threading.Event()
    caps = []

    def factory(index, api):
        cap = ScriptedCapture(tex, 0, 15, "freeze", thaw)
        caps.append(cap)
        return cap

    def source():
        return CameraSource(0, capture_factory=factory, stall_timeout_s=0.4)

    form = create(ctx, source_factory=source, setup=_setup(), realtime=False)
    qtbot.addWidget(form)
    form.show()
    form.start()
    qtbot.waitUntil(lambda: form.state == "stalled", timeout=60_000)
    assert "stalled" in form.banner.text() and "no frames" in form.banner.text()
    assert form.buttons["stop"].isEnabled()
    frames_at_stall = form.frames_done
    thaw.set()  # the driver recovers: frames flow again and the banner says so
    qtbot.waitUntil(lambda: form.frames_done > frames_at_stall + 5, timeout=60_000)
    qtbot.waitUntil(lambda: form.state == "running", timeout=10_000)
    form.set_units("imperial")
    form.refresh()
    assert form.readouts["distance"].text().endswith(" ft")
    assert form.readouts["speed"].text().endswith(" mph")
    assert form.coverage["area"].text().endswith(" ft²")
    form.stop()
    _wait_finished(qtbot, form)
    assert caps[0].released
    archive = Archive.open(ctx.settings.archive_file())
    try:
        (job,) = archive.list_jobs()
        assert job.status == "stopped"
        assert "stalled" in [e.kind for e in archive.load_events(job)]
    finally:
        archive.close()


def test_closing_the_window_mid_run_stops_the_worker(qtbot, ctx):
    from app.core.archive.store import Archive
    from app.gui.tracking.form import create

    tex = _texture(2)
    thaw = threading.Event()

    def source():
        return CameraSource(
            0, capture_factory=lambda i, a: ScriptedCapture(tex, 0, 10**6, "freeze", thaw)
        )

    form = create(ctx, source_factory=source, setup=_setup(), realtime=False)
    qtbot.addWidget(form)
    form.show()
    form.start()
    qtbot.waitUntil(lambda: form.frames_done >= 10, timeout=60_000)
    # dragging the region lines moves the running tracker's regions
    form.video.sky_line.setValue(70)
    form.video.ground_line.setValue(150)
    form.video.ground_line.sigPositionChangeFinished.emit(form.video.ground_line)  # drag ends
    qtbot.waitUntil(
        lambda: (
            form.last_result is not None
            and (form.last_result.sky_row, form.last_result.ground_row) == (70, 150)
        ),
        timeout=30_000,
    )
    # pause, resume and a new rolling zone
    qtbot.mouseClick(form.buttons["pause"], Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: form.state == "paused", timeout=30_000)
    assert form.buttons["pause"].text() == "Resume"
    paused_at = form.frames_done
    qtbot.wait(300)
    assert form.frames_done <= paused_at + 1  # at most the frame in flight
    qtbot.mouseClick(form.buttons["pause"], Qt.MouseButton.LeftButton)
    qtbot.waitUntil(
        lambda: form.state == "running" and form.frames_done > paused_at + 3, timeout=30_000
    )
    zone1_frames = len(form.trajectory(1))
    qtbot.mouseClick(form.buttons["new_zone"], Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: form.zone == 2 and len(form.trajectory(2)) >= 5, timeout=30_000)
    assert len(form.trajectory(1)) >= zone1_frames
    form.refresh()
    assert form.readouts["zone"].text() == "2"
    assert form.running
    form.close()  # waits for the worker: when close() returns, the run is over
    assert not form.running and form.worker is None
    archive = Archive.open(ctx.settings.archive_file())
    try:
        (job,) = archive.list_jobs()
        assert job.status == "stopped" and job.frames >= 10
    finally:
        archive.close()


def test_demo_job_map_statistics_equal_the_engines(qtbot, ctx):
    from app.gui.tracking.form import create

    form = create(ctx, max_frames=150, realtime=False)
    qtbot.addWidget(form)
    form.show()
    assert form.source_kind.currentData() == "demo"
    form.start()
    _wait_finished(qtbot, form, timeout=300_000)
    assert form.state == "finished", form.banner.text()
    assert form.frames_done == 150
    final = form.final_update
    assert final is not None and final.grid is not None

    # recompute the pass map from the frame results the form received
    traj = form.trajectory(final.zone)
    assert len(traj) == 150
    cfg = form.pm_config
    own = passmap_from_trajectory(traj[:, 0], traj[:, 1], traj[:, 2], cfg)
    mine, theirs = own.statistics(), final.stats
    assert theirs.cells_rolled > 0
    assert mine.histogram == theirs.histogram
    assert mine.area_rolled_m2 == pytest.approx(theirs.area_rolled_m2)
    assert np.array_equal(own.grid().counts, final.grid.counts)
    # ... and the form shows those numbers
    assert form.coverage["area"].text() == f"{theirs.area_rolled_m2:,.1f} m²"
    assert form.coverage["below"].text() == f"{theirs.pct_below:.1f} %"
    assert isinstance(cfg, PassMapConfig)
    assert form.map.cells.image is not None
    assert form.map.cells.image.shape[:2] == final.grid.counts.shape
    # a source of known length shows its progress: fraction, rate and time left
    assert form.progress.isVisibleTo(form) and form.progress.value() == 1000
    assert form.progress.format().startswith("100 % · ")
    assert form.progress.format().endswith("0:00 left")


def test_recorded_files_run_at_full_speed_unless_demo_pacing_is_asked(qtbot, ctx):
    from app.gui.tracking.form import create

    form = create(ctx)
    qtbot.addWidget(form)
    assert not form.realtime.isChecked()
    assert not form.progress.isVisibleTo(form)  # nothing to show before a run


def test_folder_recorder_keeps_the_job_without_the_archive(tmp_path):
    from app.core.jobs.output import FolderRecorder
    from app.core.passmap import load_passmap_csv

    @dataclasses.dataclass
    class R:
        index: int
        time_s: float
        x_m: float
        y_m: float
        heading_deg: float
        n_features: int = 50
        confidence: float = 1.0

    rec = FolderRecorder(tmp_path / "job", metadata={"required_passes": 4})
    pm = passmap_from_trajectory([0.05, 0.05], [0.05, 2.05], [0.0, 0.0])
    rec.on_event("start", "demo")
    for i in range(3):
        rec.on_frame(R(i, i / 15, 0.0, 0.1 * i, 0.0))
    rec.on_passmap(1, pm.grid(), pm.statistics())
    rec.close("stopped")
    lines = (tmp_path / "job" / "trajectory.csv").read_text().splitlines()
    assert lines[0].startswith("frame,time_s,x_m,y_m,heading_deg")
    assert len(lines) == 4 and lines[3].startswith("2,0.1333,0.0000,0.2000,0.000")
    back = load_passmap_csv(tmp_path / "job" / "passmap_zone1.csv")
    assert np.array_equal(back.counts, pm.grid().counts)
    assert (tmp_path / "job" / "passmap_zone1.png").is_file()
    assert '"status": "stopped"' in (tmp_path / "job" / "job.json").read_text()


def test_a_video_without_a_ground_plane_is_refused_with_directions(tmp_path):
    from app.core.errors import RollerPathError, SourceError
    from app.core.jobs.setup import open_job
    from app.gui.tracking.job_setup import RunRequest, SourceChoice, job_plan

    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 15, (W, H), False)
    for i in range(3):
        writer.write(np.full((H, W), 40 * i, np.uint8))
    writer.release()
    request = RunRequest(
        SourceChoice("video", str(video)),
        Settings(),
        PassMapConfig(),
        "auto",
        {},
        None,
        realtime=False,
        record=False,
    )
    with pytest.raises(RollerPathError, match="Ground Plane"):
        open_job(job_plan(request))
    with pytest.raises(SourceError, match="Choose a video file"):
        SourceChoice("video", "").spec()


def test_frames_that_do_not_fit_the_calibration_fail_with_a_message(qtbot, ctx):
    from app.gui.tracking.form import create

    tex = _texture(3)
    camera = CameraModel.nominal(640, 480, 36.0, 27.0)  # the frames are 320x240
    setup = JobSetup(camera, ground_from_height_tilt(camera, 2.5, 20.0))

    def source():
        return CameraSource(
            0, capture_factory=lambda i, a: ScriptedCapture(tex, 0, 10**6, "unplug")
        )

    form = create(ctx, source_factory=source, setup=setup, realtime=False)
    qtbot.addWidget(form)
    form.show()
    form.start()
    qtbot.waitUntil(lambda: not form.running, timeout=60_000)
    assert form.state == "failed"
    assert "320x240" in form.banner.text() and "640x480" in form.banner.text()
    assert form.buttons["start"].isEnabled() and not form.buttons["stop"].isEnabled()


def test_map_view_draws_cells_north_up_and_follows_the_roller(qtbot):
    from app.core.passmap import PassGrid, pass_colour
    from app.gui.widgets.map_view import MapView, legend_entries

    view = MapView()
    qtbot.addWidget(view)
    view.resize(500, 500)
    view.show()
    grid = PassGrid(np.array([[1, 0, 0], [0, 0, 4]], np.int32), -0.1, 0.3, 0.1)
    view.set_grid(grid)
    img = view.cells.image
    assert img.shape == (2, 3, 3)
    # ImageItem row 0 sits at the smallest y of the plot (the plot's y axis points up)
    assert tuple(img[0, 0]) == pass_colour(1, 4) and tuple(img[1, 2]) == pass_colour(4, 4)
    rect = view.cells.mapRectToParent(view.cells.boundingRect())
    assert (rect.left(), rect.top()) == pytest.approx((-0.15, 0.25))
    assert (rect.width(), rect.height()) == pytest.approx((0.3, 0.2))
    view.set_pose(100.0, 200.0, 30.0)
    (x0, x1), (y0, y1) = view.plot.getViewBox().viewRange()
    assert (x0 + x1) / 2 == pytest.approx(100.0, abs=0.5) and (y0 + y1) / 2 == pytest.approx(
        200.0, abs=0.5
    )
    view.fit()  # fitting the whole map ends follow mode
    assert not view.follow.isChecked()
    labels = [text for _c, text in legend_entries(4, 2)]
    assert labels == ["not rolled", "1", "2", "3", "4–6 target", "> 6 over-rolled"]
    view.set_units("imperial")
    assert "ft" in view.plot.getAxis("left").labelText


def test_video_view_shows_features_by_maturity_and_keeps_the_sky_above_the_ground(qtbot):
    from app.gui.widgets.video_view import VideoView

    view = VideoView()
    qtbot.addWidget(view)
    view.show()
    view.set_frame(np.full((H, W), 90, np.uint8))
    pts = np.array([[10, 20], [30, 40], [50, 60], [70, 80]], np.float32)
    view.set_features(pts, np.array([0, 2, 2, 1], np.uint8))
    assert [len(item.data) for item in view.features] == [1, 1, 2]  # red, yellow, green
    view.set_rows(60, 110)
    assert view.rows() == (60, 110)
    got = []
    view.rowsChanged.connect(lambda s, g: got.append((s, g)))
    view.sky_line.setValue(150)  # dragged below the ground line: the two swap
    view.sky_line.sigPositionChangeFinished.emit(view.sky_line)
    assert got == [(110, 150)] and view.rows() == (110, 150)


def test_tuned_preset_parameters_reach_the_tracker_before_and_during_the_run(qtbot, ctx):
    from app.gui.tracking.form import create

    tex = _texture(4)
    thaw = threading.Event()

    def source():
        return CameraSource(
            0, capture_factory=lambda i, a: ScriptedCapture(tex, 0, 10**6, "freeze", thaw)
        )

    form = create(ctx, source_factory=source, setup=_setup(), realtime=False, record=False)
    qtbot.addWidget(form)
    form.show()
    form.preset.setCurrentIndex(form.preset.findData("medium"))
    assert form.params["block_size"].isEnabled() and form.params["block_size"].value() == 10
    form.params["block_size"].setValue(7)
    assert form.overrides() == {"block_size": 7}
    form.start()
    qtbot.waitUntil(lambda: form.job is not None and form.frames_done >= 3, timeout=60_000)
    assert form.job.tracker.preset.block_size == 7
    form.params["max_corners"].setValue(150)  # mid-run edit, sent after a short pause
    qtbot.waitUntil(lambda: form.job.tracker.preset.max_corners == 150, timeout=30_000)
    assert form.job.tracker.preset.block_size == 7  # the earlier edit is kept
    form.preset.setCurrentIndex(form.preset.findData("auto"))
    assert not form.params["block_size"].isEnabled()
    qtbot.waitUntil(
        lambda: form.last_result is not None and form.last_result.preset == "auto", timeout=30_000
    )
    assert form.recorded_in == "not recorded"
    form.close()


def test_job_details_go_to_the_archive_before_and_after_a_run(qtbot, ctx):
    from app.core.archive.store import Archive
    from app.gui.tracking.form import create

    tex = _texture(5)
    opened = []

    def factory(index, api):
        if opened:
            return _Dead()
        opened.append(ScriptedCapture(tex, 0, 12, "unplug"))
        return opened[-1]

    def source():
        return CameraSource(
            0, capture_factory=factory, reconnect_delays_s=(0.05,), give_up_after_s=0.3
        )

    form = create(ctx, source_factory=source, setup=_setup(), realtime=False)
    qtbot.addWidget(form)
    form.show()
    form.details["operator"].setText("Ann")
    form.details["roller"].setText("CB-2")
    assert not form.recorded_at.isVisible()  # a camera: no recording time to ask
    assert not form.settings_panel.save_details.isEnabled()  # nothing recorded yet
    form.start()
    _wait_finished(qtbot, form)
    with Archive.open(ctx.settings.archive_file()) as arc:
        (job,) = arc.list_jobs()
        assert (job.operator, job.roller) == ("Ann", "CB-2")
    # corrected after the run
    form.details["operator"].setText("Bea")
    assert form.settings_panel.save_details.isEnabled()
    assert form.save_job_details()
    with Archive.open(ctx.settings.archive_file()) as arc:
        assert arc.get_job(job.name).operator == "Bea"


def test_a_video_source_asks_when_it_was_recorded_with_a_guess(qtbot, tmp_path):
    import os

    from app.gui.tracking.settings_panel import TrackingSettingsPanel

    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48), False)
    for i in range(30):  # 3 s of video
        writer.write(np.full((48, 64), i, np.uint8))
    writer.release()
    os.utime(video, (1_700_000_000, 1_700_000_000))
    panel = TrackingSettingsPanel(Settings())
    qtbot.addWidget(panel)
    panel.show()
    panel.set_video(str(video))
    assert panel.recorded_at.isVisible() and "guess" in panel.recorded_note.text().lower()
    details = panel.job_details()
    assert details["recorded_at"] == 1_700_000_000 - 3  # modification time minus its length
    assert details["recorded_at_guessed"] is True
    panel.recorded_at.setDateTime(panel.recorded_at.dateTime().addSecs(-3600))
    details = panel.job_details()
    assert details["recorded_at"] == 1_700_000_000 - 3 - 3600
    assert details["recorded_at_guessed"] is False
    panel.set_video(None)
    assert "recorded_at" not in panel.job_details()
