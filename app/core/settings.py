"""The user's settings: a typed, versioned JSON file in the per-user config folder.

A missing file gives the defaults. A corrupt or foreign file is refused with a message, the
program starts with the defaults, and the bad file is kept (renamed aside on the next save) so
nothing the user had is lost. Window geometry is not here: that is QSettings' job.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.core import paths
from app.core.errors import SettingsError
from app.core.fileio import WriteError, atomic_write_text, describe_os_error

SCHEMA_VERSION = 1
UNITS = ("metric", "imperial")
CAMERA_BACKENDS = ("auto", "dshow", "msmf", "v4l2", "any")
PRESETS = ("auto", "low", "medium", "high")
# The job archive (SQLite) uses its own extension so that Windows can associate it with us.
ARCHIVE_SUFFIX = ".rollerpath"

log = logging.getLogger(__name__)
#: a settings file is well under a kilobyte; anything this large is not one
MAX_SETTINGS_BYTES = 1_000_000


def _number_text(value: float) -> str:
    """10000000, not 1e+07; 0.3, not 0.30000000000000004."""
    if math.isfinite(value) and value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return f"{value:g}"


@dataclass(frozen=True)
class Range:
    """The allowed values of one number, shared by the settings, the forms and the command
    line (`app/commands/options.py` builds its option validators from `RANGES`)."""

    low: float
    high: float
    label: str
    unit: str = ""
    integer: bool = False
    low_open: bool = False  # the low end itself is not allowed (a length that must be > 0)

    def describe(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        low, high = _number_text(self.low), _number_text(self.high)
        if math.isinf(self.high):
            return f"{'more than' if self.low_open else 'at least'} {low}{unit}"
        if self.low_open:
            return f"more than {low} and at most {high}{unit}"
        return f"between {low} and {high}{unit}"

    def contains(self, value: float) -> bool:
        if isinstance(value, bool) or not isinstance(value, int | float):
            return False
        if not math.isfinite(value):
            return False
        if self.integer and value != int(value):
            return False
        above = value > self.low if self.low_open else value >= self.low
        return above and value <= self.high

    def problem(self, value: float) -> str | None:
        """None when `value` is allowed, else a message naming the allowed range."""
        if self.contains(value):
            return None
        kind = "a whole number" if self.integer else "a number"
        return f"{self.label} must be {kind} {self.describe()}; got {value!r}"


INF = math.inf
#: every numeric value a user can enter, by name: settings fields and command-line options
RANGES: dict[str, Range] = {
    # the settings (and the settings dialog / tracking form)
    "roller_width_m": Range(0.3, 6.0, "roller width", "m"),
    "required_passes": Range(1, 50, "required passes", integer=True),
    "cell_size_m": Range(0.01, 2.0, "cell size", "m"),
    # the roller profile: motion beyond it is held for a frame or tracked with a warning
    "roller_max_speed_kmh": Range(1.0, 200.0, "roller maximum speed", "km/h"),
    "roller_max_turn_rate_dps": Range(1.0, 360.0, "roller maximum turn rate", "deg/s"),
    "roller_camera_lever_m": Range(-5.0, 5.0, "camera ahead of the turning axle", "m"),
    # the ground plane (homography form)
    "lane_width_m": Range(0.0, 50.0, "lane width W", "m", low_open=True),
    "d1_m": Range(-50.0, 50.0, "d1", "m"),
    "d2_m": Range(0.0, 200.0, "d2", "m"),
    "d3_m": Range(0.0, 200.0, "d3", "m", low_open=True),
    "height_m": Range(0.0, 20.0, "camera height", "m", low_open=True),
    "tilt_deg": Range(0.0, 89.0, "tilt", "degrees"),
    "distance_m": Range(0.0, 500.0, "distance D", "m", low_open=True),
    # tracking (tracking form)
    "reference_offset_m": Range(-10.0, 10.0, "reference offset", "m"),
    "over_margin": Range(0, 20, "over-rolled margin", integer=True),
    "fps": Range(0.0, 1000.0, "frame rate", "frames/s", low_open=True),
    "max_frames": Range(1, INF, "max frames", integer=True),
    "progress_every_s": Range(0.0, 86_400.0, "progress interval", "s"),
    "linger_s": Range(0.0, 86_400.0, "linger", "s"),
    "window_px": Range(0, 20_000, "window size", "px", integer=True),
    "image_row": Range(0, 100_000, "row", integer=True),
    "camera_index": Range(0, 16, "camera index", integer=True),
    # calibration (calibration form)
    "pattern_points": Range(2, 40, "points per row/column", integer=True),
    "spacing_mm": Range(0.1, 1000.0, "spacing", "mm"),
    "equalize_level": Range(0.5, 20.0, "CLAHE clip limit"),
    "max_views": Range(3, 500, "views", integer=True),
    "every": Range(0, 1_000_000, "every Nth frame", integer=True),
    # simulation, benchmark, archive exports
    "seconds": Range(0.0, 86_400.0, "seconds", "s", low_open=True),
    "seed": Range(0, 2**32 - 1, "seed", integer=True),
    "vibration_deg": Range(0.0, 5.0, "vibration", "degrees RMS"),
    "passes": Range(1, 50, "passes", integer=True),
    "pass_length_m": Range(1.0, 2000.0, "pass length", "m"),
    "strips": Range(1, 20, "strips", integer=True),
    "frames": Range(1, 10_000_000, "frames", integer=True),
    "zone": Range(0, 1_000_000, "zone", integer=True),
    "epsg": Range(1024, 32767, "EPSG code", integer=True),
    "coordinate_m": Range(-1e8, 1e8, "coordinate", "m"),
    "bearing_deg": Range(-360.0, 360.0, "bearing", "degrees"),
    # thermal (radiometric camera): surface temperatures
    "emissivity": Range(0.1, 1.0, "emissivity"),
    "reflected_temp_c": Range(-100.0, 200.0, "reflected temperature", "C"),
    "cessation_temp_c": Range(0.0, 200.0, "cessation temperature", "C"),
    # the site link (app.core.site): the MQTT broker every roller publishes to
    "site_broker_port": Range(1, 65535, "broker port", integer=True),
}


@dataclass
class Settings:
    schema_version: int = SCHEMA_VERSION
    units: str = "metric"
    roller_width_m: float = 2.0
    required_passes: int = 4
    cell_size_m: float = 0.1
    # roller profile (TrackerConfig.max_speed_mps = this / 3.6, max_turn_rate_dps): far above
    # any roller (rolling 3-12 km/h, turning ~10-20 deg/s), so only impossible steps are held
    roller_max_speed_kmh: float = 54.0
    roller_max_turn_rate_dps: float = 60.0
    # how far the camera sits ahead (+) of the drum axle its frame turns about (a tape
    # measure along the roller, TrackerConfig.camera_lever_m): it swings sideways in turns
    roller_camera_lever_m: float = 0.0
    preset: str = "auto"
    last_calibration: str = ""
    last_homography: str = ""
    last_radiometric: str = ""  # the tracking form's last counts -> C conversion (R.yaml)
    last_export_folder: str = ""  # where the archive's export dialogs open
    archive_path: str = ""  # empty: the default archive in the user's data folder
    camera_backend: str = "auto"  # OpenCV capture backend; DirectShow / Media Foundation on Windows
    # radiometric camera (app.core.thermal): asphalt emissivity, the reflected (sky /
    # surroundings) temperature, and the cessation temperature below which passes are flagged
    emissivity: float = 0.95
    reflected_temp_c: float = 20.0
    cessation_temp_c: float = 80.0
    # the site link (app.core.site): broker, login (the password is kept here in plain text,
    # like any MQTT client's; use a broker account for the rollers only), site and roller
    site_broker_host: str = "127.0.0.1"
    site_broker_port: int = 1883
    site_broker_tls: bool = False
    site_broker_ca_file: str = ""  # the site CA's certificate (PEM); empty = the system's
    site_broker_user: str = ""
    site_broker_password: str = ""
    site_name: str = ""
    site_roller_id: str = ""

    def validate(self) -> None:
        problems = []
        if self.units not in UNITS:
            problems.append(f"units must be one of {', '.join(UNITS)}")
        for name in (
            "roller_width_m",
            "required_passes",
            "cell_size_m",
            "roller_max_speed_kmh",
            "roller_max_turn_rate_dps",
            "roller_camera_lever_m",
            "emissivity",
            "reflected_temp_c",
            "cessation_temp_c",
            "site_broker_port",
        ):
            problem = RANGES[name].problem(getattr(self, name))
            if problem:
                problems.append(f"{name}: {problem}")
        if self.preset not in PRESETS:
            problems.append(f"preset must be one of {', '.join(PRESETS)}")
        if self.camera_backend not in CAMERA_BACKENDS:
            problems.append(f"camera_backend must be one of {', '.join(CAMERA_BACKENDS)}")
        if problems:
            raise SettingsError("Invalid settings: " + "; ".join(problems) + ".")

    def archive_file(self) -> Path:
        if self.archive_path:
            return Path(self.archive_path)
        return paths.default_archive_file(f"jobs{ARCHIVE_SUFFIX}")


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
    values: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            continue  # settings of a removed option: ignore
        default = fields[key].default
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(value, float) and not math.isfinite(value):
            raise SettingsError(f"The settings file {path} has a bad value for {key}: {value!r}.")
        if type(value) is not type(default):
            raise SettingsError(
                f"The settings file {path} has a bad value for {key}: {value!r} "
                f"(expected {type(default).__name__})."
            )
        values[key] = value
    values["schema_version"] = SCHEMA_VERSION
    settings = Settings(**values)
    try:
        settings.validate()
    except SettingsError as exc:
        raise SettingsError(f"The settings file {path}: {exc} Using the defaults.") from exc
    return settings


def _decode(raw: bytes, path: Path) -> str:
    """The file's text: UTF-8 (a byte-order mark allowed); anything else is refused."""
    text: str | None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = None
    if text is not None and "\x00" not in text:
        return text
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff") or b"\x00" in raw[:64]:
        kind = "UTF-16 text (as Notepad saves 'Unicode')"
    else:
        kind = "in another encoding (perhaps Latin-1 or a Windows code page)"
    raise SettingsError(
        f"The settings file {path} is {kind}, not UTF-8; using the defaults. The file is kept "
        "and renamed aside when the settings are next saved."
    )


def load_settings(path: Path | None = None) -> Settings:
    """Read the settings; defaults when the file does not exist; SettingsError when corrupt."""
    path = path or settings_file()
    if not path.exists():
        return Settings()
    try:
        size = path.stat().st_size
        if size > MAX_SETTINGS_BYTES:
            raise SettingsError(
                f"The settings file {path} is {size / 1e6:.0f} MB, far too large to be settings; "
                "using the defaults. The file is kept and renamed aside when the settings are "
                "next saved."
            )
        raw = path.read_bytes()
    except OSError as exc:
        raise SettingsError(
            f"The settings file {path} cannot be read: {exc.strerror or exc}; using the defaults."
        ) from exc
    text = _decode(raw, path)
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, or a number too long
        raise SettingsError(
            f"The settings file {path} is corrupt ({exc}); using the defaults. The file is kept "
            "and renamed aside when the settings are next saved."
        ) from exc
    return _from_dict(data, path)


def load_settings_or_defaults(path: Path | None = None) -> tuple[Settings, str | None]:
    """Settings and a warning to show (None when all is well). Never raises for a bad file:
    the warning is also written to the log."""
    try:
        return load_settings(path), None
    except SettingsError as exc:
        log.warning("%s", exc)
        return Settings(), str(exc)


def save_settings(settings: Settings, path: Path | None = None) -> Path:
    """Write the settings atomically; a corrupt file already there is renamed aside, not lost."""
    settings.validate()
    path = path or settings_file()
    if path.exists():
        try:
            if path.stat().st_size > MAX_SETTINGS_BYTES:
                raise SettingsError("too large")
            _from_dict(json.loads(_decode(path.read_bytes(), path)), path)
        except (SettingsError, ValueError, OSError, RecursionError):
            stamp = time.strftime("%Y%m%d-%H%M%S")
            aside = path.with_name(f"{path.name}.corrupt-{stamp}")
            n = 1
            while aside.exists():  # never replace a copy kept earlier
                aside = path.with_name(f"{path.name}.corrupt-{stamp}-{n}")
                n += 1
            try:
                path.replace(aside)
            except OSError as exc:
                raise WriteError(
                    f"The damaged settings file {path} could not be moved aside "
                    f"({describe_os_error(exc, aside)}); the settings were not saved."
                ) from exc
    atomic_write_text(path, json.dumps(dataclasses.asdict(settings), indent=2) + "\n")
    return path
