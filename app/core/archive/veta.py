"""Veta intelligent-compaction files: the final-pass and all-passes CSVs, exactly as Veta reads them.

FHWA's Veta imports the "Veda" CSV exports of intelligent-compaction rollers. The reference is
the open-source TRex of Trimble/Caterpillar (VSS.TRex.Exports.CSV: `CSVExportFileWriter` for the
headers, `CSVExportFormatter` and `CSVExportSubGridProcessor` for each column's value). We write
what TRex writes for a northing/easting, non-"raw" Veda export:

* **Headers**: the metric or the US-survey-feet column names, `PassCount`/`TotalPasses` in the
  final-pass file and `PassNumber`/`ValidPos` in the all-passes file. TRex's feet header spells
  `lastRadioLtncy` in lower case and so do we. TRex appends the temperature unit as a separate
  `,_c` field (a bug Veta's own files do not have); we write `LastTemp_c`, as Veta's files do.
* **Time**: `yyyy/MMM/dd HH:mm:ss.fff` with English month names (`2026/Jun/03 09:30:02.800`)
  in the site's local time (the job's `time_zone`; UTC, and said so, when none is recorded).
* **Numbers**: distances with three decimals and the unit appended (`1234.567m`, `4050.125FT`),
  speed with one decimal and its unit (`5.0km/h`, `3.1mph`), the machine name in double quotes
  (`"CB-54"`), integers bare.
* **Unknowns**: `?`. One camera measures no elevation, radio latency, GPS tolerance, CMV, MDP,
  RMV, vibration frequency or amplitude, target thickness, vibration state or temperature.
* **LastGPSMode** names our position source: `Camera VO`.
* **MachineGear**: `Forward` / `Reverse` from the direction of travel against the heading at
  the pass, `Neutral` when the roller stood still.
* **Line ends**: CRLF, no byte-order mark.

Coordinates are the job's georeference (app.core.georef) in its system, or local metres when the
job has none; in the feet file metres become US survey feet unless the system is in feet.
Anything of ours that Veta has no column for (zone, local x/y, station and offset, the
coordinate note) goes into a side file `<name>.rollerpath.csv` beside the Veta file, one row per
Veta row, never into the Veta columns.

Pass times come from replaying the recorded trajectory through the same pass counter the map
uses (`PassMap`), logging the sample at which each cell was swept, so the all-passes file has one
row per counted pass and the final-pass time is the moment of the cell's last counted pass.
"""

from __future__ import annotations

import datetime as dt
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from app.core.archive.jobdata import JobData, ReportError, job_detail, site_timezone, write_files
from app.core.georef import US_FOOT_M, Georeference
from app.core.passmap import PassMap
from app.core.units import KMH_PER_MPS, MPH_PER_MPS

# ------------------------------------------------------------------------------------ headers
_PASS_FINAL, _PASS_ALL = "PassCount", "PassNumber"
_TOTAL_FINAL, _TOTAL_ALL = "TotalPasses", "ValidPos"
_METRIC_COLUMNS = (
    "Time",
    "CellN_m",
    "CellE_m",
    "Elevation_m",
    "{pass}",
    "LastRadioLtncy",
    "DesignName",
    "Machine",
    "Speed_km/h",
    "LastGPSMode",
    "GPSAccTol_m",
    "TargPassCount",
    "{total}",
    "Lift",
    "LastCMV",
    "TargCMV",
    "LastMDP",
    "TargMDP",
    "LastRMV",
    "LastFreq_Hz",
    "LastAmp_mm",
    "TargThickness_m",
    "MachineGear",
    "VibeState",
    "LastTemp_c",
)
_FEET_RENAME = {
    "CellN_m": "CellN_FT",
    "CellE_m": "CellE_FT",
    "Elevation_m": "Elevation_FT",
    "LastRadioLtncy": "lastRadioLtncy",  # lower case in the reference's feet header
    "Speed_km/h": "Speed_mph",
    "GPSAccTol_m": "GPSAccTol_FT",
    "TargThickness_m": "TargThickness_FT",
}


def veta_columns(all_passes: bool = False, feet: bool = False) -> tuple[str, ...]:
    cols = []
    for name in _METRIC_COLUMNS:
        name = name.replace("{pass}", _PASS_ALL if all_passes else _PASS_FINAL)
        name = name.replace("{total}", _TOTAL_ALL if all_passes else _TOTAL_FINAL)
        cols.append(_FEET_RENAME.get(name, name) if feet else name)
    return tuple(cols)


VETA_FINAL_METRIC = veta_columns(False, False)
VETA_ALL_METRIC = veta_columns(True, False)
VETA_FINAL_FEET = veta_columns(False, True)
VETA_ALL_FEET = veta_columns(True, True)

SIDE_COLUMNS = (
    "Row",
    "Zone",
    "CellX_m",
    "CellY_m",
    "CellSize_m",
    "PassNumber",
    "Station_m",
    "Offset_m",
    "Coordinates",
)
UNKNOWN = "?"
GPS_MODE = "Camera VO"
_MONTHS = ("Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec")
NEWLINE = "\r\n"


class Stationing(Protocol):
    def station_offset(self, x_m: np.ndarray, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(station, offset) in metres of local points."""
        ...


# ------------------------------------------------------------------------------------ values
def format_time(epoch_s: float, tz: dt.tzinfo) -> str:
    """`yyyy/MMM/dd HH:mm:ss.fff` in the given zone, English month names, milliseconds rounded."""
    ms_total = int(round(epoch_s * 1000.0))
    when = dt.datetime.fromtimestamp(ms_total // 1000, tz) + dt.timedelta(
        milliseconds=ms_total % 1000
    )
    return (
        f"{when.year:04d}/{_MONTHS[when.month - 1]}/{when.day:02d} "
        f"{when.hour:02d}:{when.minute:02d}:{when.second:02d}.{when.microsecond // 1000:03d}"
    )


def format_distance(value: float, feet: bool) -> str:
    return UNKNOWN if not math.isfinite(value) else f"{value:.3f}{'FT' if feet else 'm'}"


def format_speed(v_m_s: float, feet: bool) -> str:
    if not math.isfinite(v_m_s):
        return UNKNOWN
    v = abs(v_m_s) * (MPH_PER_MPS if feet else KMH_PER_MPS)
    return f"{v:,.1f}{'mph' if feet else 'km/h'}"


def quote_machine(name: str) -> str:
    return '"' + (name or "Unknown").replace('"', '""') + '"'


def plain_text(value: str) -> str:
    """A free-text column: '?' when empty, CSV-quoted only when it must be."""
    if not value:
        return UNKNOWN
    if any(ch in value for ch in ',"\r\n'):
        return '"' + value.replace('"', '""') + '"'
    return value


# ------------------------------------------------------------------------------------ passes
@dataclass(frozen=True)
class PassEvents:
    """Every counted pass of one zone: the cell (global indices) and the sample that swept it."""

    ix: np.ndarray
    iy: np.ndarray
    sample: np.ndarray  # index into the job's samples


class _LoggingPassMap(PassMap):
    """The map's own pass counter, also noting which sample swept each cell."""

    def __init__(self, config: Any) -> None:
        super().__init__(config)
        self.current = -1
        self.log_ix: list[np.ndarray] = []
        self.log_iy: list[np.ndarray] = []
        self.log_sample: list[np.ndarray] = []

    def _add(self, ix: np.ndarray, iy: np.ndarray) -> None:
        super()._add(ix, iy)
        self.log_ix.append(np.asarray(ix, np.int64).copy())
        self.log_iy.append(np.asarray(iy, np.int64).copy())
        self.log_sample.append(np.full(len(ix), self.current, np.int64))


def pass_events(data: JobData, zone: int) -> PassEvents:
    cache = data.extra.setdefault("_pass_events", {})
    if zone in cache:
        return cache[zone]
    pm = _LoggingPassMap(data.config)
    s = data.samples
    for i in np.flatnonzero(s.zone == zone):
        pm.current = int(i)
        pm.update(float(s.x_m[i]), float(s.y_m[i]), float(s.heading_deg[i]))
    if pm.log_ix:
        ev = PassEvents(
            np.concatenate(pm.log_ix), np.concatenate(pm.log_iy), np.concatenate(pm.log_sample)
        )
    else:
        empty = np.empty(0, np.int64)
        ev = PassEvents(empty, empty, empty)
    cache[zone] = ev
    return ev


def _gear(data: JobData) -> np.ndarray:
    """'Forward', 'Reverse' or 'Neutral' per sample, from the motion against the heading."""
    s = data.samples
    n = len(s)
    out = np.full(n, UNKNOWN, dtype=object)
    if n < 2:
        return out
    dx = np.gradient(s.x_m)
    dy = np.gradient(s.y_m)
    h = np.radians(s.heading_deg)
    along = dx * -np.sin(h) + dy * np.cos(h)
    step = np.hypot(dx, dy)
    out[:] = np.where(along >= 0, "Forward", "Reverse")
    dt_s = np.gradient(s.time_s)
    slow = step < np.maximum(dt_s, 1e-3) * 0.05  # under 5 cm/s: standing
    out[slow] = "Neutral"
    out[~np.isfinite(along)] = UNKNOWN
    return out


def _speed(data: JobData) -> np.ndarray:
    s = data.samples
    v = np.asarray(s.speed_m_s, dtype=np.float64)
    if len(s) >= 2 and not np.isfinite(v).any():
        steps = np.hypot(np.gradient(s.x_m), np.gradient(s.y_m))
        v = steps / np.maximum(np.gradient(s.time_s), 1e-6)
    return v


def job_epoch0(data: JobData) -> float:
    """UTC epoch of the first sample: the recording time if known, else the processing start."""
    j = data.job
    base = job_detail(j, "recorded_at") or j.started_at or j.created_at or 0.0
    return float(base)


# ------------------------------------------------------------------------------------ rows
@dataclass(frozen=True)
class VetaTable:
    columns: tuple[str, ...]
    rows: list[list[str]]
    side_rows: list[list[str]]
    coordinates_note: str


def _coordinates(
    georef: Georeference | None, x: np.ndarray, y: np.ndarray, feet: bool
) -> tuple[np.ndarray, np.ndarray, str]:
    """(north, east) in the output unit and a note on what they are."""
    if georef is None:
        scale = 1.0 / US_FOOT_M if feet else 1.0
        note = (
            "local ground coordinates (no georeference): CellE = x to the right of the first "
            f"forward direction, CellN = y forward, in {'US survey feet' if feet else 'metres'}"
        )
        return y * scale, x * scale, note
    e, n = georef.to_crs(x, y)
    unit = georef.unit_m
    native_feet = abs(unit - 1.0) > 1e-9
    if feet != native_feet:
        out_unit = US_FOOT_M if feet else 1.0
        e, n = e * unit / out_unit, n * unit / out_unit
        what = "converted to US survey feet" if feet else "converted to metres"
    else:
        what = f"in {georef.unit_name}"
    return n, e, f"{georef.crs} {georef.crs_name} northing/easting, {what}"


def veta_table(
    data: JobData,
    georef: Georeference | None = None,
    all_passes: bool = False,
    feet: bool = False,
    stationing: Stationing | None = None,
    machine: str | None = None,
    design: str | None = None,
) -> VetaTable:
    tz = site_timezone(str(job_detail(data.job, "time_zone") or ""))
    epoch0 = job_epoch0(data)
    s = data.samples
    t0 = float(s.time_s[0]) if len(s) else 0.0
    speeds = _speed(data)
    gears = _gear(data)
    valid = ~np.asarray(s.low_confidence, dtype=bool) if len(s) else np.zeros(0, bool)
    machine_s = quote_machine(machine if machine is not None else (data.job.roller or ""))
    design_s = plain_text(design if design is not None else (data.job.site or ""))
    lift = job_detail(data.job, "lift")
    lift_s = (
        str(int(lift))
        if isinstance(lift, int | np.integer) and not isinstance(lift, bool)
        else UNKNOWN
    )
    target = str(int(data.config.required_passes))
    rows: list[list[str]] = []
    side: list[list[str]] = []
    sample_text: dict[int, tuple[str, str]] = {}
    note = ""
    from app.core.thermal.output import pass_temperature, temperature_lookup

    for zone in data.zones:
        temps = temperature_lookup(data.meta, zone)  # None: no temperatures for the zone
        grid = data.grids[zone]
        counts = np.asarray(grid.counts)
        if counts.size == 0 or not counts.any():
            continue
        c = grid.cell_size_m
        ix0 = int(round(grid.x0_m / c))
        iy0 = int(round(grid.y0_m / c))
        ev = pass_events(data, zone)
        # per-cell pass list, in time (sample) order
        order = np.lexsort((ev.sample, ev.ix, ev.iy))
        ev_ix, ev_iy, ev_s = ev.ix[order], ev.iy[order], ev.sample[order]
        keys = (ev_iy - iy0) * (counts.shape[1] + 1) + (ev_ix - ix0)
        rr, cc = np.nonzero(counts > 0)
        cell_keys = rr * (counts.shape[1] + 1) + cc
        lo = np.searchsorted(keys, cell_keys, side="left") if keys.size else np.zeros_like(rr)
        hi = np.searchsorted(keys, cell_keys, side="right") if keys.size else np.zeros_like(rr)
        x = grid.x0_m + cc * c
        y = grid.y0_m + rr * c
        north, east, note = _coordinates(georef, x, y, feet)
        if stationing is not None:
            st, off = stationing.station_offset(x, y)
        for k in range(rr.size):
            n_stored = int(counts[rr[k], cc[k]])
            samples_k = ev_s[lo[k] : hi[k]]
            if all_passes:
                passes: Sequence[tuple[int, int]] = list(enumerate(samples_k.tolist(), 1))
            else:
                last = int(samples_k[-1]) if samples_k.size else -1
                passes = [(n_stored, last)]
            for number, si in passes:
                if si >= 0:
                    if si not in sample_text:  # many cells share a sample: format it once
                        sample_text[si] = (
                            format_time(epoch0 + float(s.time_s[si]) - t0, tz),
                            format_speed(float(speeds[si]), feet),
                        )
                    when, speed = sample_text[si]
                    gear = str(gears[si])
                else:
                    when, speed, gear = UNKNOWN, UNKNOWN, UNKNOWN
                total = (
                    (("1" if valid[si] else "0") if si >= 0 else UNKNOWN)
                    if all_passes
                    else str(n_stored)
                )
                rows.append(
                    [
                        when,
                        format_distance(float(north[k]), feet),
                        format_distance(float(east[k]), feet),
                        UNKNOWN,  # elevation
                        str(number),
                        UNKNOWN,  # radio latency
                        design_s,
                        machine_s,
                        speed,
                        GPS_MODE,
                        UNKNOWN,  # GPS accuracy / tolerance
                        target,
                        total,
                        lift_s,
                        *(
                            [UNKNOWN] * 8
                        ),  # CMV, target CMV, MDP, target MDP, RMV, freq, amp, thickness
                        gear,
                        UNKNOWN,  # vibration state
                        _temp_text(  # surface temperature at this pass (radiometric camera)
                            pass_temperature(
                                temps, ix0 + cc[k], iy0 + rr[k], number if all_passes else -1
                            )
                        ),
                    ]
                )
                side.append(
                    [
                        str(len(rows)),
                        str(zone),
                        f"{x[k]:.3f}",
                        f"{y[k]:.3f}",
                        f"{c:g}",
                        str(number),
                        f"{st[k]:.3f}" if stationing is not None else "",
                        f"{off[k]:.3f}" if stationing is not None else "",
                        "",
                    ]
                )
    if side:
        side[0][-1] = note
    return VetaTable(veta_columns(all_passes, feet), rows, side, note)


def _temp_text(value: float | None) -> str:
    return f"{value:.1f}" if value is not None else UNKNOWN


def _csv_text(columns: Sequence[str], rows: list[list[str]]) -> str:
    lines = [",".join(columns)]
    lines.extend(",".join(r) for r in rows)
    return NEWLINE.join(lines) + NEWLINE


def side_file_path(path: str | os.PathLike) -> Path:
    p = Path(path)
    return p.with_name(p.stem + ".rollerpath.csv")


def _side_text(table: VetaTable, tz_name: str) -> str:
    import csv
    import io

    buf = io.StringIO()
    buf.write("# RollerPath columns for the Veta file's rows (Row = data row number)\r\n")
    buf.write(f"# coordinates: {table.coordinates_note}\r\n")
    buf.write(
        f"# times: {'site time zone ' + tz_name if tz_name else 'UTC (no site time zone recorded)'}\r\n"
    )
    w = csv.writer(buf, lineterminator=NEWLINE)
    w.writerow(SIDE_COLUMNS)
    w.writerows(table.side_rows)
    return buf.getvalue()


def export_veta(
    data: JobData,
    path: str | os.PathLike,
    georef: Georeference | None = None,
    all_passes: bool = False,
    feet: bool = False,
    stationing: Stationing | None = None,
    machine: str | None = None,
    design: str | None = None,
) -> tuple[Path, Path]:
    """Write the Veta CSV and its side file; returns both paths. Nothing is written on error."""
    table = veta_table(data, georef, all_passes, feet, stationing, machine, design)
    if not table.rows:
        raise ReportError(f"Job {data.job.name!r} has no rolled cells to export.")
    path = Path(path)
    side = side_file_path(path)
    tz_name = str(job_detail(data.job, "time_zone") or "")
    write_files(
        [
            (path, _csv_text(table.columns, table.rows).encode("utf-8")),
            (side, _side_text(table, tz_name).encode("utf-8")),
        ],
        protect=(data.archive_path,),
    )
    return path, side
