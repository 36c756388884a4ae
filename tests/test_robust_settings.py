"""Settings files that are not UTF-8, or hold nonsense, never stop a command or the GUI."""

from __future__ import annotations

import json

import pytest

from app.cli import main
from app.core import settings
from app.core.errors import SettingsError

GOOD = {"schema_version": 1, "units": "imperial", "roller_width_m": 2.5}


@pytest.mark.parametrize(
    "encoding, what",
    [("utf-16", "UTF-16"), ("utf-16-le", "UTF-16"), ("latin-1", "Latin-1"), ("cp1252", "Latin-1")],
)
def test_non_utf8_settings_give_defaults_a_message_and_are_kept(tmp_path, encoding, what):
    path = tmp_path / "settings.json"
    text = json.dumps(
        {**GOOD, "last_calibration": "C:/Kalibrierung/Straße é.yaml"}, ensure_ascii=False
    )
    raw = text.encode(encoding)
    path.write_bytes(raw)
    with pytest.raises(SettingsError, match=what):
        settings.load_settings(path)
    loaded, warning = settings.load_settings_or_defaults(path)
    assert loaded == settings.Settings()
    assert str(path) in warning and "not UTF-8" in warning and "defaults" in warning
    assert path.read_bytes() == raw  # untouched by reading
    settings.save_settings(settings.Settings(units="imperial"), path)
    kept = list(tmp_path.glob("settings.json.corrupt-*"))
    assert len(kept) == 1 and kept[0].read_bytes() == raw
    assert settings.load_settings(path).units == "imperial"


def test_utf8_with_bom_is_read():
    # Notepad's "UTF-8 with BOM"
    path = settings.settings_file()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps(GOOD).encode())
    assert settings.load_settings(path).roller_width_m == 2.5


def test_commands_run_with_a_utf16_settings_file(capsys):
    path = settings.settings_file()
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = json.dumps(GOOD).encode("utf-16")
    path.write_bytes(raw)
    code = main(["archive", "list", "--json"])
    err = capsys.readouterr().err
    # the command goes on with the defaults: it reaches its own check (no archive yet)
    assert code == 2, err
    assert "UTF-16" in err and "no archive" in err and "Unexpected" not in err
    assert path.read_bytes() == raw


@pytest.mark.parametrize(
    "content",
    [
        b'{"schema_version": 1, "roller_width_m": NaN}',
        b'{"schema_version": 1, "cell_size_m": Infinity}',
        b'{"schema_version": 1, "required_passes": 1' + b"0" * 5000 + b"}",
        b"[" * 100_000,
        b'{"schema_version": 1, "roller_width_m": 1e400}',
    ],
)
def test_nan_huge_and_deep_values_are_refused(tmp_path, content):
    path = tmp_path / "settings.json"
    path.write_bytes(content)
    loaded, warning = settings.load_settings_or_defaults(path)
    assert loaded == settings.Settings() and warning and str(path) in warning


def test_gui_startup_shows_and_logs_the_utf16_warning(qtbot, private_home):
    """The issue: the GUI printed nothing at all and did not start."""
    from app.core.logs import current_log_path, setup_logging
    from app.gui.application import make_context
    from app.gui.startup import StartupWindow

    setup_logging()
    path = settings.settings_file()
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = json.dumps(GOOD).encode("utf-16")
    path.write_bytes(raw)
    ctx = make_context(screenshot_mode=True)
    win = StartupWindow(ctx)
    qtbot.addWidget(win)
    assert ctx.settings == settings.Settings()
    assert "UTF-16" in win.notice.text() and win.notice.isVisibleTo(win)
    assert "UTF-16" in current_log_path().read_text(encoding="utf-8")
    assert path.read_bytes() == raw


def test_corrupt_copies_kept_aside_never_replace_each_other(tmp_path):
    path = tmp_path / "settings.json"
    for i in range(3):
        path.write_bytes(f"broken {i}".encode("utf-16"))
        settings.save_settings(settings.Settings(), path)
    kept = sorted(p.read_bytes() for p in tmp_path.glob("settings.json.corrupt-*"))
    assert kept == sorted(f"broken {i}".encode("utf-16") for i in range(3))


def test_a_huge_settings_file_is_not_read(tmp_path):
    path = tmp_path / "settings.json"
    with open(path, "wb") as fh:
        fh.truncate(settings.MAX_SETTINGS_BYTES + 1)
    loaded, warning = settings.load_settings_or_defaults(path)
    assert loaded == settings.Settings() and "too large" in warning
    settings.save_settings(settings.Settings(units="imperial"), path)
    assert len(list(tmp_path.glob("settings.json.corrupt-*"))) == 1
    assert settings.load_settings(path).units == "imperial"
