"""The trajectory's columns, defined once, and the row format of trajectory.csv.

DESIGN.md fixes the first five columns of every trajectory file, estimated or true:
``frame,time_s,x_m,y_m,heading_deg`` (`POSE_COLUMNS`). The `track` command's trajectory.csv
(`TRAJECTORY_COLUMNS`) adds what the tracker measured for each frame: the motion since the
previous frame, speed, distance so far, confidence and the feature counts, the time the frame
took and its status. Readers, writers and exports import these names from here.
"""

from __future__ import annotations

import math
from typing import Any

POSE_COLUMNS = ("frame", "time_s", "x_m", "y_m", "heading_deg")
MEASUREMENT_COLUMNS = (
    "dx_m",
    "dy_m",
    "dheading_deg",
    "speed_m_s",
    "distance_m",
    "confidence",
    "low_confidence",
    "n_features",
    "n_green_sky",
    "n_green_ground",
    "processing_ms",
    "status",
)
TRAJECTORY_COLUMNS = POSE_COLUMNS + MEASUREMENT_COLUMNS


def format_cell(value: Any, digits: int = 5) -> str:
    """One CSV cell: booleans as 1/0, ints as they are, floats fixed-point, non-finite 'nan'."""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, int):
        return str(value)
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value).replace(",", ";")
    if not math.isfinite(v):
        return "nan"
    return f"{v:.{digits}f}"


def trajectory_header() -> str:
    return ",".join(TRAJECTORY_COLUMNS) + "\n"


def trajectory_row(result: Any) -> str:
    """A tracker `FrameResult` as one trajectory.csv line (columns of `TRAJECTORY_COLUMNS`)."""
    nan = float("nan")

    def g(name: str, default: Any = nan) -> Any:
        return getattr(result, name, default)

    cells = [
        str(int(result.index)),
        format_cell(result.time_s, 4),
        format_cell(result.x_m),
        format_cell(result.y_m),
        format_cell(result.heading_deg, 4),
        format_cell(g("dx_m")),
        format_cell(g("dy_m")),
        format_cell(g("dheading_deg"), 4),
        format_cell(g("speed_m_s"), 4),
        format_cell(g("distance_m"), 4),
        format_cell(g("confidence"), 3),
        format_cell(bool(g("low_confidence", False))),
        str(int(g("n_features", 0))),
        str(int(g("n_green_sky", 0))),
        str(int(g("n_green_ground", 0))),
        format_cell(g("processing_ms"), 3),
        str(g("status", "")).replace(",", ";").replace("\n", " "),
    ]
    return ",".join(cells) + "\n"
