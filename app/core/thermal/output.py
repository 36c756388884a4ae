"""The thermal recorder's results as files of a run's output folder.

* cell_temperatures.csv: one row per pass: x_m,y_m,pass,time_s,temp_c,flag,below_cessation
  (temp_c empty where none could be given; flag ok | no_reading | out_of_range);
* temperature_map.csv: one row per rolled cell: x_m,y_m,passes,first_pass_c,last_pass_c,
  passes_below_cessation,flag (the map layers);
* temperature_summary.json: statistics (% of area compacted above cessation, histogram ...).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from app.core.fileio import atomic_write_text
from app.core.thermal.recorder import CellLayers, PassTemperatures, ThermalRecorder, cell_layers

PASS_FILE = "cell_temperatures.csv"
MAP_FILE = "temperature_map.csv"
SUMMARY_FILE = "temperature_summary.json"
ARCHIVE_KEY = "thermal"  # the archive's job metadata key


def _c(v: float) -> str:
    return f"{v:.2f}" if math.isfinite(v) else ""


def save_pass_temperatures(res: PassTemperatures, path: Path) -> Path:
    lines = [
        f"# cessation_temp_c={res.cessation_c:g}",
        f"# cessation_margin_c={res.margin_c:g}",
        f"# cell_size_m={res.cell_size_m:g}",
    ]
    lines.append("x_m,y_m,pass,time_s,temp_c,flag,below_cessation")
    below = res.below
    for k in range(res.x_m.size):
        lines.append(
            f"{res.x_m[k]:.3f},{res.y_m[k]:.3f},{int(res.number[k])},{res.time_s[k]:.3f},"
            f"{_c(float(res.temp_c[k]))},{res.flag[k]},{int(below[k])}"
        )
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def load_pass_temperatures(path: Path) -> dict[str, np.ndarray]:
    """cell_temperatures.csv -> columns (temp_c NaN where empty)."""
    rows = []
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("#") or line.startswith("x_m") or not line.strip():
                continue
            rows.append(line.rstrip("\n").split(","))

    def col(i, kind=float):
        return np.array([kind(r[i]) if r[i] != "" else np.nan for r in rows], dtype=float)

    return {
        "x_m": col(0),
        "y_m": col(1),
        "pass": col(2).astype(int) if rows else np.empty(0, int),
        "time_s": col(3),
        "temp_c": col(4),
        "flag": np.array([r[5] for r in rows], dtype=object),
        "below_cessation": np.array([r[6] == "1" for r in rows], dtype=bool),
    }


def save_layers(lay: CellLayers, path: Path) -> Path:
    lines = ["x_m,y_m,passes,first_pass_c,last_pass_c,passes_below_cessation,flag"]
    for k in range(lay.x_m.size):
        lines.append(
            f"{lay.x_m[k]:.3f},{lay.y_m[k]:.3f},{int(lay.passes[k])},{_c(float(lay.first_c[k]))},"
            f"{_c(float(lay.last_c[k]))},{int(lay.below_count[k])},{lay.flag[k]}"
        )
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def write_outputs(rec: ThermalRecorder, folder: Path) -> dict[str, Any]:
    """Write the three files into folder; the summary (also returned)."""
    res = rec.results()
    save_pass_temperatures(res, folder / PASS_FILE)
    save_layers(cell_layers(res), folder / MAP_FILE)
    summary = rec.statistics(res)
    summary.update(
        {
            "conversion": rec.conversion.describe(),
            "emissivity": rec.config.emissivity,
            "reflected_temp_c": rec.config.reflected_temp_c,
            "frames_measured": rec.frames,
            "warnings": list(rec.warnings),
        }
    )
    atomic_write_text(folder / SUMMARY_FILE, json.dumps(summary, indent=2) + "\n")
    return summary


def archive_payload(rec: ThermalRecorder) -> dict[str, Any]:
    """What the archive keeps (job metadata key "thermal"): the summary and the per-cell
    layers as columns (temperatures to 0.1 C, null where none)."""
    res = rec.results()
    lay = cell_layers(res)

    def r1(a: np.ndarray) -> list:
        return [round(float(v), 1) if math.isfinite(v) else None for v in a]

    # every pass's temperature, per cell in the layers' order
    c = res.cell_size_m
    keys = np.rint(res.y_m / c).astype(np.int64) * (1 << 32) + np.rint(res.x_m / c).astype(np.int64)
    order = np.lexsort((res.number, keys))
    cell_keys = np.rint(lay.y_m / c).astype(np.int64) * (1 << 32) + np.rint(lay.x_m / c).astype(
        np.int64
    )
    sk = keys[order]
    lo = np.searchsorted(sk, cell_keys, side="left")
    hi = np.searchsorted(sk, cell_keys, side="right")
    temps = res.temp_c[order]
    per_pass = [r1(temps[a:b]) for a, b in zip(lo.tolist(), hi.tolist())]

    return {
        "summary": rec.statistics(res),
        "cell_size_m": res.cell_size_m,
        "cells": {
            "x_m": [round(float(v), 3) for v in lay.x_m],
            "y_m": [round(float(v), 3) for v in lay.y_m],
            "first_pass_c": r1(lay.first_c),
            "last_pass_c": r1(lay.last_c),
            "passes_below_cessation": [int(v) for v in lay.below_count],
            "pass_temps_c": per_pass,
        },
    }


def temperature_lookup(meta: dict) -> dict[tuple[int, int], list] | None:
    """From an archived job's metadata: (ix, iy) -> the temperature of each pass (C or None),
    or None when the job has no temperatures (the exports then leave them unknown)."""
    stored = meta.get(ARCHIVE_KEY) if isinstance(meta, dict) else None
    if not isinstance(stored, dict):
        return None
    try:
        c = float(stored["cell_size_m"])
        cells = stored["cells"]
        out = {}
        for x, y, temps in zip(cells["x_m"], cells["y_m"], cells["pass_temps_c"]):
            out[(int(round(x / c)), int(round(y / c)))] = list(temps)
        return out
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        return None


def pass_temperature(lookup: dict | None, ix: int, iy: int, number: int) -> float | None:
    """The temperature of pass `number` (1-based; -1 = the last) of cell (ix, iy), or None."""
    if not lookup:
        return None
    temps = lookup.get((int(ix), int(iy)))
    if not temps:
        return None
    k = len(temps) - 1 if number < 0 else number - 1
    if not 0 <= k < len(temps):
        return None
    v = temps[k]
    return float(v) if v is not None else None
