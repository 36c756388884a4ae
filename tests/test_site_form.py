"""The site map form: live from a real Mosquitto, two rollers, one without a georeference."""

from __future__ import annotations

import pytest
from site_helpers import GEO_A, Mosquitto, finish, spawn, true_counts, write_trajectory

from app.gui.context import AppContext

pytestmark = pytest.mark.timeout(120)


def test_site_map_form_shows_the_combined_map_and_keeps_the_unreferenced_roller_apart(
    qtbot, tmp_path
):
    from app.core.archive.exports import GEOREF_KEY
    from app.core.archive.jobdata import load_job_data
    from app.core.archive.store import Archive
    from app.core.settings import Settings
    from app.gui.site_map_form import create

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
