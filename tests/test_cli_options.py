"""Shared command-line helpers: range-checked numbers and refusing to overwrite an input."""

from __future__ import annotations

import argparse
import math
import os
import sys

import pytest

from app.commands.options import number, refuse_overwrite, same_file
from app.core.errors import OutputError
from app.core.settings import RANGES, Settings


def test_number_accepts_the_settings_range_and_names_it_when_refusing():
    parse = number("roller_width_m")
    assert parse("0.3") == 0.3 and parse("6") == 6.0
    for bad in ("0.29", "6.01", "nan", "inf", "-inf", "1e400", "two", ""):
        with pytest.raises(argparse.ArgumentTypeError, match="between 0.3 and 6 m"):
            parse(bad)


def test_integer_ranges_refuse_fractions_and_return_ints():
    parse = number("required_passes")
    value = parse("4")
    assert value == 4 and isinstance(value, int)
    assert parse("4.0") == 4
    for bad in ("4.5", "0", "51", "nan"):
        with pytest.raises(argparse.ArgumentTypeError, match="whole number between 1 and 50"):
            parse(bad)


def test_open_low_end_refuses_zero():
    with pytest.raises(argparse.ArgumentTypeError, match="more than 0"):
        number("lane_width_m")("0")
    assert number("d2_m")("0") == 0.0


def test_settings_validation_uses_the_same_table():
    s = Settings(roller_width_m=RANGES["roller_width_m"].high + 0.1)
    with pytest.raises(Exception, match="between 0.3 and 6 m"):
        s.validate()
    Settings(roller_width_m=RANGES["roller_width_m"].high).validate()
    with pytest.raises(Exception, match="cell size"):
        Settings(cell_size_m=math.nan).validate()


def test_argparse_reports_the_range_with_exit_2(capsys):
    parser = argparse.ArgumentParser(prog="x")
    parser.add_argument("--cell-size", type=number("cell_size_m"))
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(["--cell-size", "5"])
    assert exc.value.code == 2
    assert "cell size must be a number between 0.01 and 2 m; got 5.0" in capsys.readouterr().err


def test_refuse_overwrite_same_path_relative_and_linked(tmp_path, monkeypatch):
    cal = tmp_path / "cal.yaml"
    cal.write_text("x")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputError, match="one of this command's inputs"):
        refuse_overwrite("cal.yaml", None, str(cal))
    with pytest.raises(OutputError):
        refuse_overwrite(tmp_path / "sub" / ".." / "cal.yaml", cal)
    if hasattr(os, "symlink"):
        link = tmp_path / "link.yaml"
        link.symlink_to(cal)
        with pytest.raises(OutputError):
            refuse_overwrite(link, cal)
    refuse_overwrite(tmp_path / "h.yaml", cal, None, "")  # a different file is fine
    refuse_overwrite([tmp_path / "a", tmp_path / "b"], cal)
    with pytest.raises(OutputError):
        refuse_overwrite([tmp_path / "a", cal], cal)
    assert cal.read_text() == "x"


@pytest.mark.skipif(sys.platform != "win32", reason="case-insensitive names on Windows")
def test_refuse_overwrite_ignores_case_on_windows(tmp_path):
    assert same_file(tmp_path / "CAL.yaml", tmp_path / "cal.yaml")
