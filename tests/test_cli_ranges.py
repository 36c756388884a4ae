"""Every numeric option of `track` gets the range the settings and forms enforce (one table,
app.core.settings.RANGES), with a message naming it; before, --roller-width 100, --fps -5,
--fps nan and --reference-offset 1e308 were accepted and tracked."""

from __future__ import annotations

import pytest

from app.cli import main
from app.core.settings import RANGES


@pytest.mark.parametrize(
    "option, value, words",
    [
        ("--roller-width", "100", "--roller-width must be a number between 0.3 and 6 m; got 100.0"),
        ("--roller-width", "nan", "between 0.3 and 6 m"),
        ("--required-passes", "0", "whole number between 1 and 50"),
        ("--required-passes", "2.5", "whole number between 1 and 50"),
        ("--cell-size", "0", "between 0.01 and 2 m"),
        ("--cell-size", "inf", "between 0.01 and 2 m"),
        ("--reference-offset", "1e308", "between -10 and 10 m"),
        ("--camera-lever", "6", "--camera-lever must be a number between -5 and 5 m"),
        ("--fps", "-5", "--fps must be a number more than 0 and at most 1000 frames/s"),
        ("--fps", "nan", "frames/s"),
        ("--max-frames", "0", "--max-frames must be a whole number at least 1"),
        ("--sky-row", "-5", "--sky-row must be a whole number between 0 and 100000"),
        ("--ground-row", "x", "--ground-row"),
        ("--progress-every", "-1", "--progress-every"),
    ],
)
def test_track_options_are_range_checked(tmp_path, capsys, option, value, words):
    with pytest.raises(SystemExit) as exc:
        main(["track", "demo", "--out", str(tmp_path / "run"), option, value])
    assert exc.value.code == 2
    assert words in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_the_form_and_settings_share_the_ranges():
    from app.core.settings import Settings

    for name in ("roller_width_m", "required_passes", "cell_size_m"):
        rng = RANGES[name]
        Settings(**{name: rng.high}).validate()
        with pytest.raises(Exception, match=rng.label):
            Settings(**{name: type(rng.high)(rng.high * 2)}).validate()


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--seed", "-1"], "--seed must be a whole number between 0 and 4294967295; got -1"),
        (
            ["--benchmark", "--frames", "0"],
            "--frames must be a whole number between 1 and 10000000",
        ),
    ],
)
def test_simulate_options_are_range_checked(tmp_path, capsys, argv, words):
    """--seed -1 ended in 'Unexpected error (ValueError)', --frames 0 was accepted."""
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "demo-night", "--out", str(tmp_path / "s"), *argv])
    assert exc.value.code == 2
    assert words in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, words",
    [
        (["site-replay", "t.csv", "--site", "s", "--roller", "r", "--linger", "nan"], "--linger"),
        (["site-replay", "t.csv", "--site", "s", "--roller", "r", "--roller-width", "100"],
         "roller width must be a number between 0.3 and 6 m"),
        (["site-map", "--site", "s", "--out", "o", "--required-passes", "0"],
         "required passes must be a whole number between 1 and 50"),
        (["track", "demo", "--out", "o", "--publish", "mqtt://127.0.0.1:1", "--site", "s",
          "--roller", "r", "--publish-linger", "nan"], "--publish-linger must be a number"),
        (["screenshot", "startup", "o.png", "--width", "-100"],
         "--width must be a whole number between 0 and 20000 px"),
    ],
)  # fmt: skip
def test_site_and_screenshot_options_are_range_checked(tmp_path, capsys, monkeypatch, argv, words):
    """--linger nan, --roller-width 100, --required-passes 0 and --width -100 were accepted."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert words in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
