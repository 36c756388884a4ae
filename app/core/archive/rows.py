"""Reading rows back from an archive file, trusting nothing.

An archive is a file a user can copy, truncate, edit with an SQLite browser or restore from a
damaged disk, and SQLite stores any value in any column (text in a REAL column, 1e999 as
infinity). Every row read from the file goes through one of these decoders, which either return
well-typed, finite, plausible values or raise `ArchiveError` naming the job, the table and the
value, so a damaged archive gives one clear message instead of a crash, a frozen program (a
"grid" of ten billion cells) or a silently wrong report.

The bounds are generous: far beyond any real job, tight enough that nothing built from the
values (arrays, pass maps, plots) can exhaust memory.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from app.core.archive.db import ArchiveError
from app.core.archive.records import SAMPLE_FIELDS, STATUSES, Event, JobInfo, Samples, maybe_json
from app.core.archive.schema import JOB_COLUMNS
from app.core.passmap import PassGrid, PassMapConfig
from app.core.settings import RANGES

MAX_ABS_COORD_M = 1e6  # a job 1000 km from its start is not a rolling job
MAX_ABS_TIME = 1e10  # epoch seconds (year 2286) and seconds into a run
MAX_ABS_VALUE = 1e12  # any other number (distance, duration, speed ...)
MAX_INT = 2**53
MAX_ZONE = 100_000
MAX_CELLS = 40_000_000  # cells of one zone's pass map (160 MB as int32)

_INT_COLUMNS = ("id", "frames", "required_passes", "writer_pid", "lift", "recorded_at_guessed")
_TIME_COLUMNS = ("created_at", "started_at", "ended_at", "heartbeat_at", "recorded_at")
_FLOAT_COLUMNS = (
    "lane_width_m",
    "roller_width_m",
    "cell_size_m",
    "reference_offset_m",
    "distance_m",
    "duration_s",
)
_REQUIRED = {"id": 0, "frames": 0, "created_at": 0.0, "distance_m": 0.0, "duration_s": 0.0}


def _damaged(path: Path, what: str, detail: str) -> ArchiveError:
    return ArchiveError(
        f"The archive {path} is damaged: {what} ({detail}). Keep the file for recovery; the "
        "other jobs can still be listed, and `archive check` tests the whole file."
    )


def _number(value: Any, bound: float, integer: bool = False) -> float | int | None:
    """`value` as a bounded finite number, None when it is None; ValueError otherwise."""
    if value is None:
        return None
    if isinstance(value, bytes | bytearray | memoryview | str) or isinstance(value, bool):
        raise ValueError(f"{value!r:.40} is not a number")
    number = float(value)
    if not math.isfinite(number) or abs(number) > bound:
        raise ValueError(f"{number!r} is out of range")
    if integer:
        if number != int(number):
            raise ValueError(f"{number!r} is not a whole number")
        return int(number)
    return number


def job_from_row(row: Sequence[Any], path: Path) -> JobInfo:
    values = dict(zip(JOB_COLUMNS, row))
    name = values.get("name")
    label = f"the record of job {name!r}" if isinstance(name, str) else "a job record"
    try:
        for key in _INT_COLUMNS:
            values[key] = _number(values[key], MAX_INT, integer=True)
        for key in _TIME_COLUMNS:
            values[key] = _number(values[key], MAX_ABS_TIME)
        for key in _FLOAT_COLUMNS:
            values[key] = _number(values[key], MAX_ABS_VALUE)
        for key, default in _REQUIRED.items():
            if values[key] is None:
                values[key] = default
    except (TypeError, ValueError, OverflowError) as exc:
        raise _damaged(path, label, f"{key}: {exc}") from exc
    if not isinstance(name, str) or values["status"] not in STATUSES:
        raise _damaged(path, label, f"name {name!r:.40}, status {values['status']!r:.40}")
    for key in JOB_COLUMNS:
        if key not in (*_INT_COLUMNS, *_TIME_COLUMNS, *_FLOAT_COLUMNS):
            value = values[key]
            values[key] = "" if value is None else (value if isinstance(value, str) else "")
    values["writer_host"] = values["writer_host"] or None
    values["recorded_at_guessed"] = bool(values["recorded_at_guessed"])
    extra = maybe_json(values["extra"] or "{}")
    values["extra"] = extra if isinstance(extra, dict) else {}
    return JobInfo(**values)


def passmap_config(job: JobInfo, path: Path) -> PassMapConfig:
    """The job's pass-map settings, defaults where it recorded none; out of range is damage."""
    base = PassMapConfig()
    values = {
        "cell_size_m": job.cell_size_m or base.cell_size_m,
        "roller_width_m": job.roller_width_m or base.roller_width_m,
        "required_passes": int(job.required_passes or base.required_passes),
        "reference_offset_m": job.reference_offset_m or 0.0,
        "over_margin": job.extra.get("over_margin", base.over_margin),
    }
    for key, value in values.items():
        problem = (
            RANGES[key].problem(value)
            if isinstance(value, int | float) and not isinstance(value, bool)
            else f"{key} is {value!r:.40}"
        )
        if problem:
            raise _damaged(path, f"the settings of job {job.name!r}", problem)
    return PassMapConfig(**values)  # type: ignore[arg-type]


_FLOAT_SAMPLES = {
    "time_s": MAX_ABS_TIME,
    "x_m": MAX_ABS_COORD_M,
    "y_m": MAX_ABS_COORD_M,
    "heading_deg": MAX_ABS_VALUE,
    "speed_m_s": MAX_ABS_VALUE,
    "distance_m": MAX_ABS_VALUE,
    "confidence": MAX_ABS_VALUE,
}
_NOT_NULL_SAMPLES = ("time_s", "x_m", "y_m", "heading_deg")


def _column(key: str, values: list[Any]) -> np.ndarray:
    for v in values:
        if isinstance(v, str | bytes | bytearray | memoryview):
            raise ValueError(f"{v!r:.40} is not a number")
    if key in _FLOAT_SAMPLES:
        col = np.array([np.nan if v is None else v for v in values], dtype=np.float64)
        bad = np.isinf(col) | (np.abs(np.nan_to_num(col)) > _FLOAT_SAMPLES[key])
        if key in _NOT_NULL_SAMPLES:
            bad |= np.isnan(col)
        if bad.any():
            raise ValueError(f"{col[bad][0]!r} is out of range")
        return col
    if key == "low_confidence":
        return np.array([bool(v) for v in values], dtype=bool)
    col = np.array([v or 0 for v in values], dtype=np.float64)
    limit = MAX_ZONE if key == "zone" else MAX_INT
    if (~np.isfinite(col)).any() or (np.abs(col) > limit).any():
        raise ValueError("a whole number is out of range")
    return col.astype(np.int64)


def samples_from_rows(rows: list[tuple], job: JobInfo, path: Path) -> Samples:
    """Rows of (SAMPLE_FIELDS..., status)."""
    columns: dict[str, Any] = {}
    for i, key in enumerate(SAMPLE_FIELDS):
        try:
            columns[key] = _column(key, [r[i] for r in rows])
        except (TypeError, ValueError, OverflowError) as exc:
            raise _damaged(path, f"the samples of job {job.name!r}", f"{key}: {exc}") from exc
    columns["status"] = tuple(r[-1] if isinstance(r[-1], str) else "" for r in rows)
    return Samples(**columns)


def events_from_rows(rows: list[tuple], job: JobInfo, path: Path) -> list[Event]:
    out = []
    for t, f, k, m, w in rows:
        try:
            time_s = _number(t, MAX_ABS_TIME)
            frame = _number(f, MAX_INT, integer=True)
            wall = _number(w, MAX_ABS_TIME)
        except (TypeError, ValueError, OverflowError) as exc:
            raise _damaged(path, f"the events of job {job.name!r}", str(exc)) from exc
        out.append(
            Event(
                float(time_s) if time_s is not None else 0.0,
                int(frame) if frame is not None else -1,
                k if isinstance(k, str) else "",
                m if isinstance(m, str) else "",
                wall,
            )
        )
    return out


def _required(value: Any, bound: float) -> float:
    number = _number(value, bound)
    if number is None:
        raise ValueError("a value is missing")
    return float(number)


def _whole(value: Any, bound: float) -> int:
    number = _number(value, bound, integer=True)
    if number is None or number < 0:
        raise ValueError(f"{value!r:.40} is not a count")
    return int(number)


def grid_from_row(row: tuple, job: JobInfo, path: Path) -> tuple[int, PassGrid]:
    zone, n_rows, n_cols, x0, y0, cell, dtype, blob = row
    what = f"the pass map of job {job.name!r}"
    try:
        zone = _whole(zone, MAX_ZONE)
        n_rows, n_cols = _whole(n_rows, MAX_CELLS), _whole(n_cols, MAX_CELLS)
        x0, y0 = _required(x0, MAX_ABS_COORD_M), _required(y0, MAX_ABS_COORD_M)
        cell = _required(cell, MAX_ABS_VALUE)
        if n_rows * n_cols > MAX_CELLS:
            raise ValueError(f"{n_rows} x {n_cols} cells")
        problem = RANGES["cell_size_m"].problem(cell)
        if problem:
            raise ValueError(problem)
        kind = np.dtype(str(dtype))
        if kind.kind not in "iu" or kind.itemsize > 4:
            raise ValueError(f"cell type {dtype!r:.20}")
        expected = n_rows * n_cols * kind.itemsize
        raw = zlib.decompressobj().decompress(bytes(blob), expected + 1)
        if len(raw) != expected:
            raise ValueError(f"{len(raw)} bytes for {n_rows} x {n_cols} cells")
        counts = np.frombuffer(raw, dtype=kind).reshape(n_rows, n_cols)
        if counts.size and counts.min() < 0:
            raise ValueError("a negative pass count")
    except (TypeError, ValueError, OverflowError, zlib.error) as exc:
        raise _damaged(path, f"{what}, zone {zone!r:.20}", str(exc)) from exc
    grid = PassGrid(counts=counts.astype(np.int32), x0_m=x0, y0_m=y0, cell_size_m=cell)
    return zone, grid


def stats_from_row(zone: Any, text: Any, job: JobInfo, path: Path) -> tuple[int, dict] | None:
    """(zone, statistics dict with int histogram keys), None for a row that is not a dict."""
    data = maybe_json(text) if isinstance(text, str) else None
    if not isinstance(data, dict):
        return None
    try:
        zone_number = _whole(zone, MAX_ZONE)
        hist = data.get("histogram")
        if isinstance(hist, dict):
            data["histogram"] = {
                _whole(float(k), MAX_INT): _whole(v, MAX_INT) for k, v in hist.items()
            }
    except (TypeError, ValueError, OverflowError) as exc:
        raise _damaged(path, f"the statistics of job {job.name!r}", str(exc)) from exc
    return zone_number, data


def check_rebuild_size(x_m: np.ndarray, y_m: np.ndarray, config: PassMapConfig) -> None:
    """Refuse to rebuild a pass map whose grid would not fit in memory."""
    if x_m.size == 0:
        return
    margin = config.roller_width_m + abs(config.reference_offset_m)
    span_x = float(np.ptp(x_m)) + 2 * margin
    span_y = float(np.ptp(y_m)) + 2 * margin
    cells = (span_x / config.cell_size_m + 1) * (span_y / config.cell_size_m + 1)
    if cells > MAX_CELLS:
        raise ArchiveError(
            f"The pass map of this job cannot be rebuilt: its path spans {span_x:,.0f} x "
            f"{span_y:,.0f} m, more than a pass map of {config.cell_size_m:g} m cells can hold. "
            "The trajectory is probably damaged."
        )
