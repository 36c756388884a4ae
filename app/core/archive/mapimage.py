"""The map picture of a job: pass-count colours with legend, arrow and scale bar (OpenCV).

Used by the PNG export and the archive form; the PDF draws its own vector map
(app/gui/reports/pdf.py) with the same colours and legend entries.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.core.archive.jobdata import (
    AnyGeoref,
    JobData,
    ReportError,
    write_files,
)
from app.core.passmap import (
    PassGrid,
    grid_to_rgb,
    pass_colour,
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
