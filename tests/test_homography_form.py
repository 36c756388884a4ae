"""The ground-plane form driven like a user: picks (clicked and set), compute, errors that keep
the picks, save / load, units, and the top-down preview of a simulated road."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
import pytest
from PySide6.QtCore import QPointF, Qt

from app.core.ground import ground_from_picks, load_ground
from app.gui.context import AppContext
from app.gui.ground.form import HomographyForm, synthetic_road_frame

pg.setConfigOptions(imageAxisOrder="row-major")


@pytest.fixture
def form(qtbot):
    ctx = AppContext(screenshot_mode=True)  # errors go to the status line, no modal boxes
    w = HomographyForm(ctx)
    qtbot.addWidget(w)
    w.resize(1280, 780)
    w.show()
    qtbot.waitExposed(w)
    return w


@pytest.fixture
def scene():
    return synthetic_road_frame()


def _load_scene(form, scene):
    frame, camera, setup = scene
    form.set_camera(camera, "test camera")
    form.set_frame(frame)
    for key, spin in (
        ("lane_width_m", form.lane_width),
        ("d1_m", form.d1),
        ("d2_m", form.d2),
        ("d3_m", form.d3),
    ):
        spin.set_metres(setup[key])
    return frame, camera, setup


def test_compute_from_set_picks(form, scene):
    frame, camera, setup = _load_scene(form, scene)
    form.set_picks(setup["points_px"])
    plane = form.compute()
    assert plane is not None and form.last_error is None
    expected = ground_from_picks(camera, setup["points_px"], 3.6, 1.2, 8.0, 10.0)
    assert np.allclose(plane.homography, expected.homography, atol=1e-9)
    # overlays and preview exist and agree with the plane
    assert form.canvas.sky_row == plane.sky_row and form.canvas.ground_row == plane.ground_row
    assert form.top_down.view is not None
    assert "Horizon" in form.result.text()
    assert form.save_button.isEnabled()


def test_clicking_places_picks_in_order(form, qtbot, scene):
    frame, camera, setup = _load_scene(form, scene)
    for u, v in setup["points_px"]:
        pos = form.canvas.image_to_widget(u, v)
        qtbot.mouseClick(form.canvas, Qt.MouseButton.LeftButton, pos=pos.toPoint())
    picks = form.picks()
    assert picks.shape == (4, 2)
    # a click lands within a display pixel of the target (the canvas scale is > 1)
    assert np.abs(picks - np.asarray(setup["points_px"])).max() < 1.0
    assert form.compute() is not None


def test_drag_refines_a_handle(form, qtbot, scene):
    frame, camera, setup = _load_scene(form, scene)
    form.set_picks(setup["points_px"])
    u, v = setup["points_px"][2]
    start = form.canvas.image_to_widget(u, v).toPoint()
    end = form.canvas.image_to_widget(u + 5, v + 3).toPoint()
    qtbot.mousePress(form.canvas, Qt.MouseButton.LeftButton, pos=start)
    from PySide6.QtGui import QMouseEvent

    move = QMouseEvent(
        QMouseEvent.Type.MouseMove,
        QPointF(end),
        QPointF(form.canvas.mapToGlobal(end)),
        Qt.MouseButton.NoButton,
        Qt.MouseButton.LeftButton,
        Qt.KeyboardModifier.NoModifier,
    )
    form.canvas.mouseMoveEvent(move)
    qtbot.mouseRelease(form.canvas, Qt.MouseButton.LeftButton, pos=end)
    moved = form.picks()[2]
    assert np.hypot(moved[0] - (u + 5), moved[1] - (v + 3)) < 1.0
    assert form.magnifier.canvas.focus is not None
    # keyboard nudge of the selected handle: Shift+Right = 0.1 px
    before = form.picks()[2].copy()
    qtbot.keyClick(form.canvas, Qt.Key.Key_Right, Qt.KeyboardModifier.ShiftModifier)
    assert form.picks()[2][0] == pytest.approx(before[0] + 0.1)


def test_bad_picks_error_and_picks_kept(form, scene):
    frame, camera, setup = _load_scene(form, scene)
    crossing = np.asarray(setup["points_px"])[[0, 1, 3, 2]]
    form.set_picks(crossing)
    assert form.compute() is None
    assert "cross" in form.last_error
    assert "cross" in form.status.text()
    assert np.allclose(form.picks(), crossing)  # kept for correction
    assert form.plane is None and not form.save_button.isEnabled()
    # too few picks
    form.set_picks(crossing[:2])
    assert form.compute() is None
    assert "FR, FL" in form.last_error
    # a bad distance
    form.set_picks(setup["points_px"])
    form.d3.set_metres(0.0)
    assert form.compute() is None
    assert "d3" in form.last_error
    assert np.allclose(form.picks(), setup["points_px"])


def test_wrong_frame_size_refused(form, scene):
    frame, camera, setup = _load_scene(form, scene)
    form.set_frame(np.zeros((480, 640), np.uint8))
    assert "640x480" in form.last_error
    form.set_picks(setup["points_px"])
    assert form.compute() is None
    assert "640x480" in form.last_error


def test_save_load_round_trip(form, qtbot, scene, tmp_path):
    frame, camera, setup = _load_scene(form, scene)
    form.set_picks(setup["points_px"])
    plane = form.compute()
    out = form.save_to(tmp_path / "site.yaml")
    assert out is not None and out.is_file()
    assert form.ctx.settings.last_homography == str(out)
    assert np.allclose(load_ground(out).homography, plane.homography)

    other = HomographyForm(AppContext(screenshot_mode=True))
    qtbot.addWidget(other)
    other.set_camera(camera, "test camera")
    loaded = other.load_from(out)
    assert loaded is not None
    assert np.allclose(other.picks(), setup["points_px"])
    assert other.lane_width.metres() == pytest.approx(3.6)
    assert other.d2.metres() == pytest.approx(8.0)
    assert np.allclose(other.plane.homography, plane.homography)
    # a broken file: a message, the form keeps working
    bad = tmp_path / "bad.yaml"
    bad.write_text("%YAML:1.0\nnothing: 1\n")
    assert other.load_from(bad) is None
    assert "not a ground-plane file" in other.last_error
    assert np.allclose(other.plane.homography, plane.homography)


def test_geometric_tab(form, scene):
    frame, camera, setup = _load_scene(form, scene)
    form.tabs.setCurrentIndex(1)
    form.height_spin.set_metres(2.8)
    form.tilt.setValue(9.0)
    plane = form.compute()
    assert plane is not None and plane.inputs.mode == "geometric"
    # the height box does not hide the widget's own height() (it once shadowed it)
    assert isinstance(form.height(), int) and form.height_spin.metres() == pytest.approx(2.8)
    form.tabs.setCurrentIndex(0)
    form.set_picks(setup["points_px"])
    picks = form.compute()
    grid = np.array([[u, v] for v in range(picks.ground_row, 240, 10) for u in range(0, 320, 40)])
    diff = np.hypot(*(picks.to_ground(grid) - plane.to_ground(grid)).T)
    assert diff.max() < 0.02


def test_imperial_units_store_metres(qtbot, scene):
    ctx = AppContext(screenshot_mode=True)
    ctx.settings.units = "imperial"
    w = HomographyForm(ctx)
    qtbot.addWidget(w)
    assert w.lane_width.suffix() == " ft"
    w.lane_width.setValue(12.0)
    assert w.lane_width.metres() == pytest.approx(12 * 0.3048)
    # metres set from a file or a scene stay exact although feet are shown rounded
    w.d1.set_metres(0.9)
    assert w.d1.text().endswith("ft") and w.d1.metres() == 0.9


def test_top_down_preview_has_parallel_edges(form, scene):
    """The warped synthetic road: the two bright painted edges stay at the same columns."""
    frame, camera, setup = _load_scene(form, scene)
    form.set_picks(setup["points_px"])
    form.compute()
    view = form.top_down.view
    img = view.image.astype(float)
    cols = []
    for y in (9.0, 12.0, 16.0):
        row = int(round((view.y_max_m - y) * view.px_per_m))
        line = img[row]
        expect = view.to_view(np.array([[-1.2, y], [2.4, y]]))[:, 0]
        found = []
        for c in expect:
            lo, hi = int(c - 0.5 * view.px_per_m), int(c + 0.5 * view.px_per_m)
            found.append(lo + int(np.argmax(line[lo:hi])))
        cols.append(found)
    cols = np.array(cols, dtype=float)
    # edges are vertical (parallel) within 2 view pixels and the lane is W wide
    assert np.ptp(cols[:, 0]) <= 2 and np.ptp(cols[:, 1]) <= 2
    width_m = (cols[:, 1] - cols[:, 0]).mean() / view.px_per_m
    assert width_m == pytest.approx(3.6, abs=0.1)


def test_screenshot_state(qtbot):
    from app.gui.ground import form as homography_form

    ctx = AppContext(screenshot_mode=True)
    w = homography_form.create(ctx)
    qtbot.addWidget(w)
    w.show()
    homography_form.prepare_for_screenshot(w)
    assert w.plane is not None and w.top_down.view is not None
    assert len(w.picks()) == 4


def test_video_start_and_grab(form, qtbot, tmp_path, scene):
    import cv2

    frame, camera, setup = scene
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, (320, 240), False)
    assert writer.isOpened()
    for k in range(20):
        writer.write(np.roll(frame, k, axis=1))
    writer.release()
    form.source_kind.setCurrentText("Video")
    form.source_path.setText(str(path))
    form.start_or_stop()
    assert form.start_button.text() == "Stop"
    qtbot.waitUntil(lambda: form.frame is not None, timeout=5000)
    form.grab_frame()
    assert form.worker is None
    assert form.frame.shape == (240, 320)
    assert form.last_error is None
    # a missing video: a message, no crash, no thread left
    form.source_path.setText(str(tmp_path / "missing.avi"))
    form.start_or_stop()
    qtbot.waitUntil(lambda: form.worker is None, timeout=5000)
    assert "does not exist" in form.last_error


def test_simulated_scene_preview_edges_parallel(form):
    """The screenshot's scene: the simulator's mat edges come out straight, parallel and W
    apart in the top-down view (found as the strongest brightness step near each edge)."""
    sim = pytest.importorskip("app.core.simulate")
    if not hasattr(sim, "make_scenario"):
        pytest.skip("the simulator is not complete yet")
    form.load_demo_scene()
    assert form.compute() is not None
    view, inp = form.top_down.view, form.plane.inputs
    assert inp.mode == "picks"
    step = np.abs(np.diff(view.image.astype(float), axis=1))
    edges_m = []
    for y in (10.0, 13.0, 16.0, 19.0, 22.0):
        row = int(round((view.y_max_m - y) * view.px_per_m))
        found = []
        for x in (-inp.d1_m, inp.lane_width_m - inp.d1_m):
            c = view.to_view(np.array([[x, y]]))[0, 0]
            lo, hi = int(c - 0.5 * view.px_per_m), int(c + 0.5 * view.px_per_m)
            # average a few view rows: one row's strongest step is at the mercy of sensor noise
            profile = step[row - 3 : row + 4, lo:hi].mean(axis=0)
            found.append((lo + np.argmax(profile) + 0.5) / view.px_per_m + view.x_min_m)
        edges_m.append(found)
    edges_m = np.array(edges_m)
    truth = np.array([-inp.d1_m, inp.lane_width_m - inp.d1_m])
    assert np.abs(edges_m - truth).max() < 0.06  # two view pixels
    assert np.ptp(edges_m[:, 0]) < 0.06 and np.ptp(edges_m[:, 1]) < 0.06


def test_snap_to_edges_button(form):
    sim = pytest.importorskip("app.core.simulate")
    if not hasattr(sim, "make_scenario"):
        pytest.skip("the simulator is not complete yet")
    form.load_demo_scene()
    true = form.picks().copy()
    form.set_picks(true + np.array([[1.5, 0.0], [-1.5, 0.0], [1.5, 0.0], [-1.5, 0.0]]))
    assert form.snap_button.isEnabled()
    assert form.snap_to_edges()
    cam = form.camera
    und_true, und = cam.undistort_points(true), cam.undistort_points(form.picks())
    for i, (a, b) in enumerate([(0, 3), (1, 2), (1, 2), (0, 3)]):
        d = und_true[b] - und_true[a]
        normal = np.array([-d[1], d[0]]) / np.hypot(*d)
        assert abs((und[i] - und_true[a]) @ normal) < 0.3  # back on its mat edge
    assert "Snapped" in form.status.text()
    # a blank frame: a message, the picks stay
    form.set_frame(np.full((240, 320), 80, np.uint8))
    kept = form.picks().copy()
    assert not form.snap_to_edges()
    assert "edge" in form.last_error and np.allclose(form.picks(), kept)


def test_result_follows_edits_and_never_goes_stale(form, scene):
    frame, camera, setup = _load_scene(form, scene)
    form.set_picks(setup["points_px"])
    first = form.compute()
    # a new lane width recomputes at once
    form.lane_width.set_metres(4.0)
    assert form.plane is not None and form.plane.inputs.lane_width_m == pytest.approx(4.0)
    assert not np.allclose(form.plane.homography, first.homography)
    # a handle dragged into a bad place: an error in the status, nothing stale left to save
    bad = np.asarray(setup["points_px"])[[0, 1, 3, 2]]
    form.set_picks(bad)
    assert form.plane is None and not form.save_button.isEnabled()
    assert "cross" in form.last_error
    assert np.allclose(form.picks(), bad)
    form.set_picks(setup["points_px"])
    assert form.plane is not None and form.last_error is None


def test_undistort_view_keeps_raw_picks(form):
    sim = pytest.importorskip("app.core.simulate")
    if not hasattr(sim, "make_scenario"):
        pytest.skip("the simulator is not complete yet")
    form.load_demo_scene()
    raw = form.picks().copy()
    assert form.camera.has_distortion
    shown_raw = form.canvas.display_picks().copy()
    form.undistort_box.setChecked(True)
    shown_und = form.canvas.display_picks()
    assert np.allclose(form.picks(), raw)  # stored picks stay raw pixels
    assert np.allclose(shown_und, form.camera.undistort_points(raw))
    assert np.abs(shown_und - shown_raw).max() > 0.1
    # a click in the undistorted view is stored as the raw pixel it shows
    form.canvas.set_picks(raw[:3])
    u, v = form.camera.undistort_points(raw[3:])[0]
    form.canvas.add_pick_display(u, v)
    assert np.abs(form.picks()[3] - raw[3]).max() < 0.05
