"""How the archive form's panels write distances, areas, cells, speeds and durations.

One place for the archive panels; it follows the settings' units ("metric" or "imperial").
The conversion factors move to app.core.units once that module exists.
"""

from __future__ import annotations

from typing import Any

import numpy as np

FT_PER_M = 3.280839895
IN_PER_M = 39.37007874
MPH_PER_M_S = 2.2369362921
KMH_PER_M_S = 3.6


class ArchiveUnits:
    def __init__(self, units: str = "metric") -> None:
        self.imperial = units == "imperial"

    def dist(self, m: float) -> str:
        return f"{m * FT_PER_M:,.1f} ft" if self.imperial else f"{m:,.1f} m"

    def area(self, m2: float) -> str:
        return f"{m2 * FT_PER_M**2:,.0f} ft²" if self.imperial else f"{m2:,.1f} m²"

    def area_value(self, m2: Any) -> Any:
        return np.asarray(m2) * FT_PER_M**2 if self.imperial else np.asarray(m2)

    @property
    def area_unit(self) -> str:
        return "ft²" if self.imperial else "m²"

    def cell(self, m: float) -> str:
        return f"{m * IN_PER_M:.1f} in" if self.imperial else f"{m * 100:g} cm"

    def speed(self, m_s: Any) -> Any:
        return np.asarray(m_s) * (MPH_PER_M_S if self.imperial else KMH_PER_M_S)

    @property
    def speed_unit(self) -> str:
        return "mph" if self.imperial else "km/h"


def fmt_duration(seconds: float) -> str:
    seconds = max(0.0, float(seconds))
    if seconds < 60:
        return f"{seconds:.1f} s"
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min" if h else f"{m} min {s:02d} s"
