"""The archive form: job list (search, sort), open and replay a job, exports, rename, delete."""

from __future__ import annotations

import csv

import numpy as np
import pyqtgraph as pg
import pytest

from app.core.archive.store import Archive
from app.core.passmap import passmap_from_trajectory
from app.gui.archive.demo import make_demo_archive
from app.gui.archive.form import ArchiveForm
from app.gui.context import AppContext


@pytest.fixture(scope="module")
def demo_db(tmp_path_factory):
    return make_demo_archive(tmp_path_factory.mktemp("demo"))


@pytest.fixture
def form(qtbot, demo_db, tmp_path):
    pg.setConfigOptions(imageAxisOrder="row-major")
    db = tmp_path / "jobs.sqlite"
    db.write_bytes(demo_db.read_bytes())  # each test edits its own copy
    opened = []
    ctx = AppContext()
    ctx.open_form = lambda name, **kw: opened.append((name, kw))
    widget = ArchiveForm(ctx, archive_path=db)
    widget.opened = opened
    qtbot.addWidget(widget)
    widget.show()
    yield widget
    widget.close()


def open_job(qtbot, form, name):
    with qtbot.waitSignal(form.job_loaded, timeout=20000):
        assert form.select_job(name)
    assert form.data.job.name == name
    return form.data


def test_list_search_and_sort(form):
    assert form.jobs.proxy.rowCount() == 3
    form.jobs.search.setText("ramp")
    assert form.job_names() == ["Freeway ramp C (power cut)"]
    form.jobs.search.setText("COMPLETE")  # any column, any case
    assert sorted(form.job_names()) == ["County road 17, base course", "I-90 EB night, lift 2"]
    form.jobs.search.clear()
    form.jobs.table.sortByColumn(3, pg.QtCore.Qt.SortOrder.AscendingOrder)  # frames, numerically
    frames = [form.archive.get_job(n).frames for n in form.job_names()]
    assert frames == sorted(frames) and len(frames) == 3


def test_open_replay_and_statistics(qtbot, form):
    data = open_job(qtbot, form, "I-90 EB night, lift 2")
    s = data.samples
    assert form.replay_panel.slider.maximum() == len(s) - 1
    assert (
        form.replay_panel.shown_grid is not None and form.replay_panel.shown_grid.counts.max() >= 4
    )
    form.replay_panel.slider.setValue(100)
    assert form.replay_panel.shown_pose == pytest.approx(
        (s.x_m[100], s.y_m[100], s.heading_deg[100])
    )
    assert "frame 100" in form.replay_panel.replay_label.text()
    assert form.plots.cursors[0].value() == pytest.approx(s.time_s[100])
    # the map shows the passes made up to the replay time ...
    qtbot.waitUntil(lambda: not form.replay_panel.map_pending(), timeout=5000)
    so_far = passmap_from_trajectory(s.x_m[:101], s.y_m[:101], s.heading_deg[:101], data.config)
    np.testing.assert_array_equal(form.replay_panel.shown_grid.counts, so_far.grid().counts)
    form.replay_panel.slider.setValue(150)  # forward: updated at once
    so_far = passmap_from_trajectory(s.x_m[:151], s.y_m[:151], s.heading_deg[:151], data.config)
    np.testing.assert_array_equal(form.replay_panel.shown_grid.counts, so_far.grid().counts)
    # ... and at the end the zone's stored map
    form.replay_panel.slider.setValue(form.replay_panel.slider.maximum())
    np.testing.assert_array_equal(form.replay_panel.shown_grid.counts, data.grids[1].counts)
    form.replay_panel.progressive.setChecked(False)
    form.replay_panel.slider.setValue(100)
    qtbot.waitUntil(lambda: not form.replay_panel.map_pending(), timeout=5000)
    np.testing.assert_array_equal(form.replay_panel.shown_grid.counts, data.grids[1].counts)
    form.replay_panel.slider.setValue(100)
    x, y = form.plots.curves["speed"].getData()
    np.testing.assert_allclose(y, s.speed_m_s * 3.6)
    bars = form.details.histogram_bars()
    assert len(bars) == 1
    stats = data.zone_stats()
    heights = bars[0].opts["height"]
    assert heights[3] == pytest.approx(stats.histogram[4] * data.config.cell_size_m**2)
    assert f"{stats.pct_at:.1f} %" in form.details.details.text()


def test_replay_plays_forward(qtbot, form):
    open_job(qtbot, form, "I-90 EB night, lift 2")
    form.replay_panel.slider.setValue(0)
    form.replay_panel.speed_box.setCurrentIndex(3)  # x64
    form.replay_panel.play_button.setChecked(True)
    qtbot.waitUntil(lambda: form.replay_panel.slider.value() > 50, timeout=10000)
    form.replay_panel.play_button.setChecked(False)
    assert not form.replay_panel.timer.isActive()


def test_interrupted_job_is_viewable(qtbot, form):
    data = open_job(qtbot, form, "Freeway ramp C (power cut)")
    assert data.job.status == "interrupted"
    assert (
        form.replay_panel.shown_grid is not None and form.replay_panel.shown_grid.counts.max() >= 1
    )


def test_exports_from_the_form(qtbot, form, tmp_path):
    open_job(qtbot, form, "County road 17, base course")
    form.exports.georef_check.setChecked(True)
    form.exports.easting.setValue(500000.0)
    form.exports.northing.setValue(4000000.0)
    form.exports.bearing.setValue(90.0)
    with qtbot.waitSignal(form.export_done, timeout=30000):
        form.export("csv", tmp_path / "cells")  # the suffix is added
    with open(tmp_path / "cells.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and float(rows[0]["CellE_m"]) == pytest.approx(500000 + float(rows[0]["CellY_m"]))
    with qtbot.waitSignal(form.export_done, timeout=30000):
        form.export("pdf", tmp_path / "report.pdf")
    assert (tmp_path / "report.pdf").read_bytes().startswith(b"%PDF")
    assert form.last_export == tmp_path / "report.pdf"
    assert form.exports.buttons_enabled()
    assert "No georeference" in form.exports.coordinates.text()
    with qtbot.waitSignal(form.export_done, timeout=30000):
        form.export("veta", tmp_path / "final")
    head = (tmp_path / "final.csv").read_bytes().split(b"\r\n")[0]
    assert head.startswith(b"Time,CellN_m,CellE_m,Elevation_m,PassCount,")
    assert form.export_folder() == tmp_path  # the next dialog opens where the last file went
    # ... in the next session too: the folder is kept in the saved settings
    from app.core.settings import load_settings_or_defaults

    saved, _warning = load_settings_or_defaults()
    assert saved.last_export_folder == str(tmp_path)


def test_rename_delete_and_track_again(qtbot, form):
    open_job(qtbot, form, "I-90 EB night, lift 2")
    assert not form.rename_job("I-90 EB night, lift 2", "County road 17, base course")
    assert "already has that name" in form.status.text()
    assert form.rename_job("I-90 EB night, lift 2", "I-90 night 2")
    assert "I-90 night 2" in form.job_names()
    assert form.selected_name() == "I-90 night 2"

    form.confirm = lambda title, text: False
    form.ask_delete()
    assert "I-90 night 2" in form.job_names()
    open_job(qtbot, form, "I-90 night 2")
    settings = form.track_with_settings()
    assert form.opened and form.opened[0][0] == "tracking"
    assert settings["required_passes"] == 4 and form.ctx.settings.required_passes == 4
    assert settings["preset"] == "high" and form.ctx.settings.preset == "high"

    form.confirm = lambda title, text: "cannot be undone" in text
    form.ask_delete()
    assert "I-90 night 2" not in form.job_names()
    with Archive.open(form.archive.path) as again:
        assert again.find_job("I-90 night 2") is None


def test_refused_archive_is_explained(qtbot, tmp_path):
    bad = tmp_path / "notes.sqlite"
    bad.write_text("not a database")
    widget = ArchiveForm(AppContext(), archive_path=bad)
    qtbot.addWidget(widget)
    assert widget.archive is None
    assert "not an SQLite database" in widget.status.text()
    assert widget.jobs.proxy.rowCount() == 0
    widget.close()


def test_imperial_units_follow_the_settings(qtbot, demo_db, tmp_path):
    from app.core import units

    db = tmp_path / "jobs.sqlite"
    db.write_bytes(demo_db.read_bytes())
    ctx = AppContext()
    ctx.settings.units = "imperial"
    widget = ArchiveForm(ctx, archive_path=db)
    qtbot.addWidget(widget)
    data = open_job(qtbot, widget, "I-90 EB night, lift 2")
    _x, y = widget.plots.curves["speed"].getData()
    np.testing.assert_allclose(y, data.samples.speed_m_s * units.MPH_PER_MPS)
    assert (
        " ft" in widget.details.details.text() and "mph" in widget.replay_panel.replay_label.text()
    )
    widget.close()


def test_details_editor_saves_checks_and_the_search_finds_them(qtbot, form):
    open_job(qtbot, form, "County road 17, base course")
    editor = form.edit_details(show=False)
    qtbot.addWidget(editor)
    editor.fields["project"].setText("CR-17 overlay")
    editor.fields["lot"].setText("7")
    editor.fields["lift"].setText("second")  # refused: the dialog stays open, nothing written
    editor.time_zone.setCurrentText("America/Chicago")
    editor.recorded_at.setText("2026-06-03 09:30:00")
    editor.accept()
    assert "lift is a whole number" in editor.error.text() and editor.saved is None
    assert form.archive.get_job("County road 17, base course").project == ""
    editor.fields["lift"].setText("2")
    editor.accept()
    job = editor.saved
    assert (job.project, job.lot, job.lift, job.time_zone) == (
        "CR-17 overlay",
        "7",
        2,
        "America/Chicago",
    )
    assert job.recorded_iso == "2026-06-03T14:30:00Z"  # 09:30 CDT
    text = form.details.details.text()
    assert "CR-17 overlay" in text and "2026-06-03 09:30:00 America/Chicago" in text
    form.jobs.search.setText("lot:7")
    assert form.job_names() == ["County road 17, base course"]
    form.jobs.search.setText("overlay lift:2")
    assert form.job_names() == ["County road 17, base course"]
    form.jobs.search.setText("lot:8")
    assert form.job_names() == []
    form.jobs.search.clear()
    assert len(form.job_names()) == 3


def test_georeference_button_stores_and_reloads(qtbot, form, monkeypatch):
    from app.core.archive.exports import GEOREF_KEY
    from app.core.georef import ControlPoint, fit_georeference
    from app.gui.reports import georef_dialog as georef_dialog

    handed = {}

    def fake_dialog(parent, archive, job, grid=None, path=None):  # the modal dialog's OK
        handed.update(grid=grid, path=path)
        geo = fit_georeference(
            [ControlPoint(0, 0, 500000.0, 4e6), ControlPoint(0, 30, 500000.0, 4e6 + 30)],
            "EPSG:32616",
        )
        archive.set_job_meta(job, GEOREF_KEY, geo.to_dict())
        return geo

    monkeypatch.setattr(georef_dialog, "edit_georeference", fake_dialog)
    open_job(qtbot, form, "County road 17, base course")
    assert "No georeference" in form.exports.coordinates.text()
    with qtbot.waitSignal(form.job_loaded, timeout=20000):
        form.exports.georef_button.click()
    assert "Exports in EPSG:32616" in form.exports.coordinates.text()
    assert form.data.georeference is not None
    # the dialog got the job's pass map and path to pick the points on
    assert handed["grid"] is not None and np.count_nonzero(handed["grid"].counts) > 0
    assert len(handed["path"][0]) == len(form.data.samples.x_m)
    # the map's position readout words the point under the mouse in the grid system too
    mv = form.replay_panel.map_view
    text = mv.position_at(0.0, 30.0)
    assert text.startswith("x 0.00 m, y 30.00 m")
    assert "E 500000.00, N 4000030.00" in text and "EPSG:32616" in text
    vb = mv.plot.getViewBox()
    mv.plot.scene().sigMouseMoved.emit(vb.mapViewToScene(vb.viewRect().center()))
    centre = vb.viewRect().center()
    shown = mv.position.text()  # to the screen pixel the scene position rounds to
    x_shown = float(shown.split(",")[0].split()[1])
    assert abs(x_shown - centre.x()) < 0.1 and "EPSG:32616" in shown
