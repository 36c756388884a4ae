"""GeoJSON (RFC 7946, WGS84, merged cells) and KML/KMZ exports; the georeference round trip."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
import zipfile

import cv2
import numpy as np
import pytest
from pyproj import Transformer

from app.core.archive.exports import GEOREF_KEY, ReportError, load_job_data
from app.core.archive.gis import export_geojson, export_kml, merge_cells
from app.core.archive.store import Archive
from app.core.archive.trajectories import record_trajectory, synthetic_pattern
from app.core.georef import ControlPoint, fit_georeference

UTM15 = "EPSG:32615"
KML_NS = {"k": "http://www.opengis.net/kml/2.2"}


def area2(ring):
    return sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(ring, ring[1:]))


def covered(polys, rows, cols):
    """Which cell centres lie inside the polygons (outer minus holes)."""
    out = np.zeros((rows, cols), bool)
    for poly in polys:
        outer = np.array(poly.outer[:-1], np.float32).reshape(-1, 1, 2)
        holes = [np.array(h[:-1], np.float32).reshape(-1, 1, 2) for h in poly.holes]
        for r in range(rows):
            for c in range(cols):
                pt = (c + 0.5, r + 0.5)
                if cv2.pointPolygonTest(outer, pt, False) > 0 and not any(
                    cv2.pointPolygonTest(h, pt, False) > 0 for h in holes
                ):
                    out[r, c] = True
    return out


def test_a_strip_is_one_rectangle_and_a_gap_is_a_hole():
    m = np.zeros((50, 6), bool)
    m[:, 1:5] = True
    polys = merge_cells(m)
    assert len(polys) == 1 and polys[0].outer == [(1, 0), (5, 0), (5, 50), (1, 50), (1, 0)]
    m[20, 2] = False
    (poly,) = merge_cells(m)
    assert len(poly.holes) == 1 and area2(poly.holes[0]) == -2  # one cell, clockwise
    assert area2(poly.outer) == 2 * 200  # counter-clockwise, 4 x 50 cells


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_merged_polygons_cover_exactly_the_cells(seed):
    rng = np.random.default_rng(seed)
    m = rng.random((12, 14)) < 0.55
    polys = merge_cells(m)
    area = sum(area2(p.outer) + sum(area2(h) for h in p.holes) for p in polys)
    assert area == 2 * int(m.sum())
    assert (covered(polys, *m.shape) == m).all()
    for p in polys:
        assert area2(p.outer) > 0 and all(area2(h) < 0 for h in p.holes)


@pytest.fixture
def georeferenced(tmp_path):
    p = synthetic_pattern(pass_length_m=8.0, lanes=2, passes_per_lane=3)
    db = tmp_path / "jobs.sqlite"
    # two surveyed marks: the start of the first pass and its end, 8 m up the road,
    # which runs 30 degrees east of north
    b = np.radians(30.0)
    pts = [
        ControlPoint(0.0, 0.0, 500_000.0, 4_100_000.0),
        ControlPoint(0.0, 8.0, 500_000.0 + 8 * np.sin(b), 4_100_000.0 + 8 * np.cos(b)),
    ]
    geo = fit_georeference(pts, UTM15)
    with Archive.open(db) as archive:
        record_trajectory(
            archive, "Geo job", p["time_s"], p["x_m"], p["y_m"], p["heading_deg"], required_passes=3
        )
        archive.set_job_meta("Geo job", GEOREF_KEY, geo.to_dict())
        data = load_job_data(archive, "Geo job")
    assert data.georeference == geo
    return db, data, geo


def test_geojson_round_trip_within_a_centimetre(georeferenced, tmp_path):
    _, data, geo = georeferenced
    doc = json.loads(export_geojson(data, tmp_path / "job.geojson", geo).read_text())
    assert doc["type"] == "FeatureCollection" and "crs" not in doc  # RFC 7946: WGS84 only
    assert "longitude/latitude" in doc["rollerpath"]["coordinates"]
    back = Transformer.from_crs("EPSG:4326", UTM15, always_xy=True)
    path = next(f for f in doc["features"] if f["properties"]["kind"] == "path")
    lonlat = np.array(path["geometry"]["coordinates"])
    assert (np.abs(lonlat[:, 0]) <= 180).all() and (np.abs(lonlat[:, 1]) <= 90).all()
    e, n = back.transform(lonlat[:, 0], lonlat[:, 1])
    s = data.samples
    e_fit, n_fit = geo.to_crs(s.x_m, s.y_m)
    assert np.max(np.hypot(e - e_fit, n - n_fit)) < 0.01
    # the control points themselves: local (0, 8) is the second mark
    assert geo.max_residual_m < 1e-6
    # the merged cells: corners back on the fitted cell corners
    grid = data.grids[1]
    c = grid.cell_size_m
    cells = [f for f in doc["features"] if f["properties"]["kind"] == "cells"]
    for f in cells:
        for poly in f["geometry"]["coordinates"]:
            ring = np.array(poly[0])
            e, n = back.transform(ring[:, 0], ring[:, 1])
            x, y = geo.to_local(e, n)
            # every corner lies on the cell-corner lattice of the grid
            u = (x - grid.x0_m) / c + 0.5
            v = (y - grid.y0_m) / c + 0.5
            assert np.max(np.abs(u - np.round(u))) * c < 0.01
            assert np.max(np.abs(v - np.round(v))) * c < 0.01
            assert area2(ring.tolist()) > 0  # exterior counter-clockwise in lon/lat too


def test_geojson_one_multipolygon_per_pass_count(georeferenced, tmp_path):
    _, data, geo = georeferenced
    doc = json.loads(export_geojson(data, tmp_path / "job.geojson", geo).read_text())
    cells = [f for f in doc["features"] if f["properties"]["kind"] == "cells"]
    grid = data.grids[1]
    counts = np.unique(grid.counts[grid.counts > 0]).tolist()
    assert sorted(f["properties"]["pass_count"] for f in cells) == counts
    assert all(f["geometry"]["type"] == "MultiPolygon" for f in cells)
    n_rolled = int(np.count_nonzero(grid.counts))
    assert sum(f["properties"]["cells"] for f in cells) == n_rolled
    # far fewer polygons than cells: merged, not one square per cell
    assert sum(len(f["geometry"]["coordinates"]) for f in cells) < n_rolled / 20


def test_geojson_without_georeference_says_local(georeferenced, tmp_path):
    _, data, _ = georeferenced
    doc = json.loads(export_geojson(data, tmp_path / "local.geojson", None).read_text())
    assert "local coordinates, not longitude/latitude" in doc["name"]
    assert "NOT longitude/latitude" in doc["rollerpath"]["coordinates"]


def test_kml_and_kmz(georeferenced, tmp_path):
    _, data, geo = georeferenced
    kml = export_kml(data, tmp_path / "job.kml", geo)
    root = ET.parse(kml).getroot()
    marks = root.findall(".//k:Placemark", KML_NS)
    grid = data.grids[1]
    n_counts = len(np.unique(grid.counts[grid.counts > 0]))
    assert len(marks) == n_counts + 1  # one per pass count and the path
    path = [m for m in marks if m.find("k:name", KML_NS).text == "Roller path"][0]
    text = path.find(".//k:coordinates", KML_NS).text.split()
    lon, lat = np.array([[float(v) for v in t.split(",")[:2]] for t in text]).T
    e, n = Transformer.from_crs("EPSG:4326", UTM15, always_xy=True).transform(lon, lat)
    e_fit, n_fit = geo.to_crs(data.samples.x_m, data.samples.y_m)
    assert np.max(np.hypot(e - e_fit, n - n_fit)) < 0.01
    kmz = export_kml(data, tmp_path / "job.kmz", geo)
    with zipfile.ZipFile(kmz) as z:
        assert z.namelist() == ["doc.kml"]
        assert z.read("doc.kml") == kml.read_bytes()


def test_kml_needs_a_georeference(georeferenced, tmp_path):
    _, data, _ = georeferenced
    with pytest.raises(ReportError, match="no georeference"):
        export_kml(data, tmp_path / "x.kml", None)
    assert not (tmp_path / "x.kml").exists()


def test_our_tables_give_metres_for_a_feet_system(georeferenced, tmp_path):
    """The cell and trajectory CSVs say _m: a US-feet system's coordinates come in metres."""
    import csv

    from app.core.archive.tables import export_cells_csv, export_trajectory_csv
    from app.core.georef import US_FOOT_M

    _, data, _ = georeferenced
    ft = fit_georeference(
        [
            ControlPoint(0, 0, 2_000_000.0, 13_000_000.0),
            ControlPoint(0, 8, 2_000_000.0, 13_000_000.0 + 8 / US_FOOT_M),
        ],
        "EPSG:2277",
    )
    with open(export_cells_csv(data, tmp_path / "c.csv", ft), newline="") as fh:
        row = next(csv.DictReader(fh))
    assert float(row["CellE_m"]) == pytest.approx(
        2_000_000.0 * US_FOOT_M + float(row["CellX_m"]), abs=2e-3
    )
    with open(export_trajectory_csv(data, tmp_path / "t.csv", ft), newline="") as fh:
        first = next(csv.DictReader(fh))
    assert float(first["northing_m"]) == pytest.approx(
        13_000_000.0 * US_FOOT_M + float(first["y_m"]), abs=2e-3
    )
