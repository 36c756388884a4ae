"""Exports of an archived job round-trip: cell CSV, trajectory CSV, GeoJSON, PNG, PDF, CLI."""

from __future__ import annotations

import csv
import json
import math
import re
from datetime import UTC, datetime

import cv2
import numpy as np
import pytest

from app.cli import main
from app.core.archive.exports import (
    GEOREF_KEY,
    STATIONING_KEY,
    VETA_COLUMNS,
    Georef,
    ReportError,
    export_cells_csv,
    export_png,
    export_trajectory_csv,
    job_map,
    load_job_data,
)
from app.core.archive.gis import export_geojson, validate_geojson
from app.core.archive.store import Archive
from app.core.archive.trajectories import record_trajectory, synthetic_pattern
from app.core.passmap import grid_to_rgb, pass_colour


@pytest.fixture
def archived(tmp_path):
    """A two-lane, four-passes-per-lane synthetic job in two zones."""
    p = synthetic_pattern(pass_length_m=8.0, lanes=2, passes_per_lane=4)
    db = tmp_path / "jobs.sqlite"
    with Archive.open(db) as archive:
        record_trajectory(
            archive,
            "Demo job",
            p["time_s"],
            p["x_m"],
            p["y_m"],
            p["heading_deg"],
            zone_starts=(400,),
            site="I-90 km 12",
            roller="CB-54",
            required_passes=4,
        )
        data = load_job_data(archive, "Demo job")
    return db, data


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_cell_csv_local_round_trip(archived, tmp_path):
    _, data = archived
    out = export_cells_csv(data, tmp_path / "cells.csv")
    header = out.read_text().splitlines()[0].split(",")
    assert header[:9] == [
        "Time",
        "CellN_m",
        "CellE_m",
        "Elevation_m",
        "PassCount",
        "TargPassCount",
        "Speed_km/h",
        "Machine",
        "DesignName",
    ]
    assert tuple(header) == VETA_COLUMNS
    rows = read_csv(out)
    total_cells = sum(int(np.count_nonzero(g.counts)) for g in data.grids.values())
    assert len(rows) == total_cells
    for row in rows[:: max(1, len(rows) // 200)]:
        zone = int(row["Zone"])
        x, y = float(row["CellX_m"]), float(row["CellY_m"])
        assert float(row["CellE_m"]) == x and float(row["CellN_m"]) == y  # local: E=x, N=y
        assert int(row["PassCount"]) == data.grids[zone].count_at(x, y) >= 1
        assert row["TargPassCount"] == "4" and row["Machine"] == "CB-54"
        assert row["DesignName"] == "I-90 km 12" and float(row["Elevation_m"]) == 0.0
        assert 4.0 < float(row["Speed_km/h"]) < 6.0  # the pattern rolls at 1.4 m/s = 5 km/h
        assert re.fullmatch(r"\d{4}/\d\d/\d\d \d\d:\d\d:\d\d\.\d{3}", row["Time"])


def test_cell_time_is_the_last_pass(archived, tmp_path):
    _, data = archived
    rows = read_csv(export_cells_csv(data, tmp_path / "cells.csv"))
    s = data.samples
    # a cell in the middle of lane 1, zone 1: crossed when the roller's y passes through it
    x_c, y_c = 0.0, 4.0
    row = next(
        r
        for r in rows
        if r["Zone"] == "1" and float(r["CellX_m"]) == x_c and float(r["CellY_m"]) == y_c
    )
    zone1 = s.zone == 1
    ys, ts = s.y_m[zone1], s.time_s[zone1]
    crossed = np.flatnonzero(np.diff(np.sign(ys - y_c)) != 0)
    last_cross_s = ts[crossed[-1] + 1]
    when = datetime.strptime(row["Time"], "%Y/%m/%d %H:%M:%S.%f").replace(tzinfo=UTC)
    stamp = when.timestamp() - data.job.started_at
    assert stamp == pytest.approx(last_cross_s - s.time_s[0], abs=0.2)


def test_cell_csv_georeferenced(archived, tmp_path):
    _, data = archived
    geo = Georef(easting_m=500000.0, northing_m=4100000.0, bearing_deg=90.0)  # forward = east
    rows = read_csv(export_cells_csv(data, tmp_path / "cells.csv", georef=geo))
    for row in rows[:50]:
        x, y = float(row["CellX_m"]), float(row["CellY_m"])
        assert float(row["CellE_m"]) == pytest.approx(500000.0 + y, abs=1e-3)
        assert float(row["CellN_m"]) == pytest.approx(4100000.0 - x, abs=1e-3)
    geo30 = Georef(10.0, 20.0, 30.0)
    e, n = geo30.apply(np.array([0.0]), np.array([1.0]))  # one metre forward
    assert (e[0], n[0]) == pytest.approx(
        (10 + math.sin(math.radians(30)), 20 + math.cos(math.radians(30)))
    )


def test_trajectory_csv_round_trip(archived, tmp_path):
    from app.core.evaluation.metrics import load_trajectory

    _, data = archived
    geo = Georef(1000.0, 2000.0, 45.0)
    out = export_trajectory_csv(data, tmp_path / "trajectory.csv", georef=geo)
    assert out.read_text().startswith("frame,time_s,x_m,y_m,heading_deg,")
    traj = load_trajectory(out)
    s = data.samples
    np.testing.assert_array_equal(traj.frame, s.frame)
    np.testing.assert_allclose(traj.x_m, s.x_m, atol=1e-4)
    np.testing.assert_allclose(traj.y_m, s.y_m, atol=1e-4)
    np.testing.assert_allclose(traj.time_s, s.time_s, atol=1e-4)
    east, north = geo.apply(s.x_m, s.y_m)
    np.testing.assert_allclose(traj.extra["easting_m"], east, atol=1e-3)
    np.testing.assert_allclose(traj.extra["northing_m"], north, atol=1e-3)
    np.testing.assert_allclose(traj.extra["zone"], s.zone)


def test_geojson_structure_and_values(archived, tmp_path):
    _, data = archived
    out = export_geojson(data, tmp_path / "job.geojson")
    doc = json.loads(out.read_text())
    assert validate_geojson(doc) == []
    assert doc["type"] == "FeatureCollection"
    paths = [f for f in doc["features"] if f["properties"]["kind"] == "path"]
    cells = [f for f in doc["features"] if f["properties"]["kind"] == "cells"]
    assert [p["properties"]["zone"] for p in paths] == [1, 2]
    assert all(p["geometry"]["type"] == "LineString" for p in paths)
    assert sum(len(p["geometry"]["coordinates"]) for p in paths) == len(data.samples)
    # one merged MultiPolygon per zone and pass count, covering every rolled cell once
    for zone, grid in data.grids.items():
        mine = [c for c in cells if c["properties"]["zone"] == zone]
        counts = sorted(np.unique(grid.counts[grid.counts > 0]).tolist())
        assert sorted(c["properties"]["pass_count"] for c in mine) == counts
        for c in mine:
            k = c["properties"]["pass_count"]
            area = 0.0
            for poly in c["geometry"]["coordinates"]:
                for ring in poly:
                    area += sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(ring, ring[1:])) / 2
            assert area == pytest.approx(int((grid.counts == k).sum()) * 0.01, rel=1e-6)
    # local coordinates, and the file says so
    assert "NOT longitude/latitude" in doc["rollerpath"]["coordinates"]
    first = paths[0]["geometry"]["coordinates"][0]
    assert first == pytest.approx([data.samples.x_m[0], data.samples.y_m[0]], abs=1e-3)


def test_validator_catches_bad_geojson():
    bad = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "LineString", "coordinates": [[0, 0]]},
            },
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [0, 1], [1, 1], [0, 0]]]},
            },
        ],
    }
    problems = validate_geojson(bad)
    assert any("two or more" in p for p in problems)
    assert any("counter-clockwise" in p for p in problems)
    far = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "Point", "coordinates": [500000, 10]},
            }
        ],
    }
    assert validate_geojson(far) == []
    assert "not longitude/latitude" in validate_geojson(far, lonlat=True)[0]


def test_png_has_map_legend_and_expected_size(archived, tmp_path):
    _, data = archived
    out = export_png(data, tmp_path / "map.png")
    img = cv2.imread(str(out))
    assert img is not None
    picture = job_map(data)
    assert img.shape == picture.image.shape
    rgb = img[:, :, ::-1]
    # legend swatches carry the pass-map colours
    lx, ly, _, _ = picture.legend_rect
    for i, (_label, colour) in enumerate(picture.legend_entries):
        y = ly + 30 + 24 * i + 8
        assert tuple(int(v) for v in rgb[y, lx + 14]) == tuple(colour)
    assert picture.legend_entries[0][1] == pass_colour(0, 4)
    # the map area is the grid's colour picture, scaled
    mx, my, w, h = picture.map_rect
    grid = data.grid()
    expected = cv2.resize(grid_to_rgb(grid, 4), (w, h), interpolation=cv2.INTER_NEAREST)
    same = np.all(rgb[my : my + h, mx : mx + w] == expected, axis=2).mean()
    assert same > 0.9  # all but the drawn path line
    assert img.shape[1] > mx + w + 150  # room for the legend


def test_pdf_report_is_one_page(archived, tmp_path):
    from app.gui.reports.pdf import render_report_image, write_pdf_report

    _, data = archived
    out = write_pdf_report(data, tmp_path / "report.pdf", paper="a4")
    raw = out.read_bytes()
    assert raw.startswith(b"%PDF") and raw.rstrip().endswith(b"%%EOF")
    assert len(re.findall(rb"/Type\s*/Page[^s]", raw)) == 1
    assert re.search(rb"/MediaBox\s*\[\s*0\s+0\s+595(\.\d+)?\s+842", raw)
    image = render_report_image(data, scale=1.0)
    assert (image.width(), image.height()) == (595, 842)
    letter = write_pdf_report(data, tmp_path / "letter.pdf", paper="letter").read_bytes()
    assert re.search(rb"/MediaBox\s*\[\s*0\s+0\s+612(\.\d+)?\s+792", letter)


def test_paper_follows_the_locale():
    from PySide6.QtCore import QLocale

    from app.gui.reports.pdf import default_paper

    assert (
        default_paper(QLocale(QLocale.Language.English, QLocale.Country.UnitedStates)) == "letter"
    )
    assert default_paper(QLocale(QLocale.Language.French, QLocale.Country.Canada)) == "letter"
    assert default_paper(QLocale(QLocale.Language.German, QLocale.Country.Germany)) == "a4"


def _straight_job(tmp_path, length_m=30.0):
    n = int(length_m / 0.05)
    y = np.arange(n) * 0.05
    with Archive.open(tmp_path / "straight.sqlite") as archive:
        record_trajectory(
            archive, "Straight", y / 1.4, np.zeros(n), y, np.zeros(n), required_passes=1
        )
        return load_job_data(archive, "Straight")


@pytest.mark.parametrize("length_m", [30.0, 47.3])
def test_printed_map_shows_every_rolled_cell(tmp_path, length_m):
    """The white-stripes bug: the printed map must show each rolled cell in its colour."""
    from app.gui.reports.pdf import render_report

    data = _straight_job(tmp_path, length_m)
    grid = data.grid()
    scale = 4.0
    image, tf = render_report(data, scale=scale)
    rr, cc = np.nonzero(grid.counts >= 0)
    u, v = tf.to_page(grid.x0_m + cc * grid.cell_size_m, grid.y0_m + rr * grid.cell_size_m)
    # the cells are drawn as vector areas: sample each cell centre in the rendered page
    w, h = image.width(), image.height()
    ptr = image.constBits()
    rgb = np.frombuffer(ptr, np.uint8).reshape(h, image.bytesPerLine() // 4, 4)[:, :w, 2::-1]
    px = rgb[np.round(v * scale).astype(int), np.round(u * scale).astype(int)]
    expected = np.array([pass_colour(int(k), 1) for k in grid.counts[rr, cc]])
    # cells under the drawn roller path (0.7 pt line) or its start dot (2 pt radius) are
    # covered by those on purpose; every other cell must show its own colour
    x = grid.x0_m + cc * grid.cell_size_m
    y = grid.y0_m + rr * grid.cell_size_m
    s = data.samples
    px_m = 1.0 / (tf.scale * scale)  # one image pixel in metres
    near_path = np.abs(x - 0.0) < (0.35 / tf.scale + 2 * px_m)  # the path runs along x = 0
    near_dot = np.hypot(x - s.x_m[0], y - s.y_m[0]) < (2.35 / tf.scale + 2 * px_m)
    ok = np.all(np.abs(px.astype(int) - expected) <= 2, axis=1) | near_path | near_dot
    assert near_path.mean() < 0.2
    rows_missing = sorted(set(rr[~ok].tolist()))
    assert rows_missing == [], f"grid rows not printed: {rows_missing[:10]}"


def test_printed_pdf_has_no_white_rows(tmp_path):
    """The PDF itself, rasterised by poppler (when installed), has no white row in the strip."""
    import shutil
    import subprocess

    from app.gui.reports.pdf import render_report, write_pdf_report

    if shutil.which("pdftoppm") is None:
        pytest.skip("pdftoppm (poppler-utils) not installed")
    data = _straight_job(tmp_path, 60.0)
    _, tf = render_report(data, scale=1.0)
    pdf = write_pdf_report(data, tmp_path / "s.pdf", paper="a4")
    subprocess.run(
        ["pdftoppm", "-r", "144", "-png", "-singlefile", str(pdf), str(tmp_path / "s")], check=True
    )
    img = cv2.imread(str(tmp_path / "s.png"))[:, :, ::-1]
    k = 144 / 72
    grid = data.grid()
    # a column a quarter of the strip in from its left edge, over the strip's whole length
    x = grid.x0_m + grid.counts.shape[1] * grid.cell_size_m * 0.25 - grid.cell_size_m / 2
    top_u, top_v = tf.to_page(x, grid.y0_m + (grid.counts.shape[0] - 1) * grid.cell_size_m)
    _, bot_v = tf.to_page(x, grid.y0_m)
    col = int(round(float(top_u) * k))
    rows = img[int(round(float(top_v) * k)) + 1 : int(round(float(bot_v) * k)) - 1, col]
    white = np.all(rows > 245, axis=1)
    assert not white.any(), f"{int(white.sum())} white pixel rows across the strip"


def test_cli_list_show_export(archived, tmp_path, capsys):
    db, data = archived
    assert main(["archive", "list", "--archive", str(db), "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert listed["jobs"][0]["name"] == "Demo job"
    assert listed["jobs"][0]["status"] == "complete"
    assert listed["jobs"][0]["frames"] == len(data.samples)
    assert listed["jobs"][0]["distance_m"] == pytest.approx(data.job.distance_m, abs=1e-3)

    assert main(["archive", "show", "Demo job", "--archive", str(db), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert set(shown["zones"]) == {"1", "2"} and shown["events"][0]["kind"] == "start"
    # the text form names each zone with the same figures
    assert main(["archive", "show", "Demo job", "--archive", str(db)]) == 0
    text = capsys.readouterr().out
    for zone, z in shown["zones"].items():
        assert (
            f"zone {zone}: {z['area_rolled_m2']:.1f} m2 rolled, {z['pct_at']:.1f} % at target"
            in text
        )

    base = ["--archive", str(db)]
    # georeference with two control points, then every export format
    rc = main(
        ["archive", "georeference", "Demo job", *base, "--crs", "EPSG:32615"]
        + ["--point", "0,0,500000,4100000", "--point", "0,8,500000,4100008.05"]
    )
    assert rc == 0
    printed = capsys.readouterr()
    assert "EPSG:32615" in printed.out and "0.025 m" in printed.out  # 5 cm shared by two points
    with Archive.open(db) as archive:
        assert GEOREF_KEY in archive.job_meta("Demo job")
    assert main(["archive", "stationing", "Demo job", *base, "--start-station", "1+200"]) == 0
    assert "1+200.000" in capsys.readouterr().out
    for fmt, name in (
        ("veta", "v.csv"),
        ("veta-all", "va.csv"),
        ("csv", "c.csv"),
        ("geojson", "g.geojson"),
        ("kml", "k.kmz"),
        ("trajectory", "t.csv"),
        ("png", "m.png"),
        ("pdf", "r.pdf"),
    ):
        out = tmp_path / name
        rc = main(["archive", "export", "Demo job", *base, "--format", fmt, "--out", str(out)])
        assert rc == 0, capsys.readouterr().err
        assert out.stat().st_size > 0
    side = (tmp_path / "v.rollerpath.csv").read_text()
    assert "Station_m" in side and "EPSG:32615" in side
    station = float(side.splitlines()[4].split(",")[6])
    assert 1199.0 < station < 1210.0
    gdoc = json.loads((tmp_path / "g.geojson").read_text())
    assert validate_geojson(gdoc, lonlat=True) == []
    capsys.readouterr()

    def fails(args, words):
        assert main(args) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and all(w in err for w in words), err

    fails(
        ["archive", "export", "nope", *base, "--format", "csv", "--out", str(tmp_path / "x.csv")],
        ["no job 'nope'", "Demo job"],
    )
    assert not (tmp_path / "x.csv").exists()
    fails(
        ["archive", "export", "Demo job", *base, "--format", "veta", "--out", str(db)], ["inputs"]
    )
    fails(
        [
            "archive",
            "georeference",
            "Demo job",
            *base,
            "--crs",
            "EPSG:99999",
            "--point",
            "0,0,1,1",
            "--point",
            "0,5,1,6",
        ],
        ["EPSG:99999"],
    )
    fails(
        ["archive", "georeference", "Demo job", *base, "--crs", "EPSG:32615", "--point", "0,0,1,1"],
        ["at least two"],
    )
    fails(
        [
            "archive",
            "georeference",
            "Demo job",
            *base,
            "--crs",
            "EPSG:32615",
            "--point",
            "0,0,1,1",
            "--point",
            "0,0,1,9",
        ],
        ["coincident"],
    )
    empty = tmp_path / "empty.xml"
    empty.write_text("<LandXML><Surfaces/></LandXML>")
    fails(["archive", "stationing", "Demo job", *base, "--landxml", str(empty)], ["no alignment"])
    with Archive.open(db) as archive:  # the failed commands changed nothing
        assert archive.job_meta("Demo job")[STATIONING_KEY]["start_station_m"] == 1200.0

    assert main(["archive", "delete", "Demo job", "--archive", str(db)]) == 2
    assert "--yes" in capsys.readouterr().err
    assert main(["archive", "rename", "Demo job", "Night 1", "--archive", str(db)]) == 0
    assert main(["archive", "delete", "Night 1", "--archive", str(db), "--yes"]) == 0
    capsys.readouterr()
    assert main(["archive", "list", "--archive", str(db)]) == 0
    assert "no jobs" in capsys.readouterr().out


def test_locked_file_is_named_and_nothing_written(archived, tmp_path, monkeypatch):
    """Excel keeps a CSV it shows locked (PermissionError on Windows): say so, write nothing."""
    import builtins

    from app.core.archive.veta import export_veta, side_file_path

    _, data = archived
    target = tmp_path / "held.csv"
    target.write_text("old")
    real_open = builtins.open

    def locked(file, mode="r", *args, **kwargs):
        if str(file) == str(target) and mode != "r":
            raise PermissionError(13, "The process cannot access the file", str(file))
        return real_open(file, mode, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", locked)
    with pytest.raises(ReportError, match="open in another program"):
        export_veta(data, target)
    monkeypatch.undo()
    assert target.read_text() == "old" and not side_file_path(target).exists()
    assert [p.name for p in tmp_path.iterdir()] == ["jobs.sqlite", "held.csv"] or sorted(
        p.name for p in tmp_path.iterdir()
    ) == ["held.csv", "jobs.sqlite"]


def test_daily_summary_pdf(tmp_path):
    from app.gui.reports.daily import daily_jobs, lot_coverage, write_daily_report

    p = synthetic_pattern(pass_length_m=6.0, lanes=1, passes_per_lane=4)
    june3 = datetime(2026, 6, 3, 14, 0, tzinfo=UTC).timestamp()
    with Archive.open(tmp_path / "day.sqlite") as archive:
        for i, (lot, when) in enumerate(
            (("7", june3), ("7", june3 + 3600), ("8", june3 + 7200), ("7", june3 + 86400))
        ):
            record_trajectory(
                archive,
                f"Run {i}",
                p["time_s"],
                p["x_m"],
                p["y_m"],
                p["heading_deg"],
                site="I-90 km 12",
                lot=lot,
                required_passes=4,
                time_zone="America/Chicago",
                recorded_at=when,
            )
        datas = daily_jobs(archive, "I-90 km 12", datetime(2026, 6, 3).date())
        assert [d.job.name for d in datas] == ["Run 0", "Run 1", "Run 2"]  # not the next day
        lots = lot_coverage(datas)
        assert [(lot, n) for lot, n, *_ in lots] == [("7", 2), ("8", 1)]
        one = datas[0].zone_stats()
        assert lots[0][2] == pytest.approx(2 * one.area_rolled_m2)
        assert lots[0][3] == pytest.approx(one.pct_at)
        out, n = write_daily_report(
            archive, "I-90 km 12", datetime(2026, 6, 3).date(), tmp_path / "day.pdf"
        )
        assert n == 3 and out.read_bytes().startswith(b"%PDF")
        with pytest.raises(ReportError, match="No jobs of site 'Nowhere'"):
            write_daily_report(archive, "Nowhere", datetime(2026, 6, 3).date(), tmp_path / "x.pdf")
    assert not (tmp_path / "x.pdf").exists()


def test_empty_job_exports_explain(tmp_path):
    with Archive.open(tmp_path / "a.sqlite") as archive:
        archive.start_job("empty").close("stopped")
        data = load_job_data(archive, "empty")
    with pytest.raises(ReportError, match="no rolled cells"):
        export_cells_csv(data, tmp_path / "c.csv")
    with pytest.raises(ReportError, match="no trajectory samples"):
        export_trajectory_csv(data, tmp_path / "t.csv")
    assert not (tmp_path / "c.csv").exists()
    assert cv2.imread(str(export_png(data, tmp_path / "m.png"))) is not None  # "nothing rolled"


def test_last_pass_fills_cells_the_sweep_missed(archived):
    import dataclasses

    from app.core.archive.exports import last_pass_fields
    from app.core.passmap import PassGrid

    _, data = archived
    grid = data.grids[1]
    counts = np.pad(grid.counts, ((0, 0), (0, 6)))  # six columns to the right ...
    counts[5, -1] = 2  # ... and one rolled cell there that no recorded pose swept
    wider = PassGrid(counts, grid.x0_m, grid.y0_m, grid.cell_size_m)
    t_img, v_img = last_pass_fields(dataclasses.replace(data, grids={1: wider}), 1)
    stamped = np.isfinite(t_img)
    stamped[5, -1] = False
    rr, cc = np.nonzero(stamped)
    nearest = np.argmin((rr - 5) ** 2 + (cc - (counts.shape[1] - 1)) ** 2)
    assert t_img[5, -1] == t_img[rr[nearest], cc[nearest]]
    assert np.isfinite(v_img[5, -1])
    assert np.isfinite(t_img[:, :-6][grid.counts > 0]).all()


def test_printed_pdf_has_no_seams_between_cells(tmp_path):
    """Rasterised by poppler, the edge between two cells of different pass counts shows a mix
    of their two colours, never a lighter seam (filling each count on its own left
    anti-aliasing seams of paper white between them: up to +115 in R+G+B at 100 dpi)."""
    import shutil
    import subprocess

    from app.gui.reports.pdf import render_report, write_pdf_report

    if shutil.which("pdftoppm") is None:
        pytest.skip("pdftoppm (poppler-utils) not installed")
    p = synthetic_pattern(pass_length_m=6.0, lanes=2, passes_per_lane=4)
    with Archive.open(tmp_path / "j.sqlite") as archive:
        record_trajectory(
            archive,
            "Two lanes",
            p["time_s"],
            p["x_m"],
            p["y_m"],
            p["heading_deg"],
            zone_starts=(400,),
            required_passes=4,
        )
        data = load_job_data(archive, "Two lanes")
    grid = data.grid(data.main_zone())
    _, tf = render_report(data, scale=1.0)
    pdf = write_pdf_report(data, tmp_path / "seams.pdf", paper="a4")
    dpi = 100
    subprocess.run(
        ["pdftoppm", "-r", str(dpi), "-png", "-singlefile", str(pdf), str(tmp_path / "s")],
        check=True,
    )
    img = cv2.imread(str(tmp_path / "s.png"))[:, :, ::-1].astype(int)
    counts, c = grid.counts, grid.cell_size_m
    rr, cc = np.nonzero(
        (counts[:, :-1] > 0) & (counts[:, 1:] > 0) & (counts[:, :-1] != counts[:, 1:])
    )
    assert rr.size > 20  # the two lanes overlap: many such edges
    u, v = tf.to_page(grid.x0_m + (cc + 0.5) * c, grid.y0_m + rr * c)
    k = dpi / 72
    px = img[np.round(v * k).astype(int), np.round(u * k).astype(int)]
    left = np.array([pass_colour(int(n), 4) for n in counts[rr, cc]])
    right = np.array([pass_colour(int(n), 4) for n in counts[rr, cc + 1]])
    excess = px.sum(axis=1) - np.maximum(left.sum(axis=1), right.sum(axis=1))
    assert int(excess.max()) <= 30, f"{int((excess > 30).sum())} lighter seams"
