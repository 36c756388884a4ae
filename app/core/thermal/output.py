"""The thermal recorder's results as files of a run's output folder.

* cell_temperatures.csv: one row per pass: x_m,y_m,pass,time_s,temp_c,flag,below_cessation,
  zone (temp_c empty where none could be given; flag ok | no_reading | out_of_range);
* temperature_map.csv: one row per rolled cell of each zone: x_m,y_m,passes,first_pass_c,
  last_pass_c,passes_below_cessation,flag,zone (the map layers);
* temperature_summary.json: statistics (% of area compacted above cessation, histogram ...)
  of the whole job, and per zone under "zones".

The archive (job metadata key "thermal", `archive_payload`) keeps, per zone, the summary and
the cells' layers with every pass's temperature (version 2). A job archived before zones were
kept (one block, "summary" and "cells" at the top) still reads: `zone_payload(meta, zone)`
gives that one block for every zone, as it was shown then.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from app.core.fileio import atomic_write_text
from app.core.thermal.recorder import (
    CellLayers,
    PassTemperatures,
    ThermalRecorder,
    cell_layers,
    join_zones,
    temperature_statistics,
)

PASS_FILE = "cell_temperatures.csv"
MAP_FILE = "temperature_map.csv"
SUMMARY_FILE = "temperature_summary.json"
ARCHIVE_KEY = "thermal"  # the archive's job metadata key
PAYLOAD_VERSION = 2


def _c(v: float) -> str:
    return f"{v:.2f}" if math.isfinite(v) else ""


def save_pass_temperatures(res: PassTemperatures, path: Path) -> Path:
    lines = [
        f"# cessation_temp_c={res.cessation_c:g}",
        f"# cessation_margin_c={res.margin_c:g}",
        f"# cell_size_m={res.cell_size_m:g}",
    ]
    lines.append("x_m,y_m,pass,time_s,temp_c,flag,below_cessation,zone")
    below = res.below
    zone = res.zone if res.zone is not None else np.ones(res.x_m.size, np.int64)
    for k in range(res.x_m.size):
        lines.append(
            f"{res.x_m[k]:.3f},{res.y_m[k]:.3f},{int(res.number[k])},{res.time_s[k]:.3f},"
            f"{_c(float(res.temp_c[k]))},{res.flag[k]},{int(below[k])},{int(zone[k])}"
        )
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def load_pass_temperatures(path: Path) -> dict[str, np.ndarray]:
    """cell_temperatures.csv -> columns (temp_c NaN where empty; zone 1 in files written
    before zones were kept)."""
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
        "zone": np.array([int(r[7]) if len(r) > 7 else 1 for r in rows], dtype=int),
    }


def save_layers(lay: CellLayers, path: Path) -> Path:
    lines = ["x_m,y_m,passes,first_pass_c,last_pass_c,passes_below_cessation,flag,zone"]
    zone = lay.zone if lay.zone is not None else np.ones(lay.x_m.size, np.int64)
    for k in range(lay.x_m.size):
        lines.append(
            f"{lay.x_m[k]:.3f},{lay.y_m[k]:.3f},{int(lay.passes[k])},{_c(float(lay.first_c[k]))},"
            f"{_c(float(lay.last_c[k]))},{int(lay.below_count[k])},{lay.flag[k]},{int(zone[k])}"
        )
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def zone_results(rec: ThermalRecorder) -> dict[int, PassTemperatures]:
    """Each zone's passes with their temperatures (a zone nothing was rolled in left out, but
    always at least zone 1)."""
    out = {z: rec.results(z) for z in rec.zones}
    kept = {z: r for z, r in out.items() if r.x_m.size}
    return kept or {1: out[1]}


def write_outputs(rec: ThermalRecorder, folder: Path) -> dict[str, Any]:
    """Write the three files into folder; the summary (also returned)."""
    per_zone = zone_results(rec)
    res = join_zones(per_zone)
    save_pass_temperatures(res, folder / PASS_FILE)
    save_layers(cell_layers(res), folder / MAP_FILE)
    required = rec.passmap_config.required_passes
    summary = temperature_statistics(res, required)
    summary.update(
        {
            "conversion": rec.conversion.describe(),
            "emissivity": rec.config.emissivity,
            "reflected_temp_c": rec.config.reflected_temp_c,
            "frames_measured": rec.frames,
            "warnings": list(rec.warnings),
            "zones": {str(z): temperature_statistics(r, required) for z, r in per_zone.items()},
        }
    )
    atomic_write_text(folder / SUMMARY_FILE, json.dumps(summary, indent=2) + "\n")
    return summary


def _r1(a: np.ndarray) -> list:
    return [round(float(v), 1) if math.isfinite(v) else None for v in a]


def _zone_block(res: PassTemperatures, required: int) -> dict[str, Any]:
    """One zone's summary and cell layers as columns (temperatures to 0.1 C, null where
    none), with every pass's temperature per cell in the layers' order."""
    lay = cell_layers(res)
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
    per_pass = [_r1(temps[a:b]) for a, b in zip(lo.tolist(), hi.tolist())]
    return {
        "summary": temperature_statistics(res, required),
        "cells": {
            "x_m": [round(float(v), 3) for v in lay.x_m],
            "y_m": [round(float(v), 3) for v in lay.y_m],
            "first_pass_c": _r1(lay.first_c),
            "last_pass_c": _r1(lay.last_c),
            "passes_below_cessation": [int(v) for v in lay.below_count],
            "pass_temps_c": per_pass,
        },
    }


def archive_payload(rec: ThermalRecorder) -> dict[str, Any]:
    """What the archive keeps (job metadata key "thermal"): the whole job's summary and, per
    zone ("1", "2", ...), that zone's summary and cell layers."""
    per_zone = zone_results(rec)
    required = rec.passmap_config.required_passes
    return {
        "version": PAYLOAD_VERSION,
        "cell_size_m": rec.cell,
        "summary": temperature_statistics(join_zones(per_zone), required),
        "zones": {str(z): _zone_block(r, required) for z, r in per_zone.items()},
        "conversion_yaml": conversion_text(rec.conversion),
    }


def conversion_text(conv: Any) -> str:
    """The radiometric.yaml text of a conversion (kept with the job, like its calibration, so
    a new run can start with it); "" when it cannot be written."""
    import tempfile

    from app.core.thermal.conversion import save_conversion

    try:
        with tempfile.TemporaryDirectory(prefix="rollerpath-r-") as tmp:
            path = save_conversion(conv, Path(tmp) / "radiometric.yaml")
            return path.read_text(encoding="utf-8")
    except (OSError, AttributeError, TypeError, ValueError):
        return ""


def zone_payload(meta: Any, zone: int) -> dict[str, Any] | None:
    """From an archived job's metadata: zone's {"summary", "cells", "cell_size_m"}, or None
    when the job has no temperatures for it. A payload archived before zones were kept holds
    one block: it is every zone's (what was shown for each zone then)."""
    stored = meta.get(ARCHIVE_KEY) if isinstance(meta, dict) else None
    if not isinstance(stored, dict):
        return None
    cell = stored.get("cell_size_m")
    zones = stored.get("zones")
    if isinstance(zones, dict):
        block = zones.get(str(int(zone)))
    else:
        block = stored if "cells" in stored else None
    if not isinstance(block, dict) or not isinstance(block.get("cells"), dict):
        return None
    return {"summary": block.get("summary", {}), "cells": block["cells"], "cell_size_m": cell}


def temperature_zones(meta: Any) -> list[int]:
    """The zones an archived job has temperatures for ([1] for a payload from before zones
    were kept; [] without temperatures)."""
    stored = meta.get(ARCHIVE_KEY) if isinstance(meta, dict) else None
    if not isinstance(stored, dict):
        return []
    zones = stored.get("zones")
    if isinstance(zones, dict):
        return sorted(int(z) for z in zones if str(z).isdigit())
    return [1] if isinstance(stored.get("cells"), dict) else []


def temperature_lookup(meta: dict, zone: int = 1) -> dict[tuple[int, int], list] | None:
    """From an archived job's metadata: zone's (ix, iy) -> the temperature of each pass (C or
    None), or None when the job has no temperatures there (the exports leave them unknown)."""
    stored = zone_payload(meta, zone)
    if stored is None:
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
