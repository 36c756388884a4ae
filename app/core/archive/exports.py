"""QC/QA exports of an archived job: the one entry point `export_job` and the details table.

The formats and where they are made:

* `veta`, `veta-all`: the Veta final-pass / all-passes CSVs (app.core.archive.veta);
* `geojson`, `kml`: GIS layers on WGS84 (app.core.archive.gis);
* `csv`, `trajectory`: RollerPath's cell table and per-frame path (app.core.archive.tables);
* `png`: the map picture (app.core.archive.mapimage);
* `pdf`: drawn with Qt in app/gui/reports/pdf.py (Qt is not allowed in app/core).

The job itself, its georeference and safe writing are in app.core.archive.jobdata; their names
are re-exported here for the callers that import them from this module.
"""

from __future__ import annotations

import os
from pathlib import Path

from app.core.archive.jobdata import (
    GEOREF_KEY,
    STATIONING_KEY,
    AnyGeoref,
    Georef,
    JobData,
    ReportError,
    job_detail,
    load_job_data,
    local_time_text,
    site_timezone,
    write_files,
)
from app.core.archive.mapimage import MapPicture, export_png, job_map, legend_entries, render_map
from app.core.archive.tables import (
    GEOREF_TRAJECTORY_COLUMNS,
    TRAJECTORY_COLUMNS,
    VETA_COLUMNS,
    cell_rows,
    export_cells_csv,
    export_trajectory_csv,
    last_pass_fields,
)
from app.core.errors import RollerPathError

__all__ = [
    "FORMATS",
    "FORMAT_SUFFIX",
    "GEOREF_KEY",
    "GEOREF_TRAJECTORY_COLUMNS",
    "STATIONING_KEY",
    "TRAJECTORY_COLUMNS",
    "VETA_COLUMNS",
    "AnyGeoref",
    "Georef",
    "JobData",
    "MapPicture",
    "ReportError",
    "cell_rows",
    "details_table",
    "export_cells_csv",
    "export_job",
    "export_png",
    "export_trajectory_csv",
    "job_detail",
    "job_map",
    "last_pass_fields",
    "legend_entries",
    "load_job_data",
    "local_time_text",
    "position_text",
    "render_map",
    "site_timezone",
    "write_files",
]

FORMATS = ("veta", "veta-all", "geojson", "kml", "csv", "trajectory", "png", "pdf")
FORMAT_SUFFIX = {
    "veta": ".csv",
    "veta-all": ".csv",
    "geojson": ".geojson",
    "kml": ".kml",
    "csv": ".csv",
    "trajectory": ".csv",
    "png": ".png",
    "pdf": ".pdf",
}


# --------------------------------------------------------------------------------- dispatch
def export_job(
    data: JobData,
    fmt: str,
    path: str | os.PathLike,
    georef: AnyGeoref | None = None,
    zone: int | None = None,
    feet: bool = False,
) -> Path:
    """Write one export (all but the PDF, which needs Qt: app.gui.reports.pdf).

    georef: None uses the job's stored georeference (local coordinates when it has none).
    feet: the Veta files in US survey feet.
    """
    if georef is None:
        georef = data.georeference
    # the old start-point form has no coordinate system unless it names an EPSG code: the
    # Veta and GIS files then use the stored georeference
    fitted = (
        (georef.as_georeference() or data.georeference) if isinstance(georef, Georef) else georef
    )
    if fmt == "png":
        return export_png(data, path, zone, georef)
    if fmt == "csv":
        return export_cells_csv(data, path, georef)
    if fmt == "trajectory":
        return export_trajectory_csv(data, path, georef)
    if fmt in ("veta", "veta-all"):
        from app.core.archive.veta import export_veta

        return export_veta(
            data, path, fitted, all_passes=fmt == "veta-all", feet=feet, stationing=data.stationing
        )[0]
    if fmt == "geojson":
        from app.core.archive.gis import export_geojson

        return export_geojson(data, path, fitted)
    if fmt == "kml":
        from app.core.archive.gis import export_kml

        return export_kml(data, path, fitted)
    if fmt == "pdf":
        raise ReportError("The PDF report is drawn by app.gui.reports.pdf.write_pdf_report.")
    raise ReportError(f"Unknown export format {fmt!r}; use one of {', '.join(FORMATS)}.")


def details_table(data: JobData, units: str = "metric") -> list[tuple[str, str]]:
    """Label / value pairs describing the job, with units (used by the PDF and the form)."""
    from app.core.units import format_length

    j = data.job
    end_time = data.samples.time_s[-1] if len(data.samples) else 0.0
    tz = str(job_detail(j, "time_zone") or "")

    def text(key: str) -> str:
        value = job_detail(j, key)
        return "-" if value in (None, "") else str(value)

    def length(v: float | None, decimals: int = 1) -> str:
        return "-" if v is None else format_length(float(v), units, decimals)

    recorded = job_detail(j, "recorded_at")
    geo = data.georeference
    try:
        st = data.stationing
    except RollerPathError as exc:
        st, st_text = None, f"unusable: {exc}"
    else:
        st_text = st.describe() if st is not None else "-"
    rows = [
        ("Job", j.name),
        ("Project", text("project")),
        ("Lot", text("lot")),
        ("Lift", text("lift")),
        ("Lane", text("lane")),
        ("Mix", text("mix")),
        ("Site", j.site or "-"),
        ("Roller", j.roller or "-"),
        ("Operator", j.operator or "-"),
        ("Recorded", local_time_text(recorded, tz) if recorded else "- (not given)"),
        ("Processed (UTC)", j.started_iso.replace("T", " ").rstrip("Z") or "-"),
        ("Time zone", tz or "- (times in UTC)"),
        ("Duration", f"{(j.duration_s or end_time):.1f} s"),
        ("Distance", length(j.distance_m)),
        ("Roller width", length(data.config.roller_width_m, 2)),
        ("Lane width", length(j.lane_width_m, 2)),
        ("Required passes", str(data.config.required_passes)),
        ("Cell size", length(data.config.cell_size_m, 2)),
        (
            "Coordinates",
            f"{geo.crs} ({geo.unit_name}), max residual {geo.max_residual_m:.3f} m"
            if geo
            else "LOCAL (no georeference)",
        ),
        ("Stationing", st_text),
        ("Status", j.status),
        ("Source", j.source or "-"),
        ("Software", j.software_version or "-"),
    ]
    return rows


def position_text(data: JobData, x_m: float, y_m: float, units: str = "metric") -> str:
    """One line for a map's hover or pick: local x, y; grid E, N; station and offset.

    'x 1.20 m, y 35.40 m · E 2300116.14, N 13800003.94 US ft (EPSG:2277) · station 1+269.400,
    offset 1.20 m right'. The parts the job has no georeference or stationing for are left out.
    """
    from app.core.stationing import format_station
    from app.core.units import format_length

    parts = [f"x {format_length(x_m, units, 2)}, y {format_length(y_m, units, 2)}"]
    geo = data.georeference
    if geo is not None:
        e, n = geo.to_crs(x_m, y_m)
        parts.append(f"E {float(e):.2f}, N {float(n):.2f} {geo.unit_name} ({geo.crs})")
    try:
        st = data.stationing
    except RollerPathError:
        st = None
    if st is not None:
        s, o = st.station_offset(x_m, y_m)
        side = "right" if float(o) >= 0 else "left"
        parts.append(
            f"station {format_station(float(s), units == 'imperial')}, offset "
            f"{format_length(abs(float(o)), units, 2)} {side}"
        )
    return " · ".join(parts)
