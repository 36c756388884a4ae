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
import io
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.core.archive.store import Archive, Event, JobInfo, Samples
from app.core.errors import RollerPathError
from app.core.fileio import atomic_write_bytes, atomic_write_text
from app.core.georef import Georeference
from app.core.passmap import (
    PassGrid,
    PassMapConfig,
    PassMapStats,
    grid_statistics,
    grid_to_rgb,
    pass_colour,
)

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
FORMATS = ("png", "csv", "trajectory", "geojson", "pdf")
FORMAT_SUFFIX = {
    "png": ".png",
    "csv": ".csv",
    "trajectory": ".csv",
    "geojson": ".geojson",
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

    def compass_bearing(self, heading_deg: np.ndarray) -> np.ndarray:
        """Roller heading (counter-clockwise from the first forward) -> compass bearing."""
        return np.mod(self.bearing_deg - np.asarray(heading_deg, dtype=np.float64), 360.0)

    def north_in_local(self) -> tuple[float, float]:
        """Unit vector (x, y) of grid north in the local frame."""
        b = math.radians(self.bearing_deg)
        return -math.sin(b), math.cos(b)


def _coords(georef: Georef | None, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if georef is None:
        return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    return georef.apply(x, y)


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
    georef: Georef | None = None,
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
    georef: Georef | None = None,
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
    data: JobData, path: str | os.PathLike, zone: int | None = None, georef: Georef | None = None
) -> Path:
    path = Path(path)
    picture = job_map(data, zone, georef)

    atomic_write_bytes(path, _imencode_png(picture.image))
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
    georef: Georef | None = None,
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


def _write_csv(path: Path, columns: tuple[str, ...], rows: list[dict]) -> Path:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buf.getvalue())
    return path


def export_cells_csv(
    data: JobData,
    path: str | os.PathLike,
    georef: Georef | None = None,
    machine: str | None = None,
    design: str | None = None,
) -> Path:
    rows = cell_rows(data, georef, machine, design)
    if not rows:
        raise ReportError(f"Job {data.job.name!r} has no rolled cells to export.")
    return _write_csv(Path(path), VETA_COLUMNS, rows)


# --------------------------------------------------------------------------------- trajectory CSV
def export_trajectory_csv(
    data: JobData, path: str | os.PathLike, georef: Georef | None = None
) -> Path:
    s = data.samples
    if len(s) == 0:
        raise ReportError(f"Job {data.job.name!r} has no trajectory samples to export.")
    columns = TRAJECTORY_COLUMNS + (GEOREF_TRAJECTORY_COLUMNS if georef else ())
    if georef:
        east, north = georef.apply(s.x_m, s.y_m)
        bearing = georef.compass_bearing(s.heading_deg)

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
    return _write_csv(Path(path), columns, rows)


# --------------------------------------------------------------------------------- GeoJSON
def _r(v: float) -> float:
    return round(float(v), 3)


def geojson_dict(data: JobData, georef: Georef | None = None, cells: str = "polygons") -> dict:
    """A GeoJSON FeatureCollection (RFC 7946 structure): one LineString path per zone, one
    Polygon (or Point) per rolled cell with its pass_count. Coordinates are local metres or
    grid easting/northing (see `rollerpath.coordinates`), not longitude/latitude."""
    if cells not in ("polygons", "points", "none"):
        raise ReportError(f"GeoJSON cells must be polygons, points or none (got {cells!r}).")
    features: list[dict] = []
    s = data.samples
    zones = sorted(set(s.zone.tolist()) | set(data.zones))
    required = data.config.required_passes
    top = required + data.config.over_margin
    for zone in zones:
        mask = s.zone == zone
        if mask.any():
            ok = mask & np.isfinite(s.x_m) & np.isfinite(s.y_m)
            east, north = _coords(georef, s.x_m[ok], s.y_m[ok])
            coords = [[_r(e), _r(n)] for e, n in zip(east, north)]
            dist = s.distance_m[mask]
            props = {
                "kind": "path",
                "job": data.job.name,
                "zone": int(zone),
                "frames": int(mask.sum()),
                "start_time_s": _r(s.time_s[mask][0]),
                "end_time_s": _r(s.time_s[mask][-1]),
                "distance_m": _r(np.nanmax(dist) - np.nanmin(dist))
                if np.isfinite(dist).any()
                else None,
            }
            geometry = (
                {"type": "LineString", "coordinates": coords}
                if len(coords) >= 2
                else {"type": "Point", "coordinates": coords[0]}
            )
            if coords:
                features.append({"type": "Feature", "geometry": geometry, "properties": props})
        grid = data.grids.get(zone)
        if grid is None or cells == "none" or grid.counts.size == 0:
            continue
        counts = np.asarray(grid.counts)
        rr, cc = np.nonzero(counts > 0)
        x = grid.x0_m + cc * grid.cell_size_m
        y = grid.y0_m + rr * grid.cell_size_m
        h = grid.cell_size_m / 2
        if cells == "points":
            east, north = _coords(georef, x, y)
            corners = None
        else:
            # counter-clockwise exterior rings (RFC 7946 right-hand rule); a rotation keeps it
            cx = np.stack([x - h, x + h, x + h, x - h, x - h], axis=1)
            cy = np.stack([y - h, y - h, y + h, y + h, y - h], axis=1)
            corners = _coords(georef, cx, cy)
        for i in range(rr.size):
            n = int(counts[rr[i], cc[i]])
            props = {
                "kind": "cell",
                "zone": int(zone),
                "pass_count": n,
                "target_pass_count": required,
                "coverage": "below" if n < required else ("over" if n > top else "at"),
            }
            if corners is None:
                geometry = {"type": "Point", "coordinates": [_r(east[i]), _r(north[i])]}
            else:
                ring = [[_r(e), _r(nn)] for e, nn in zip(corners[0][i], corners[1][i])]
                geometry = {"type": "Polygon", "coordinates": [ring]}
            features.append({"type": "Feature", "geometry": geometry, "properties": props})
    out: dict[str, Any] = {
        "type": "FeatureCollection",
        "name": data.job.name,
        "features": features,
        "rollerpath": {
            "job": data.job.name,
            "status": data.job.status,
            "started": data.job.started_iso,
            "units": "m",
            "coordinates": (
                "grid easting/northing in metres" if georef else "local metres: x right, y forward"
            ),
            "easting_m": georef.easting_m if georef else None,
            "northing_m": georef.northing_m if georef else None,
            "bearing_deg": georef.bearing_deg if georef else None,
            "required_passes": required,
            "cell_size_m": data.config.cell_size_m,
            "roller_width_m": data.config.roller_width_m,
        },
    }
    if georef is not None and georef.epsg:
        # the pre-RFC 7946 crs member: ignored by strict readers, honoured by GIS desktop tools
        out["crs"] = {
            "type": "name",
            "properties": {"name": f"urn:ogc:def:crs:EPSG::{int(georef.epsg)}"},
        }
    return out


def export_geojson(
    data: JobData, path: str | os.PathLike, georef: Georef | None = None, cells: str = "polygons"
) -> Path:
    doc = geojson_dict(data, georef, cells)
    if not doc["features"]:
        raise ReportError(f"Job {data.job.name!r} has no trajectory or pass map to export.")
    path = Path(path)
    atomic_write_text(path, json.dumps(doc, separators=(",", ":")) + "\n")
    return path


def validate_geojson(doc: Any) -> list[str]:
    """Problems with the structure of a GeoJSON FeatureCollection (empty list: valid)."""
    problems: list[str] = []

    def position(p: Any, where: str) -> None:
        if not (
            isinstance(p, list)
            and len(p) >= 2
            and all(isinstance(v, int | float) and math.isfinite(v) for v in p)
        ):
            problems.append(f"{where}: bad position {p!r}")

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
        elif kind == "Polygon":
            if not isinstance(coords, list) or not coords:
                problems.append(f"{where}: a Polygon needs rings")
                continue
            for ring in coords:
                if not isinstance(ring, list) or len(ring) < 4 or ring[0] != ring[-1]:
                    problems.append(f"{where}: a ring needs 4+ positions, first = last")
                    continue
                for p in ring:
                    position(p, where)
            ring = coords[0]
            if isinstance(ring, list) and len(ring) >= 4:
                area2 = sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(ring, ring[1:]))
                if area2 <= 0:
                    problems.append(f"{where}: exterior ring is not counter-clockwise")
        else:
            problems.append(f"{where}: unexpected geometry {kind!r}")
    return problems


# --------------------------------------------------------------------------------- dispatch
def export_job(
    data: JobData,
    fmt: str,
    path: str | os.PathLike,
    georef: Georef | None = None,
    zone: int | None = None,
) -> Path:
    """Write one export (all but the PDF, which needs Qt: app.gui.report_pdf)."""
    if fmt == "png":
        return export_png(data, path, zone, georef)
    if fmt == "csv":
        return export_cells_csv(data, path, georef)
    if fmt == "trajectory":
        return export_trajectory_csv(data, path, georef)
    if fmt == "geojson":
        return export_geojson(data, path, georef)
    if fmt == "pdf":
        raise ReportError("The PDF report is drawn by app.gui.report_pdf.write_pdf_report.")
    raise ReportError(f"Unknown export format {fmt!r}; use one of {', '.join(FORMATS)}.")


def details_table(data: JobData) -> list[tuple[str, str]]:
    """Label / value pairs describing the job, with units (used by the PDF and the form)."""
    j = data.job
    end_time = data.samples.time_s[-1] if len(data.samples) else 0.0

    def f(v: Any, unit: str = "", fmt: str = "g") -> str:
        return "-" if v in (None, "") else f"{format(v, fmt)}{(' ' + unit) if unit else ''}"

    rows = [
        ("Job", j.name),
        ("Status", j.status),
        ("Site", j.site or "-"),
        ("Roller", j.roller or "-"),
        ("Operator", j.operator or "-"),
        ("Started (UTC)", j.started_iso.replace("T", " ").rstrip("Z") or "-"),
        ("Frames", str(j.frames)),
        ("Duration", f(j.duration_s or end_time, "s", ".1f")),
        ("Distance", f(j.distance_m, "m", ".1f")),
        ("Roller width", f(data.config.roller_width_m, "m")),
        ("Lane width", f(j.lane_width_m, "m")),
        ("Required passes", str(data.config.required_passes)),
        ("Cell size", f(data.config.cell_size_m, "m")),
        ("Preset", j.preset or "-"),
        ("Zones", str(len(data.zones))),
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
