"""The command line's progress helper and the units module."""

from __future__ import annotations

import io

import numpy as np
import pytest

from app.commands.progress import CliProgress
from app.core import units


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_to_a_file_writes_plain_lines_without_carriage_returns():
    out = io.StringIO()
    with CliProgress("track", total=200, unit="frames", stream=out, log_every_s=0.0) as bar:
        for i in range(1, 201):
            bar.update_to(i, postfix=f"{i * 0.1:.2f} m")
        bar.message("warning: something")
    text = out.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert "warning: something" in lines
    last = [ln for ln in lines if ln.startswith("track: 200/200 frames (100.0 %)")][-1]
    assert "frames/s" in last and "left" in last and "20.00 m" in last


def test_progress_to_a_file_is_quiet_between_intervals():
    out = io.StringIO()
    with CliProgress("simulate", total=10, stream=out, log_every_s=3600) as bar:
        for i in range(11):
            bar.update_to(i)
    assert out.getvalue().count("\n") == 1  # only the closing line
    assert "10/10" in out.getvalue()


def test_progress_on_a_terminal_updates_in_place_with_eta():
    out = _Tty()
    with CliProgress("track", total=50, stream=out) as bar:
        for i in range(1, 51):
            bar.update_to(i)
    text = out.getvalue()
    assert "\r" in text  # tqdm redraws the line
    assert "50/50" in text and "100.0%" in text


def test_progress_callback_takes_the_core_shape():
    out = io.StringIO()
    bar = CliProgress("render", stream=out, log_every_s=0.0)
    bar.callback(0.5, "frame 5 of 10")
    bar.callback(None, "a note")
    bar.close()
    lines = out.getvalue().splitlines()
    assert "a note" in lines
    assert lines[0].startswith("render: 500/1000")
    assert "\r" not in out.getvalue()


def test_unknown_total_shows_count_and_rate():
    out = io.StringIO()
    with CliProgress("camera", stream=out, log_every_s=0.0) as bar:
        bar.update_to(7)
    assert out.getvalue().splitlines()[-1].startswith("camera: 7 frames")


def test_units_round_trip_and_agree_with_definitions():
    assert units.mps_to_kmh(10.0) == pytest.approx(36.0)
    assert units.mps_to_mph(1609.344 / 3600) == pytest.approx(1.0)
    assert units.feet_to_metres(units.metres_to_feet(12.5)) == pytest.approx(12.5)
    assert units.length(1.0, "imperial") == pytest.approx(3.280839895)
    assert units.format_speed(1.0, "metric") == "3.6 km/h"
    assert units.format_speed(1.0, "imperial") == "2.2 mph"
    assert units.format_length(1234.56, "metric") == "1,234.6 m"
    assert units.format_length(100.0, "imperial") == "328.1 ft"
    assert units.format_area(10.0, "imperial") == "108 ft²"
    assert units.format_area(10.0, "metric") == "10.0 m²"
    arr = units.speed(np.array([1.0, 2.0]), "metric")
    np.testing.assert_allclose(arr, [3.6, 7.2])
    assert units.length_to_metres(units.length(3.0, "imperial"), "imperial") == pytest.approx(3.0)
