"""Counts -> degrees C: linear, two-point, Planck; range; emissivity; the YAML file."""

import numpy as np
import pytest

from app.core.thermal.conversion import (
    Conversion,
    ThermalError,
    load_conversion,
    planck_from_metadata,
    save_conversion,
)

FLIR = {
    "PlanckR1": 21106.77,
    "PlanckR2": 0.012545258,
    "PlanckB": 1501.0,
    "PlanckF": 1.0,
    "PlanckO": -7340.0,
}


def test_linear_tlinear_and_range():
    conv = Conversion.linear(0.01, -273.15, min_counts=20000, max_counts=60000)
    assert conv.apparent_c(np.array([27315 + 8000]))[0] == pytest.approx(80.0)
    out = conv.apparent_c(np.array([100, 19999, 60001, 65535]))
    assert np.all(np.isnan(out))  # outside the calibrated range: never a temperature


def test_two_point_line_through_both_points():
    conv = Conversion.two_point(8000, 20.0, 18000, 220.0)
    assert conv.apparent_c(np.array([8000.0, 18000.0, 13000.0])) == pytest.approx([20, 220, 120])


@pytest.mark.parametrize(
    "points,word",
    [
        ((8000, 20.0, 8000, 220.0), "equal"),
        ((8000, 20.0, 9000, 20.0), "equal"),
        ((18000, 20.0, 8000, 220.0), "reversed"),
    ],
)
def test_two_point_equal_or_reversed_refused(points, word):
    with pytest.raises(ThermalError, match=word):
        Conversion.two_point(*points)


def test_planck_from_metadata_round_trip():
    conv = planck_from_metadata(FLIR)
    assert conv is not None and conv.model == "planck"
    counts = conv.counts_for(np.array([20.0, 80.0, 150.0]))
    assert np.all(np.diff(counts) > 0)
    assert conv.apparent_c(counts) == pytest.approx([20.0, 80.0, 150.0], abs=1e-6)
    assert planck_from_metadata({"PlanckB": 1500}) is None


@pytest.mark.parametrize("conv", [Conversion.linear(0.02, -60.0), planck_from_metadata(FLIR)])
def test_emissivity_and_reflection_undone(conv):
    surface = np.array([60.0, 80.0, 140.0])
    app = conv.apparent_from_surface(surface, 0.95, -10.0)
    assert np.all(app < surface)  # a grey body under a cold sky reads colder
    assert conv.surface_c(app, 0.95, -10.0) == pytest.approx(surface, abs=1e-6)
    table = conv.lookup_table(0.95, -10.0)
    c = int(round(float(conv.counts_for(app[1]))))
    assert table[c] == pytest.approx(80.0, abs=0.05)


def test_yaml_round_trip(tmp_path):
    conv = Conversion.linear(0.02, -60.0, min_counts=500, max_counts=15500, emissivity=0.93)
    back = load_conversion(save_conversion(conv, tmp_path / "r.yaml"))
    assert (back.gain, back.offset, back.min_counts, back.max_counts, back.emissivity) == (
        pytest.approx(0.02),
        pytest.approx(-60.0),
        500,
        15500,
        pytest.approx(0.93),
    )


def test_yaml_two_point_reversed_and_missing(tmp_path):
    p = tmp_path / "r.yaml"
    p.write_text(
        "%YAML:1.0\n---\nmodel: two_point\ncounts_1: 9000\ntemp_1_c: 20.\n"
        "counts_2: 8000\ntemp_2_c: 200.\n"
    )
    with pytest.raises(ThermalError, match="reversed"):
        load_conversion(p)
    p.write_text("%YAML:1.0\n---\nmodel: linear\ngain: 0.01\n")
    with pytest.raises(ThermalError, match="gain and offset"):
        load_conversion(p)
    with pytest.raises(ThermalError, match="does not exist"):
        load_conversion(tmp_path / "none.yaml")
