"""Where things live on disk, for a source checkout and for a frozen (PyInstaller) build.

`ROLLERPATH_HOME` overrides the per-user folders (the tests use it so that they never touch the
real user's files).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import platformdirs

APP_NAME = "RollerPath"


def install_root() -> Path:
    """Folder that holds `resources/` and `calibration_files/`."""
    frozen_root = getattr(sys, "_MEIPASS", None)
    if frozen_root:
        return Path(frozen_root)
    return Path(__file__).resolve().parents[2]


def resources_dir() -> Path:
    return install_root() / "resources"


def shipped_calibration_dir() -> Path:
    """Calibration files that ship with the program (read-only in an installed build)."""
    return install_root() / "calibration_files"


def user_data_dir() -> Path:
    """Per-user data folder (archive, demo cache, logs). Not created here."""
    home = os.environ.get("ROLLERPATH_HOME")
    if home:
        return Path(home) / "data"
    return Path(platformdirs.user_data_dir(APP_NAME, APP_NAME))


def user_config_dir() -> Path:
    home = os.environ.get("ROLLERPATH_HOME")
    if home:
        return Path(home) / "config"
    return Path(platformdirs.user_config_dir(APP_NAME, APP_NAME))


def user_log_dir() -> Path:
    home = os.environ.get("ROLLERPATH_HOME")
    if home:
        return Path(home) / "logs"
    return Path(platformdirs.user_log_dir(APP_NAME, APP_NAME))


def user_documents_dir() -> Path:
    """`Documents/RollerPath`: where the user's records go (job archives, calibrations), so
    that they are found, backed up and copied like any other document, not hidden in the
    application-data folder. Not created here."""
    home = os.environ.get("ROLLERPATH_HOME")
    if home:
        return Path(home) / "documents"
    return Path(platformdirs.user_documents_dir()) / APP_NAME


def default_archive_file(name: str) -> Path:
    """The default job archive `name` in `Documents/RollerPath`; an archive already kept in the
    older default place (the application-data folder) stays in use until the user moves it."""
    new = user_documents_dir() / name
    old = user_data_dir() / name
    if not new.exists() and old.is_file():
        return old
    return new


def calibration_dir() -> Path:
    """Where new calibration and homography files are saved by default.

    The checkout's `calibration_files/` when it is writable (a developer or a portable install),
    otherwise `Documents/RollerPath/calibration_files`.
    """
    shipped = shipped_calibration_dir()
    if shipped.is_dir() and os.access(shipped, os.W_OK) and not getattr(sys, "frozen", False):
        return shipped
    return user_documents_dir() / "calibration_files"


def default_calibration_file() -> Path:
    """The nominal calibration of the FLIR PathFindIR, the default camera."""
    return shipped_calibration_dir() / "flir_pathfindir_320x240.yaml"
