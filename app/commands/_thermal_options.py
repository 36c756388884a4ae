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
    from app.core.jobs.output import archive_temperatures

    archive_temperatures(job, rec)
