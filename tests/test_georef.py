"""Georeference: least-squares similarity fit, units, WGS84 via pyproj, storage, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pyproj import Transformer

from app.core.errors import RollerPathError
from app.core.georef import (
    RESIDUAL_WARN_M,
    US_FOOT_M,
    ControlPoint,
    Georeference,
    GeorefError,
    crs_unit_m,
    fit_georeference,
    list_projected_crs,
    parse_point,
)

UTM15 = "EPSG:32615"  # WGS 84 / UTM zone 15N, metres
TX_FT = "EPSG:2277"  # NAD83 / Texas Central (ftUS)


def _points(theta_deg, e0, n0, local, scale=1.0, unit=1.0, noise=None):
    t = math.radians(theta_deg)
    out = []
    for i, (x, y) in enumerate(local):
        e = scale * (math.cos(t) * x - math.sin(t) * y)
        n = scale * (math.sin(t) * x + math.cos(t) * y)
        de, dn = (0.0, 0.0) if noise is None else noise[i]
        out.append(ControlPoint(x, y, e0 + (e + de) / unit, n0 + (n + dn) / unit))
    return out


def test_exact_fit_recovers_rotation_and_shift():
    local = [(0.0, 0.0), (0.0, 120.0), (3.5, 60.0)]
    pts = _points(30.0, 500_000.0, 4_100_000.0, local)
    g = fit_georeference(pts, UTM15)
    assert g.crs == UTM15 and not g.scale_fitted and g.scale == 1.0
    assert g.rotation_deg == pytest.approx(30.0, abs=1e-9)
    assert g.easting0 == pytest.approx(500_000.0, abs=1e-6)
    assert g.northing0 == pytest.approx(4_100_000.0, abs=1e-6)
    assert max(g.residuals_m) < 1e-6 and g.warnings() == []
    e, n = g.to_crs([p.x_m for p in pts], [p.y_m for p in pts])
    np.testing.assert_allclose(e, [p.easting for p in pts], atol=1e-6)
    np.testing.assert_allclose(n, [p.northing for p in pts], atol=1e-6)
    x, y = g.to_local(e, n)
    np.testing.assert_allclose(x, [p[0] for p in local], atol=1e-6)
    np.testing.assert_allclose(y, [p[1] for p in local], atol=1e-6)


def test_least_squares_residuals_and_the_warning():
    local = [(0.0, 0.0), (0.0, 100.0), (10.0, 50.0), (-5.0, 20.0)]
    noise = [(0.02, -0.01), (-0.01, 0.02), (0.0, 0.0), (0.25, 0.0)]  # point 4 is 25 cm off
    g = fit_georeference(_points(-75.0, 700_000.0, 3_300_000.0, local, noise=noise), UTM15)
    assert len(g.residuals_m) == 4
    assert g.rotation_deg == pytest.approx(-75.0, abs=0.2)
    worst = int(np.argmax(g.residuals_m))
    assert worst == 3 and g.residuals_m[3] > RESIDUAL_WARN_M
    assert all(r < RESIDUAL_WARN_M for r in g.residuals_m[:3])
    warnings = g.warnings()
    assert len(warnings) == 1 and "control point 4" in warnings[0] and "0.10 m" in warnings[0]


def test_scale_is_fixed_by_default_and_fitted_on_request():
    local = [(0.0, 0.0), (0.0, 200.0)]
    pts = _points(10.0, 1000.0, 2000.0, local, scale=1.001)  # 20 cm longer on the grid
    fixed = fit_georeference(pts, UTM15)
    assert fixed.scale == 1.0
    assert fixed.residuals_m == pytest.approx((0.1, 0.1), abs=1e-6)  # the mismatch, shared
    fitted = fit_georeference(pts, UTM15, fit_scale=True)
    assert fitted.scale_fitted and fitted.scale == pytest.approx(1.001, abs=1e-9)
    assert max(fitted.residuals_m) < 1e-6


def test_us_feet_system_takes_feet_and_reports_metres():
    assert crs_unit_m(TX_FT) == pytest.approx(US_FOOT_M, rel=1e-12)
    local = [(0.0, 0.0), (0.0, 100.0), (4.0, 50.0)]
    # a 1 ft (0.3048 m) error on the third point's easting, in a feet system
    noise = [(0.0, 0.0), (0.0, 0.0), (US_FOOT_M, 0.0)]
    pts = _points(45.0, 2_300_000.0, 13_800_000.0, local, unit=US_FOOT_M, noise=noise)
    g = fit_georeference(pts, TX_FT)
    assert g.unit_name == "US ft"
    # least squares spreads the error, but the total is a fraction of 0.3048 m, not of 1.0
    assert 0.15 < max(g.residuals_m) < US_FOOT_M
    exact = fit_georeference(_points(45.0, 2_300_000.0, 13_800_000.0, local, unit=US_FOOT_M), TX_FT)
    assert max(exact.residuals_m) < 1e-6 and exact.scale == 1.0
    e, n = exact.to_crs(0.0, 100.0)  # 100 m north-west of the start, in feet
    assert float(e) == pytest.approx(2_300_000.0 - 100 * math.sin(math.pi / 4) / US_FOOT_M)
    assert float(n) == pytest.approx(13_800_000.0 + 100 * math.cos(math.pi / 4) / US_FOOT_M)


def test_lonlat_agrees_with_pyproj_and_back():
    pts = _points(0.0, 500_000.0, 4_100_000.0, [(0.0, 0.0), (0.0, 50.0)])
    g = fit_georeference(pts, UTM15)
    lon, lat = g.to_lonlat([0.0, 0.0], [0.0, 50.0])
    back = Transformer.from_crs("EPSG:4326", UTM15, always_xy=True)
    e, n = back.transform(lon, lat)
    np.testing.assert_allclose(e, [500_000.0, 500_000.0], atol=1e-4)
    np.testing.assert_allclose(n, [4_100_000.0, 4_100_050.0], atol=1e-4)
    assert float(lon[0]) == pytest.approx(-93.0, abs=1e-9)  # central meridian of zone 15
    x, y = g.from_lonlat(lon, lat)
    np.testing.assert_allclose(y, [0.0, 50.0], atol=1e-4)


def test_bearings_and_north_arrow():
    g = Georeference(UTM15, 0.0, 1.0, 0.0, 0.0)  # local forward (+y) is grid north
    assert g.grid_bearing([0.0, 90.0, -90.0]).tolist() == pytest.approx([0.0, 270.0, 90.0])
    assert g.north_in_local() == pytest.approx((0.0, 1.0))
    g90 = Georeference(UTM15, 90.0, 1.0, 0.0, 0.0)  # local x -> north, forward -> west
    assert float(g90.grid_bearing(0.0)) == pytest.approx(270.0)
    assert g90.north_in_local() == pytest.approx((1.0, 0.0), abs=1e-12)


def test_dict_round_trip_and_validation():
    g = fit_georeference(_points(12.0, 10.0, 20.0, [(0, 0), (1, 30)]), "epsg:32615")
    d = g.to_dict()
    assert d["crs"] == "EPSG:32615"
    assert Georeference.from_dict(d) == g
    for bad, words in (
        ({**d, "crs": "EPSG:99999"}, "Unknown coordinate system"),
        ({**d, "scale": 0.0}, "scale must be positive"),
        ({**d, "rotation_deg": "x"}, "rotation_deg is not a number"),
        ({k: v for k, v in d.items() if k != "easting0"}, "lacks easting0"),
        ("nonsense", "not an object"),
    ):
        with pytest.raises(GeorefError, match=words):
            Georeference.from_dict(bad)


@pytest.mark.parametrize(
    "crs, words",
    [
        ("EPSG:99999", "no such EPSG code"),
        ("UTM 15", "must be an EPSG code"),
        ("EPSG:4326", "not a projected system"),
    ],
)
def test_bad_systems_are_clear_errors(crs, words):
    with pytest.raises(GeorefError, match=words):
        fit_georeference(_points(0, 0, 0, [(0, 0), (0, 10)]), crs)


def test_too_few_and_coincident_points():
    assert issubclass(GeorefError, RollerPathError)
    with pytest.raises(GeorefError, match="at least two control points"):
        fit_georeference([ControlPoint(0, 0, 1, 1)], UTM15)
    with pytest.raises(GeorefError, match=r"points 1 and 2 have the same local positions"):
        fit_georeference([ControlPoint(0, 0, 1, 1), ControlPoint(0, 0, 1, 50)], UTM15)
    with pytest.raises(GeorefError, match=r"points 2 and 3 have the same eastings/northings"):
        fit_georeference(
            [ControlPoint(0, 0, 1, 1), ControlPoint(0, 10, 1, 11), ControlPoint(0, 20, 1, 11)],
            UTM15,
        )


def test_parse_point():
    assert parse_point(" 1.5, 2,500000,4100000.25") == ControlPoint(1.5, 2, 500000, 4100000.25)
    for bad in ("1,2,3", "a,b,c,d", "1,2,3,nan"):
        with pytest.raises(GeorefError, match="four numbers"):
            parse_point(bad)


def test_picker_lists_state_plane_and_utm_in_metres_and_feet():
    sp = dict(list_projected_crs("state-plane"))
    utm = dict(list_projected_crs("utm"))
    both = dict(list_projected_crs())
    assert sp["EPSG:2277"] == "NAD83 / Texas Central (ftUS)"
    assert sp["EPSG:32139"] == "NAD83 / Texas Central"
    assert "EPSG:6578" in sp  # NAD83(2011) / Texas Central (ftUS)
    assert utm["EPSG:32615"] == "WGS 84 / UTM zone 15N"
    assert "EPSG:26915" in utm and "EPSG:25832" in utm  # NAD83 and ETRS89 zones
    assert not set(sp) & set(utm) and set(both) == set(sp) | set(utm)
    assert "EPSG:4326" not in both and "EPSG:3857" not in both
    assert not any("WISCRS" in name or "BLM" in name or "UTM" in name for name in sp.values())
    # the names say the unit, and pyproj agrees
    for code in ("EPSG:2277", "EPSG:32139", "EPSG:2225", "EPSG:26915"):
        name = both[code]
        unit = crs_unit_m(code)
        assert (unit == pytest.approx(US_FOOT_M)) == ("(ftUS)" in name)
    with pytest.raises(GeorefError):
        list_projected_crs("mercator")


# ------------------------------------------------------------------------------ the dialog
def test_dialog_fits_shows_residuals_and_stores(qtbot, tmp_path):
    from app.core.archive.exports import GEOREF_KEY
    from app.core.archive.store import Archive
    from app.core.archive.trajectories import record_trajectory, synthetic_pattern
    from app.gui.reports.georef_dialog import GeorefDialog

    dialog = GeorefDialog(None, None, "Demo")
    qtbot.addWidget(dialog)
    assert dialog.points_table.rowCount() == 2 and not dialog.ok_button.isEnabled()
    dialog.crs_filter.setText("Texas Central ftUS")
    names = [dialog.crs_list.item(i).text() for i in range(dialog.crs_list.count())]
    assert any("EPSG:2277" in n for n in names) and all(
        "Texas" in n and "Central" in n and "ftUS" in n for n in names
    )
    dialog.crs_filter.setText("32615")
    dialog.crs_list.setCurrentRow(0)
    assert dialog.crs() == UTM15 and "metre" not in dialog.crs_label.text()
    for r, values in enumerate(((0, 0, 500000, 4100000), (0, 50, 500000, 4100050.3))):
        for c, v in enumerate(values):
            dialog.points_table.item(r, c).setText(str(v))
    geo = dialog.fit()
    assert geo is not None and dialog.ok_button.isEnabled()
    assert dialog.points_table.item(0, 4).text().startswith("0.150")
    assert "over 0.10" in dialog.points_table.item(0, 4).text()
    assert "Warning" in dialog.result_label.text()
    dialog.fit_scale.setChecked(True)  # an edit invalidates the fit
    assert not dialog.ok_button.isEnabled()
    assert dialog.fit().scale_fitted and dialog.points_table.item(0, 4).text() == "0.000"
    dialog.grab().save(str(tmp_path / "dialog.png"))
    # unknown codes and coincident points are shown, not raised
    dialog.crs_list.clearSelection()
    dialog.crs_list.setCurrentItem(None)
    dialog.crs_filter.setText("EPSG:99999")
    assert dialog.fit() is None and "no such EPSG code" in dialog.result_label.text()
    assert not dialog.ok_button.isEnabled()

    p = synthetic_pattern(pass_length_m=5.0, lanes=1, passes_per_lane=2)
    with Archive.open(tmp_path / "a.sqlite") as archive:
        record_trajectory(archive, "Demo", p["time_s"], p["x_m"], p["y_m"], p["heading_deg"])
        archive.set_job_meta("Demo", GEOREF_KEY, geo.to_dict())
        again = GeorefDialog(None, Georeference.from_dict(archive.job_meta("Demo")[GEOREF_KEY]))
        qtbot.addWidget(again)
        assert again.crs() == UTM15 and again.ok_button.isEnabled()
        assert again.result_georeference == geo


def test_control_points_are_picked_on_the_jobs_map(qtbot):
    """A click on the dialog's map sets the selected row's local x, y (or adds a row)."""
    from PySide6.QtCore import QPoint, QPointF, Qt
    from PySide6.QtTest import QTest

    from app.core.passmap import PassMap, PassMapConfig
    from app.gui.reports.georef_dialog import GeorefDialog

    pm = PassMap(PassMapConfig(roller_width_m=2.0))
    ys = np.linspace(0.0, 30.0, 301)
    for y in ys:
        pm.update(0.0, float(y), 0.0)
    dialog = GeorefDialog(None, None, "Demo", pm.grid(), (np.zeros_like(ys), ys))
    qtbot.addWidget(dialog)
    dialog.resize(1100, 700)
    dialog.show()
    qtbot.waitExposed(dialog)
    view = dialog.map
    assert view is not None and view.isVisible()

    def click(x_m: float, y_m: float) -> None:
        plot = view.plot
        scene = plot.getViewBox().mapViewToScene(QPointF(x_m, y_m))
        at = plot.mapFromScene(scene)
        QTest.mouseClick(plot.viewport(), Qt.MouseButton.LeftButton, pos=QPoint(at.x(), at.y()))

    dialog.points_table.selectRow(1)
    click(0.5, 12.0)
    x, y = (float(dialog.points_table.item(1, c).text()) for c in (0, 1))
    span = view.plot.getViewBox().viewRange()[1]
    metres_per_px = (span[1] - span[0]) / view.plot.getViewBox().height()
    assert abs(x - 0.5) <= 2 * metres_per_px and abs(y - 12.0) <= 2 * metres_per_px
    assert dialog.points_table.item(0, 0).text() == ""  # the other row untouched
    # the next click goes to a new row (row 1 was the last), and both show as marks
    assert dialog.pick_point(1.0, 25.0) == 2 and dialog.points_table.rowCount() == 3
    assert dialog.points_table.item(2, 1).text() == "25.000"
    marks = dialog._marks.getData()
    assert list(marks[1]) == [float(dialog.points_table.item(1, 1).text()), 25.0]
    dialog.points_table.selectRow(0)  # clicks fill the rows in turn from the selected one
    assert dialog.pick_point(2.0, 5.0) == 0 and dialog.pick_point(2.0, 6.0) == 1
    # without a map (a job without passes) the dialog is as before
    plain = GeorefDialog(None, None, "Demo")
    qtbot.addWidget(plain)
    assert plain.map is None
