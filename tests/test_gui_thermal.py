"""The map's temperature layers in the tracking form and the archive viewer (issue 21): the
layer switch, the colours painted against the palette, the legend in °C / °F, a radiometric
job tracked through the form (live layers, the warnings of unsuitable sources) and shown again
from the archive; jobs without temperatures keep the pass map alone."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
import pytest

from app.cli import main
from app.core.archive.store import Archive
from app.core.camera import load_camera
from app.core.jobs.output import ground_from_setup, load_setup
from app.core.passmap import PassGrid
from app.core.settings import Settings
from app.core.thermal.output import ARCHIVE_KEY
from app.gui.archive.demo import make_demo_archive
from app.gui.archive.form import ArchiveForm
from app.gui.context import AppContext
from app.gui.tracking.job_setup import JobSetup
from app.gui.widgets.map_view import MapView
from app.gui.widgets.thermal_legend import colour_of
from app.gui.widgets.thermal_palette import (
    BELOW_COLOURS,
    NO_READING,
    NO_TEMPERATURES_TIP,
    ThermalLayers,
    data_scale_range,
    temperature_rgb,
)

pg.setConfigOptions(imageAxisOrder="row-major")
C = 0.1  # cell size


# ---------------------------------------------------------------------- hand-made layers
def _grid_and_layers() -> tuple[PassGrid, ThermalLayers]:
    """A 4 m x 8 m zone: rows of 0.1 m cells whose first-pass temperature falls from 150 C at
    the bottom by 1 C a row, the last pass 40 C colder; the bottom 10 rows unmeasured; the
    left 5 columns never rolled."""
    rows, cols = 80, 40
    counts = np.zeros((rows, cols), np.int32)
    counts[:, 5:] = 3
    grid = PassGrid(counts, -2.0, 0.0, C)
    gx0, gy0 = grid.index_origin()
    rr, cc = np.nonzero(counts)
    first = 150.0 - rr
    first[rr < 10] = np.nan
    last = first - 40.0
    below = np.where(np.isfinite(last), (last < 80.3).astype(int) + (last < 60), 0)
    lay = ThermalLayers(
        (cc + gx0) * C,
        (rr + gy0) * C,
        first,
        last,
        below,
        C,
        80.0,
        passes=counts[rr, cc].astype(np.int64),
    )
    return grid, lay


def _cell_xy(grid: PassGrid, row: int, col: int) -> tuple[float, float]:
    gx0, gy0 = grid.index_origin()
    return (col + gx0) * C, (row + gy0) * C


def test_palette_blue_below_cessation_warm_above_grey_without():
    lo, hi = data_scale_range([70.0, 90.0, 140.0], 80.0)
    assert lo <= 70.0 and hi >= 140.0 and lo <= 70.0 < 80.0 < 90.0 <= hi
    cold, just_below, hot, none = temperature_rgb([lo, 79.0, hi, np.nan], lo, hi, 80.0)
    assert cold[2] > cold[0] and just_below[2] > just_below[0]  # blues below cessation
    assert hot[0] > hot[2]  # red above
    assert tuple(none) == NO_READING
    # a mat that is 65-75 C everywhere gets a scale of its own, cessation on it
    assert data_scale_range(np.linspace(65, 75, 50), 80.0) == (60.0, 90.0)


def test_switch_disabled_without_temperatures(qtbot):
    view = MapView()
    qtbot.addWidget(view)
    grid, _lay = _grid_and_layers()
    view.set_grid(grid)
    assert not view.layer_box.isEnabled()
    assert view.layer_box.toolTip() == NO_TEMPERATURES_TIP
    view.set_layer("first")  # refused: the pass count stays
    assert view.layer == "passes" and view.thermal_legend.isHidden()


def test_layers_paint_the_palette_and_the_legend_follows(qtbot):
    view = MapView()
    qtbot.addWidget(view)
    view.resize(520, 640)
    grid, lay = _grid_and_layers()
    view.set_grid(grid)
    view.set_thermal(lay)
    view.show()
    assert view.layer_box.isEnabled()
    before = view.shown_colour_at(*_cell_xy(grid, 50, 20))  # the pass-count colour
    view.set_layer("first")
    lo, hi = view.scale()
    assert (lo, hi) == lay.scale_range() and lo <= 60.0 and hi >= 140.0
    # row 50: first pass 100 C, last pass 60 C
    x, y = _cell_xy(grid, 50, 20)
    first_rgb = tuple(int(v) for v in temperature_rgb([100.0], lo, hi, 80.0)[0])
    assert view.shown_colour_at(x, y) == first_rgb != before
    assert view.layer_value_at(x, y) == pytest.approx(100.0)
    assert view.shown_colour_at(*_cell_xy(grid, 5, 20)) == NO_READING  # rolled, unmeasured
    assert view.shown_colour_at(*_cell_xy(grid, 50, 2)) == (255, 255, 255)  # never rolled
    legend = view.thermal_legend
    assert legend.isVisible() and not view._legend_widget.isVisible()
    assert "first pass" in legend.title.text() and "°C" in legend.title.text()
    assert legend.cessation_text == "cessation 80 °C"
    assert legend.ticks[0][0] >= lo and legend.ticks[-1][0] <= hi

    view.set_layer("last")
    last_rgb = tuple(int(v) for v in temperature_rgb([60.0], lo, hi, 80.0)[0])
    assert view.shown_colour_at(x, y) == last_rgb != first_rgb
    assert "last pass" in legend.title.text()

    view.set_layer("below")  # 60 C: one pass below 80.3 C, not below 60
    assert view.shown_colour_at(x, y) == BELOW_COLOURS[1]
    assert view.shown_colour_at(*_cell_xy(grid, 15, 20)) == BELOW_COLOURS[0]  # 95 C: none
    assert view.shown_colour_at(*_cell_xy(grid, 75, 20)) == BELOW_COLOURS[2]  # 35 C
    assert "80 °C" in legend.title.text() and legend.bar.isHidden()
    swatch = view.findChild(pg.QtWidgets.QLabel, "below_swatch_1")
    assert colour_of(swatch).getRgb()[:3] == BELOW_COLOURS[1]

    # what is painted on the screen: the middle of a uniform block of cells
    view.set_layer("first")
    view.plot.setRange(xRange=(-0.5, 1.5), yRange=(4.5, 5.5), padding=0)
    pg.QtWidgets.QApplication.processEvents()
    img = view.plot.grab().toImage()
    vb = view.plot.getViewBox()
    # (0.43, 4.72) is well inside cell row 47 (first pass 103 C), off the grid lines
    assert view.layer_value_at(0.43, 4.72) == pytest.approx(103.0)
    scene_pt = vb.mapViewToScene(pg.QtCore.QPointF(0.43, 4.72))
    pt = view.plot.mapFromScene(scene_pt)
    colour = img.pixelColor(pt.x(), pt.y()).getRgb()[:3]
    expected = tuple(int(v) for v in temperature_rgb([103.0], lo, hi, 80.0)[0])
    assert np.abs(np.subtract(colour, expected)).max() <= 2

    # imperial units: the legend in °F, the colours unchanged
    view.set_units("imperial")
    assert "°F" in legend.title.text() and legend.cessation_text == "cessation 176 °F"
    assert view.shown_colour_at(x, y) == first_rgb
    assert "212 °F" in view.position_at(x, y)  # 100 C under the mouse


# ---------------------------------------------------------------------- a radiometric job
@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    out = tmp_path_factory.mktemp("gui_thermal") / "scene"
    code = main(
        ["simulate", "freeway-day-a", "--radiometric", "--seconds", "13", "--out", str(out)]
    )
    assert code == 0
    return out


def _form(qtbot, tmp_path, **kw):
    from app.gui.tracking.form import create

    settings = Settings(archive_path=str(tmp_path / "jobs.rollerpath"))
    form = create(AppContext(settings=settings, screenshot_mode=True), realtime=False, **kw)
    qtbot.addWidget(form)
    form.show()
    return form


def _run(qtbot, form, kind: str, path, radiometric: str = "") -> None:
    form.source_kind.setCurrentIndex(form.source_kind.findData(kind))
    form.path_edit.setText(str(path))
    form.radiometric.setText(radiometric)
    form.start()


def test_radiometric_job_through_the_form_and_the_archive(qtbot, tmp_path, scene):
    form = _form(qtbot, tmp_path)
    assert not form.map.layer_box.isEnabled()  # before any job
    rad = str(scene / "radiometric.yaml")
    _run(qtbot, form, "folder", scene, rad)
    assert form.ctx.settings.last_radiometric == rad
    # live, paused at frame ~100: the once-a-second timer takes the recorder's layers so far
    qtbot.waitUntil(lambda: form.frames_done >= 100, timeout=120_000)
    form.toggle_pause()
    qtbot.waitUntil(lambda: form.paused, timeout=30_000)
    assert form.map.layer_box.isEnabled() and form.thermal_recorder is not None
    ticks = form.timing["thermal"][0]
    qtbot.waitUntil(lambda: form.timing["thermal"][0] > ticks, timeout=10_000)
    live = form.thermal_layers
    assert live is not None and len(live) > 0
    zone1_y = float(live.y_m.max())
    # a new zone: the first zone's temperatures leave the map at once
    form.map.set_layer("first")
    form.new_zone()
    qtbot.waitUntil(lambda: form.zone == 2, timeout=30_000)
    assert form.thermal_layers is None and form.map.thermal is None
    assert form.map.layer == "first" and form.map.layer_box.isEnabled()
    form.toggle_pause()
    qtbot.waitUntil(lambda: not form.running, timeout=120_000)
    assert form.error is None and form.notes.isHidden()
    final = form.thermal_final
    assert final is not None and final.problem == "" and "archive job" in final.saved_to
    assert sorted(final.layers) == [1, 2]
    lay = form.thermal_layers  # zone 2's, the zone on the map
    assert len(lay) == len(final.layers[2].x_m) and np.isfinite(lay.last_c).sum() > 200
    assert float(lay.y_m.min()) > zone1_y - 3.0  # zone 2 starts where zone 1 stopped
    assert form.coverage["hot"].text().endswith("%")
    assert "80 °C" in form.coverage_hot_caption.text()

    form.map.set_layer("last")
    ok = np.flatnonzero(np.isfinite(lay.last_c))
    k = ok[len(ok) // 2]
    lo, hi = form.map.scale()
    want = tuple(int(v) for v in temperature_rgb([lay.last_c[k]], lo, hi, 80.0)[0])
    assert form.map.shown_colour_at(lay.x_m[k], lay.y_m[k]) == want
    # the coverage histogram follows: passes per 5 C band of zone 2, then passes per count
    heights = form.bars.opts["height"]
    assert sum(heights) == final.statistics[2]["passes_with_temperature"] > 0
    assert form.cessation_line.isVisible() and form.cessation_line.value() == 80.0
    form.map.set_layer("passes")
    assert not form.cessation_line.isVisible()
    assert sum(form.bars.opts["height"]) == form.last_stats.cells_rolled
    form.map.set_layer("last")
    form.set_units("imperial")
    assert "°F" in form.map.thermal_legend.title.text()
    assert "176 °F" in form.coverage_hot_caption.text()
    form.set_units("metric")

    # the archive keeps them per zone; the viewer shows each zone's own
    name = form._recorded_job[1]
    with Archive.open(tmp_path / "jobs.rollerpath") as archive:
        meta = archive.job_meta(name)
    assert sorted(meta[ARCHIVE_KEY]["zones"]) == ["1", "2"]
    form.close()

    viewer = ArchiveForm(AppContext(settings=Settings()), archive_path=tmp_path / "jobs.rollerpath")
    qtbot.addWidget(viewer)
    viewer.show()
    with qtbot.waitSignal(viewer.job_loaded, timeout=20_000):
        viewer.select_job(name)
    panel = viewer.replay_panel
    mv = panel.map_view
    assert mv.layer_box.isEnabled() and panel.shown_zone == 2  # the last sample's zone
    mv.set_layer("last")
    assert (
        "Temperature at last pass" in panel.map_title.text() and "zone 2" in panel.map_title.text()
    )
    shown = panel.thermal
    assert len(shown) == len(lay)
    j = int(np.argmin(np.hypot(shown.x_m - lay.x_m[k], shown.y_m - lay.y_m[k])))
    assert shown.last_c[j] == pytest.approx(lay.last_c[k], abs=0.06)  # archived to 0.1 C
    lo, hi = mv.scale()
    want = tuple(int(v) for v in temperature_rgb([shown.last_c[j]], lo, hi, 80.0)[0])
    assert mv.shown_colour_at(shown.x_m[j], shown.y_m[j]) == want
    row = dict(viewer.details.rows(viewer.data, panel.shown_zone))
    assert "compacted above 80 °C" in row["Above cessation"]
    # a temperature layer on the map: the details' histogram counts the passes per 5 C band
    (bars,) = viewer.details.histogram_bars()
    zone_summary = meta[ARCHIVE_KEY]["zones"]["2"]["summary"]
    assert sum(bars.opts["height"]) == zone_summary["passes_with_temperature"] > 0
    assert "Temperature at each pass" in viewer.details.histogram.getPlotItem().titleLabel.text
    # back in zone 1 (the replay slider): zone 1's layers, the layer kept
    panel.slider.setValue(panel.replay.zone_first(1))
    assert panel.shown_zone == 1 and mv.layer == "last"
    assert len(panel.thermal) == len(final.layers[1].x_m) != len(shown)
    mv.set_layer("passes")  # back to the pass histogram
    (bars,) = viewer.details.histogram_bars()
    assert "Pass histogram" in viewer.details.histogram.getPlotItem().titleLabel.text
    viewer.close()


def test_unsuitable_sources_say_so_and_track_without_temperatures(qtbot, tmp_path, scene):
    # an 8-bit video with a calibration
    form = _form(qtbot, tmp_path, max_frames=15)
    _run(qtbot, form, "video", scene / "video.avi", str(scene / "radiometric.yaml"))
    qtbot.waitUntil(lambda: not form.running, timeout=120_000)
    assert form.error is None and form.state == "finished"
    assert form.notes.isVisible() and "8-bit" in form.notes.text()
    assert "clear “Temperatures”" in form.notes.text()  # what to do about it
    assert not form.map.layer_box.isEnabled()
    assert form.map.layer_box.toolTip() == NO_TEMPERATURES_TIP
    assert form.coverage["hot"].text() == "—" and not form.coverage["hot"].isHidden()
    form.close()
    # an ordinary job (no calibration asked for) does not show the temperature row at all
    plain = _form(qtbot, tmp_path, max_frames=15)
    assert plain.coverage["hot"].isHidden() and plain.coverage_hot_caption.isHidden()
    plain.close()
    # a folder of 16-bit images without one (the scene's camera and ground plane given)
    cam = load_camera(scene / "calibration.yaml")
    ground = ground_from_setup(cam, load_setup(scene / "setup.json"))
    form = _form(qtbot, tmp_path, max_frames=15, setup=JobSetup(cam, ground))
    _run(qtbot, form, "folder", scene / "frames16", "")
    qtbot.waitUntil(lambda: not form.running, timeout=120_000)
    assert form.error is None and form.state == "finished"
    assert "16-bit" in form.notes.text() and "without temperatures" in form.notes.text()
    assert "clear “Temperatures”" not in form.notes.text()
    assert not form.map.layer_box.isEnabled()
    # a two-point calibration whose points are reversed (the hotter one reads fewer counts)
    bad = tmp_path / "reversed.yaml"
    bad.write_text(
        "%YAML:1.0\n---\nmodel: two_point\ncounts_1: 20000\ntemp_1_c: 150.0\n"
        "counts_2: 30000\ntemp_2_c: 20.0\n"
    )
    _run(qtbot, form, "folder", scene / "frames16", str(bad))
    qtbot.waitUntil(lambda: not form.running, timeout=120_000)
    assert form.error is None and form.state == "finished"
    assert "two-point calibration" in form.notes.text() and "reversed" in form.notes.text()
    assert "without temperatures" in form.notes.text()
    assert not form.map.layer_box.isEnabled()
    form.close()


# ---------------------------------------------------------------------- the archive viewer
def test_archive_jobs_without_and_with_an_old_payload(qtbot, tmp_path):
    db = make_demo_archive(tmp_path)
    grid, lay = _grid_and_layers()
    with Archive.open(db) as archive:
        names = [j.name for j in archive.list_jobs()]
        # the first thermal payload (before zones were kept): one block for every zone
        cells = {
            "x_m": lay.x_m.tolist(),
            "y_m": lay.y_m.tolist(),
            "first_pass_c": [None if np.isnan(v) else float(v) for v in lay.first_c],
            "last_pass_c": [None if np.isnan(v) else float(v) for v in lay.last_c],
            "passes_below_cessation": lay.below_count.tolist(),
            "pass_temps_c": [[None] * 3 for _ in range(len(lay))],
        }
        summary = {"cessation_temp_c": 80.0, "pct_area_compacted_above_cessation": 12.5}
        old = names[0]
        archive.set_job_meta(
            old, ARCHIVE_KEY, {"summary": summary, "cell_size_m": C, "cells": cells}
        )
    viewer = ArchiveForm(AppContext(settings=Settings()), archive_path=db)
    qtbot.addWidget(viewer)
    viewer.show()
    plain = names[1]
    with qtbot.waitSignal(viewer.job_loaded, timeout=20_000):
        viewer.select_job(plain)
    mv = viewer.replay_panel.map_view
    assert not mv.layer_box.isEnabled() and mv.layer == "passes"
    assert "Above cessation" not in dict(viewer.details.rows(viewer.data, None))
    with qtbot.waitSignal(viewer.job_loaded, timeout=20_000):
        viewer.select_job(old)
    assert mv.layer_box.isEnabled()
    mv.set_layer("below")
    assert not mv.thermal_legend.isHidden()
    shown = viewer.replay_panel.thermal
    assert shown is not None and len(shown) == len(lay)
    row = dict(viewer.details.rows(viewer.data, viewer.replay_panel.shown_zone))
    assert "12.5&nbsp;%" in row["Above cessation"]
    with qtbot.waitSignal(viewer.job_loaded, timeout=20_000):
        viewer.select_job(plain)  # back to a job without: the pass count again
    assert mv.layer == "passes" and not mv.layer_box.isEnabled()
    viewer.close()
