"""Pass-count colours as the forms show them: the standard ramp or a colour-blind-safe one.

The standard colours are the core's (`app.core.passmap.pass_colour`: red → orange → yellow →
green, purple over-rolled, white never rolled), which the exported reports keep. Red against
green is exactly what most colour-blind drivers cannot tell apart. The colour-blind-safe palette
therefore separates its classes by lightness and by the blue-yellow axis, which protan and
deutan vision keep: below the target a ramp from pale yellow through orange to dark brown (each
pass darker), the target in sky blue, over-rolled in violet. Simulated with Machado, Oliveira and
Fernandes' (2009) full-severity matrices, its classes stay at least ΔE 19 apart (CIELAB) for
protanopia, deuteranopia and tritanopia up to four required passes, where the standard ramp
falls to 12 (tests/test_gui_theme.py). At night a never-rolled cell is dark grey, not white.
"""

from __future__ import annotations

import numpy as np

from app.core.passmap import pass_colour as core_pass_colour
from app.gui import theme

RGB = tuple[int, int, int]

CB_RAMP: tuple[RGB, ...] = ((248, 228, 130), (235, 150, 40), (150, 50, 10))
CB_TARGET: RGB = (70, 150, 240)
CB_OVER: RGB = (90, 40, 160)
WHITE: RGB = (255, 255, 255)


def current_palette() -> str:
    return theme.prefs().pass_palette


def pass_colour(
    count: int,
    required_passes: int,
    over_margin: int = 2,
    palette: str | None = None,
    night: bool | None = None,
) -> RGB:
    """Display colour of one pass count in the chosen palette (default: the user's) and mode."""
    palette = palette or current_palette()
    night = theme.is_night() if night is None else night
    if count <= 0:
        return theme.NIGHT_EMPTY_CELL if night else WHITE
    if palette != "colour-blind":
        return core_pass_colour(count, required_passes, over_margin)
    if count > required_passes + over_margin:
        return CB_OVER
    if count >= required_passes:
        return CB_TARGET
    t = 0.0 if required_passes <= 2 else (count - 1) / (required_passes - 2)
    pos = t * (len(CB_RAMP) - 1)
    i = min(int(pos), len(CB_RAMP) - 2)
    f = pos - i
    a, b = CB_RAMP[i], CB_RAMP[i + 1]
    return tuple(int(round(x + f * (y - x))) for x, y in zip(a, b))  # type: ignore[return-value]


def colour_table(
    required_passes: int,
    over_margin: int = 2,
    palette: str | None = None,
    night: bool | None = None,
) -> np.ndarray:
    """(required + margin + 2, 3) uint8: row k = colour of count k; the last row = over-rolled."""
    n = required_passes + over_margin + 2
    rows = [pass_colour(k, required_passes, over_margin, palette, night) for k in range(n)]
    return np.array(rows, np.uint8)
