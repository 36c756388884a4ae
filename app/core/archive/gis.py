"""GIS exports of an archived job: GeoJSON (RFC 7946) and KML / KMZ for Google Earth.

Cells are merged: all cells with the same pass count become one MultiPolygon (GeoJSON) or one
Placemark of polygons (KML), outlined along the cell edges. The outline is traced exactly on the
grid's corner lattice (`merge_cells`): every cell contributes its four edges counter-clockwise,
edges shared by two cells of the set cancel, and the rest chain into rings - outer rings
counter-clockwise, holes clockwise, as RFC 7946 asks. Where two cells touch only at a corner the
chain turns left, so rings never cross. Collinear points are dropped, so a straight strip is a
rectangle of four corners, whatever its length.

Coordinates. With a georeference (app.core.georef) positions are WGS84 longitude/latitude, as
RFC 7946 requires, with 8 decimals (about 1 mm). Without one, the GeoJSON holds the job's local
metres and says so: its name ends in "(local coordinates, not longitude/latitude)" and the
`rollerpath.coordinates` member explains the frame; GIS tools would otherwise read metres as
degrees. KML has no local mode: Google Earth needs longitude/latitude, so a KML export of a job
without georeference is refused with a message saying how to georeference it.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

import cv2
import numpy as np

from app.core.archive.jobdata import JobData, ReportError, write_files
from app.core.georef import Georeference
from app.core.passmap import PassGrid, pass_colour

LONLAT_DECIMALS = 8
LOCAL_DECIMALS = 3


# ------------------------------------------------------------------------------- merging cells
Ring = list[tuple[int, int]]  # corner lattice points (col, row); closed: first == last


@dataclass(frozen=True)
class CellPolygon:
    """One polygon of merged cells on the corner lattice: outer ring and holes."""

    outer: Ring
    holes: tuple[Ring, ...]


def _ring_area2(ring: Ring) -> int:
    return sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(ring, ring[1:]))


def _simplify(ring: Ring) -> Ring:
    pts = ring[:-1]
    out: list[tuple[int, int]] = []
    n = len(pts)
    for i in range(n):
        a, b, c = pts[i - 1], pts[i], pts[(i + 1) % n]
        if (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]) != 0:
            out.append(b)
    out.append(out[0])
    return out


def merge_cells(mask: np.ndarray) -> list[CellPolygon]:
    """Outline the True cells of a (rows x cols) mask; row 0 is the smallest y.

    Corner (c, r) is the lower-left corner of cell (row r, col c).
    """
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return []
    p = np.pad(m, 1)
    inner = p[1:-1, 1:-1]
    below, above = p[:-2, 1:-1], p[2:, 1:-1]
    left, right = p[1:-1, :-2], p[1:-1, 2:]
    edges: dict[tuple[int, int], list[tuple[int, int]]] = defaultdict(list)
    for side, (dc0, dr0, dc1, dr1) in (
        (inner & ~below, (0, 0, 1, 0)),
        (inner & ~right, (1, 0, 1, 1)),
        (inner & ~above, (1, 1, 0, 1)),
        (inner & ~left, (0, 1, 0, 0)),
    ):
        rr, cc = np.nonzero(side)
        for r, c in zip(rr.tolist(), cc.tolist()):
            edges[(c + dc0, r + dr0)].append((c + dc1, r + dr1))

    def pop_edge(at: tuple[int, int], din: tuple[int, int] | None) -> tuple[int, int]:
        outs = edges[at]
        if len(outs) > 1 and din is not None:
            # a corner shared diagonally: take the left turn, so rings stay simple
            outs.sort(key=lambda q: din[0] * (q[1] - at[1]) - din[1] * (q[0] - at[0]))
        nxt = outs.pop()
        if not outs:
            del edges[at]
        return nxt

    rings: list[Ring] = []
    while edges:
        start = next(iter(edges))
        ring = [start]
        prev, cur = start, pop_edge(start, None)
        while True:
            ring.append(cur)
            if cur == start:
                break
            nxt = pop_edge(cur, (cur[0] - prev[0], cur[1] - prev[1]))
            prev, cur = cur, nxt
        rings.append(_simplify(ring))
    outers = [r for r in rings if _ring_area2(r) > 0]
    holes = [r for r in rings if _ring_area2(r) < 0]
    polys: dict[int, list[Ring]] = {i: [] for i in range(len(outers))}
    contours = [np.array(r[:-1], np.float32).reshape(-1, 1, 2) for r in outers]
    areas = [_ring_area2(r) for r in outers]
    for hole in holes:
        # a point just inside the hole: the middle of its first edge moved a quarter to the
        # hole's interior side (holes run clockwise, so the interior is on the right)
        (x0, y0), (x1, y1) = hole[0], hole[1]
        mx, my = (x0 + x1) / 2, (y0 + y1) / 2
        dx, dy = np.sign(x1 - x0), np.sign(y1 - y0)
        probe = (float(mx + dy * 0.25), float(my - dx * 0.25))
        best = None
        for i, cnt in enumerate(contours):
            if cv2.pointPolygonTest(cnt, probe, False) > 0 and (
                best is None or areas[i] < areas[best]
            ):
                best = i
        if best is not None:
            polys[best].append(hole)
    return [CellPolygon(outers[i], tuple(polys[i])) for i in range(len(outers))]


def pass_count_polygons(grid: PassGrid) -> dict[int, list[CellPolygon]]:
    counts = np.asarray(grid.counts)
    out: dict[int, list[CellPolygon]] = {}
    if counts.size == 0:
        return out
    for k in np.unique(counts[counts > 0]).tolist():
        out[int(k)] = merge_cells(counts == k)
    return out


def _lattice_to_local(grid: PassGrid, ring: Ring) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(ring, dtype=np.float64)
    c = grid.cell_size_m
    return grid.x0_m + (a[:, 0] - 0.5) * c, grid.y0_m + (a[:, 1] - 0.5) * c


# ------------------------------------------------------------------------------- positions
def _positions(georef: Georeference | None, x: np.ndarray, y: np.ndarray) -> list[list[float]]:
    if georef is None:
        return [
            [round(float(a), LOCAL_DECIMALS), round(float(b), LOCAL_DECIMALS)] for a, b in zip(x, y)
        ]
    lon, lat = georef.to_lonlat(x, y)
    return [
        [round(float(a), LONLAT_DECIMALS), round(float(b), LONLAT_DECIMALS)]
        for a, b in zip(lon, lat)
    ]


def _coverage(count: int, required: int, top: int) -> str:
    return "below" if count < required else ("over" if count > top else "at")


def coordinates_note(georef: Georeference | None) -> str:
    if georef is None:
        return (
            "local metres of the job's ground frame (x to the right of the first forward "
            "direction, y forward), NOT longitude/latitude: the job has no georeference"
        )
    return f"WGS84 longitude/latitude (from {georef.crs} {georef.crs_name})"


# ------------------------------------------------------------------------------- GeoJSON
def geojson_document(data: JobData, georef: Georeference | None = None) -> dict:
    """An RFC 7946 FeatureCollection: one path LineString per zone, one MultiPolygon per zone
    and pass count (the merged cells)."""
    features: list[dict] = []
    s = data.samples
    required = data.config.required_passes
    top = required + data.config.over_margin
    zones = sorted(set(s.zone.tolist()) | set(data.zones))
    for zone in zones:
        mask = (s.zone == zone) & np.isfinite(s.x_m) & np.isfinite(s.y_m)
        if mask.sum() >= 2:
            features.append(
                {
                    "type": "Feature",
                    "geometry": {
                        "type": "LineString",
                        "coordinates": _positions(georef, s.x_m[mask], s.y_m[mask]),
                    },
                    "properties": {
                        "kind": "path",
                        "job": data.job.name,
                        "zone": int(zone),
                        "frames": int(mask.sum()),
                    },
                }
            )
        grid = data.grids.get(zone)
        if grid is None:
            continue
        cell_area = grid.cell_size_m**2
        for count, polys in pass_count_polygons(grid).items():
            multi = []
            for poly in polys:
                rings = [poly.outer, *poly.holes]
                multi.append([_positions(georef, *_lattice_to_local(grid, r)) for r in rings])
            n_cells = int(np.count_nonzero(np.asarray(grid.counts) == count))
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "MultiPolygon", "coordinates": multi},
                    "properties": {
                        "kind": "cells",
                        "zone": int(zone),
                        "pass_count": int(count),
                        "target_pass_count": required,
                        "coverage": _coverage(count, required, top),
                        "cells": n_cells,
                        "area_m2": round(n_cells * cell_area, 3),
                    },
                }
            )
        from app.core.thermal.gis import temperature_layers  # radiometric jobs only

        for props, polys in temperature_layers(data.meta, grid, merge_cells, int(zone)):
            multi = [
                [_positions(georef, *_lattice_to_local(grid, r)) for r in [p.outer, *p.holes]]
                for p in polys
            ]
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "MultiPolygon", "coordinates": multi},
                    "properties": {"zone": int(zone), **props},
                }
            )
    name = (
        data.job.name if georef else f"{data.job.name} (local coordinates, not longitude/latitude)"
    )
    doc: dict[str, Any] = {
        "type": "FeatureCollection",
        "name": name,
        "features": features,
        "rollerpath": {
            "job": data.job.name,
            "coordinates": coordinates_note(georef),
            "georeference": georef.to_dict() if georef else None,
            "required_passes": required,
            "cell_size_m": data.config.cell_size_m,
            "roller_width_m": data.config.roller_width_m,
        },
    }
    if georef is not None:
        xs, ys = (
            s.x_m[np.isfinite(s.x_m) & np.isfinite(s.y_m)],
            s.y_m[np.isfinite(s.x_m) & np.isfinite(s.y_m)],
        )
        if xs.size:
            lon, lat = georef.to_lonlat(xs, ys)
            doc["bbox"] = [
                round(float(lon.min()), LONLAT_DECIMALS),
                round(float(lat.min()), LONLAT_DECIMALS),
                round(float(lon.max()), LONLAT_DECIMALS),
                round(float(lat.max()), LONLAT_DECIMALS),
            ]
    return doc


def export_geojson(
    data: JobData, path: str | os.PathLike, georef: Georeference | None = None
) -> Path:
    doc = geojson_document(data, georef)
    if not doc["features"]:
        raise ReportError(f"Job {data.job.name!r} has no trajectory or pass map to export.")
    path = Path(path)
    write_files(
        [(path, (json.dumps(doc, separators=(",", ":")) + "\n").encode("utf-8"))],
        protect=(data.archive_path,),
    )
    return path


def validate_geojson(doc: Any, lonlat: bool = False) -> list[str]:
    """Problems with the structure of a GeoJSON FeatureCollection (empty list: valid):
    RFC 7946 geometry shapes, closed rings, exterior rings counter-clockwise, holes clockwise,
    and (when `lonlat`) positions within longitude/latitude ranges."""
    problems: list[str] = []

    def position(p: Any, where: str) -> None:
        if not (
            isinstance(p, list)
            and len(p) >= 2
            and all(isinstance(v, int | float) and math.isfinite(v) for v in p)
        ):
            problems.append(f"{where}: bad position {p!r}")
        elif lonlat and not (-180 <= p[0] <= 180 and -90 <= p[1] <= 90):
            problems.append(f"{where}: {p!r} is not longitude/latitude")

    def polygon(rings: Any, where: str) -> None:
        if not isinstance(rings, list) or not rings:
            problems.append(f"{where}: a Polygon needs rings")
            return
        for i, ring in enumerate(rings):
            if not isinstance(ring, list) or len(ring) < 4 or ring[0] != ring[-1]:
                problems.append(f"{where}: a ring needs 4+ positions, first = last")
                continue
            for p in ring:
                position(p, where)
            area2 = sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(ring, ring[1:]))
            if i == 0 and area2 <= 0:
                problems.append(f"{where}: exterior ring is not counter-clockwise")
            if i > 0 and area2 >= 0:
                problems.append(f"{where}: a hole is not clockwise")

    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        return ["not a FeatureCollection"]
    feats = doc.get("features")
    if not isinstance(feats, list):
        return ["features is not a list"]
    for i, f in enumerate(feats):
        where = f"feature {i}"
        if not isinstance(f, dict) or f.get("type") != "Feature":
            problems.append(f"{where}: not a Feature")
            continue
        if "properties" not in f or not (
            f["properties"] is None or isinstance(f["properties"], dict)
        ):
            problems.append(f"{where}: properties missing")
        g = f.get("geometry")
        if g is None:
            continue
        kind, coords = g.get("type"), g.get("coordinates")
        if kind == "Point":
            position(coords, where)
        elif kind == "LineString":
            if not isinstance(coords, list) or len(coords) < 2:
                problems.append(f"{where}: a LineString needs two or more positions")
            else:
                for p in coords:
                    position(p, where)
        elif kind in ("Polygon", "MultiPolygon"):
            polys = [coords] if kind == "Polygon" else coords
            if not isinstance(polys, list) or not polys:
                problems.append(f"{where}: a {kind} needs polygons")
                continue
            for poly in polys:
                polygon(poly, where)
        else:
            problems.append(f"{where}: unexpected geometry {kind!r}")
    return problems


# ------------------------------------------------------------------------------- KML / KMZ
def _kml_colour(rgb: tuple[int, int, int], alpha: int = 0xB0) -> str:
    r, g, b = (int(v) for v in rgb)
    return f"{alpha:02x}{b:02x}{g:02x}{r:02x}"  # KML is aabbggrr


def _kml_coords(positions: list[list[float]]) -> str:
    return " ".join(f"{p[0]:.{LONLAT_DECIMALS}f},{p[1]:.{LONLAT_DECIMALS}f},0" for p in positions)


def kml_document(data: JobData, georef: Georeference | None) -> str:
    if georef is None:
        raise ReportError(
            f"Job {data.job.name!r} has no georeference, and Google Earth needs longitude/"
            "latitude. Georeference it first (archive georeference ... --crs EPSG:NNNN --point "
            "X,Y,E,N --point X,Y,E,N, or the Georeference button of the archive form)."
        )
    required = data.config.required_passes
    top = required + data.config.over_margin
    out = io.StringIO()
    w = out.write
    w('<?xml version="1.0" encoding="UTF-8"?>\n')
    w('<kml xmlns="http://www.opengis.net/kml/2.2">\n<Document>\n')
    w(f"<name>{escape(data.job.name)}</name>\n")
    w(
        f"<description>{escape(coordinates_note(georef))}; {required} passes required; "
        f"cell {data.config.cell_size_m:g} m</description>\n"
    )
    counts_seen = sorted(
        {int(k) for g in data.grids.values() for k in np.unique(g.counts[g.counts > 0])}
    )
    for k in counts_seen:
        colour = _kml_colour(pass_colour(k, required, data.config.over_margin))
        w(
            f'<Style id="pass{k}"><LineStyle><width>0</width></LineStyle>'
            f"<PolyStyle><color>{colour}</color><outline>0</outline></PolyStyle></Style>\n"
        )
    w('<Style id="path"><LineStyle><color>ffa03c28</color><width>2</width></LineStyle></Style>\n')
    s = data.samples
    for zone in sorted(set(s.zone.tolist()) | set(data.zones)):
        w(f"<Folder><name>Zone {int(zone)}</name>\n")
        grid = data.grids.get(zone)
        if grid is not None:
            for k, polys in pass_count_polygons(grid).items():
                w(
                    f"<Placemark><name>{k} pass{'es' if k != 1 else ''} "
                    f"({_coverage(k, required, top)})</name><styleUrl>#pass{k}</styleUrl>"
                    "<MultiGeometry>\n"
                )
                _kml_polygons(w, polys, grid, georef)
                w("</MultiGeometry></Placemark>\n")
            _kml_temperatures(w, data, grid, georef, int(zone))
        mask = (s.zone == zone) & np.isfinite(s.x_m) & np.isfinite(s.y_m)
        if mask.sum() >= 2:
            w("<Placemark><name>Roller path</name><styleUrl>#path</styleUrl><LineString>")
            w("<tessellate>1</tessellate><coordinates>")
            w(_kml_coords(_positions(georef, s.x_m[mask], s.y_m[mask])))
            w("</coordinates></LineString></Placemark>\n")
        w("</Folder>\n")
    w("</Document>\n</kml>\n")
    return out.getvalue()


def _kml_polygons(w: Any, polys: Any, grid: PassGrid, georef: Georeference | None) -> None:
    """KML <Polygon> elements (outer ring and holes) of lattice polygons on `grid`."""
    for poly in polys:
        w("<Polygon><outerBoundaryIs><LinearRing><coordinates>")
        w(_kml_coords(_positions(georef, *_lattice_to_local(grid, poly.outer))))
        w("</coordinates></LinearRing></outerBoundaryIs>")
        for hole in poly.holes:
            w("<innerBoundaryIs><LinearRing><coordinates>")
            w(_kml_coords(_positions(georef, *_lattice_to_local(grid, hole))))
            w("</coordinates></LinearRing></innerBoundaryIs>")
        w("</Polygon>\n")


def _kml_temperatures(
    w: Any, data: JobData, grid: PassGrid, georef: Georeference | None, zone: int = 1
) -> None:
    """The temperature layers of a radiometric job (app.core.thermal.gis), one folder."""
    from app.core.thermal.gis import temperature_layers
    from app.core.thermal.palette import BELOW_COLOURS, temperature_rgb, zone_scale

    layers = list(temperature_layers(data.meta, grid, merge_cells, zone))
    if not layers:
        return
    lo, hi, cess = zone_scale(data.meta, zone)  # the colours of the map on screen and the PDF
    w("<Folder><name>Surface temperature</name><visibility>0</visibility>\n")
    for props, polys in layers:
        if "temp_from_c" in props:
            name = f"{props['layer'].replace('_', ' ')} {props['temp_from_c']:g}-{props['temp_to_c']:g} C"
            mid = (props["temp_from_c"] + props["temp_to_c"]) / 2
            r, g, b = (int(v) for v in temperature_rgb([mid], lo, hi, cess)[0])
            rgb = (r, g, b)
        else:
            name = f"passes below cessation ({props['cessation_temp_c']:g} C)"
            rgb = BELOW_COLOURS[1]
        w(
            f"<Placemark><name>{escape(name)}</name><visibility>0</visibility><Style><PolyStyle>"
            f"<color>{_kml_colour(rgb)}</color><outline>0</outline></PolyStyle></Style>"
            "<MultiGeometry>\n"
        )
        _kml_polygons(w, polys, grid, georef)
        w("</MultiGeometry></Placemark>\n")
    w("</Folder>\n")


def export_kml(data: JobData, path: str | os.PathLike, georef: Georeference | None = None) -> Path:
    """KML, or KMZ (zipped, doc.kml inside) when the file name ends in .kmz."""
    text = kml_document(data, georef)
    path = Path(path)
    if path.suffix.lower() == ".kmz":
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("doc.kml", text)
        payload = buf.getvalue()
    else:
        payload = text.encode("utf-8")
    write_files([(path, payload)], protect=(data.archive_path,))
    return path
