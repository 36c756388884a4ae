"""Veta final-pass and all-passes CSVs: headers character for character, each column's form."""

from __future__ import annotations

import csv
import re
from datetime import datetime
from zoneinfo import ZoneInfo

import numpy as np
import pytest

from app.core.archive.exports import ReportError, load_job_data
from app.core.archive.store import Archive
from app.core.archive.trajectories import record_trajectory, synthetic_pattern
from app.core.archive.veta import (
    export_veta,
    format_speed,
    format_time,
    side_file_path,
    veta_columns,
)
from app.core.georef import US_FOOT_M, ControlPoint, fit_georeference

# the reference strings (issue 18; TRex CSVExportFileWriter's raw Veda headers)
FINAL_METRIC = (
    "Time,CellN_m,CellE_m,Elevation_m,PassCount,LastRadioLtncy,DesignName,Machine,Speed_km/h,"
    "LastGPSMode,GPSAccTol_m,TargPassCount,TotalPasses,Lift,LastCMV,TargCMV,LastMDP,TargMDP,"
    "LastRMV,LastFreq_Hz,LastAmp_mm,TargThickness_m,MachineGear,VibeState,LastTemp_c"
)
ALL_METRIC = (
    "Time,CellN_m,CellE_m,Elevation_m,PassNumber,LastRadioLtncy,DesignName,Machine,Speed_km/h,"
    "LastGPSMode,GPSAccTol_m,TargPassCount,ValidPos,Lift,LastCMV,TargCMV,LastMDP,TargMDP,"
    "LastRMV,LastFreq_Hz,LastAmp_mm,TargThickness_m,MachineGear,VibeState,LastTemp_c"
)
FINAL_FEET = (
    "Time,CellN_FT,CellE_FT,Elevation_FT,PassCount,lastRadioLtncy,DesignName,Machine,Speed_mph,"
    "LastGPSMode,GPSAccTol_FT,TargPassCount,TotalPasses,Lift,LastCMV,TargCMV,LastMDP,TargMDP,"
    "LastRMV,LastFreq_Hz,LastAmp_mm,TargThickness_FT,MachineGear,VibeState,LastTemp_c"
)
ALL_FEET = (
    "Time,CellN_FT,CellE_FT,Elevation_FT,PassNumber,lastRadioLtncy,DesignName,Machine,Speed_mph,"
    "LastGPSMode,GPSAccTol_FT,TargPassCount,ValidPos,Lift,LastCMV,TargCMV,LastMDP,TargMDP,"
    "LastRMV,LastFreq_Hz,LastAmp_mm,TargThickness_FT,MachineGear,VibeState,LastTemp_c"
)

TIME_RE = r"\d{4}/(Jan|Feb|Mar|Apr|May|Jun|Jul|Aug|Sep|Oct|Nov|Dec)/\d\d \d\d:\d\d:\d\d\.\d{3}"
# each column's form in a metric file of ours (TRex CSVExportFormatter's non-raw forms)
METRIC_FORMS = {
    "Time": TIME_RE,
    "CellN_m": r"-?\d+\.\d{3}m",
    "CellE_m": r"-?\d+\.\d{3}m",
    "Elevation_m": r"\?",
    "PassCount": r"[1-9]\d*",
    "LastRadioLtncy": r"\?",
    "DesignName": r"I-90 km 12",
    "Machine": r'"CB-54"',
    "Speed_km/h": r"\d{1,3}(,\d{3})*\.\d km/h".replace(" ", ""),
    "LastGPSMode": r"Camera VO",
    "GPSAccTol_m": r"\?",
    "TargPassCount": r"4",
    "TotalPasses": r"[1-9]\d*",
    "Lift": r"2",
    "MachineGear": r"Forward|Reverse|Neutral",
}
RECORDED = datetime(2026, 6, 3, 14, 30, 2, 800000, tzinfo=ZoneInfo("UTC")).timestamp()


@pytest.fixture
def job(tmp_path):
    p = synthetic_pattern(pass_length_m=6.0, lanes=2, passes_per_lane=3)
    db = tmp_path / "jobs.sqlite"
    with Archive.open(db) as archive:
        record_trajectory(
            archive,
            "Veta job",
            p["time_s"],
            p["x_m"],
            p["y_m"],
            p["heading_deg"],
            site="I-90 km 12",
            roller="CB-54",
            required_passes=4,
            lift=2,
            time_zone="America/Chicago",
            recorded_at=RECORDED,
        )
        data = load_job_data(archive, "Veta job")
    return db, data


def rows_of(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.reader(fh))


def test_headers_match_the_reference_character_for_character():
    assert ",".join(veta_columns(False, False)) == FINAL_METRIC
    assert ",".join(veta_columns(True, False)) == ALL_METRIC
    assert ",".join(veta_columns(False, True)) == FINAL_FEET
    assert ",".join(veta_columns(True, True)) == ALL_FEET
    assert len(FINAL_METRIC.split(",")) == 25


def test_final_pass_file_rows_and_formats(job, tmp_path):
    _, data = job
    out, side = export_veta(data, tmp_path / "final.csv")
    raw = out.read_bytes()
    assert raw.startswith((FINAL_METRIC + "\r\n").encode())
    assert raw.count(b"\r\n") == raw.count(b"\n")  # CRLF everywhere, no bare LF
    assert not raw.startswith(b"\xef\xbb\xbf")
    rows = rows_of(out)
    header, body = rows[0], rows[1:]
    assert len(body) == sum(int(np.count_nonzero(g.counts)) for g in data.grids.values())
    lines = raw.decode().split("\r\n")[1:-1]
    for line in lines[::37]:
        fields = line.split(",")  # nothing of ours contains a comma: the raw fields are the cells
        assert len(fields) == 25
        values = dict(zip(header, fields))
        for col, form in METRIC_FORMS.items():
            assert re.fullmatch(form, values[col]), (col, values[col])
        unknown = header[14:22] + ["VibeState", "LastTemp_c"]
        assert all(values[c] == "?" for c in unknown)
        assert values["PassCount"] == values["TotalPasses"]
    # local coordinates: CellE = x, CellN = y; the side file says so and carries x, y, zone
    side_rows = [r for r in rows_of(side) if r and not r[0].startswith("#")]
    assert side_rows[0][:4] == ["Row", "Zone", "CellX_m", "CellY_m"]
    assert len(side_rows) - 1 == len(body)
    assert "local ground coordinates" in side_rows[1][-1]
    for srow, row in zip(side_rows[1::41], body[::41]):
        assert float(row[2].rstrip("m")) == pytest.approx(float(srow[2]))
        assert float(row[1].rstrip("m")) == pytest.approx(float(srow[3]))
        zone = int(srow[1])
        assert data.grids[zone].count_at(float(srow[2]), float(srow[3])) == int(row[4])


def test_times_are_site_local_from_the_recording_time(job, tmp_path):
    _, data = job
    out, _ = export_veta(data, tmp_path / "final.csv")
    body = rows_of(out)[1:]
    stamps = [datetime.strptime(r[0], "%Y/%b/%d %H:%M:%S.%f") for r in body]
    first = min(stamps)
    # recorded 14:30:02.8 UTC on 3 June = 09:30:02.8 in Chicago (CDT, UTC-5)
    t0 = float(data.samples.time_s[0])
    duration = float(data.samples.time_s[-1]) - t0
    start_local = datetime(2026, 6, 3, 9, 30, 2, 800000)
    assert (first - start_local).total_seconds() >= -0.001
    assert (max(stamps) - start_local).total_seconds() <= duration + 0.001
    assert format_time(RECORDED, ZoneInfo("America/Chicago")) == "2026/Jun/03 09:30:02.800"


def test_all_passes_file_has_one_row_per_pass(job, tmp_path):
    _, data = job
    out, side = export_veta(data, tmp_path / "all.csv", all_passes=True)
    rows = rows_of(out)
    assert ",".join(rows[0]) == ALL_METRIC
    body = rows[1:]
    assert len(body) == sum(int(g.counts.sum()) for g in data.grids.values())
    side_rows = [r for r in rows_of(side) if r and not r[0].startswith("#")][1:]
    by_cell: dict[tuple, list] = {}
    for row, srow in zip(body, side_rows):
        by_cell.setdefault((srow[1], srow[2], srow[3]), []).append(row)
        assert row[12] in ("0", "1")  # ValidPos
    for (zone, x, y), passes in list(by_cell.items())[::29]:
        n = data.grids[int(zone)].count_at(float(x), float(y))
        assert [int(r[4]) for r in passes] == list(range(1, n + 1))
        times = [datetime.strptime(r[0], "%Y/%b/%d %H:%M:%S.%f") for r in passes]
        assert times == sorted(times)


def test_feet_file_and_georeferenced_coordinates(job, tmp_path):
    _, data = job
    pts = [
        ControlPoint(0, 0, 2_000_000.0, 13_000_000.0),
        ControlPoint(0, 6, 2_000_000.0, 13_000_006 / 1),
    ]
    # a US-feet system (Texas Central ftUS), local forward = grid north, 6 m = 19.685 ft
    pts = [
        ControlPoint(0.0, 0.0, 2_000_000.0, 13_000_000.0),
        ControlPoint(0.0, 6.0, 2_000_000.0, 13_000_000.0 + 6.0 / US_FOOT_M),
    ]
    geo = fit_georeference(pts, "EPSG:2277")
    out, side = export_veta(data, tmp_path / "feet.csv", georef=geo, feet=True)
    rows = rows_of(out)
    assert ",".join(rows[0]) == FINAL_FEET
    side_rows = [r for r in rows_of(side) if r and not r[0].startswith("#")][1:]
    assert "EPSG:2277" in side_rows[0][-1]
    for row, srow in list(zip(rows[1:], side_rows))[::53]:
        assert re.fullmatch(r"\d+\.\d{3}FT", row[1]) and re.fullmatch(r"\d+\.\d{3}FT", row[2])
        assert re.fullmatch(r"\d+\.\d mph".replace(" ", ""), row[8])
        x, y = float(srow[2]), float(srow[3])
        assert float(row[2][:-2]) == pytest.approx(2_000_000.0 + x / US_FOOT_M, abs=0.002)
        assert float(row[1][:-2]) == pytest.approx(13_000_000.0 + y / US_FOOT_M, abs=0.002)
    # the same job in metres: easting/northing converted to metres
    out_m, _ = export_veta(data, tmp_path / "m.csv", georef=geo)
    first = rows_of(out_m)[1]
    assert first[2].endswith("m") and float(first[2][:-1]) == pytest.approx(
        float(rows[1][2][:-2]) * US_FOOT_M, abs=0.002
    )


def test_value_forms():
    assert format_speed(1.4, False) == "5.0km/h"
    assert format_speed(-1.4, True) == "3.1mph"
    assert format_speed(float("nan"), False) == "?"
    assert format_time(0.0004, ZoneInfo("UTC")) == "1970/Jan/01 00:00:00.000"
    assert format_time(59.9996, ZoneInfo("UTC")) == "1970/Jan/01 00:01:00.000"


def test_nothing_written_on_error(job, tmp_path):
    db, data = job
    with pytest.raises(ReportError, match="archive or an input"):
        export_veta(data, db)
    target = tmp_path / "locked.csv"
    assert not target.exists() and not side_file_path(target).exists()
    assert db.stat().st_size > 0
