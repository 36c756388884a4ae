"""How the archive form's panels write distances, areas, cells, speeds and durations: the
conversions of app.core.units, bound to the settings' units ("metric" or "imperial")."""

from __future__ import annotations

from typing import Any

import numpy as np

from app.core import units as u


class ArchiveUnits:
    def __init__(self, units: str = u.METRIC) -> None:
        self.units = units

    def dist(self, m: float) -> str:
        return u.format_length(m, self.units)

    def area(self, m2: float) -> str:
        return u.format_area(m2, self.units)

    def area_value(self, m2: Any) -> Any:
        return u.area(np.asarray(m2, dtype=float), self.units)

    @property
    def area_unit(self) -> str:
        return u.area_unit(self.units)

    def cell(self, m: float) -> str:
        if self.units == u.IMPERIAL:
            return f"{u.metres_to_feet(float(m)) * 12:.1f} in"
        return f"{m * 100:g} cm"

    def speed(self, m_s: Any) -> Any:
        return u.speed(np.asarray(m_s, dtype=float), self.units)

    @property
    def speed_unit(self) -> str:
        return u.speed_unit(self.units)

    def temp(self, c: float) -> str:
        return u.format_temperature(c, self.units)


def fmt_duration(seconds: float) -> str:
    seconds = max(0.0, float(seconds))
    if seconds < 60:
        return f"{seconds:.1f} s"
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min" if h else f"{m} min {s:02d} s"
