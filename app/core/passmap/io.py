"""Pass-map files: the CSV grid (written atomically, read with clear errors) and the PNG picture."""

from __future__ import annotations

import math
import os
from pathlib import Path

import cv2
import numpy as np

from app.core.fileio import atomic_path, atomic_write_text
from app.core.passmap.colours import grid_to_rgb
from app.core.passmap.counting import _centre
from app.core.passmap.grid import CSV_MAGIC, PassGrid, PassMapError


# ---------------------------------------------------------------------- files
def save_passmap_csv(grid: PassGrid, path: str | os.PathLike) -> Path:
    path = Path(path)
    counts = np.asarray(grid.counts)
    rows, cols = counts.shape
    lines = [
        CSV_MAGIC,
        f"# cell_size_m={grid.cell_size_m!r}",
        f"# x0_m={grid.x0_m!r}",
        f"# y0_m={grid.y0_m!r}",
        f"# rows={rows}",
        f"# cols={cols}",
        "x_m,y_m,pass_count",
    ]
    rr, cc = np.nonzero(counts)
    c = grid.cell_size_m
    ix0, iy0 = grid.index_origin()
    for r, k in zip(rr.tolist(), cc.tolist()):
        lines.append(f"{_centre(ix0 + k, c):g},{_centre(iy0 + r, c):g},{int(counts[r, k])}")
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def load_passmap_csv(path: str | os.PathLike) -> PassGrid:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise PassMapError(f"The pass-map file {path} does not exist.") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise PassMapError(f"The pass-map file {path} cannot be read: {exc}.") from exc
    lines = text.splitlines()
    if not lines or lines[0].strip() != CSV_MAGIC:
        raise PassMapError(
            f"{path} is not a RollerPath pass-map CSV (its first line should be '{CSV_MAGIC}')."
        )
    header: dict[str, str] = {}
    body_start = None
    for n, line in enumerate(lines[1:], start=2):
        s = line.strip()
        if s.startswith("#"):
            if "=" in s:
                key, _, value = s[1:].partition("=")
                header[key.strip()] = value.strip()
            continue
        if s.replace(" ", "") != "x_m,y_m,pass_count":
            raise PassMapError(f"{path} line {n}: expected the column header 'x_m,y_m,pass_count'.")
        body_start = n
        break
    if body_start is None:
        raise PassMapError(f"{path} has no 'x_m,y_m,pass_count' column header.")
    try:
        cell = float(header["cell_size_m"])
        x0 = float(header["x0_m"])
        y0 = float(header["y0_m"])
        rows = int(header["rows"])
        cols = int(header["cols"])
    except KeyError as exc:
        raise PassMapError(f"{path}: the header lacks {exc.args[0]}.") from exc
    except ValueError as exc:
        raise PassMapError(f"{path}: a header value is not a number ({exc}).") from exc
    if not (cell > 0 and rows >= 0 and cols >= 0 and math.isfinite(x0) and math.isfinite(y0)):
        raise PassMapError(f"{path}: the header has an invalid cell size or grid shape.")
    counts = np.zeros((rows, cols), dtype=np.int32)
    grid = PassGrid(counts, x0, y0, cell)
    ix0, iy0 = grid.index_origin()
    for n, line in enumerate(lines[body_start:], start=body_start + 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split(",")
        try:
            if len(parts) != 3:
                raise ValueError("expected 3 values")
            x, y, k = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError as exc:
            raise PassMapError(
                f"{path} line {n}: '{s}' is not 'x_m,y_m,pass_count' ({exc})."
            ) from exc
        c = int(round(x / cell)) - ix0
        r = int(round(y / cell)) - iy0
        if not (0 <= r < rows and 0 <= c < cols):
            raise PassMapError(
                f"{path} line {n}: cell ({x}, {y}) lies outside the grid in the header."
            )
        if k < 0:
            raise PassMapError(f"{path} line {n}: a pass count cannot be negative ({k}).")
        counts[r, c] = k
    return grid


def save_passmap_png(
    grid: PassGrid,
    path: str | os.PathLike,
    required_passes: int,
    over_margin: int = 2,
    scale: int = 1,
) -> Path:
    """The colour map as a PNG, forward (largest y) up; `scale` pixels per cell."""
    path = Path(path)
    rgb = grid_to_rgb(grid, required_passes, over_margin)
    if rgb.size == 0:
        rgb = np.full((1, 1, 3), 255, np.uint8)
    if scale > 1:
        rgb = np.repeat(np.repeat(rgb, scale, axis=0), scale, axis=1)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
            raise PassMapError(f"Could not encode the pass-map picture {path}.")
    return path
