"""One archived job, loaded for the exports: `JobData`, its georeference, and safe writing.

`load_job_data` reads everything the exports need from the archive once (samples, events, the
pass grids and their statistics, the pass-map settings, the job's `job_meta` with its
georeference and stationing). `write_files` writes one or more export files all-or-nothing and
names a file that another program holds open.

Coordinates. The exports use the job's local ground frame (metres, x to the right of the first
frame's forward direction, y forward; DESIGN.md) unless a georeference is given: a fitted
`app.core.georef.Georeference` (control points, an EPSG system), or the older `Georef` (the
easting/northing of the start point and the compass bearing b of the first forward direction):

    E = E0 + x cos(b) + y sin(b)        N = N0 - x sin(b) + y cos(b)

Both offer `to_crs`, `grid_bearing` and `north_in_local`, so the writers take either.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from app.core.archive.db import same_file
from app.core.archive.records import Event, JobInfo, Samples
from app.core.archive.store import Archive
from app.core.errors import RollerPathError
from app.core.georef import Georeference
from app.core.passmap import (
    PassGrid,
    PassMapConfig,
    PassMapStats,
    grid_statistics,
)
from app.core.stationing import Stationing, stationing_from_dict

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
    """Grid easting/northing in metres (a feet system's values converted), or local x, y."""
    if georef is None:
        return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    e, n = georef.to_crs(x, y)
    unit = getattr(georef, "unit_m", 1.0)
    return (e * unit, n * unit) if unit != 1.0 else (e, n)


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


# --------------------------------------------------------------------------------- safe writing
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
            if prot and same_file(t, Path(prot)):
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
