"""Stationing: start station and direction, LandXML alignments of lines and arcs, formatting."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.georef import US_FOOT_M, ControlPoint, fit_georeference
from app.core.stationing import (
    StationingError,
    StationLine,
    alignment_stationing,
    format_station,
    read_landxml,
    stationing_from_dict,
)

E0, N0 = 500_000.0, 4_100_000.0


def landxml(tmp_path, body, unit="meter", epsg=None, sta="1000"):
    cs = f'<CoordinateSystem epsgCode="{epsg}"/>' if epsg else ""
    kind = "Metric" if unit == "meter" else "Imperial"
    text = f"""<?xml version="1.0"?>
<LandXML xmlns="http://www.landxml.org/schema/LandXML-1.2" version="1.2">
  <Units><{kind} linearUnit="{unit}" areaUnit="squareMeter" volumeUnit="cubicMeter"/></Units>
  {cs}
  <Alignments><Alignment name="CL Main" staStart="{sta}" length="0">
    <CoordGeom>{body}</CoordGeom>
  </Alignment></Alignments>
</LandXML>"""
    path = tmp_path / "road.xml"
    path.write_text(text)
    return path


# north 100 m, then a 90-degree left (counter-clockwise) curve of radius 50 m, then west 40 m
ROAD = f"""
<Line><Start>{N0} {E0}</Start><End>{N0 + 100} {E0}</End></Line>
<Curve rot="ccw" radius="50"><Start>{N0 + 100} {E0}</Start><Center>{N0 + 100} {E0 - 50}</Center>
  <End>{N0 + 150} {E0 - 50}</End></Curve>
<Line><Start>{N0 + 150} {E0 - 50}</Start><End>{N0 + 150} {E0 - 90}</End></Line>
"""


def test_start_station_and_direction():
    st = StationLine(start_station_m=100.0)
    s, o = st.station_offset([0.5, -1.0], [10.0, 2.0])
    assert s.tolist() == pytest.approx([110.0, 102.0]) and o.tolist() == pytest.approx([0.5, -1.0])
    back = StationLine(start_station_m=100.0, direction_deg=180.0)
    s, o = back.station_offset(0.5, 10.0)
    assert float(s) == pytest.approx(90.0) and float(o) == pytest.approx(-0.5)
    assert stationing_from_dict(back.to_dict(), None) == back


def test_landxml_lines_and_arc(tmp_path):
    al = read_landxml(landxml(tmp_path, ROAD))
    assert al.name == "CL Main" and len(al.elements) == 3
    arc_len = 50 * math.pi / 2
    assert al.end_station_m == pytest.approx(1000 + 100 + arc_len + 40)
    # on the first line, 2 m right (east) of it
    s, o = al.station_offset_grid([E0 + 2.0], [N0 + 30.0])
    assert (s[0], o[0]) == pytest.approx((1030.0, 2.0))
    # on the arc, 45 degrees in, 3 m outside (right of a left curve)
    a = math.radians(45)
    e = E0 - 50 + 53 * math.cos(a)
    n = N0 + 100 + 53 * math.sin(a)
    s, o = al.station_offset_grid(e, n)
    assert float(s) == pytest.approx(1100 + 50 * a) and float(o) == pytest.approx(3.0)
    # on the last line, heading west, 1 m to the north = right
    s, o = al.station_offset_grid(E0 - 70, N0 + 151)
    assert float(s) == pytest.approx(1100 + arc_len + 20) and float(o) == pytest.approx(1.0)


def test_clockwise_arc_and_feet(tmp_path):
    ft = US_FOOT_M
    body = f"""
<Curve rot="cw"><Start>{N0 / ft} {E0 / ft}</Start><Center>{N0 / ft} {(E0 + 100) / ft}</Center>
  <End>{(N0 + 100) / ft} {(E0 + 100) / ft}</End></Curve>"""
    al = read_landxml(landxml(tmp_path, body, unit="USSurveyFoot", sta="4000"))
    assert al.start_station_m == pytest.approx(4000 * ft)
    a = math.radians(30)  # 30 degrees along the right-hand curve, 2 m inside (right)
    e = E0 + 100 - 98 * math.cos(a)
    n = N0 + 98 * math.sin(a)
    s, o = al.station_offset_grid(e, n)
    assert float(s) == pytest.approx(4000 * ft + 100 * a) and float(o) == pytest.approx(2.0)


def test_job_points_through_the_georeference(tmp_path):
    geo = fit_georeference(
        [ControlPoint(0, 0, E0 + 1.0, N0 + 10.0), ControlPoint(0, 20, E0 + 1.0, N0 + 30.0)],
        "EPSG:32615",
    )
    st = alignment_stationing(landxml(tmp_path, ROAD, epsg=32615), geo)
    s, o = st.station_offset([0.0, 0.5], [0.0, 5.0])
    assert s.tolist() == pytest.approx([1010.0, 1015.0], abs=1e-6)
    assert o.tolist() == pytest.approx([1.0, 1.5], abs=1e-6)
    assert stationing_from_dict(st.to_dict(), geo).station_offset(0.0, 0.0)[0] == pytest.approx(
        1010.0
    )
    with pytest.raises(StationingError, match="georeference the job first"):
        alignment_stationing(landxml(tmp_path, ROAD), None)
    with pytest.raises(StationingError, match="EPSG:26915 but the job"):
        alignment_stationing(landxml(tmp_path, ROAD, epsg=26915), geo)


def test_bad_landxml_files(tmp_path):
    empty = tmp_path / "empty.xml"
    empty.write_text(
        '<LandXML xmlns="http://www.landxml.org/schema/LandXML-1.2"><Surfaces/></LandXML>'
    )
    with pytest.raises(StationingError, match="has no alignment"):
        read_landxml(empty)
    other = tmp_path / "other.xml"
    other.write_text("<kml/>")
    with pytest.raises(StationingError, match="not a LandXML file"):
        read_landxml(other)
    broken = tmp_path / "broken.xml"
    broken.write_text("<LandXML><Alignments>")
    with pytest.raises(StationingError, match="not a readable XML file"):
        read_landxml(broken)
    spiral = landxml(tmp_path, "<Spiral><Start>0 0</Start><End>1 1</End></Spiral>")
    with pytest.raises(StationingError, match="<Spiral> is not supported"):
        read_landxml(spiral)
    with pytest.raises(StationingError, match="no alignment 'CL 2'"):
        read_landxml(landxml(tmp_path, ROAD), name="CL 2")


def test_format_station():
    assert format_station(1234.5671) == "1+234.567"
    assert format_station(12.0) == "0+012.000"
    assert format_station(4050.12 * US_FOOT_M, imperial=True) == "40+50.12"
    assert format_station(float("nan")) == "-"
    assert np.isfinite(StationLine().station_offset(1.0, 1.0)[0])


def test_position_text_for_the_map(tmp_path):
    from app.core.archive.exports import GEOREF_KEY, STATIONING_KEY, load_job_data, position_text
    from app.core.archive.store import Archive
    from app.core.archive.trajectories import record_trajectory, synthetic_pattern

    p = synthetic_pattern(pass_length_m=5.0, lanes=1, passes_per_lane=2)
    geo = fit_georeference(
        [ControlPoint(0, 0, E0, N0), ControlPoint(0, 5, E0, N0 + 5)], "EPSG:32615"
    )
    with Archive.open(tmp_path / "a.sqlite") as archive:
        record_trajectory(archive, "J", p["time_s"], p["x_m"], p["y_m"], p["heading_deg"])
        assert position_text(load_job_data(archive, "J"), 1.2, 3.4) == "x 1.20 m, y 3.40 m"
        archive.set_job_meta("J", GEOREF_KEY, geo.to_dict())
        archive.set_job_meta("J", STATIONING_KEY, StationLine(1200.0).to_dict())
        text = position_text(load_job_data(archive, "J"), 1.2, 3.4)
    assert text == (
        "x 1.20 m, y 3.40 m · E 500001.20, N 4100003.40 m (EPSG:32615) · "
        "station 1+203.400, offset 1.20 m right"
    )


def test_parse_station():
    from app.core.stationing import parse_station

    assert parse_station("1+234.5") == pytest.approx(1234.5)
    assert parse_station("12+34.5", imperial=True) == pytest.approx(1234.5 * US_FOOT_M)
    assert parse_station("250") == 250.0
    with pytest.raises(StationingError, match="such as 1\\+234.5"):
        parse_station("km 12")


def test_stationing_dialog(qtbot, tmp_path):
    from app.gui.reports.georef_dialog import StationingDialog

    dialog = StationingDialog(None, None, {"kind": "line", "start_station_m": 1234.5})
    qtbot.addWidget(dialog)
    assert dialog.start_station.text() == "1+234.500"
    assert not dialog.use_landxml.isEnabled()  # no georeference: no alignment
    dialog.start_station.setText("2+000")
    dialog.direction.setValue(180.0)
    dialog._accept()
    assert dialog.result_stationing == StationLine(2000.0, 180.0)
    geo = fit_georeference(
        [ControlPoint(0, 0, E0 + 1.0, N0 + 10.0), ControlPoint(0, 20, E0 + 1.0, N0 + 30.0)],
        "EPSG:32615",
    )
    with_geo = StationingDialog(None, geo)
    qtbot.addWidget(with_geo)
    empty = tmp_path / "empty.xml"
    empty.write_text("<LandXML/>")
    with_geo.use_landxml.setChecked(True)
    with_geo.landxml_path.setText(str(empty))
    with_geo._accept()
    assert with_geo.result_stationing is None and "has no alignment" in with_geo.result_label.text()
    with_geo.landxml_path.setText(str(landxml(tmp_path, ROAD)))
    with_geo._accept()
    s, o = with_geo.result_stationing.station_offset(0.0, 0.0)
    assert (float(s), float(o)) == pytest.approx((1010.0, 1.0))
