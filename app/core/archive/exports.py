"""QC/QA exports of an archived job: map picture, cell CSV (Veta layout), trajectory CSV, GeoJSON.

Everything here is Qt-free (numpy + OpenCV); the one-page PDF is drawn with Qt in
`app/gui/report_pdf.py` from the same `JobData` and the same map picture.

Coordinates. By default the exports use the job's local ground frame: metres, x to the right of
the first frame's forward direction, y forward (DESIGN.md); the cell CSV then has CellE = x and
CellN = y. With a `Georef` (the easting / northing of the start point and the compass bearing of
the first forward direction, degrees clockwise from grid north) every point is rotated and
shifted onto the grid:

    E = E0 + x cos(b) + y sin(b)        N = N0 - x sin(b) + y cos(b)

so forward (+y) points along bearing b and the roller's compass bearing is b - heading_deg.

Cell CSV ("Veta-compatible"): one row per rolled cell with the columns of the intelligent-
compaction exports that FHWA's Veta imports (Time, CellN_m, CellE_m, Elevation_m, PassCount,
TargPassCount, Speed_km/h, Machine, DesignName) followed by RollerPath's own (Zone, CellX_m,
CellY_m, CellSize_m). Time is the moment of the cell's last pass (UTC), found by sweeping the
reference line of the recorded trajectory over the grid; Speed is the roller speed then.
Elevation is 0: one camera gives no height.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as dt
import io
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.core.archive.records import Event, JobInfo, Samples
from app.core.archive.store import Archive
from app.core.errors import RollerPathError
from app.core.georef import Georeference
from app.core.passmap import (
    PassGrid,
    PassMapConfig,
    PassMapStats,
    grid_statistics,
    grid_to_rgb,
    pass_colour,
)
from app.core.stationing import Stationing, stationing_from_dict

VETA_COLUMNS = (
    "Time",
    "CellN_m",
    "CellE_m",
    "Elevation_m",
    "PassCount",
    "TargPassCount",
    "Speed_km/h",
    "Machine",
    "DesignName",
    "Zone",
    "CellX_m",
    "CellY_m",
    "CellSize_m",
)
TRAJECTORY_COLUMNS = (
    "frame",
    "time_s",
    "x_m",
    "y_m",
    "heading_deg",
    "speed_m_s",
    "distance_m",
    "n_features",
    "confidence",
    "low_confidence",
    "zone",
    "status",
)
GEOREF_TRAJECTORY_COLUMNS = ("easting_m", "northing_m", "bearing_deg")
FORMATS = ("veta", "veta-all", "geojson", "kml", "csv", "trajectory", "png", "pdf")
FORMAT_SUFFIX = {
    "veta": ".csv",
    "veta-all": ".csv",
    "geojson": ".geojson",
    "kml": ".kml",
    "csv": ".csv",
    "trajectory": ".csv",
    "png": ".png",
    "pdf": ".pdf",
}


GEOREF_KEY = "georeference"  # job_meta keys
STATIONING_KEY = "stationing"


class ReportError(RollerPathError):
    """An export could not be made (bad options, nothing to export, unwritable file)."""


# --------------------------------------------------------------------------------- georeference
@dataclass(frozen=True)
class Georef:
    """Local ground metres -> grid easting / northing (a rotation and a shift)."""

    easting_m: float = 0.0
    northing_m: float = 0.0
    bearing_deg: float = 0.0  # compass bearing of the first frame's forward (+y) direction
    epsg: int | None = None  # optional: the grid's EPSG code, written into the GeoJSON

    def __post_init__(self) -> None:
        for name in ("easting_m", "northing_m", "bearing_deg"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ReportError(
                    f"The georeference {name} must be a finite number (got {value!r})."
                )

    def apply(self, x_m: np.ndarray, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        b = math.radians(self.bearing_deg)
        x = np.asarray(x_m, dtype=np.float64)
        y = np.asarray(y_m, dtype=np.float64)
        east = self.easting_m + x * math.cos(b) + y * math.sin(b)
        north = self.northing_m - x * math.sin(b) + y * math.cos(b)
        return east, north

    def to_crs(self, x_m: np.ndarray, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The same interface as app.core.georef.Georeference (either can be passed)."""
        return self.apply(x_m, y_m)

    def grid_bearing(self, heading_deg: np.ndarray) -> np.ndarray:
        return self.compass_bearing(heading_deg)

    def compass_bearing(self, heading_deg: np.ndarray) -> np.ndarray:
        """Roller heading (counter-clockwise from the first forward) -> compass bearing."""
        return np.mod(self.bearing_deg - np.asarray(heading_deg, dtype=np.float64), 360.0)

    def north_in_local(self) -> tuple[float, float]:
        """Unit vector (x, y) of grid north in the local frame."""
        b = math.radians(self.bearing_deg)
        return -math.sin(b), math.cos(b)

    def as_georeference(self) -> Georeference | None:
        """The same transform as a Georeference (None without an EPSG code: no lon/lat)."""
        if not self.epsg:
            return None
        return Georeference(
            crs=f"EPSG:{int(self.epsg)}",
            rotation_deg=-self.bearing_deg,
            scale=1.0,
            easting0=self.easting_m,
            northing0=self.northing_m,
        )


AnyGeoref = Georef | Georeference  # the old bearing form or a fitted georeference


def _coords(
    georef: AnyGeoref | None, x: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    if georef is None:
        return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    return georef.to_crs(x, y)


# --------------------------------------------------------------------------------- job data
@dataclass(frozen=True)
class JobData:
    """Everything the exports need from one archived job (load once, export many)."""

    job: JobInfo
    samples: Samples
    events: list[Event]
    grids: dict[int, PassGrid]
    stats: dict[int, PassMapStats]
    config: PassMapConfig
    archive_path: str = ""
    extra: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)  # the job's `job_meta` (georeference, stationing)

    @property
    def georeference(self) -> Georeference | None:
        """The job's stored georeference (app.core.georef), or None."""
        stored = self.meta.get(GEOREF_KEY)
        return Georeference.from_dict(stored) if stored else None

    @property
    def stationing(self) -> Stationing | None:
        """The job's stored stationing (app.core.stationing), or None."""
        stored = self.meta.get(STATIONING_KEY)
        return stationing_from_dict(stored, self.georeference) if stored else None

    @property
    def zones(self) -> list[int]:
        return sorted(self.grids)

    def main_zone(self) -> int | None:
        """The zone a one-map report shows: the one with most rolled cells (ties: the last)."""
        if not self.grids:
            return None
        return max(self.grids, key=lambda z: (int(np.count_nonzero(self.grids[z].counts)), z))

    def grid(self, zone: int | None = None) -> PassGrid:
        zone = self.main_zone() if zone is None else zone
        if zone is None or zone not in self.grids:
            if zone is not None and self.grids:
                raise ReportError(
                    f"Job {self.job.name!r} has no zone {zone}; zones: "
                    f"{', '.join(str(z) for z in self.zones)}."
                )
            return PassGrid(np.zeros((0, 0), np.int32), 0.0, 0.0, self.config.cell_size_m)
        return self.grids[zone]

    def zone_stats(self, zone: int | None = None) -> PassMapStats:
        zone = self.main_zone() if zone is None else zone
        if zone is not None and zone in self.stats:
            return self.stats[zone]
        return grid_statistics(
            self.grid(zone), self.config.required_passes, self.config.over_margin
        )

    def zone_samples(self, zone: int | None) -> np.ndarray:
        """Boolean mask of the samples of `zone` (all samples when zone is None)."""
        if zone is None:
            return np.ones(len(self.samples), dtype=bool)
        return self.samples.zone == zone


def load_job_data(archive: Archive, name_or_id: str | int | JobInfo) -> JobData:
    job = archive.get_job(name_or_id)
    config = archive.passmap_config(job)
    grids = archive.job_grids(job)
    stats = {
        zone: grid_statistics(grid, config.required_passes, config.over_margin)
        for zone, grid in grids.items()
    }
    return JobData(
        job=job,
        samples=archive.load_samples(job),
        events=archive.load_events(job),
        grids=grids,
        stats=stats,
        config=config,
        archive_path=str(archive.path),
        meta=archive.job_meta(job),
    )


# --------------------------------------------------------------------------------- map picture
@dataclass(frozen=True)
class MapPicture:
    image: np.ndarray  # HxWx3 uint8 RGB
    map_rect: tuple[int, int, int, int]  # x, y, w, h of the map inside the picture
    legend_rect: tuple[int, int, int, int]
    pixels_per_cell: float
    legend_entries: tuple[tuple[str, tuple[int, int, int]], ...]


_FONT = cv2.FONT_HERSHEY_SIMPLEX
_INK = (30, 30, 30)
_PATH_COLOUR = (40, 60, 160)


def legend_entries(required: int, over_margin: int = 2) -> list[tuple[str, tuple[int, int, int]]]:
    entries = [("not rolled", pass_colour(0, required, over_margin))]
    for count in range(1, required):
        entries.append(
            (f"{count} pass{'es' if count > 1 else ''}", pass_colour(count, required, over_margin))
        )
    top = required + over_margin
    label = (
        f"{required} passes (target)" if over_margin == 0 else f"{required}-{top} passes (target)"
    )
    entries.append((label, pass_colour(required, required, over_margin)))
    entries.append((f"over {top}: over-rolled", pass_colour(top + 1, required, over_margin)))
    return entries


def _nice_length(max_m: float) -> float:
    best = 0.1
    for exp in range(-1, 5):
        for m in (1, 2, 5):
            value = m * 10.0**exp
            if value <= max_m:
                best = value
    return best


def _text(
    img: np.ndarray,
    text: str,
    org: tuple[int, int],
    scale: float = 0.5,
    thick: int = 1,
    colour=_INK,
) -> None:
    cv2.putText(img, text, (int(org[0]), int(org[1])), _FONT, scale, colour, thick, cv2.LINE_AA)


def _fmt_len(m: float) -> str:
    return f"{m:g} m" if m >= 1 else f"{m * 100:g} cm"


def render_map(
    grid: PassGrid,
    required_passes: int,
    over_margin: int = 2,
    path_xy: np.ndarray | None = None,
    georef: AnyGeoref | None = None,
    title: str = "",
    subtitle: str = "",
    target_px: int = 900,
    max_px: int = 2400,
) -> MapPicture:
    """The pass map with legend, north (or forward) arrow and scale bar, as an RGB array.

    The map is drawn forward (+y) up, `path_xy` (N x 2 local metres) as a thin line on top.
    """
    counts = np.asarray(grid.counts)
    rows, cols = counts.shape if counts.ndim == 2 else (0, 0)
    if rows and cols:
        rgb = grid_to_rgb(grid, required_passes, over_margin)
        ppc = min(12.0, max(1.0, math.floor(target_px / max(rows, cols))))
        if max(rows, cols) * ppc > max_px:
            ppc = max_px / max(rows, cols)
        w, h = max(1, int(round(cols * ppc))), max(1, int(round(rows * ppc)))
        map_img = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_NEAREST)
    else:
        ppc = 1.0
        w = h = 240
        map_img = np.full((h, w, 3), 255, np.uint8)
        _text(map_img, "nothing rolled", (60, 125), 0.55)
    cell = grid.cell_size_m

    if path_xy is not None and rows and cols and len(path_xy) >= 2:
        pts = np.asarray(path_xy, dtype=np.float64)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        u = ((pts[:, 0] - grid.x0_m) / cell + 0.5) * ppc
        v = (rows - 0.5 - (pts[:, 1] - grid.y0_m) / cell) * ppc
        poly = np.round(np.stack([u, v], axis=1) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(map_img, [poly], False, _PATH_COLOUR, 1, cv2.LINE_AA, shift=4)
        cv2.circle(map_img, (int(u[0]), int(v[0])), 4, (0, 0, 0), -1, cv2.LINE_AA)
        cv2.circle(map_img, (int(u[-1]), int(v[-1])), 4, _PATH_COLOUR, 2, cv2.LINE_AA)

    entries = legend_entries(required_passes, over_margin)
    left, top, right_w, bottom = 90, 64 if title else 24, 230, 80
    legend_h = 34 + 24 * len(entries) + 40
    canvas_h = top + max(h, legend_h) + bottom
    canvas_w = left + max(w, 260) + right_w + 20
    for text, scale, thick in ((title, 0.7, 2), (subtitle, 0.45, 1)):
        if text:
            canvas_w = max(canvas_w, cv2.getTextSize(text, _FONT, scale, thick)[0][0] + 32)
    canvas = np.full((canvas_h, canvas_w, 3), 255, np.uint8)
    mx, my = left, top
    canvas[my : my + h, mx : mx + w] = map_img
    cv2.rectangle(canvas, (mx - 1, my - 1), (mx + w, my + h), (120, 120, 120), 1)

    if title:
        _text(canvas, title, (16, 28), 0.7, 2)
    if subtitle:
        _text(canvas, subtitle, (16, 52), 0.45)

    # legend
    lx = mx + max(w, 260) + 20
    ly = my
    _text(canvas, "Pass count", (lx, ly + 16), 0.55, 1)
    for i, (label, colour) in enumerate(entries):
        y0 = ly + 30 + 24 * i
        cv2.rectangle(canvas, (lx, y0), (lx + 28, y0 + 16), tuple(int(c) for c in colour), -1)
        cv2.rectangle(canvas, (lx, y0), (lx + 28, y0 + 16), (90, 90, 90), 1)
        _text(canvas, label, (lx + 36, y0 + 13), 0.45)
    y_path = ly + 30 + 24 * len(entries) + 8
    if path_xy is not None:
        cv2.line(canvas, (lx, y_path + 8), (lx + 28, y_path + 8), _PATH_COLOUR, 2, cv2.LINE_AA)
        _text(canvas, "roller path", (lx + 36, y_path + 13), 0.45)
    legend_rect = (lx, ly, right_w, legend_h)

    # north / forward arrow, left of the map
    ax, ay, length = left // 2, my + 60, 34
    if georef is not None:
        nx, ny = georef.north_in_local()
        label = "N"
    else:
        nx, ny = 0.0, 1.0
        label = "Fwd"
    tip = (int(round(ax + nx * length / 2)), int(round(ay - ny * length / 2)))
    tail = (int(round(ax - nx * length / 2)), int(round(ay + ny * length / 2)))
    cv2.arrowedLine(canvas, tail, tip, _INK, 2, cv2.LINE_AA, tipLength=0.35)
    size = cv2.getTextSize(label, _FONT, 0.55, 2)[0]
    lab_x = int(ax + nx * (length / 2 + 14) - size[0] / 2)
    lab_y = int(ay - ny * (length / 2 + 14) + size[1] / 2)
    _text(canvas, label, (lab_x, lab_y), 0.55, 2)

    # scale bar under the map
    if rows and cols:
        px_per_m = ppc / cell
        bar_m = _nice_length(max(w, 260) * 0.4 / px_per_m)
        bar_px = max(2, int(round(bar_m * px_per_m)))
        bx, by = mx, my + h + 24
        half = bar_px // 2
        cv2.rectangle(canvas, (bx, by), (bx + half, by + 8), _INK, -1)
        cv2.rectangle(canvas, (bx + half, by), (bx + bar_px, by + 8), (255, 255, 255), -1)
        cv2.rectangle(canvas, (bx, by), (bx + bar_px, by + 8), _INK, 1)
        _text(canvas, "0", (bx - 4, by + 26), 0.45)
        _text(canvas, _fmt_len(bar_m), (bx + bar_px - 10, by + 26), 0.45)
        _text(canvas, f"cell {_fmt_len(cell)}", (bx + bar_px + 50, by + 26), 0.45)
    return MapPicture(canvas, (mx, my, w, h), legend_rect, float(ppc), tuple(entries))


def job_map(
    data: JobData,
    zone: int | None = None,
    georef: AnyGeoref | None = None,
    with_title: bool = True,
    target_px: int = 900,
) -> MapPicture:
    zone = data.main_zone() if zone is None else zone
    grid = data.grid(zone)
    mask = data.zone_samples(zone)
    path = (
        np.stack([data.samples.x_m[mask], data.samples.y_m[mask]], axis=1) if mask.any() else None
    )
    stats = data.zone_stats(zone)
    title = subtitle = ""
    if with_title:
        title = f"{data.job.name}"
        if len(data.zones) > 1:
            title += f" - zone {zone}"
        subtitle = (
            f"{stats.area_rolled_m2:.1f} m2 rolled; {stats.pct_at:.1f} % at target, "
            f"{stats.pct_below:.1f} % below, {stats.pct_above:.1f} % over "
            f"({data.config.required_passes} passes required); {data.job.started_iso}"
        )
    return render_map(
        grid,
        data.config.required_passes,
        data.config.over_margin,
        path_xy=path,
        georef=georef,
        title=title,
        subtitle=subtitle,
        target_px=target_px,
    )


def _imencode_png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ReportError("Could not encode the map picture as PNG.")
    return buf.tobytes()


def export_png(
    data: JobData, path: str | os.PathLike, zone: int | None = None, georef: AnyGeoref | None = None
) -> Path:
    path = Path(path)
    picture = job_map(data, zone, georef)

    write_files([(path, _imencode_png(picture.image))], protect=(data.archive_path,))
    return path


# --------------------------------------------------------------------------------- last pass
def last_pass_fields(data: JobData, zone: int) -> tuple[np.ndarray, np.ndarray]:
    """(time_s, speed_m_s) per cell of the zone's grid: the moment of the cell's last pass.

    The reference line (roller width across, through the reference point) is swept from each
    sample to the next and every cell under the swept quadrilateral gets that step's time and
    speed; later steps overwrite earlier ones, so a cell ends with its last pass. Cells the
    raster misses (a rounding edge) get the nearest stamped value. NaN where nothing is known.
    """
    grid = data.grid(zone)
    rows, cols = grid.counts.shape
    t_img = np.full((rows, cols), np.nan, np.float32)
    v_img = np.full((rows, cols), np.nan, np.float32)
    mask = data.zone_samples(zone)
    s = data.samples
    xs, ys, hs = s.x_m[mask], s.y_m[mask], s.heading_deg[mask]
    ts, vs = s.time_s[mask], s.speed_m_s[mask]
    if rows == 0 or cols == 0 or xs.size < 2:
        return t_img.astype(np.float64), v_img.astype(np.float64)
    if not np.isfinite(vs).any():
        steps = np.hypot(np.diff(xs), np.diff(ys)) / np.maximum(np.diff(ts), 1e-6)
        vs = np.concatenate([[0.0], steps])
    c = grid.cell_size_m
    half = data.config.roller_width_m / 2 + c / 2  # a half cell more: the raster must not miss
    h = np.radians(hs)
    fx, fy = -np.sin(h), np.cos(h)
    rx = xs + data.config.reference_offset_m * fx
    ry = ys + data.config.reference_offset_m * fy
    # right-hand end and left-hand end of the reference line, in grid pixel units (col, row)
    ex_r, ey_r = rx + half * fy, ry - half * fx
    ex_l, ey_l = rx - half * fy, ry + half * fx
    to_col = lambda x: (x - grid.x0_m) / c  # noqa: E731
    to_row = lambda y: (y - grid.y0_m) / c  # noqa: E731
    shift = 4
    k = float(1 << shift)
    for i in range(1, xs.size):
        if not np.isfinite([rx[i - 1], ry[i - 1], rx[i], ry[i]]).all():
            continue
        if math.hypot(rx[i] - rx[i - 1], ry[i] - ry[i - 1]) < 1e-4:
            continue  # standing still is no pass
        quad = np.array(
            [
                (to_col(ex_r[i - 1]), to_row(ey_r[i - 1])),
                (to_col(ex_r[i]), to_row(ey_r[i])),
                (to_col(ex_l[i]), to_row(ey_l[i])),
                (to_col(ex_l[i - 1]), to_row(ey_l[i - 1])),
            ]
        )
        poly = np.round(quad * k).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(t_img, [poly], float(ts[i]), lineType=cv2.LINE_8, shift=shift)
        speed = float(vs[i]) if np.isfinite(vs[i]) else 0.0
        cv2.fillPoly(v_img, [poly], speed, lineType=cv2.LINE_8, shift=shift)
    rolled = grid.counts > 0
    known = np.isfinite(t_img)
    missing = rolled & ~known
    if missing.any() and known.any():
        # nearest stamped cell: the distance transform labels every pixel with its nearest
        # zero (= stamped) pixel, numbered in raster order
        _dist, labels = cv2.distanceTransformWithLabels(
            np.where(known, 0, 1).astype(np.uint8),
            cv2.DIST_L2,
            5,
            labelType=cv2.DIST_LABEL_PIXEL,
        )
        kr, kc = np.nonzero(known)
        pick = labels[missing] - 1
        t_img[missing] = t_img[kr[pick], kc[pick]]
        v_img[missing] = v_img[kr[pick], kc[pick]]
    return t_img.astype(np.float64), v_img.astype(np.float64)


def _utc_stamp(epoch: float) -> str:
    whole = math.floor(epoch)
    ms = int(round((epoch - whole) * 1000))
    if ms == 1000:
        whole, ms = whole + 1, 0
    return time.strftime("%Y/%m/%d %H:%M:%S", time.gmtime(whole)) + f".{ms:03d}"


# --------------------------------------------------------------------------------- cell CSV
def cell_rows(
    data: JobData,
    georef: AnyGeoref | None = None,
    machine: str | None = None,
    design: str | None = None,
) -> list[dict]:
    rows_out: list[dict] = []
    start = data.job.started_at or data.job.created_at or 0.0
    t0 = float(data.samples.time_s[0]) if len(data.samples) else 0.0
    machine = machine if machine is not None else (data.job.roller or "RollerPath")
    design = design if design is not None else (data.job.site or data.job.name)
    target = data.config.required_passes
    for zone in data.zones:
        grid = data.grids[zone]
        counts = np.asarray(grid.counts)
        if counts.size == 0:
            continue
        t_img, v_img = last_pass_fields(data, zone)
        rr, cc = np.nonzero(counts > 0)
        x = grid.x0_m + cc * grid.cell_size_m
        y = grid.y0_m + rr * grid.cell_size_m
        east, north = _coords(georef, x, y)
        for i in range(rr.size):
            r, c = rr[i], cc[i]
            t = t_img[r, c]
            v = v_img[r, c]
            rows_out.append(
                {
                    "Time": _utc_stamp(start + (t - t0)) if np.isfinite(t) else "",
                    "CellN_m": f"{north[i]:.3f}",
                    "CellE_m": f"{east[i]:.3f}",
                    "Elevation_m": "0.000",
                    "PassCount": str(int(counts[r, c])),
                    "TargPassCount": str(target),
                    "Speed_km/h": f"{v * 3.6:.2f}" if np.isfinite(v) else "",
                    "Machine": machine,
                    "DesignName": design,
                    "Zone": str(zone),
                    "CellX_m": f"{x[i]:.3f}",
                    "CellY_m": f"{y[i]:.3f}",
                    "CellSize_m": f"{grid.cell_size_m:g}",
                }
            )
    return rows_out


def _write_csv(path: Path, columns: tuple[str, ...], rows: list[dict], protect: str = "") -> Path:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_files([(path, buf.getvalue().encode("utf-8"))], protect=(protect,))
    return path


def export_cells_csv(
    data: JobData,
    path: str | os.PathLike,
    georef: AnyGeoref | None = None,
    machine: str | None = None,
    design: str | None = None,
) -> Path:
    rows = cell_rows(data, georef, machine, design)
    if not rows:
        raise ReportError(f"Job {data.job.name!r} has no rolled cells to export.")
    return _write_csv(Path(path), VETA_COLUMNS, rows, data.archive_path)


# --------------------------------------------------------------------------------- trajectory CSV
def export_trajectory_csv(
    data: JobData, path: str | os.PathLike, georef: AnyGeoref | None = None
) -> Path:
    s = data.samples
    if len(s) == 0:
        raise ReportError(f"Job {data.job.name!r} has no trajectory samples to export.")
    columns = TRAJECTORY_COLUMNS + (GEOREF_TRAJECTORY_COLUMNS if georef else ())
    if georef:
        east, north = georef.to_crs(s.x_m, s.y_m)
        bearing = georef.grid_bearing(s.heading_deg)

    def num(v: float, fmt: str) -> str:
        return format(v, fmt) if np.isfinite(v) else ""

    rows = []
    for i in range(len(s)):
        row = {
            "frame": str(int(s.frame[i])),
            "time_s": num(s.time_s[i], ".4f"),
            "x_m": num(s.x_m[i], ".4f"),
            "y_m": num(s.y_m[i], ".4f"),
            "heading_deg": num(s.heading_deg[i], ".3f"),
            "speed_m_s": num(s.speed_m_s[i], ".4f"),
            "distance_m": num(s.distance_m[i], ".4f"),
            "n_features": str(int(s.n_features[i])),
            "confidence": num(s.confidence[i], ".3f"),
            "low_confidence": "1" if s.low_confidence[i] else "0",
            "zone": str(int(s.zone[i])),
            "status": s.status[i] if i < len(s.status) else "",
        }
        if georef:
            row.update(
                easting_m=f"{east[i]:.3f}",
                northing_m=f"{north[i]:.3f}",
                bearing_deg=f"{bearing[i]:.3f}",
            )
        rows.append(row)
    return _write_csv(Path(path), columns, rows, data.archive_path)


# --------------------------------------------------------------------------------- dispatch
def export_job(
    data: JobData,
    fmt: str,
    path: str | os.PathLike,
    georef: AnyGeoref | None = None,
    zone: int | None = None,
    feet: bool = False,
) -> Path:
    """Write one export (all but the PDF, which needs Qt: app.gui.report_pdf).

    georef: None uses the job's stored georeference (local coordinates when it has none).
    feet: the Veta files in US survey feet.
    """
    if georef is None:
        georef = data.georeference
    fitted = georef.as_georeference() if isinstance(georef, Georef) else georef
    if fmt == "png":
        return export_png(data, path, zone, georef)
    if fmt == "csv":
        return export_cells_csv(data, path, georef)
    if fmt == "trajectory":
        return export_trajectory_csv(data, path, georef)
    if fmt in ("veta", "veta-all"):
        from app.core.archive.veta import export_veta

        return export_veta(
            data, path, fitted, all_passes=fmt == "veta-all", feet=feet, stationing=data.stationing
        )[0]
    if fmt == "geojson":
        from app.core.archive.gis import export_geojson

        return export_geojson(data, path, fitted)
    if fmt == "kml":
        from app.core.archive.gis import export_kml

        return export_kml(data, path, fitted)
    if fmt == "pdf":
        raise ReportError("The PDF report is drawn by app.gui.report_pdf.write_pdf_report.")
    raise ReportError(f"Unknown export format {fmt!r}; use one of {', '.join(FORMATS)}.")


def job_detail(job: Any, key: str) -> Any:
    """A job detail (lift, time_zone, recorded_at ...): the JobInfo field, else its `extra`."""
    value = getattr(job, key, None)
    if value in (None, ""):
        value = (getattr(job, "extra", None) or {}).get(key)
    return value


def site_timezone(name: str) -> dt.tzinfo:
    """The job's time zone: an IANA name ("America/Chicago") or "" for UTC."""
    if not name:
        return dt.UTC
    try:
        from zoneinfo import ZoneInfo

        return ZoneInfo(name)
    except Exception as exc:  # ZoneInfoNotFoundError, ValueError for odd names
        raise ReportError(
            f"Unknown time zone {name!r} for the job's site; use an IANA name such as "
            "America/Chicago (on Windows the tzdata package provides them)."
        ) from exc


def local_time_text(epoch_s: float | None, tz_name: str) -> str:
    """'2026-06-03 09:30:02 CDT' in the site's zone ('... UTC' without one); '-' for None."""
    if not epoch_s:
        return "-"
    when = dt.datetime.fromtimestamp(float(epoch_s), site_timezone(tz_name))
    return when.strftime("%Y-%m-%d %H:%M:%S ") + (when.tzname() or "UTC")


def details_table(data: JobData, units: str = "metric") -> list[tuple[str, str]]:
    """Label / value pairs describing the job, with units (used by the PDF and the form)."""
    from app.core.units import format_length

    j = data.job
    end_time = data.samples.time_s[-1] if len(data.samples) else 0.0
    tz = str(job_detail(j, "time_zone") or "")

    def text(key: str) -> str:
        value = job_detail(j, key)
        return "-" if value in (None, "") else str(value)

    def length(v: float | None, decimals: int = 1) -> str:
        return "-" if v is None else format_length(float(v), units, decimals)

    recorded = job_detail(j, "recorded_at")
    geo = data.georeference
    try:
        st = data.stationing
    except RollerPathError as exc:
        st, st_text = None, f"unusable: {exc}"
    else:
        st_text = st.describe() if st is not None else "-"
    rows = [
        ("Job", j.name),
        ("Project", text("project")),
        ("Lot", text("lot")),
        ("Lift", text("lift")),
        ("Lane", text("lane")),
        ("Mix", text("mix")),
        ("Site", j.site or "-"),
        ("Roller", j.roller or "-"),
        ("Operator", j.operator or "-"),
        ("Recorded", local_time_text(recorded, tz) if recorded else "- (not given)"),
        ("Processed (UTC)", j.started_iso.replace("T", " ").rstrip("Z") or "-"),
        ("Time zone", tz or "- (times in UTC)"),
        ("Duration", f"{(j.duration_s or end_time):.1f} s"),
        ("Distance", length(j.distance_m)),
        ("Roller width", length(data.config.roller_width_m, 2)),
        ("Lane width", length(j.lane_width_m, 2)),
        ("Required passes", str(data.config.required_passes)),
        ("Cell size", length(data.config.cell_size_m, 2)),
        (
            "Coordinates",
            f"{geo.crs} ({geo.unit_name}), max residual {geo.max_residual_m:.3f} m"
            if geo
            else "LOCAL (no georeference)",
        ),
        ("Stationing", st_text),
        ("Status", j.status),
        ("Source", j.source or "-"),
        ("Software", j.software_version or "-"),
    ]
    return rows


# --------------------------------------------------------------------------------- safe writing
def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.normcase(os.path.abspath(a)) == os.path.normcase(os.path.abspath(b))


def write_files(
    files: list[tuple[Path, bytes]], protect: tuple[str | os.PathLike, ...] = ()
) -> None:
    """Write one or more export files all-or-nothing.

    Refuses a target that is one of `protect` (the open archive, an input). A target that
    another program holds open (Excel and Acrobat lock the files they show: PermissionError on
    Windows) is found before anything is replaced, and named in the message. Each file is first
    written to a temporary name beside it, then renamed over the target.
    """
    targets = [Path(p) for p, _ in files]
    for t in targets:
        for prot in protect:
            if prot and _same_file(t, Path(prot)):
                raise ReportError(
                    f"The export file {t} is the archive or an input of this export; writing "
                    "there would destroy it. Choose another file name."
                )
        if t.exists() and t.is_dir():
            raise ReportError(f"The export file {t} is a folder; give a file name.")
    for t in targets:
        if t.exists():
            try:
                with open(t, "r+b"):
                    pass
            except PermissionError:
                raise ReportError(_locked_message(t)) from None
            except OSError:
                pass
    temps: list[Path] = []
    try:
        for t, data in files:
            t.parent.mkdir(parents=True, exist_ok=True)
            tmp = t.with_name(f".{t.stem}.tmp-{os.getpid()}{t.suffix}")
            temps.append(tmp)
            with open(tmp, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        for (t, _), tmp in zip(files, temps):
            try:
                os.replace(tmp, t)
            except PermissionError:
                raise ReportError(_locked_message(t)) from None
    except OSError as exc:
        from app.core.fileio import describe_os_error

        raise ReportError(describe_os_error(exc, Path(exc.filename or targets[0]))) from exc
    finally:
        for tmp in temps:
            with contextlib.suppress(OSError):
                tmp.unlink()


def _locked_message(path: Path) -> str:
    return (
        f"Cannot write {path}: the file is open in another program (Excel, Acrobat or a "
        "viewer keeps it locked). Close it there and export again."
    )
