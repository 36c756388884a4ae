"""How the command line reports what goes wrong: user errors, the disk, a broken command."""

from __future__ import annotations

import errno
import types
from pathlib import Path

import pytest

import app.cli as cli


def _fake(run):
    return types.SimpleNamespace(NAME="fake", HELP="fake", add_arguments=lambda p: None, run=run)


def _run(monkeypatch, capsys, run):
    monkeypatch.setattr(cli, "discover_commands", lambda: {"fake": _fake(run)})
    code = cli.main(["fake"])
    return code, capsys.readouterr().err


@pytest.mark.parametrize(
    "err, words",
    [
        (errno.ENOSPC, "The disk is full"),
        (errno.EFBIG, "too large"),
        (errno.EROFS, "No permission"),
        (errno.EEXIST, "a file, not a folder"),
    ],
)
def test_a_full_or_read_only_disk_is_a_user_error(monkeypatch, capsys, tmp_path, err, words):
    monkeypatch.chdir(tmp_path)

    def run(_args):
        if err == errno.EEXIST:  # mkdir of an output folder where a file is
            Path("out").write_text("a file")
            Path("out").mkdir()
        raise OSError(err, "boom", "out/trajectory.csv")

    code, text = _run(monkeypatch, capsys, run)
    assert code == 2
    assert text.startswith("error: ") and words in text and "out" in text
    assert "Unexpected" not in text


def test_other_os_errors_stay_unexpected(monkeypatch, capsys):
    def run(_args):
        raise OSError(errno.EBADF, "bad file descriptor")

    code, text = _run(monkeypatch, capsys, run)
    assert code == 1 and "Unexpected error" in text


def test_a_command_that_fails_to_import_does_not_break_the_others(monkeypatch, capsys):
    real = cli.discover_commands

    def broken_import(name, *a, **k):
        if name.endswith((".simulate", ".options")):  # a command, and a helper module
            raise ModuleNotFoundError("No module named 'app.core.simulate.city'")
        return importlib_import(name, *a, **k)

    import importlib

    importlib_import = importlib.import_module
    monkeypatch.setattr(cli.importlib, "import_module", broken_import)
    found = real()
    assert "evaluate" in found and "homography" in found
    assert "options" not in found  # a helper without NAME is not listed as a command
    monkeypatch.setattr(cli, "discover_commands", lambda: found)
    code = cli.main(["simulate", "--list"])
    text = capsys.readouterr().err
    assert code == 2 and "simulate command cannot be loaded" in text and "Traceback" not in text
    with pytest.raises(SystemExit) as exc:
        cli.main(["homography", "--help"])
    assert exc.value.code == 0
