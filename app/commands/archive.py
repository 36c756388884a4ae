"""`python -m app archive ...`: list, show, set details, export, copy, merge, rename and delete
archived jobs."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

NAME = "archive"
HELP = "list, show, set details, export, copy (export-job), merge, rename or delete archived jobs"
DESCRIPTION = (
    "Work with the archive of tracked jobs (one SQLite file; default: the archive file of the "
    "settings). An inspector's round: `list` (search by project:, lot:, lift:, recorded: ...) "
    "and `show` a job; `set` its details (project, lot, lift, lane, mix, roller ID, operator, "
    "site time zone, recording time); `georeference` it from control points and give it a "
    "`stationing`; `export` the Veta files, GeoJSON, KML, CSVs, map or PDF; `daily-report` a "
    "site's day; `export-job` one job into its own archive file to hand over, and `merge` "
    "archives from several rollers into one. `check` tests the file's integrity."
)


def _add_archive_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--archive",
        default=None,
        metavar="DB",
        help="archive file (default: the archive of the settings)",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="archive_command", metavar="ACTION")
    sub.required = True

    p = sub.add_parser("list", help="the jobs with status, frames and distance")
    _add_archive_option(p)
    p.add_argument(
        "--search",
        default="",
        help="only jobs whose name, site, project, lot, roller, operator ... contain this; "
        "field:value narrows to one field (project:I-90 lot:12 lift:2 recorded:2026-06-03)",
    )
    p.add_argument(
        "--sort",
        default="started",
        choices=(
            "started",
            "recorded",
            "name",
            "status",
            "frames",
            "distance",
            "site",
            "project",
            "lot",
            "lift",
            "duration",
        ),
    )
    p.add_argument("--ascending", action="store_true", help="oldest / smallest first")
    p.add_argument("--json", action="store_true", help="print one JSON object")

    p = sub.add_parser("show", help="one job's details, coverage statistics and events")
    p.add_argument("name", help="job name (or id)")
    _add_archive_option(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")

    from app.commands import archive_qc  # export, georeference, stationing, daily-report

    archive_qc.add_subcommands(sub, _add_archive_option)

    from app.commands import archive_jobs  # set, export-job, merge

    archive_jobs.add_subcommands(sub, _add_archive_option)

    p = sub.add_parser("rename", help="give a job a new (unique) name")
    p.add_argument("old")
    p.add_argument("new")
    _add_archive_option(p)

    p = sub.add_parser("delete", help="delete a job and all its data")
    p.add_argument("name")
    _add_archive_option(p)
    p.add_argument("--yes", action="store_true", help="confirm the deletion")

    p = sub.add_parser("check", help="check the archive file's integrity")
    _add_archive_option(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _archive_path(args: argparse.Namespace) -> Path:
    if args.archive:
        return Path(args.archive)
    from app.core.settings import load_settings_or_defaults

    settings, warning = load_settings_or_defaults()
    if warning:
        print(f"warning: {warning}", file=sys.stderr)
    return settings.archive_file()


def _open(args: argparse.Namespace):
    from app.core.archive.store import Archive

    archive = Archive.open(_archive_path(args), create=False)
    for name in archive.interrupted_on_open:
        print(
            f"note: job {name!r} was left recording by a process that ended; marked interrupted",
            file=sys.stderr,
        )
    return archive


def run(args: argparse.Namespace) -> int:
    action = args.archive_command
    if action == "delete" and not args.yes:
        from app.core.archive.store import ArchiveError

        raise ArchiveError(f"Deleting {args.name!r} removes all its data; add --yes to confirm.")
    with _open(args) as archive:
        return {
            "list": _list,
            "show": _show,
            "rename": _rename,
            "delete": _delete,
            "check": _check,
            **_qc_handlers(),
        }[action](archive, args)


def _qc_handlers() -> dict:
    from app.commands import archive_jobs, archive_qc

    return {**archive_qc.HANDLERS, **archive_jobs.HANDLERS}


def _list(archive, args) -> int:
    jobs = archive.list_jobs(search=args.search, sort=args.sort, descending=not args.ascending)
    for problem in archive.damaged_jobs:
        print(f"warning: left out of the list: {problem}", file=sys.stderr)
    if args.json:
        print(json.dumps({"archive": str(archive.path), "jobs": [j.summary() for j in jobs]}))
        return 0
    if not jobs:
        print("no jobs" + (f" matching {args.search!r}" if args.search else ""))
        return 0
    width = max(4, *(len(j.name) for j in jobs))
    print(
        f"{'name':<{width}}  {'status':<11}  {'frames':>7}  {'distance':>10}  "
        f"{'started (UTC)':<20}  site / project / lot / lift"
    )
    for j in jobs:
        where = " / ".join(
            "-" if v in (None, "") else str(v) for v in (j.site, j.project, j.lot, j.lift)
        )
        print(
            f"{j.name:<{width}}  {j.status:<11}  {j.frames:>7}  {j.distance_m:>8.1f} m  "
            f"{j.started_iso.replace('T', ' ').rstrip('Z'):<20}  {where}"
        )
    return 0


def _show(archive, args) -> int:
    from app.core.archive.exports import details_table, load_job_data

    data = load_job_data(archive, args.name)
    zones: dict[str, dict[str, Any]] = {}
    for zone in data.zones:
        s = data.zone_stats(zone)
        zones[str(zone)] = {
            "area_rolled_m2": round(s.area_rolled_m2, 3),
            "cells_rolled": s.cells_rolled,
            "pct_below": round(s.pct_below, 2),
            "pct_at": round(s.pct_at, 2),
            "pct_above": round(s.pct_above, 2),
            "histogram": {str(k): v for k, v in sorted(s.histogram.items())},
        }
    if args.json:
        out = data.job.as_dict()
        out["zones"] = zones
        out["events"] = [
            {"time_s": e.time_s, "frame": e.frame, "kind": e.kind, "message": e.message}
            for e in data.events
        ]
        print(json.dumps(out))
        return 0
    for label, value in details_table(data):
        print(f"{label + ':':<17} {value}")
    for name, z in zones.items():
        print(
            f"zone {name}: {z['area_rolled_m2']:.1f} m2 rolled, {z['pct_at']:.1f} % at target, "
            f"{z['pct_below']:.1f} % below, {z['pct_above']:.1f} % over-rolled"
        )
        hist = ", ".join(f"{k}: {v}" for k, v in z["histogram"].items())
        print(f"  cells per pass count: {hist or '-'}")
    if data.events:
        print("events:")
        for e in data.events:
            print(f"  {e.time_s:8.2f} s  {e.kind:<12} {e.message}")
    return 0


def _rename(archive, args) -> int:
    job = archive.rename(args.old, args.new)
    print(f"renamed {args.old!r} to {job.name!r}")
    return 0


def _delete(archive, args) -> int:
    job = archive.get_job(args.name)
    archive.delete(job.id)
    print(f"deleted {job.name!r} ({job.frames} frames)")
    return 0


def _check(archive, args) -> int:
    result = archive.integrity_check()
    jobs = archive.list_jobs()
    if args.json:
        print(
            json.dumps(
                {
                    "archive": str(archive.path),
                    "integrity": result,
                    "schema_version": archive.schema_version,
                    "jobs": len(jobs),
                }
            )
        )
    else:
        print(
            f"{archive.path}: integrity {result}, schema {archive.schema_version}, {len(jobs)} jobs"
        )
    if result != "ok":
        from app.core.archive.db import ArchiveError

        raise ArchiveError(
            f"The archive {archive.path} failed its integrity check: {result}. Keep the file "
            "and work on a copy; jobs that still open can be copied out with `archive export-job`."
        )
    return 0
