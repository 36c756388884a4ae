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
    VETA_COLUMNS,
    Georef,
    ReportError,
    export_cells_csv,
    export_geojson,
    export_png,
    export_trajectory_csv,
    job_map,
    load_job_data,
    validate_geojson,
)
from app.core.archive.store import Archive, record_trajectory, synthetic_pattern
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
    cells = [f for f in doc["features"] if f["properties"]["kind"] == "cell"]
    assert [p["properties"]["zone"] for p in paths] == [1, 2]
    assert all(p["geometry"]["type"] == "LineString" for p in paths)
    assert sum(len(p["geometry"]["coordinates"]) for p in paths) == len(data.samples)
    assert len(cells) == sum(int(np.count_nonzero(g.counts)) for g in data.grids.values())
    assert sum(c["properties"]["pass_count"] for c in cells) == sum(
        int(g.counts.sum()) for g in data.grids.values()
    )
    ring = cells[0]["geometry"]["coordinates"][0]
    assert len(ring) == 5 and ring[0] == ring[-1]
    side = math.dist(ring[0], ring[1])
    assert side == pytest.approx(data.config.cell_size_m, abs=1e-3)
    # a cell polygon's centre carries the grid's count there
    c = cells[len(cells) // 2]
    cx = sum(p[0] for p in c["geometry"]["coordinates"][0][:4]) / 4
    cy = sum(p[1] for p in c["geometry"]["coordinates"][0][:4]) / 4
    grid = data.grids[c["properties"]["zone"]]
    assert grid.count_at(cx, cy) == c["properties"]["pass_count"]

    geo = export_geojson(data, tmp_path / "geo.geojson", Georef(500000, 4000000, 90, epsg=32615))
    gdoc = json.loads(geo.read_text())
    assert validate_geojson(gdoc) == []  # rotation keeps rings counter-clockwise
    assert gdoc["crs"]["properties"]["name"].endswith("32615")
    first = gdoc["features"][0]["geometry"]["coordinates"][0]
    x0, y0 = data.samples.x_m[0], data.samples.y_m[0]
    assert first == pytest.approx([500000 + y0, 4000000 - x0], abs=1e-3)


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
    from app.gui.report_pdf import render_report_image, write_pdf_report

    _, data = archived
    out = write_pdf_report(data, tmp_path / "report.pdf")
    raw = out.read_bytes()
    assert raw.startswith(b"%PDF") and raw.rstrip().endswith(b"%%EOF")
    assert len(re.findall(rb"/Type\s*/Page[^s]", raw)) == 1
    assert len(raw) > 20_000  # the map image is in it
    image = render_report_image(data, scale=1.0)
    assert (image.width(), image.height()) == (595, 842)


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

    for fmt, name in (
        ("csv", "c.csv"),
        ("geojson", "g.geojson"),
        ("png", "m.png"),
        ("pdf", "r.pdf"),
    ):
        out = tmp_path / name
        rc = main(
            [
                "archive",
                "export",
                "Demo job",
                "--archive",
                str(db),
                "--format",
                fmt,
                "--out",
                str(out),
            ]
            + ["--easting", "500000", "--northing", "4000000", "--bearing", "10"]
        )
        assert rc == 0, capsys.readouterr().err
        assert out.stat().st_size > 0
    capsys.readouterr()

    assert (
        main(
            [
                "archive",
                "export",
                "nope",
                "--archive",
                str(db),
                "--format",
                "csv",
                "--out",
                str(tmp_path / "x.csv"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "no job 'nope'" in err and "Demo job" in err
    assert not (tmp_path / "x.csv").exists()

    assert main(["archive", "delete", "Demo job", "--archive", str(db)]) == 2
    assert "--yes" in capsys.readouterr().err
    assert main(["archive", "rename", "Demo job", "Night 1", "--archive", str(db)]) == 0
    assert main(["archive", "delete", "Night 1", "--archive", str(db), "--yes"]) == 0
    capsys.readouterr()
    assert main(["archive", "list", "--archive", str(db)]) == 0
    assert "no jobs" in capsys.readouterr().out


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
