"""A job's details: what a user types about a job (project, lot, lift, lane, mix, roller ID,
operator, site, its time zone and when the video was recorded), checked once for every way in
(the recorder's metadata, `Archive.update_job`, `archive set`, the archive form's editor).

`check_details(values)` returns the cleaned column values or raises `ArchiveError` naming the
field and what is allowed, so nothing is written when one value is wrong.

Recording time (`recorded_at`) is stored as epoch seconds (UTC) and is distinct from the
processing time (`started_at`). It is given as epoch seconds, a `datetime`, or ISO 8601 text:
with an offset (`2026-06-03T09:30:02-05:00`, `...Z`) it is exact; without one it is read in the
job's site time zone, which must then be known. A time before 2000 or in the future (beyond
`FUTURE_SLACK_S` of clock difference) is refused. `recorded_at_guessed` marks a value the program
guessed (a file's modification time minus its length) rather than one the user gave.
"""

from __future__ import annotations

import datetime as dt
import math
import time
from typing import Any

from app.core.archive.db import ArchiveError

TEXT_DETAILS = ("site", "project", "lot", "lane", "mix", "roller", "operator", "notes")
DETAILS = (*TEXT_DETAILS, "lift", "time_zone", "recorded_at", "recorded_at_guessed")
LABELS = {
    "site": "site",
    "project": "project",
    "lot": "lot",
    "lane": "lane",
    "mix": "mix",
    "roller": "roller ID",
    "operator": "operator",
    "notes": "notes",
    "lift": "lift",
    "time_zone": "site time zone",
    "recorded_at": "recording time",
}
MAX_TEXT = 200
MAX_NOTES = 5000
MAX_LIFT = 999
EARLIEST_RECORDING = dt.datetime(2000, 1, 1, tzinfo=dt.UTC).timestamp()
FUTURE_SLACK_S = 300.0  # a camera clock a few minutes ahead is not "the future"


def _text(key: str, value: Any) -> str:
    text = str(value).strip()
    limit = MAX_NOTES if key == "notes" else MAX_TEXT
    if len(text) > limit:
        raise ArchiveError(f"The {LABELS[key]} can be at most {limit} characters long.")
    allowed = "\n\t" if key == "notes" else ""
    if any(ord(c) < 32 and c not in allowed for c in text):
        raise ArchiveError(f"The {LABELS[key]} cannot contain line breaks or control characters.")
    return text


def _lift(value: Any) -> int | None:
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    try:
        number = float(str(value).strip()) if isinstance(value, str) else float(value)
    except (TypeError, ValueError):
        number = math.nan
    if isinstance(value, bool) or not math.isfinite(number) or number != int(number):
        raise ArchiveError(f"The lift is a whole number from 0 to {MAX_LIFT}, not {value!r}.")
    if not 0 <= number <= MAX_LIFT:
        raise ArchiveError(f"The lift is a whole number from 0 to {MAX_LIFT}, not {value!r}.")
    return int(number)


def check_time_zone(name: Any) -> str:
    """An IANA time zone name ("America/Chicago", "Europe/Rome", "UTC") or "" for unknown."""
    text = str(name or "").strip()
    if not text:
        return ""
    from zoneinfo import ZoneInfo

    try:
        ZoneInfo(text)
    except (ValueError, OSError, KeyError) as exc:  # ZoneInfoNotFoundError is a KeyError
        raise ArchiveError(
            f"Unknown time zone {text!r}: give an IANA name such as America/Chicago, "
            "America/New_York, Europe/Berlin or UTC."
        ) from exc
    return text


def parse_recorded_at(value: Any, time_zone: str = "", now: float | None = None) -> float | None:
    """The recording time as epoch seconds (see the module docstring); None for empty."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    if isinstance(value, dt.datetime):
        when = value
    elif isinstance(value, int | float) and not isinstance(value, bool):
        if not math.isfinite(float(value)):
            raise ArchiveError(f"The recording time {value!r} is not a time.")
        when = dt.datetime.fromtimestamp(float(value), dt.UTC)
    else:
        text = str(value).strip()
        try:
            when = dt.datetime.fromisoformat(text.replace("Z", "+00:00").replace("z", "+00:00"))
        except ValueError as exc:
            raise ArchiveError(
                f"The recording time {text!r} is not an ISO 8601 time; write it like "
                "2026-06-03T09:30:00-05:00 (or ...Z for UTC, or without an offset in the site's "
                "time zone)."
            ) from exc
    if when.tzinfo is None:
        if not time_zone:
            raise ArchiveError(
                f"The recording time {when.isoformat()} has no UTC offset and the job has no site "
                "time zone: add the offset (for example -05:00 or Z) or give the time zone."
            )
        from zoneinfo import ZoneInfo

        when = when.replace(tzinfo=ZoneInfo(time_zone))
    epoch = when.timestamp()
    now = time.time() if now is None else now
    if epoch < EARLIEST_RECORDING:
        raise ArchiveError(
            f"The recording time {when.isoformat()} is before 2000: that is not a recording of "
            "this system. Check the date."
        )
    if epoch > now + FUTURE_SLACK_S:
        raise ArchiveError(
            f"The recording time {when.isoformat()} is in the future. Check the date and the "
            "time zone (or the offset)."
        )
    return epoch


def check_details(values: dict[str, Any], time_zone: str = "") -> dict[str, Any]:
    """The detail columns of `values` (only the keys given), cleaned and checked.

    time_zone: the job's stored site time zone, used for a recording time without an offset
    when `values` does not give one.
    """
    unknown = [k for k in values if k not in DETAILS]
    if unknown:
        raise ArchiveError(
            f"Cannot set {', '.join(unknown)}; job details are {', '.join(DETAILS)}."
        )
    out: dict[str, Any] = {}
    for key, value in values.items():
        if key in TEXT_DETAILS:
            out[key] = "" if value is None else _text(key, value)
        elif key == "lift":
            out[key] = _lift(value)
        elif key == "time_zone":
            out[key] = check_time_zone(value)
        elif key == "recorded_at_guessed":
            out[key] = int(bool(value))
    if "recorded_at" in values:
        zone = out.get("time_zone", time_zone)
        out["recorded_at"] = parse_recorded_at(values["recorded_at"], zone)
    return out


def local_time_input(epoch_s: float | None, time_zone: str = "") -> str:
    """A recording time as editable text, 'YYYY-MM-DD HH:MM:SS' in the site's zone (with a
    trailing 'Z' in UTC when the zone is not known): `parse_recorded_at` reads it back."""
    if epoch_s is None:
        return ""
    if time_zone:
        from zoneinfo import ZoneInfo

        when = dt.datetime.fromtimestamp(float(epoch_s), ZoneInfo(time_zone))
        return when.strftime("%Y-%m-%d %H:%M:%S")
    return dt.datetime.fromtimestamp(float(epoch_s), dt.UTC).strftime("%Y-%m-%d %H:%M:%SZ")
