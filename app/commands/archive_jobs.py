"""Job subcommands of `python -m app archive`: set a job's details, copy a job into a new
archive, merge another archive in.

Registered by app/commands/archive.py (`add_subcommands`, `HANDLERS`); this module has no NAME
of its own, so the command discovery skips it.

    archive set NAME --archive DB [--project P] [--lot L] [--lift N] [--lane L] [--mix M]
                [--roller R] [--operator O] [--site S] [--time-zone TZ] [--recorded-at ISO8601]
                [--notes TEXT]
    archive export-job NAME --archive DB --out FILE.rollerpath
    archive merge OTHER.rollerpath --archive DB
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

# option -> job detail (app.core.archive.details)
DETAIL_OPTIONS = {
    "project": "project name or number",
    "lot": "lot",
    "lift": "lift number (0-999)",
    "lane": "lane",
    "mix": "mix (design or type)",
    "roller": "roller ID",
    "operator": "operator",
    "site": "site",
    "time_zone": "site time zone, an IANA name such as America/Chicago",
    "recorded_at": "when the video was recorded, ISO 8601 (2026-06-03T09:30:00-05:00; "
    "without an offset: in the site time zone)",
    "notes": "notes",
}


def add_subcommands(
    sub: Any, add_archive_option: Callable[[argparse.ArgumentParser], None]
) -> None:
    p = sub.add_parser(
        "set",
        help="set a job's details: project, lot, lift, lane, mix, roller, operator, time ...",
        description="Only the options given change; an empty value ('') clears a detail. "
        "Every value is checked first: one wrong value writes nothing.",
    )
    p.add_argument("name", help="job name (or id)")
    add_archive_option(p)
    for key, help_text in DETAIL_OPTIONS.items():
        p.add_argument("--" + key.replace("_", "-"), dest=key, default=None, help=help_text)
    p.add_argument("--json", action="store_true", help="print the job's details as JSON")

    p = sub.add_parser(
        "export-job", help="copy one job (with all its data) into a new archive file"
    )
    p.add_argument("name", help="job name (or id)")
    add_archive_option(p)
    p.add_argument("--out", required=True, help="new archive file (*.rollerpath)")

    p = sub.add_parser(
        "merge",
        help="add all jobs of another archive to this one (a name taken here gets ' (2)')",
    )
    p.add_argument("other", help="the other archive file")
    add_archive_option(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def set_details(archive: Any, args: argparse.Namespace) -> int:
    from app.core.archive.details import local_time_input

    fields = {k: getattr(args, k) for k in DETAIL_OPTIONS if getattr(args, k) is not None}
    if not fields:
        from app.core.archive.db import ArchiveError

        options = ", ".join("--" + k.replace("_", "-") for k in DETAIL_OPTIONS)
        raise ArchiveError(f"Nothing to set: give one or more of {options}.")
    job = archive.update_job(args.name, **fields)
    details = job.details()
    if args.json:
        print(json.dumps({"job": job.name, **details, "recorded": job.recorded_iso}))
        return 0
    print(f"job {job.name!r}:")
    for key, value in details.items():
        if key == "recorded_at" and job.recorded_at:
            local = local_time_input(job.recorded_at, job.time_zone)
            zone = f" {job.time_zone} ({job.recorded_iso})" if job.time_zone else ""
            value = local + zone + (" (a guess)" if job.recorded_at_guessed else "")
        if key != "recorded_at_guessed":
            print(f"  {key.replace('_', ' '):<13} {'-' if value in (None, '') else value}")
    return 0


def export_job(archive: Any, args: argparse.Namespace) -> int:
    from app.commands.options import refuse_overwrite
    from app.core.archive.transfer import export_job_archive

    out = Path(args.out)
    if not out.suffix:
        out = out.with_suffix(".rollerpath")
    refuse_overwrite(out, archive.path)
    out = export_job_archive(archive, args.name, out)
    print(f"wrote {out} (job {archive.get_job(args.name).name!r})")
    return 0


def merge(archive: Any, args: argparse.Namespace) -> int:
    from app.commands.options import refuse_overwrite
    from app.core.archive.transfer import merge_archive

    refuse_overwrite(archive.path, args.other, option="--archive")
    result = merge_archive(archive, Path(args.other))
    if args.json:
        print(
            json.dumps(
                {
                    "archive": str(archive.path),
                    "added": [{"from": a, "as": b} for a, b in result.added],
                    "skipped": result.skipped,
                }
            )
        )
        return 0
    print(f"merged {len(result.added)} job(s) from {args.other} into {archive.path}")
    for old, new in result.renamed:
        print(f"  {old!r} is here as {new!r} (the name was taken)")
    for name in result.skipped:
        print(f"  skipped {name!r}: still being recorded there")
    return 0


HANDLERS: dict[str, Callable[[Any, argparse.Namespace], int]] = {
    "set": set_details,
    "export-job": export_job,
    "merge": merge,
}
