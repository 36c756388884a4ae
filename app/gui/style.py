"""Shared look: the application icon, fonts and a few colours used by several forms.

Colours that must follow night mode come from `app.gui.theme`; the helpers a form needs are
re-exported here so that a form imports one module for its look:
- `caption(label)`: a dimmer caption (instead of `color: #555`);
- `set_tone(label, "ok" | "warning" | "error" | "info" | "caption" | None)`: a message colour;
- `tone(name)` / `status_colour(word)`: the hex colour, for rich text;
- `banner_colours(state)` / `banner_style(state)`: a state banner's colours or style sheet;
- `plot_colours()` and `style_plot(widget)`: pyqtgraph backgrounds, axes, path and cursor;
- `pass_colour(count, required, margin)`: pass colours in the user's palette (map, histograms);
- `bad_row_background()`: a table row that needs attention.
Each follows a switch of night mode; a widget that paints its own colours connects to
`theme.notifier().changed`.
"""

from __future__ import annotations

from PySide6.QtGui import QIcon

from app.core.paths import resources_dir
from app.gui.theme import (
    bad_row_background,
    banner_colours,
    banner_style,
    caption,
    plot_colours,
    set_tone,
    status_colour,
    style_plot,
    tone,
)
from app.gui.widgets.pass_palette import pass_colour

__all__ = [
    "MATURITY_COLOURS",
    "app_icon",
    "bad_row_background",
    "banner_colours",
    "banner_style",
    "caption",
    "icon_path",
    "pass_colour",
    "plot_colours",
    "set_tone",
    "status_colour",
    "style_plot",
    "tone",
]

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
