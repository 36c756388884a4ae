"""Shared look: the application icon, fonts and a few colours used by several forms."""

from __future__ import annotations

from PySide6.QtGui import QIcon

from app.core.paths import resources_dir

# Maturity colours of tracked features (red = new, yellow = 3 frames, green = 5 frames).
MATURITY_COLOURS = ((220, 40, 40), (240, 200, 0), (40, 200, 60))


def app_icon() -> QIcon:
    icon = QIcon()
    for size in (16, 32, 48, 64, 128, 256):
        path = resources_dir() / "icons" / f"rollerpath-{size}.png"
        if path.exists():
            icon.addFile(str(path))
    return icon


def icon_path(name: str) -> str:
    return str(resources_dir() / "icons" / name)
