"""The calibration form: load images, calibrate in the worker, remove a view, save and load."""

from __future__ import annotations

import cv2
import numpy as np
import pyqtgraph as pg
import pytest
from PySide6.QtCore import Qt

from app.core.calibration import PatternSpec
from app.core.camera import load_camera
from app.core.simulate.targets import TargetScene, render_views
from app.gui.calibration import form as calibration_form
from app.gui.calibration import results as calibration_results
from app.gui.context import AppContext

pg.setConfigOptions(imageAxisOrder="row-major")


@pytest.fixture(scope="module")
def image_files(tmp_path_factory):
    """Six heated-circle views plus one without the pattern, as PNG files."""
    folder = tmp_path_factory.mktemp("views")
    synth = render_views(PatternSpec("circles", 7, 6, 30.0), 6, TargetScene(seed=4), seed=4)
    paths = []
    for name, img in zip(synth.names, synth.images):
        cv2.imwrite(str(folder / name), img)
        paths.append(folder / name)
    empty = folder / "empty.png"
    cv2.imwrite(str(empty), np.full((480, 640), 45, np.uint8))
    paths.insert(2, empty)
    return paths


@pytest.fixture
def form(qtbot):
    opened = []
    ctx = AppContext(open_form=lambda name, **kw: opened.append(name))
    widget = calibration_form.create(ctx)
    qtbot.addWidget(widget)
    widget.opened = opened
    yield widget
    widget.shutdown()


def _wait_idle(qtbot, form, timeout=60000):
    qtbot.waitUntil(lambda: form.calib_worker is None, timeout=timeout)


def test_calibrate_in_worker_remove_view_save_load(qtbot, form, image_files, tmp_path):
    form.set_pattern("circles", 7, 6, 30.0)
    form.add_image_files(image_files)
    assert form.thumbs.count() == 7
    assert form.calibrate_button.isEnabled()

    qtbot.mouseClick(form.calibrate_button, Qt.MouseButton.LeftButton)
    assert form.calib_worker is not None  # the GUI thread is not blocked: the worker runs
    _wait_idle(qtbot, form)
    result = form.result
    assert result is not None
    assert result.views_used == 6 and result.skipped_views == ["empty.png"]
    # all seven views are listed; the skipped one says so
    assert form.results.table.rowCount() == 7
    texts = [form.results.table.item(r, 1).text() for r in range(7)]
    assert texts.count("no pattern") == 1
    assert "RMS" in form.results.summary.text() and "px" in form.results.summary.text()
    assert "use at least 10" in form.results.summary.text()
    # circle grids get the centre correction by default, and the panel says what it did
    assert form.ellipse.isChecked() and result.centre_method == "conic"
    assert "Centre correction (Distorted-conic centroid): RMS" in form.results.summary.text()
    assert (
        form.results.coverage_label.pixmap() is not None
        and not form.results.coverage_label.pixmap().isNull()
    )
    # the thumbnails got the detected pattern drawn: a found view is coloured, not grey
    icon = form.thumbs.item(0).icon().pixmap(64, 48).toImage()
    colours = {icon.pixelColor(x, y).name() for x in range(0, 64, 4) for y in range(0, 48, 4)}
    assert any(c[1:3] != c[3:5] or c[3:5] != c[5:7] for c in colours)

    # one click on "Remove" drops the view and recalibrates
    first = form.results.table.item(0, 0).text()
    form.results.cell_clicked(0, calibration_results.REMOVE_COLUMN)
    _wait_idle(qtbot, form)
    assert form.result.views_used == 5
    assert first not in form.result.view_names
    assert form.results.table.rowCount() == 6
    assert form.thumbs.count() == 6

    # display the undistorted view
    form.undistort.setChecked(True)
    assert "calibrated" in form.view_title.text()

    out = form.save_to(tmp_path / "cam.yaml")
    assert out is not None and form.ctx.settings.last_calibration == str(out)
    cam = load_camera(out)
    assert cam.extra["views_used"] == 5
    assert np.allclose(cam.camera_matrix, form.result.camera_matrix)

    form.clear_views()
    assert form.result is None and form.results.table.rowCount() == 0
    assert form.load_from(out) is not None
    assert "Loaded cam.yaml" in form.results.summary.text()
    form.ground_button.click()
    assert form.opened == ["homography"]


def test_too_few_views_and_mixed_sizes_do_not_crash(
    qtbot, form, image_files, tmp_path, monkeypatch
):
    shown = []
    monkeypatch.setattr(calibration_form, "show_error", lambda _p, title, msg: shown.append(msg))
    monkeypatch.setattr(
        calibration_form, "show_exception", lambda _p, title, exc: shown.append(str(exc))
    )
    form.set_pattern("circles", 7, 6, 30.0)
    form.add_image_files([image_files[0], image_files[2], image_files[1]])  # two views + empty
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((240, 320), np.uint8))
    form.add_image_files([small])
    assert form.thumbs.count() == 3
    assert any("small.png is 320x240" in m for m in shown)
    bad = tmp_path / "bad.png"
    bad.write_text("nope")
    form.add_image_files([bad])
    assert any("bad.png" in m for m in shown)
    form.calibrate_now()
    assert form.result is None
    assert any("at least 3" in m for m in shown)


def test_screenshot_state(qtbot, form):
    calibration_form.prepare_for_screenshot(form)
    assert form.result is not None
    assert form.result.views_used >= 10
    assert form.results.table.rowCount() == form.result.views_total


def test_bad_view_is_highlighted(qtbot, form):
    from app.core.calibration import CalibrationOptions, Detection, calibrate_detections
    from app.core.simulate.targets import random_poses

    pattern, scene = PatternSpec("circles", 7, 6, 30.0), TargetScene(seed=6)
    rng = np.random.default_rng(0)
    names, dets = [], []
    for i, (rvec, tvec) in enumerate(random_poses(pattern, scene, 8, seed=6)):
        pts, _ = cv2.projectPoints(
            pattern.object_points(), rvec, tvec, scene.camera_matrix, scene.distortion_coefficients
        )
        # view 3 fits worse (flagged, kept); view 5 far worse (left out by the solver)
        sigma = {3: 0.4, 5: 3.0}.get(i, 0.05)
        noisy = pts.reshape(-1, 2) + rng.normal(0, sigma, (42, 2))
        names.append(f"view_{i}.png")
        dets.append(Detection(names[-1], True, noisy.astype(np.float32)))
    result = calibrate_detections(dets, pattern, CalibrationOptions(), (640, 480))
    assert result.bad_views() == [names[3]]
    assert list(result.left_out) == [names[5]] and "does not fit" in result.left_out[names[5]]
    form._show_result(result)
    table = form.results.table
    rows = {table.item(r, 0).text(): r for r in range(table.rowCount())}
    assert len(rows) == 8  # every view is listed, the left-out one too
    red = {
        n
        for n, r in rows.items()
        if table.item(r, 0).background().color() == calibration_results.BAD_ROW
    }
    assert red == {names[3], names[5]}
    assert table.item(rows[names[5]], 1).text() == "left out"
    assert "does not fit" in table.item(rows[names[5]], calibration_results.NOTE_COLUMN).text()
    assert (
        table.item(rows[names[3]], calibration_results.NOTE_COLUMN).text().startswith("detection")
    )
    assert "fit much worse" in form.results.summary.text()


def test_video_live_view_and_grab(qtbot, form, image_files, tmp_path):
    path = tmp_path / "board.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (640, 480), False)
    if not writer.isOpened():
        pytest.skip("no MJPG writer in this OpenCV build")
    for p in image_files[:3]:
        for _ in range(3):
            writer.write(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE))
    writer.release()
    form.set_pattern("circles", 7, 6, 30.0)
    form.open_video(path)
    qtbot.waitUntil(lambda: form.live_frame is not None, timeout=10000)
    assert form.grab_button.isEnabled()
    # the live view searches for the pattern and says whether it sees it
    qtbot.waitUntil(lambda: "pattern seen" in form.view_title.text(), timeout=10000)
    form.grab_frame()
    assert len(form.views) == 1 and form.views[0].name.startswith("board.avi frame")
    qtbot.waitUntil(lambda: form.live_worker is None, timeout=15000)  # the video ends
    form._pick_video_frames()
    _wait_idle(qtbot, form)
    # frames with the pattern, one per board position (the empty view has none)
    assert len(form.views) == 1 + 2


def test_removing_views_below_three_clears_the_result(qtbot, form, image_files):
    form.set_pattern("circles", 7, 6, 30.0)
    form.add_image_files([image_files[0], image_files[1], image_files[3]])
    form.calibrate_now()
    assert form.result is not None and form.result.views_used == 3
    form.results.cell_clicked(0, calibration_results.REMOVE_COLUMN)
    assert form.calib_worker is None and form.result is None
    assert form.results.table.rowCount() == 0 and "Fewer than 3" in form.status.text()
    assert not form.save_button.isEnabled()


def test_missing_camera_is_reported_not_crashed(qtbot, form, monkeypatch):
    shown = []
    monkeypatch.setattr(
        calibration_form, "show_exception", lambda _p, title, exc: shown.append(str(exc))
    )
    form.camera_index.setValue(15)
    form.start_button.setChecked(True)
    qtbot.waitUntil(lambda: form.live_worker is None, timeout=15000)
    assert any("Could not open camera 15" in m for m in shown)
    assert not form.start_button.isChecked()
    assert not form.grab_button.isEnabled()


def test_high_rms_says_recalibrate_and_names_the_worst_views(qtbot, form):
    from app.core.calibration import CalibrationOptions, Detection, calibrate_detections
    from app.core.simulate.targets import random_poses

    pattern, scene = PatternSpec("circles", 7, 6, 30.0), TargetScene(seed=6)
    rng = np.random.default_rng(3)
    dets = []
    for i, (rvec, tvec) in enumerate(random_poses(pattern, scene, 6, seed=6)):
        pts, _ = cv2.projectPoints(
            pattern.object_points(), rvec, tvec, scene.camera_matrix, scene.distortion_coefficients
        )
        noisy = pts.reshape(-1, 2) + rng.normal(0, 2.2 if i == 1 else 1.3, (42, 2))
        dets.append(Detection(f"view_{i}.png", True, noisy.astype(np.float32)))
    result = calibrate_detections(dets, pattern, CalibrationOptions(), (640, 480))
    assert result.quality == "recalibrate"
    form._show_result(result)
    text = form.results.summary.text()
    assert "Recalibrate" in text and "Good" not in text
    assert "Worst views: view_1.png" in text
