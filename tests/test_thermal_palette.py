"""One temperature palette: the map on screen, the PDF page and the KML draw a cell alike."""

from __future__ import annotations

import numpy as np

from app.core.thermal.output import ARCHIVE_KEY
from app.core.thermal.palette import (
    NO_READING,
    data_scale_range,
    payload_scale,
    temperature_rgb,
    zone_scale,
)
from app.gui.widgets.thermal_palette import ThermalLayers


def _meta(first, last, cess=80.0):
    n = len(first)
    cells = {
        "x_m": [0.1 * k for k in range(n)],
        "y_m": [0.0] * n,
        "first_pass_c": first,
        "last_pass_c": last,
        "passes_below_cessation": [int(v is not None and v < cess) for v in last],
    }
    block = {"summary": {"cessation_temp_c": cess}, "cells": cells}
    return {ARCHIVE_KEY: {"version": 2, "cell_size_m": 0.1, "zones": {"1": block}}}


def test_archived_scale_is_the_scale_of_the_screen_layers():
    first = [140.0, 120.0, 100.0, None]
    last = [95.0, 85.0, 62.0, None]
    meta = _meta(first, last)
    lo, hi, cess = zone_scale(meta, 1)
    f = np.array([np.nan if v is None else v for v in first])
    la = np.array([np.nan if v is None else v for v in last])
    lay = ThermalLayers(
        x_m=np.zeros(4), y_m=np.zeros(4), first_c=f, last_c=la, below_count=np.zeros(4),
        cell_size_m=0.1, cessation_c=80.0,
    )  # fmt: skip
    assert (lo, hi) == lay.scale_range() == data_scale_range(np.r_[f, la], 80.0)
    assert cess == 80.0 and lo <= 62.0 and hi >= 140.0
    assert zone_scale(meta, 2) == payload_scale(None)  # no such zone: the default scale


def test_pdf_map_cells_have_the_screen_colours(qapp):
    from app.gui.reports.thermal import _map_image

    meta = _meta([130.0, 110.0, 90.0, None], [120.0, 81.0, 70.0, None])
    stored = meta[ARCHIVE_KEY]["zones"]["1"]
    scale = payload_scale({**stored, "cell_size_m": 0.1})
    img, _below, _size = _map_image(stored["cells"], 0.1, scale)
    lo, hi, cess = scale
    want = temperature_rgb([120.0, 81.0, 70.0], lo, hi, cess)
    for k in range(3):
        assert img.pixelColor(k, 0).getRgb()[:3] == tuple(int(v) for v in want[k])
    assert img.pixelColor(3, 0).getRgb()[:3] == NO_READING  # rolled, no temperature
    # either side of cessation: warm colours above it, blues below it
    above, below = want[1], want[2]
    assert above[0] > above[2] and below[2] > below[0]
