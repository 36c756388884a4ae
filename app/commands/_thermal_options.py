"""The track command's --radiometric option and its outputs (app.core.thermal)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_radiometric_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--radiometric",
        metavar="R.yaml",
        default=None,
        help="counts -> C conversion of a radiometric (16-bit) source: per-cell surface "
        "temperatures at each pass go into the outputs (cell_temperatures.csv, "
        "temperature_map.csv, temperature_summary.json) and the archive",
    )


def write_thermal(job: Any, folder: Any, result: dict) -> None:
    """Write the temperatures of a run (when it had them) and name them in the summary."""
    rec = getattr(job, "thermal", None)
    if rec is None:
        return
    from app.core.thermal import output

    summary = output.write_outputs(rec, Path(folder.path(output.SUMMARY_FILE)).parent)
    result["temperature"] = {k: v for k, v in summary.items() if k != "histogram"}
    dest = Path(result.get("folder", ""))
    for name in (output.PASS_FILE, output.MAP_FILE, output.SUMMARY_FILE):
        result.setdefault("files", {})[name] = str(dest / name)
    _to_archive(job, rec)


def _to_archive(job: Any, rec: Any) -> None:
    arch = getattr(job, "archive_recorder", None)
    path = getattr(arch, "archive_path", None) or getattr(arch, "path", None)
    name = getattr(arch, "job_id", None) or getattr(arch, "name", None)
    if arch is None or path is None or name is None:
        return
    from app.core.archive.store import Archive
    from app.core.thermal.output import ARCHIVE_KEY, archive_payload

    with Archive.open(path) as archive:
        archive.set_job_meta(name, ARCHIVE_KEY, archive_payload(rec))
