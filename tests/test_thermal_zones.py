"""The thermal recorder follows the job's zones and gives live layers to another thread.

A tiny scene: a uniform 16-bit frame (every pixel 100 C) and a fake tracker driving straight
up y 0.1 m per frame; the job's pass map is the recorder's (shared), so each zone's passes
must equal the pass map the job hands its recorder for that zone."""

from __future__ import annotations

import threading
import types

import numpy as np

from app.core.camera import CameraModel
from app.core.frames.radiometric import RadiometricFrame
from app.core.frames.sources import FrameSource
from app.core.ground import ground_from_height_tilt
from app.core.jobs.session import JobRun
from app.core.passmap import PassMapConfig
from app.core.thermal.attach import attach
from app.core.thermal.conversion import Conversion

W, H = 64, 48
HOT = 20000  # counts: 100 C with gain 0.01, offset -100


class HotSource(FrameSource):
    def __init__(self, n: int) -> None:
        super().__init__()
        self.n, self.i = n, 0
        self.size = (W, H)
        self.fps = 15.0
        self.frame_count = n
        self.description = "hot"

    def _read(self, timeout_s):
        if self.i >= self.n:
            return None
        raw = np.full((H, W), HOT, np.uint16)
        f = RadiometricFrame(self.i, self.i / 15.0, np.full((H, W), 128, np.uint8), raw)
        self.i += 1
        return f


class StraightTracker:
    def __init__(self, cam, ground, config):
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
            low_confidence=False,
            frame=image,
        )


class Grids:
    """A recorder keeping each zone's last pass grid."""

    def __init__(self) -> None:
        self.grids: dict = {}

    def on_frame(self, result): ...
    def on_event(self, kind, message=""): ...
    def close(self, status): ...

    def on_passmap(self, zone, grid, stats):
        self.grids[zone] = grid


def _job(n: int, recorder=None) -> JobRun:
    cam = CameraModel.nominal(W, H, 36.0, 27.0)
    job = JobRun(
        HotSource(n),
        cam,
        ground_from_height_tilt(cam, 2.5, 20.0),
        None,
        PassMapConfig(roller_width_m=1.0),
        recorder=recorder,
        tracker_factory=StraightTracker,
    )
    conv = Conversion.linear(0.01, -100.0, emissivity=1.0, reflected_temp_c=20.0)
    attach(job, conv, types.SimpleNamespace())
    return job


def _counts(lay, grid) -> np.ndarray:
    """The layers' passes put on the grid's lattice."""
    out = np.zeros_like(np.asarray(grid.counts))
    c = grid.cell_size_m
    out[
        np.rint((lay.y_m - grid.y0_m) / c).astype(int),
        np.rint((lay.x_m - grid.x0_m) / c).astype(int),
    ] = lay.passes
    return out


def test_two_zones_two_layer_sets_equal_to_the_zone_pass_maps():
    grids = Grids()
    job = _job(60, grids)
    rec = job.thermal
    assert job.passmap is rec.passes  # one sweep per frame step, for both
    for k, _update in enumerate(job.updates()):
        if k == 30:
            job.new_zone()
    assert rec.zone == 2 == job.zone and rec.zones == [1, 2]
    one, two = rec.layers(zone=1), rec.layers(zone=2)
    assert one.x_m.size > 50 and two.x_m.size > 50
    for z, lay in ((1, one), (2, two)):
        assert np.array_equal(_counts(lay, grids.grids[z]), np.asarray(grids.grids[z].counts))
    # the zones cover different stretches of the drive: zone 2 starts where zone 1 ended
    assert one.y_m.max() < two.y_m.min() + 0.5
    # the readings are shared: a cell of zone 2 seen while zone 1 was rolled has its
    # temperature (the uniform frame: 100 C everywhere)
    ok = np.isfinite(two.first_c)
    assert ok.sum() > 0.5 * ok.size and np.allclose(two.first_c[ok], 100.0, atol=0.5)
    assert rec.live_layers(1).passes.sum() == one.passes.sum()
    assert rec.config.cessation_temp_c == 80.0


def test_live_layers_from_another_thread_while_frames_run():
    job = _job(150)
    rec = job.thermal
    assert rec.live_layers() is None  # nothing rolled yet
    seen: list[int] = []
    errors: list[BaseException] = []
    done = threading.Event()

    def poll() -> None:
        try:
            while not done.is_set():
                lay = rec.live_layers()
                if lay is not None:
                    assert lay.x_m.size == lay.passes.size == lay.first_c.size
                    seen.append(int(lay.passes.sum()))
        except BaseException as exc:  # reported in the main thread
            errors.append(exc)

    t = threading.Thread(target=poll)
    t.start()
    try:
        job.run()
    finally:
        done.set()
        t.join()
    assert not errors
    assert seen and seen == sorted(seen)  # the map only grows
    assert rec.live_layers().passes.sum() == rec.layers().passes.sum() >= seen[-1]


def _archived_two_zones(tmp_path):
    """The two-zone run recorded into a real archive, its temperatures stored as the track
    command stores them; (archive path, recorder)."""
    from app.core.archive.store import Archive
    from app.core.thermal.output import ARCHIVE_KEY, archive_payload

    db = tmp_path / "jobs.rollerpath"
    with Archive.open(db) as archive:
        arch = archive.start_job("two zones", roller_width_m=1.0, cell_size_m=0.1)
    job = _job(120, arch)  # the camera sees the road from 3.8 m ahead: 6 m per zone
    for k, _update in enumerate(job.updates()):
        if k == 60:
            job.new_zone()
    with Archive.open(db) as archive:
        archive.set_job_meta("two zones", ARCHIVE_KEY, archive_payload(job.thermal))
    return db, job.thermal


def _veta_temps(db) -> dict[int, list[str]]:
    """zone -> the LastTemp_c column of the Veta rows of that zone."""
    from app.core.archive.exports import load_job_data
    from app.core.archive.store import Archive
    from app.core.archive.veta import veta_table

    with Archive.open(db) as archive:
        table = veta_table(load_job_data(archive, "two zones"))
    col = table.columns.index("LastTemp_c")
    out: dict[int, list[str]] = {}
    for row, side in zip(table.rows, table.side_rows):
        out.setdefault(int(side[1]), []).append(row[col])
    return out


def test_archive_keeps_each_zone_and_the_exports_read_it(tmp_path):
    from app.core.archive.exports import load_job_data
    from app.core.archive.gis import geojson_document, validate_geojson
    from app.core.archive.store import Archive
    from app.core.thermal.output import temperature_zones, zone_payload

    db, rec = _archived_two_zones(tmp_path)
    with Archive.open(db) as archive:
        data = load_job_data(archive, "two zones")
    assert temperature_zones(data.meta) == [1, 2]
    for z in (1, 2):
        lay = rec.layers(zone=z)
        cells = zone_payload(data.meta, z)["cells"]
        assert [len(t) for t in cells["pass_temps_c"]] == list(lay.passes)
    temps = _veta_temps(db)
    for z in (1, 2):
        known = [float(t) for t in temps[z] if t != "?"]
        # one row per rolled cell of the zone; those measured before their pass are 100 C
        assert len(temps[z]) == np.count_nonzero(data.grids[z].counts)
        assert len(known) == int(np.isfinite(rec.layers(zone=z).last_c).sum()) > 20
        assert all(abs(t - 100.0) < 0.5 for t in known)
    doc = geojson_document(data)
    assert validate_geojson(doc) == []
    last = [f["properties"] for f in doc["features"] if f["properties"].get("layer") == "last_pass"]
    for z in (1, 2):
        cells = sum(p["cells"] for p in last if p["zone"] == z)
        assert cells == int(np.isfinite(rec.layers(zone=z).last_c).sum())
    # the PDF of each zone has that zone's temperature page
    import re

    from app.cli import main

    for z in (1, 2):
        pdf = tmp_path / f"z{z}.pdf"
        args = ["archive", "export", "two zones", "--archive", str(db), "--format", "pdf"]
        assert main([*args, "--zone", str(z), "--out", str(pdf)]) == 0
        assert len(re.findall(rb"/Type\s*/Page[^s]", pdf.read_bytes())) == 2


def test_a_job_archived_before_zones_were_kept_still_reads(tmp_path):
    """The payload of before (one block: summary, cell_size_m, cells at the top) is every
    zone's, as it was shown then: the exports give the same temperatures as from zone 1."""
    from app.core.archive.exports import load_job_data
    from app.core.archive.gis import geojson_document
    from app.core.archive.store import Archive
    from app.core.thermal.output import ARCHIVE_KEY, temperature_zones, zone_payload

    db, _rec = _archived_two_zones(tmp_path)
    before = _veta_temps(db)
    with Archive.open(db) as archive:
        new = archive.job_meta("two zones")[ARCHIVE_KEY]
        old = {
            "summary": new["zones"]["1"]["summary"],
            "cell_size_m": new["cell_size_m"],
            "cells": new["zones"]["1"]["cells"],
        }
        archive.set_job_meta("two zones", ARCHIVE_KEY, old)
        data = load_job_data(archive, "two zones")
    assert temperature_zones(data.meta) == [1]
    assert zone_payload(data.meta, 2)["cells"] is not None  # one block for every zone
    assert _veta_temps(db)[1] == before[1]
    doc = geojson_document(data)
    assert any(f["properties"].get("layer") == "last_pass" for f in doc["features"])


def _standalone_recorder():
    from app.core.thermal.recorder import ThermalRecorder

    cam = CameraModel.nominal(W, H, 36.0, 27.0)
    conv = Conversion.linear(0.01, -100.0, emissivity=1.0, reflected_temp_c=20.0)
    return ThermalRecorder(
        cam, ground_from_height_tilt(cam, 2.5, 20.0), conv, PassMapConfig(roller_width_m=1.0)
    )


def test_readings_follow_frame_time_not_frame_count():
    """Over the same 4 s a 30 frames/s camera is read as often as a 15 frames/s one."""
    raw = np.full((H, W), HOT, np.uint16)
    counts = []
    for fps in (15.0, 30.0):
        rec = _standalone_recorder()
        for i in range(int(4 * fps)):
            f = RadiometricFrame(i, i / fps, np.zeros((H, W), np.uint8), raw)
            pose = types.SimpleNamespace(
                x_m=0.0, y_m=0.5 * i / fps, heading_deg=0.0, time_s=i / fps
            )
            rec.on_frame(f, pose)
        counts.append(rec.frames)
    every = rec.config.measure_interval_s  # 0.5 s: 8 readings in 4 s
    assert counts[0] == counts[1] and abs(counts[0] - 4.0 / every) <= 1


def test_zones_of_a_recorder_on_its_own():
    rec = _standalone_recorder()
    raw = np.full((H, W), HOT, np.uint16)
    for i in range(60):
        if i == 30:
            rec.new_zone()
        t = i / 15.0
        f = RadiometricFrame(i, t, np.zeros((H, W), np.uint8), raw)
        rec.on_frame(f, types.SimpleNamespace(x_m=0.0, y_m=0.1 * i, heading_deg=0.0, time_s=t))
    assert rec.zones == [1, 2]
    one, two = rec.results(1), rec.results(2)
    assert one.time_s.max() < 2.0 <= two.time_s.min()  # zone 2's passes all after the switch


def test_a_new_run_from_the_archive_starts_with_the_jobs_conversion(tmp_path):
    """ "Track a new video with these settings": the archived job's counts -> C conversion is
    written back to a file and becomes the settings' last radiometric calibration."""
    from types import SimpleNamespace

    from app.core.archive.exports import load_job_data
    from app.core.archive.store import Archive
    from app.core.settings import Settings
    from app.core.thermal.conversion import load_conversion
    from app.gui.archive.jobs import apply_job_settings

    db, rec = _archived_two_zones(tmp_path)
    with Archive.open(db) as archive:
        data = load_job_data(archive, "two zones")
    settings = Settings()
    out = apply_job_settings(data.job, settings, tmp_path / "restored", data.meta)
    assert settings.last_radiometric == out["radiometric_file"]
    back = load_conversion(settings.last_radiometric)
    counts = np.array([rec.conversion.min_counts, rec.conversion.max_counts], float)
    assert np.allclose(back.apparent_c(counts), rec.conversion.apparent_c(counts))
    # a job without temperatures leaves the setting alone
    settings.last_radiometric = "keep.yaml"
    apply_job_settings(data.job, settings, tmp_path / "restored", SimpleNamespace())
    assert settings.last_radiometric == "keep.yaml"
