"""QC subcommands of `python -m app archive`: export, georeference, stationing, daily-report.

Registered by app/commands/archive.py (`add_subcommands`, `HANDLERS`); this module has no NAME
of its own, so the command discovery skips it.

    archive export NAME --archive DB --format veta|veta-all|geojson|kml|csv|trajectory|png|pdf
                   --out FILE [--units metric|imperial] [--paper a4|letter] [--zone N]
    archive georeference NAME --archive DB --crs EPSG:NNNN --point X_M,Y_M,E,N --point ...
                   [--scale]          (prints the residuals; --clear removes it)
    archive stationing NAME --archive DB (--start-station S [--direction DEG] [--origin X,Y]
                   | --landxml FILE [--alignment NAME] | --clear)
    archive daily-report --archive DB --site SITE --date YYYY-MM-DD --out FILE.pdf

Every export refuses an output path that is the archive itself, writes nothing on an error and
says so when Excel or Acrobat holds the file open.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

FORMATS = ("veta", "veta-all", "geojson", "kml", "csv", "trajectory", "png", "pdf")


def add_subcommands(
    sub: Any, add_archive_option: Callable[[argparse.ArgumentParser], None]
) -> None:
    p = sub.add_parser(
        "export",
        help="write a QC file of one job (Veta CSVs, GeoJSON, KML/KMZ, cell or path CSV, PNG, PDF)",
        description=(
            "veta / veta-all: the final-pass / all-passes CSV that FHWA Veta imports, with a "
            "side file NAME.rollerpath.csv of RollerPath's own columns; geojson: WGS84 (RFC "
            "7946) with one polygon per pass count; kml: Google Earth (.kmz zips it); csv: "
            "RollerPath's cell table; trajectory: the per-frame path; png: the map; pdf: the "
            "report. Coordinates come from the job's georeference (archive georeference); "
            "without one the files hold local metres and say so."
        ),
    )
    p.add_argument("name", help="job name (or id)")
    add_archive_option(p)
    p.add_argument("--format", required=True, choices=FORMATS)
    p.add_argument("--out", required=True, help="file to write (.kmz for zipped KML)")
    p.add_argument("--zone", type=int, default=None, help="zone for png/pdf (default: largest)")
    p.add_argument(
        "--units",
        choices=("metric", "imperial"),
        default=None,
        help="Veta file in metres or US feet, PDF units (default: the settings' units)",
    )
    p.add_argument(
        "--paper", choices=("a4", "letter"), default=None, help="PDF page (default: the locale's)"
    )
    p.add_argument("--machine", default=None, help="Veta/CSV Machine column (default: roller)")
    p.add_argument("--design", default=None, help="Veta/CSV DesignName column (default: site)")
    p.add_argument("--json", action="store_true", help="print one JSON object")

    p = sub.add_parser(
        "georeference",
        help="fit the job onto a coordinate system from control points; prints the residuals",
    )
    p.add_argument("name", help="job name (or id)")
    add_archive_option(p)
    p.add_argument("--crs", default=None, help="EPSG code of the system, e.g. EPSG:2277")
    p.add_argument(
        "--point",
        action="append",
        default=[],
        metavar="X_M,Y_M,E,N",
        help="a local point of the job (metres) and its easting,northing in the system's units",
    )
    p.add_argument("--scale", action="store_true", help="fit a scale too (default: 1)")
    p.add_argument("--clear", action="store_true", help="remove the job's georeference")
    p.add_argument("--json", action="store_true", help="print one JSON object")

    p = sub.add_parser("stationing", help="station and offset: start station or LandXML alignment")
    p.add_argument("name", help="job name (or id)")
    add_archive_option(p)
    p.add_argument(
        "--start-station",
        default=None,
        help="station at the origin point, e.g. 1+234.5 (metres; US feet with --units imperial)",
    )
    p.add_argument(
        "--direction",
        type=float,
        default=0.0,
        help="direction of growing stations, degrees counter-clockwise from the first "
        "forward direction (0 forward, 180 backward)",
    )
    p.add_argument("--origin", default="0,0", metavar="X,Y", help="local point of the station")
    p.add_argument("--landxml", default=None, help="LandXML file with the road's alignment")
    p.add_argument("--alignment", default=None, help="alignment name (default: the first)")
    p.add_argument("--units", choices=("metric", "imperial"), default=None)
    p.add_argument("--clear", action="store_true", help="remove the job's stationing")

    p = sub.add_parser("daily-report", help="PDF of all jobs of a site and day, coverage per lot")
    add_archive_option(p)
    p.add_argument("--site", required=True, help="site name (as stored with the jobs)")
    p.add_argument("--date", required=True, help="day, YYYY-MM-DD (the site's local date)")
    p.add_argument("--out", required=True, help="PDF file to write")
    p.add_argument("--units", choices=("metric", "imperial"), default=None)
    p.add_argument("--paper", choices=("a4", "letter"), default=None)


def _units(args: argparse.Namespace) -> str:
    if getattr(args, "units", None):
        return args.units
    from app.core.settings import load_settings_or_defaults

    settings, _warning = load_settings_or_defaults()
    return getattr(settings, "units", "metric") or "metric"


def _refuse(out: Path, archive: Any, *more: Path) -> None:
    from app.commands.options import refuse_overwrite

    refuse_overwrite([out, *more], archive.path)


def export(archive: Any, args: argparse.Namespace) -> int:
    from app.core.archive.exports import export_job, load_job_data

    out = Path(args.out)
    data = load_job_data(archive, args.name)
    units = _units(args)
    extra: list[Path] = []
    if args.format in ("veta", "veta-all"):
        from app.core.archive.veta import side_file_path

        extra.append(side_file_path(out))
    _refuse(out, archive, *extra)
    georef = data.georeference
    if args.format == "pdf":
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
        from app.gui.reports.pdf import write_pdf_report

        path = write_pdf_report(
            data, out, zone=args.zone, georef=georef, units=units, paper=args.paper
        )
    elif args.format in ("veta", "veta-all"):
        from app.core.archive.veta import export_veta

        path, side = export_veta(
            data,
            out,
            georef,
            all_passes=args.format == "veta-all",
            feet=units == "imperial",
            stationing=data.stationing,
            machine=args.machine,
            design=args.design,
        )
        extra = [side]
    elif args.format == "csv" and (args.machine or args.design):
        from app.core.archive.exports import export_cells_csv

        path = export_cells_csv(data, out, georef, machine=args.machine, design=args.design)
    else:
        path = export_job(data, args.format, out, georef=georef, zone=args.zone)
    if georef is None and args.format not in ("png", "trajectory"):
        print(
            f"note: job {data.job.name!r} has no georeference; the file holds local "
            "coordinates (archive georeference ... sets one)",
            file=sys.stderr,
        )
    if args.format in ("veta", "veta-all"):
        from app.core.archive.exports import job_detail

        if not job_detail(data.job, "time_zone"):
            print(
                f"note: job {data.job.name!r} has no site time zone; the Veta times are UTC "
                "(archive set ... sets the job's details)",
                file=sys.stderr,
            )
    if args.json:
        print(
            json.dumps(
                {
                    "job": data.job.name,
                    "format": args.format,
                    "out": str(path),
                    "bytes": path.stat().st_size,
                    "side_files": [str(p) for p in extra],
                    "georeferenced": georef is not None,
                }
            )
        )
    else:
        print(f"wrote {path}" + "".join(f" and {p}" for p in extra))
    return 0


def georeference(archive: Any, args: argparse.Namespace) -> int:
    from app.core.archive.exports import GEOREF_KEY
    from app.core.georef import (
        RESIDUAL_WARN_M,
        Georeference,
        GeorefError,
        fit_georeference,
        parse_point,
    )

    job = archive.get_job(args.name)
    if args.clear:
        archive.set_job_meta(job, GEOREF_KEY, None)
        print(f"removed the georeference of {job.name!r}")
        return 0
    if args.crs is None and not args.point:
        stored = archive.job_meta(job).get(GEOREF_KEY)
        if not stored:
            print(f"job {job.name!r} has no georeference")
            return 0
        geo = Georeference.from_dict(stored)
    else:
        if args.crs is None:
            raise GeorefError("--crs EPSG:NNNN is needed with --point.")
        points = [parse_point(p) for p in args.point]
        geo = fit_georeference(points, args.crs, fit_scale=args.scale)
        archive.set_job_meta(job, GEOREF_KEY, geo.to_dict())
    if args.json:
        print(json.dumps({"job": job.name, **geo.to_dict(), "warnings": geo.warnings()}))
    else:
        print(f"job {job.name!r}: {geo.describe()}")
        unit = geo.unit_name
        print(f"  {'point':>5} {'x_m':>9} {'y_m':>9} {'easting':>14} {'northing':>14}  residual")
        for i, (p, r) in enumerate(zip(geo.points, geo.residuals_m), 1):
            flag = "  WARNING" if r > RESIDUAL_WARN_M else ""
            print(
                f"  {i:>5} {p.x_m:9.3f} {p.y_m:9.3f} {p.easting:14.3f} {p.northing:14.3f}  "
                f"{r:.3f} m{flag}"
            )
        print(f"  (eastings/northings in {unit}; residuals in metres)")
    for w in geo.warnings():
        print(f"warning: {w}", file=sys.stderr)
    return 0


def stationing(archive: Any, args: argparse.Namespace) -> int:
    from app.core.archive.exports import GEOREF_KEY, STATIONING_KEY
    from app.core.georef import Georeference
    from app.core.stationing import (
        StationingError,
        StationLine,
        alignment_stationing,
        format_station,
        parse_station,
    )

    job = archive.get_job(args.name)
    imperial = _units(args) == "imperial"
    if args.clear:
        archive.set_job_meta(job, STATIONING_KEY, None)
        print(f"removed the stationing of {job.name!r}")
        return 0
    if (args.landxml is None) == (args.start_station is None):
        raise StationingError("Give either --start-station or --landxml (or --clear).")
    st: Any
    if args.landxml:
        stored = archive.job_meta(job).get(GEOREF_KEY)
        geo = Georeference.from_dict(stored) if stored else None
        st = alignment_stationing(args.landxml, geo, args.alignment)
    else:
        try:
            ox, oy = (float(v) for v in args.origin.split(","))
        except ValueError:
            raise StationingError(
                f"--origin must be X,Y in metres (got {args.origin!r})."
            ) from None
        st = StationLine(parse_station(args.start_station, imperial), args.direction, ox, oy)
    archive.set_job_meta(job, STATIONING_KEY, st.to_dict())
    s, _o = st.station_offset(0.0, 0.0)
    print(
        f"job {job.name!r}: {st.describe()}; the job's start is at station "
        f"{format_station(float(s), imperial)}"
    )
    return 0


def daily_report(archive: Any, args: argparse.Namespace) -> int:
    from app.core.archive.exports import ReportError

    try:
        day = dt.date.fromisoformat(args.date)
    except ValueError:
        raise ReportError(f"--date must be YYYY-MM-DD (got {args.date!r}).") from None
    out = Path(args.out)
    _refuse(out, archive)
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from app.gui.reports.daily import write_daily_report

    path, n_jobs = write_daily_report(
        archive, args.site, day, out, units=_units(args), paper=args.paper
    )
    print(f"wrote {path} ({n_jobs} job{'s' if n_jobs != 1 else ''})")
    return 0


HANDLERS: dict[str, Callable[[Any, argparse.Namespace], int]] = {
    "export": export,
    "georeference": georeference,
    "stationing": stationing,
    "daily-report": daily_report,
}
