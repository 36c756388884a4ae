"""The site map form: live from a real Mosquitto, two rollers, one without a georeference."""

from __future__ import annotations

import pytest
from site_helpers import (
    GEO_A,
    Mosquitto,
    finish,
    spawn,
    spawn_replay,
    true_counts,
    write_trajectory,
)

from app.gui.context import AppContext

pytestmark = pytest.mark.timeout(120)


def test_site_map_form_shows_the_combined_map_and_keeps_the_unreferenced_roller_apart(
    qtbot, tmp_path
):
    from app.core.archive.exports import GEOREF_KEY
    from app.core.archive.jobdata import load_job_data
    from app.core.archive.store import Archive
    from app.core.settings import Settings
    from app.gui.site.form import create

    broker = Mosquitto(tmp_path / "broker").start()
    try:
        settings = Settings(
            site_broker_port=broker.port,
            site_name="mat1",
            archive_path=str(tmp_path / "a.rollerpath"),
        )
        form = create(AppContext(settings=settings, screenshot_mode=True))
        qtbot.addWidget(form)
        form.show()
        assert form.connect_site()
        qtbot.waitUntil(lambda: form.subscriber.connected.is_set(), timeout=10_000)
        traj = write_trajectory(tmp_path / "a.csv", seed=1)
        base = ("--broker", broker.url, "--site", "mat1", "--speed", "0")
        a = spawn("site-replay", str(traj), *base, "--roller", "A", *GEO_A)
        c = spawn("site-replay", str(traj), *base, "--roller", "C")  # no georeference
        assert finish(a)[0] == 0 and finish(c)[0] == 0
        qtbot.waitUntil(lambda: form.sitemap.complete, timeout=20_000)
        form.refresh()
        texts = {
            form.table.item(r, 0).text(): form.table.item(r, 4).text()
            for r in range(form.table.rowCount())
        }
        assert texts == {"A": "yes", "C": "no"}
        assert "no georeference" in form.notes.text()
        grid = form.sitemap.grid()
        assert int(grid.counts.sum()) == sum(true_counts(traj, GEO_A).values())  # C not added
        form.grab().save(str(tmp_path / "site_form.png"))
        job = form.record_as("mat1 combined")
        with Archive.open(settings.archive_file()) as arch:
            assert arch.job_meta(job)[GEOREF_KEY]["crs"] == "EPSG:32615"
            data = load_job_data(arch, job)
        assert int(data.grid().counts.sum()) == int(grid.counts.sum())
        form.disconnect_site()
    finally:
        broker.stop()


def test_overlay_puts_the_site_cells_where_they_lie_in_the_jobs_own_frame(qtbot):
    from PySide6.QtCore import QPointF

    from app.core.georef import fit_georeference, parse_point
    from app.core.site import messages as msg
    from app.core.site.sitemap import SiteMap
    from app.gui.site.form import SiteOverlay
    from app.gui.widgets.map_view import MapView

    # the job's frame is turned 180 deg against the site's (roller B of the other tests)
    geo = fit_georeference(
        [parse_point("0,0,500003.66,4000012"), parse_point("0,10,500003.66,4000002")],
        "EPSG:32615",
    )
    site = SiteMap("mat")
    cells = msg.encode_cells([5000030, 5000031], [40000100, 40000100])
    site.handle(
        msg.topic("mat", "A", "passes"),
        msg.encode("passes", "A", "s", seq=1, frame="site", c=0.1, t=0.0, **cells),
    )
    view = MapView()
    qtbot.addWidget(view)
    overlay = SiteOverlay(view, site, geo)
    overlay.start()
    for col, (e, n) in enumerate(((500003.0, 4000010.0), (500003.1, 4000010.0))):
        p = overlay.image.mapToParent(QPointF(col + 0.5, 0.5))  # the centre of that pixel
        x, y = geo.to_local(e, n)
        assert abs(p.x() - float(x)) < 1e-6 and abs(p.y() - float(y)) < 1e-6
    overlay.stop()


def test_the_form_runs_the_embedded_broker_and_maps_through_it(qtbot, tmp_path):
    from site_helpers import free_port

    from app.core.settings import Settings
    from app.gui.site.form import create

    port = free_port()
    form = create(AppContext(settings=Settings(site_broker_port=port, site_name="mat1")))
    qtbot.addWidget(form)
    assert form.toggle_broker()
    assert f":{port}" in form.broker_edit.text() and "THIS-LAPTOP" in form.status.text()
    assert form.connect_site()
    qtbot.waitUntil(lambda: form.subscriber.connected.is_set(), timeout=10_000)
    traj = write_trajectory(tmp_path / "a.csv", seed=1)
    url = f"mqtt://127.0.0.1:{port}"
    rc, _o, err = finish(spawn_replay(url, traj, "A", *GEO_A, "--speed", "0"))
    assert rc == 0, err
    qtbot.waitUntil(lambda: form.sitemap.complete, timeout=20_000)
    assert int(form.sitemap.grid().counts.sum()) == sum(true_counts(traj, GEO_A).values())
    form.close()
    assert form.embedded is None


def test_the_tracking_hook_subscribes_and_draws_the_others_passes(qtbot, tmp_path):
    from app.core.georef import fit_georeference, parse_point
    from app.core.settings import Settings
    from app.gui.site.form import attach_site_overlay
    from app.gui.widgets.map_view import MapView

    broker = Mosquitto(tmp_path / "broker").start()
    try:
        settings = Settings(site_broker_port=broker.port, site_name="mat1", site_roller_id="B")
        view = MapView()
        qtbot.addWidget(view)
        geo = fit_georeference([parse_point(p) for p in GEO_A[3::2]], "EPSG:32615")
        assert attach_site_overlay(view, Settings(), geo) is None  # no site: the map as it was
        overlay = attach_site_overlay(view, settings, geo)
        qtbot.waitUntil(lambda: overlay.subscriber.connected.is_set(), timeout=10_000)
        traj = write_trajectory(tmp_path / "a.csv", seed=1)
        rc, _o, err = finish(spawn_replay(broker.url, traj, "A", *GEO_A, "--speed", "0"))
        assert rc == 0, err
        qtbot.waitUntil(lambda: overlay.sitemap.complete, timeout=20_000)
        overlay.refresh()
        assert overlay.image.image is not None and overlay.image.image.shape[:2] == (
            overlay.sitemap.grid().counts.shape
        )
        overlay.close()
        assert overlay.subscriber is None
    finally:
        broker.stop()


def test_the_tracking_form_shows_the_sites_passes_under_its_own(qtbot, tmp_path):
    """The operator's view: the tracking form's button subscribes to the settings' site and
    draws the other rollers' passes under this job's map, in this job's frame."""
    import dataclasses

    from app.core.georef import fit_georeference, parse_point
    from app.gui.application import make_context
    from app.gui.tracking.form import create

    ctx = make_context(screenshot_mode=True)
    form = create(ctx)
    qtbot.addWidget(form)
    geo = fit_georeference([parse_point(p) for p in GEO_A[3::2]], "EPSG:32615")
    assert not form.show_site_passes(True, georef=geo)  # no site set: a note, no overlay
    assert "Site link" in form.site_note.text() and not form.site_button.isChecked()
    broker = Mosquitto(tmp_path / "broker").start()
    try:
        ctx.settings = dataclasses.replace(
            ctx.settings, site_broker_port=broker.port, site_name="mat1", site_roller_id="B"
        )
        assert form.show_site_passes(True)  # the georeference given above is kept
        overlay = form.site_overlay
        qtbot.waitUntil(lambda: overlay.subscriber.connected.is_set(), timeout=10_000)
        traj = write_trajectory(tmp_path / "a.csv", seed=1)
        rc, _o, err = finish(spawn_replay(broker.url, traj, "A", *GEO_A, "--speed", "0"))
        assert rc == 0, err
        qtbot.waitUntil(lambda: overlay.sitemap.complete, timeout=20_000)
        overlay.refresh()
        assert overlay.image.image is not None
        assert "mat1" in form.site_note.text()
        form.show_site_passes(False)
        assert form.site_overlay is None and overlay.subscriber is None
    finally:
        broker.stop()
