"""The base: version, CLI, settings, logs, atomic writes, camera files, the Qt-free core."""

from __future__ import annotations

import ast
import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app import __version__
from app.cli import main as cli_main
from app.core import logs, settings
from app.core.camera import CameraModel, load_camera, save_camera
from app.core.errors import CameraError, SettingsError
from app.core.fileio import WriteError, atomic_write_text
from app.core.paths import default_calibration_file

REPO = Path(__file__).resolve().parents[1]


def test_version_and_help(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli_main(["--version"])
    assert exit_info.value.code == 0
    assert __version__ in capsys.readouterr().out
    with pytest.raises(SystemExit):
        cli_main(["--help"])
    assert "screenshot" in capsys.readouterr().out


def test_python_m_app_version_runs_as_a_process():
    out = subprocess.run(
        [sys.executable, "-m", "app", "--version"], capture_output=True, text=True, cwd=REPO
    )
    assert out.returncode == 0
    assert out.stdout.strip() == f"RollerPath {__version__}"


def test_core_never_imports_qt():
    """Belt and braces beside the import-linter contract: scan every module's imports."""
    offenders = []
    for path in (REPO / "app" / "core").rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module] if node.level == 0 else [f"rel:{node.module}"]
            for name in names:
                root = name.split(".")[0]
                if root in ("PySide6", "shiboken6", "pyqtgraph", "PyQt5", "PyQt6", "qtpy"):
                    offenders.append(f"{path.relative_to(REPO)} imports {name}")
                if name.startswith("app.gui") or name.startswith("rel:gui"):
                    offenders.append(f"{path.relative_to(REPO)} imports {name}")
    assert not offenders, offenders


def test_core_imports_without_qt_in_a_clean_process():
    code = (
        "import sys, importlib, pkgutil, app.core as c\n"
        "for m in pkgutil.walk_packages(c.__path__, 'app.core.'):\n"
        "    importlib.import_module(m.name)\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('PySide6', 'pyqtgraph', 'shiboken6')]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""


# --------------------------------------------------------------------------- settings
def test_settings_default_when_missing_and_round_trip(tmp_path):
    path = tmp_path / "settings.json"
    assert settings.load_settings(path) == settings.Settings()
    s = settings.Settings(units="imperial", roller_width_m=2.13, required_passes=6)
    settings.save_settings(s, path)
    assert settings.load_settings(path) == s
    assert json.loads(path.read_text())["schema_version"] == settings.SCHEMA_VERSION


def test_corrupt_settings_are_refused_with_a_message_and_kept(tmp_path):
    path = tmp_path / "settings.json"
    path.write_text("{not json", encoding="utf-8")
    with pytest.raises(SettingsError, match="corrupt"):
        settings.load_settings(path)
    loaded, warning = settings.load_settings_or_defaults(path)
    assert loaded == settings.Settings()
    assert str(path) in warning
    # saving new settings keeps the corrupt file aside instead of destroying it
    settings.save_settings(settings.Settings(units="imperial"), path)
    kept = list(tmp_path.glob("settings.json.corrupt-*"))
    assert len(kept) == 1 and kept[0].read_text() == "{not json"
    assert settings.load_settings(path).units == "imperial"


@pytest.mark.parametrize(
    "content, match",
    [
        ({"schema_version": 99}, "newer"),
        ({"schema_version": 1, "units": "furlongs"}, "units"),
        ({"schema_version": 1, "required_passes": "four"}, "required_passes"),
        ([1, 2, 3], "not a settings object"),
    ],
)
def test_invalid_settings_name_the_problem(tmp_path, content, match):
    path = tmp_path / "settings.json"
    path.write_text(json.dumps(content), encoding="utf-8")
    with pytest.raises(SettingsError, match=match):
        settings.load_settings(path)


# --------------------------------------------------------------------------- logs
def test_log_file_is_written(tmp_path):
    setup = logs.setup_logging(tmp_path / "logs")
    assert setup.warning is None
    import logging

    logging.getLogger("rollerpath.test").warning("hello log")
    for h in logging.getLogger().handlers:
        h.flush()
    assert "hello log" in (tmp_path / "logs" / logs.LOG_NAME).read_text()


@pytest.mark.skipif(os.name == "nt" or os.geteuid() == 0, reason="root ignores permissions")
def test_unwritable_log_folder_falls_back_with_a_message_nonroot(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(stat.S_IRUSR | stat.S_IXUSR)
    setup = logs.setup_logging(folder / "logs")
    assert setup.warning and "cannot be written" in setup.warning
    assert setup.path is not None and setup.path.parent != folder / "logs"


def test_unwritable_log_folder_falls_back_with_a_message(tmp_path):
    # A regular file where the folder should be cannot be written, even by root.
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    setup = logs.setup_logging(blocker / "logs")
    assert setup.warning and str(blocker / "logs") in setup.warning
    assert setup.path is not None and blocker not in setup.path.parents
    logs.setup_logging(tmp_path / "ok")  # restore a normal handler for later tests


def test_user_message_names_the_log(tmp_path):
    logs.setup_logging(tmp_path / "logs")
    text = logs.user_message(ValueError("bad thing"))
    assert "bad thing" in text and str(tmp_path / "logs") in text
    assert "Traceback" not in text


# --------------------------------------------------------------------------- files
def test_atomic_write_keeps_old_file_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "a.txt"
    atomic_write_text(target, "old")

    def boom(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(WriteError, match="disk is full"):
        atomic_write_text(target, "new")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_camera_file_round_trip(tmp_path):
    k = np.array([[500.0, 0, 161.5], [0, 502.0, 119.0], [0, 0, 1]])
    model = CameraModel(320, 240, k, [-0.2, 0.05, 0.001, -0.001, 0.0], 0.42, "Test cam")
    model.extra["pattern"] = "acircles"
    model.extra["per_view_errors"] = np.array([0.4, 0.5, 0.3])
    path = save_camera(model, tmp_path / "cam.yaml")
    back = load_camera(path)
    np.testing.assert_allclose(back.camera_matrix, k)
    np.testing.assert_allclose(back.distortion_coefficients, model.distortion_coefficients)
    assert back.avg_reprojection_error == pytest.approx(0.42)
    assert back.camera_name == "Test cam"
    assert back.extra["pattern"] == "acircles"
    np.testing.assert_allclose(np.ravel(back.extra["per_view_errors"]), [0.4, 0.5, 0.3])
    # undistort / distort are inverse
    raw = np.array([[10.0, 12.0], [160.0, 120.0], [300.0, 230.0]])
    np.testing.assert_allclose(back.distort_points(back.undistort_points(raw)), raw, atol=1e-3)


@pytest.mark.parametrize(
    "content, match",
    [
        (None, "does not exist"),
        ("%YAML:1.0\n---\nfoo: 1\n", "lacks camera_matrix"),
        ("this is: [not, {valid yaml\n", "corrupt|could not be opened"),
    ],
)
def test_bad_calibration_files_are_named(tmp_path, content, match):
    path = tmp_path / "cam.yaml"
    if content is not None:
        path.write_text(content)
    with pytest.raises(CameraError, match=match) as info:
        load_camera(path)
    assert str(path) in str(info.value)


def test_default_calibration_ships_and_checks_sizes():
    cam = load_camera(default_calibration_file())
    assert cam.image_size == (320, 240)
    hfov, vfov = cam.fov_deg()
    assert hfov == pytest.approx(36.0, abs=0.01) and vfov == pytest.approx(27.0, abs=0.01)
    with pytest.raises(CameraError, match="640x480"):
        cam.check_image_size(640, 480)


def test_log_survives_a_rollover_another_process_prevents(tmp_path):
    """On Windows a shared log cannot be renamed (WinError 32): no record may be lost."""
    import logging

    setup = logs.setup_logging(tmp_path)
    handler = next(h for h in logging.getLogger().handlers if getattr(h, "_rollerpath", False))

    def locked(_source, _dest):
        raise PermissionError(13, "The process cannot access the file (WinError 32)")

    handler.rotator = locked
    handler.maxBytes = 500  # roll over after a few lines
    log = logging.getLogger("rollover-test")
    for i in range(40):
        log.info("record %03d %s", i, "x" * 40)
    handler.flush()
    text = setup.path.read_text(encoding="utf-8")
    assert all(f"record {i:03d}" in text for i in range(40))
    assert handler.failed_rollovers == 1  # tried once, then waits before trying again
    assert f"[{os.getpid()} " in text  # lines name their process
    handler.rotator = None
    handler._retry_at = 0.0
    log.info("after the lock")
    assert setup.path.with_name(setup.path.name + ".1").exists()  # rolls over once it can
    logs.setup_logging(tmp_path / "again")  # detach from tmp_path


def test_new_archives_go_to_documents_and_an_old_default_archive_stays_in_use(tmp_path):
    from app.core import paths
    from app.core.settings import Settings

    docs = paths.user_documents_dir()
    assert docs.name == "documents" or docs.name == paths.APP_NAME
    assert Settings().archive_file() == docs / "jobs.rollerpath"
    old = paths.user_data_dir() / "jobs.rollerpath"
    old.parent.mkdir(parents=True, exist_ok=True)
    old.write_bytes(b"")  # an archive from before, in the application-data folder
    assert Settings().archive_file() == old  # nothing is lost or hidden by the new default
    (docs).mkdir(parents=True, exist_ok=True)
    (docs / "jobs.rollerpath").write_bytes(b"")
    assert Settings().archive_file() == docs / "jobs.rollerpath"
    assert Settings(archive_path=str(tmp_path / "x.rollerpath")).archive_file() == tmp_path / (
        "x.rollerpath"
    )
