"""Units: the one place that converts and formats speeds, lengths and areas (Qt-free).

The engine works in SI units (metres, metres per second, square metres). The forms, reports
and the command line show them either metric (m, km/h, m²) or imperial (ft, mph, ft²),
chosen by the settings' `units` ("metric" or "imperial"). Every conversion factor is defined
once here, from its exact definition: a foot is 0.3048 m and a mile 1609.344 m.

The converters take a float or a numpy array and return the same kind.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np

METRES_PER_FOOT = 0.3048  # exact, by definition
FEET_PER_METRE = 1.0 / METRES_PER_FOOT
SQUARE_FEET_PER_SQUARE_METRE = FEET_PER_METRE**2
METRES_PER_MILE = 1609.344  # exact, by definition
KMH_PER_MPS = 3.6  # 3600 s/h over 1000 m/km
MPH_PER_MPS = 3600.0 / METRES_PER_MILE  # 2.2369362920544...

METRIC = "metric"
IMPERIAL = "imperial"
UNIT_SYSTEMS = (METRIC, IMPERIAL)

Num = TypeVar("Num", float, np.ndarray)


def _imperial(units: str) -> bool:
    return units == IMPERIAL


# ------------------------------------------------------------------ plain conversions
def mps_to_kmh(v: Num) -> Num:
    return v * KMH_PER_MPS


def kmh_to_mps(v: Num) -> Num:
    return v / KMH_PER_MPS


def mps_to_mph(v: Num) -> Num:
    return v * MPH_PER_MPS


def mph_to_mps(v: Num) -> Num:
    return v / MPH_PER_MPS


def metres_to_feet(m: Num) -> Num:
    return m * FEET_PER_METRE


def feet_to_metres(ft: Num) -> Num:
    return ft * METRES_PER_FOOT


# ------------------------------------------------------------------ in the chosen system
def speed(v_mps: Num, units: str) -> Num:
    """A speed in m/s shown in km/h (metric) or mph (imperial)."""
    return v_mps * (MPH_PER_MPS if _imperial(units) else KMH_PER_MPS)


def speed_unit(units: str) -> str:
    return "mph" if _imperial(units) else "km/h"


def length(m: Num, units: str) -> Num:
    """A length in metres shown in feet (imperial) or metres (metric)."""
    return m * FEET_PER_METRE if _imperial(units) else m


def length_to_metres(value: Num, units: str) -> Num:
    """The inverse of `length`: a value typed in the chosen system, in metres."""
    return value * METRES_PER_FOOT if _imperial(units) else value


def length_factor(units: str) -> float:
    """Displayed length per metre: 3.28084 (imperial) or 1 (metric)."""
    return FEET_PER_METRE if _imperial(units) else 1.0


def length_unit(units: str) -> str:
    return "ft" if _imperial(units) else "m"


def area(m2: Num, units: str) -> Num:
    return m2 * SQUARE_FEET_PER_SQUARE_METRE if _imperial(units) else m2


def area_unit(units: str) -> str:
    return "ft²" if _imperial(units) else "m²"


def temperature(c: Num, units: str) -> Num:
    """A temperature in °C shown in °F (imperial) or °C (metric)."""
    return c * 1.8 + 32.0 if _imperial(units) else c


def temperature_unit(units: str) -> str:
    return "°F" if _imperial(units) else "°C"


def format_temperature(c: float, units: str, decimals: int = 0) -> str:
    """'80 °C' or '176 °F'."""
    return f"{temperature(float(c), units):.{decimals}f} {temperature_unit(units)}"


# ------------------------------------------------------------------ formatting
def format_speed(v_mps: float, units: str, decimals: int = 1) -> str:
    """'3.2 km/h' or '2.0 mph'."""
    return f"{speed(float(v_mps), units):.{decimals}f} {speed_unit(units)}"


def format_length(m: float, units: str, decimals: int = 1) -> str:
    """'1,234.5 m' or '4,050.2 ft' (thousands separated)."""
    return f"{length(float(m), units):,.{decimals}f} {length_unit(units)}"


def format_area(m2: float, units: str) -> str:
    """'1,234.5 m²' or '13,288 ft²' (square feet without decimals)."""
    if _imperial(units):
        return f"{area(float(m2), units):,.0f} ft²"
    return f"{float(m2):,.1f} m²"
