"""How the program looks on this computer, recent files and window geometry (QSettings).

These belong to the machine and its screen rather than to the job, like window geometry, so
they live in QSettings and not in the settings file. With `ROLLERPATH_HOME` set (the tests) the
store is an INI file in that folder and never the user's own.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from PySide6.QtCore import QSettings
from PySide6.QtWidgets import QWidget

THEMES = ("auto", "light", "night")  # auto: follow the system's dark setting
PASS_PALETTES = ("standard", "colour-blind")


def qsettings() -> QSettings:
    home = os.environ.get("ROLLERPATH_HOME")
    if home:
        return QSettings(
            str(Path(home) / "config" / "rollerpath-qt.ini"), QSettings.Format.IniFormat
        )
    return QSettings("RollerPath", "RollerPath")


@dataclass
class UiPrefs:
    theme: str = "auto"
    large_controls: bool = False
    pass_palette: str = "standard"

    def validate(self) -> None:
        if self.theme not in THEMES:
            self.theme = "auto"
        if self.pass_palette not in PASS_PALETTES:
            self.pass_palette = "standard"


def _bool(value: object) -> bool:
    # the INI backend gives strings back
    return value in (True, "true", "True", "1", 1)


def load_ui_prefs() -> UiPrefs:
    q = qsettings()
    prefs = UiPrefs(
        theme=str(q.value("ui/theme", "auto")),
        large_controls=_bool(q.value("ui/large_controls", False)),
        pass_palette=str(q.value("ui/pass_palette", "standard")),
    )
    prefs.validate()
    return prefs


def save_ui_prefs(prefs: UiPrefs) -> None:
    prefs.validate()
    q = qsettings()
    q.setValue("ui/theme", prefs.theme)
    q.setValue("ui/large_controls", bool(prefs.large_controls))
    q.setValue("ui/pass_palette", prefs.pass_palette)
    q.sync()


# ---------------------------------------------------------------------- window geometry
def restore_geometry(widget: QWidget, key: str) -> bool:
    value = qsettings().value(f"geometry/{key}")
    if value is None:
        return False
    return bool(widget.restoreGeometry(value))


def save_geometry(widget: QWidget, key: str) -> None:
    q = qsettings()
    q.setValue(f"geometry/{key}", widget.saveGeometry())
    q.sync()
