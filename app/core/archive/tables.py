"""RollerPath's own tables of a job: the cell CSV and the trajectory CSV.

Cell CSV: one row per rolled cell: Time, CellN_m, CellE_m, Elevation_m, PassCount,
TargPassCount, Speed_km/h, Machine, DesignName, then Zone, CellX_m, CellY_m, CellSize_m. Time is
the moment of the cell's last pass (UTC), found by sweeping the reference line of the recorded
trajectory over the grid; Speed is the roller speed then; Elevation is 0 (one camera gives no
height). It is not the file Veta reads: that is app.core.archive.veta.

Trajectory CSV: the per-frame path, with easting/northing/bearing columns when georeferenced.
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from pathlib import Path

import cv2
import numpy as np

from app.core.archive.jobdata import (
    AnyGeoref,
    JobData,
    ReportError,
    _coords,
    write_files,
)
from app.core.trajectory import POSE_COLUMNS
from app.core.units import mps_to_kmh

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
# the pose columns of DESIGN.md (app.core.trajectory), then what the archive kept per frame
TRAJECTORY_COLUMNS = POSE_COLUMNS + (
    "speed_m_s",
    "distance_m",
    "n_features",
    "confidence",
    "low_confidence",
    "zone",
    "status",
)
GEOREF_TRAJECTORY_COLUMNS = ("easting_m", "northing_m", "bearing_deg")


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
                    "Speed_km/h": f"{mps_to_kmh(v):.2f}" if np.isfinite(v) else "",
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
        east, north = _coords(georef, s.x_m, s.y_m)  # metres, as the column names say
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
