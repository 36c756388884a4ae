"""Temperature layers for the GIS exports (GeoJSON / KML of app.core.archive.gis).

From an archived job's `thermal` metadata, per zone grid (that zone's temperatures; a job
archived before zones were kept has one set, drawn in every zone): the cells grouped by their
temperature at the first pass and at the last pass in bands of `BAND_C` (each band one merged
MultiPolygon whose properties give the band, the layer, the number of cells and their mean
temperature), and the cells with at least one pass below the cessation temperature.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from app.core.thermal.output import zone_payload

BAND_C = 5.0
LAYERS = (("first_pass", "first_pass_c"), ("last_pass", "last_pass_c"))


def _cell_values(meta: dict, grid: Any, zone: int) -> dict[str, np.ndarray] | None:
    stored = zone_payload(meta, zone)
    if stored is None:
        return None
    try:
        cells = stored["cells"]
        c = float(grid.cell_size_m)
        ix = np.rint(np.asarray(cells["x_m"], float) / c).astype(np.int64)
        iy = np.rint(np.asarray(cells["y_m"], float) / c).astype(np.int64)
        layers = {
            key: np.array([np.nan if v is None else v for v in cells[key]], float)
            for _, key in LAYERS
        }
        below = np.asarray(cells["passes_below_cessation"], float)
    except (KeyError, TypeError, ValueError):
        return None
    rows, cols = np.asarray(grid.counts).shape
    gx0, gy0 = grid.index_origin()
    r, cc = iy - gy0, ix - gx0
    inside = (r >= 0) & (r < rows) & (cc >= 0) & (cc < cols)
    out: dict[str, np.ndarray] = {}
    for _, key in LAYERS:
        img = np.full((rows, cols), np.nan)
        img[r[inside], cc[inside]] = layers[key][inside]
        out[key] = img
    b = np.zeros((rows, cols))
    b[r[inside], cc[inside]] = below[inside]
    out["passes_below_cessation"] = b
    out["cessation_temp_c"] = np.array(
        float(stored.get("summary", {}).get("cessation_temp_c", 80.0))
    )
    return out


def temperature_layers(
    meta: dict, grid: Any, merge: Callable[[np.ndarray], list], zone: int = 1
) -> Iterator[tuple[dict, list]]:
    """(properties, polygons) for each temperature band of each layer and the below-cessation
    cells of `zone` (its pass grid `grid`); `merge` is app.core.archive.gis.merge_cells (mask
    -> merged lattice polygons)."""
    values = _cell_values(meta, grid, zone)
    if values is None:
        return
    cess = float(values["cessation_temp_c"])
    for layer, key in LAYERS:
        img = values[key]
        ok = np.isfinite(img)
        if not ok.any():
            continue
        band = np.full(img.shape, np.nan)
        band[ok] = np.floor(img[ok] / BAND_C) * BAND_C
        for lo in np.unique(band[ok]):
            mask = band == lo
            yield (
                {
                    "kind": "temperature",
                    "layer": layer,
                    "temp_from_c": float(lo),
                    "temp_to_c": float(lo + BAND_C),
                    "mean_temp_c": round(float(np.mean(img[mask])), 1),
                    "cells": int(mask.sum()),
                    "below_cessation": bool(lo + BAND_C <= cess),
                    "note": "surface temperature (infrared)",
                },
                merge(mask),
            )
    below = values["passes_below_cessation"] > 0
    if below.any():
        yield (
            {
                "kind": "temperature",
                "layer": "passes_below_cessation",
                "cessation_temp_c": cess,
                "cells": int(below.sum()),
                "max_passes_below": int(values["passes_below_cessation"].max()),
            },
            merge(below),
        )
