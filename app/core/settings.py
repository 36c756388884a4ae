"""The user's settings: a typed, versioned JSON file in the per-user config folder.

A missing file gives the defaults. A corrupt or foreign file is refused with a message, the
program starts with the defaults, and the bad file is kept (renamed aside on the next save) so
nothing the user had is lost. Window geometry is not here: that is QSettings' job.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.core import paths
from app.core.errors import SettingsError
from app.core.fileio import atomic_write_text

SCHEMA_VERSION = 1
UNITS = ("metric", "imperial")
CAMERA_BACKENDS = ("auto", "dshow", "msmf", "v4l2", "any")
PRESETS = ("auto", "low", "medium", "high")
# The job archive (SQLite) uses its own extension so that Windows can associate it with us.
ARCHIVE_SUFFIX = ".rollerpath"


@dataclass
class Settings:
    schema_version: int = SCHEMA_VERSION
    units: str = "metric"
    roller_width_m: float = 2.0
    required_passes: int = 4
    cell_size_m: float = 0.1
    preset: str = "auto"
    last_calibration: str = ""
    last_homography: str = ""
    archive_path: str = ""  # empty: the default archive in the user's data folder
    camera_backend: str = "auto"  # OpenCV capture backend; DirectShow / Media Foundation on Windows

    def validate(self) -> None:
        problems = []
        if self.units not in UNITS:
            problems.append(f"units must be one of {', '.join(UNITS)}")
        if not (0.3 <= self.roller_width_m <= 6.0):
            problems.append("roller_width_m must be between 0.3 and 6 m")
        if not (1 <= self.required_passes <= 50):
            problems.append("required_passes must be between 1 and 50")
        if not (0.01 <= self.cell_size_m <= 2.0):
            problems.append("cell_size_m must be between 0.01 and 2 m")
        if self.preset not in PRESETS:
            problems.append(f"preset must be one of {', '.join(PRESETS)}")
        if self.camera_backend not in CAMERA_BACKENDS:
            problems.append(f"camera_backend must be one of {', '.join(CAMERA_BACKENDS)}")
        if problems:
            raise SettingsError("Invalid settings: " + "; ".join(problems) + ".")

    def archive_file(self) -> Path:
        if self.archive_path:
            return Path(self.archive_path)
        return paths.user_data_dir() / f"jobs{ARCHIVE_SUFFIX}"


def settings_file() -> Path:
    return paths.user_config_dir() / "settings.json"


def _from_dict(data: Any, path: Path) -> Settings:
    if not isinstance(data, dict):
        raise SettingsError(f"The settings file {path} is not a settings object.")
    version = data.get("schema_version")
    if not isinstance(version, int):
        raise SettingsError(f"The settings file {path} has no schema_version.")
    if version > SCHEMA_VERSION:
        raise SettingsError(
            f"The settings file {path} was written by a newer RollerPath (schema {version}); "
            "using the defaults and keeping that file untouched."
        )
    fields = {f.name: f for f in dataclasses.fields(Settings)}
    values = {}
    for key, value in data.items():
        if key not in fields:
            continue  # settings of a removed option: ignore
        default = fields[key].default
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not type(default):
            raise SettingsError(
                f"The settings file {path} has a bad value for {key}: {value!r} "
                f"(expected {type(default).__name__})."
            )
        values[key] = value
    values["schema_version"] = SCHEMA_VERSION
    settings = Settings(**values)
    settings.validate()
    return settings


def load_settings(path: Path | None = None) -> Settings:
    """Read the settings; defaults when the file does not exist; SettingsError when corrupt."""
    path = path or settings_file()
    if not path.exists():
        return Settings()
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SettingsError(f"The settings file {path} cannot be read: {exc.strerror}.") from exc
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SettingsError(
            f"The settings file {path} is corrupt ({exc}); using the defaults. "
            "The file is kept as it is."
        ) from exc
    return _from_dict(data, path)


def load_settings_or_defaults(path: Path | None = None) -> tuple[Settings, str | None]:
    """Settings and a warning to show (None when all is well). Never raises."""
    try:
        return load_settings(path), None
    except SettingsError as exc:
        return Settings(), str(exc)


def save_settings(settings: Settings, path: Path | None = None) -> Path:
    """Write the settings atomically; a corrupt file already there is renamed aside, not lost."""
    settings.validate()
    path = path or settings_file()
    if path.exists():
        try:
            _from_dict(json.loads(path.read_text(encoding="utf-8")), path)
        except (SettingsError, ValueError, OSError):
            stamp = time.strftime("%Y%m%d-%H%M%S")
            path.replace(path.with_name(f"{path.name}.corrupt-{stamp}"))
    atomic_write_text(path, json.dumps(dataclasses.asdict(settings), indent=2) + "\n")
    return path
