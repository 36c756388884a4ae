"""Stationing: station (distance along the road) and offset (across it) of a job's points.

Road inspectors locate everything by station and offset, not by coordinates. Two ways to set it:

* **Start station and direction** (`StationLine`): the station at a local point of the job
  (default the start, local (0, 0)) and the direction in which stations grow, as an angle from
  the job's first forward direction (0 = stations grow forward, 180 = backward). Station =
  start + the distance along that direction; offset = the distance to its right.
* **A LandXML alignment** (`read_landxml`, `AlignmentStationing`): the road's centre line as
  LandXML 1.x `<Alignment>` / `<CoordGeom>` lines (`<Line>`) and circular arcs (`<Curve>`), read
  with the standard library's XML parser. Its coordinates are grid northing/easting ("N E" in
  each `<Start>`, `<End>`, `<Center>`, the LandXML order) in the LandXML file's linear unit, in
  the same coordinate system as the job's georeference, so an alignment needs a georeferenced
  job. A point's station is the alignment's start station plus the length along the elements to
  the nearest point of the alignment; its offset is the distance from there, positive to the
  right looking up-station. Spirals are not read (a clear error names them).

All stations and offsets are metres; `format_station` writes them the way plans do:
`1+234.567` (metric, kilometre + metres) or `40+50.12` (US, hundreds of feet).
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app.core.errors import RollerPathError
from app.core.georef import US_FOOT_M, Georeference

_LANDXML_UNITS = {
    "meter": 1.0,
    "metre": 1.0,
    "millimeter": 0.001,
    "centimeter": 0.01,
    "kilometer": 1000.0,
    "ussurveyfoot": US_FOOT_M,
    "foot": 0.3048,
    "internationalfoot": 0.3048,
}


class StationingError(RollerPathError):
    """Stationing cannot be set up (an unreadable LandXML file, no alignment, no georeference)."""


# ----------------------------------------------------------------------------- straight line
@dataclass(frozen=True)
class StationLine:
    """Stations along a straight line through a local point of the job."""

    start_station_m: float = 0.0
    direction_deg: float = 0.0  # counter-clockwise from the job's first forward direction
    origin_x_m: float = 0.0
    origin_y_m: float = 0.0

    def station_offset(self, x_m: Any, y_m: Any) -> tuple[np.ndarray, np.ndarray]:
        a = math.radians(self.direction_deg)
        dx, dy = -math.sin(a), math.cos(a)  # direction of growing stations (forward = +y)
        px = np.asarray(x_m, dtype=np.float64) - self.origin_x_m
        py = np.asarray(y_m, dtype=np.float64) - self.origin_y_m
        station = self.start_station_m + px * dx + py * dy
        offset = px * dy - py * dx  # to the right of the direction
        return station, offset

    def describe(self) -> str:
        return (
            f"{self.start_station_m:g} m at local ({self.origin_x_m:g}, {self.origin_y_m:g}), "
            f"growing at {self.direction_deg:g} deg"
        )

    def to_dict(self) -> dict:
        return {
            "kind": "line",
            "start_station_m": self.start_station_m,
            "direction_deg": self.direction_deg,
            "origin_x_m": self.origin_x_m,
            "origin_y_m": self.origin_y_m,
        }


# ----------------------------------------------------------------------------- alignment
@dataclass(frozen=True)
class Element:
    """One alignment element in grid metres: a line (radius 0) or a circular arc."""

    start_e: float
    start_n: float
    end_e: float
    end_n: float
    start_station_m: float
    length_m: float
    center_e: float = 0.0
    center_n: float = 0.0
    radius_m: float = 0.0  # 0: a line
    clockwise: bool = False

    def project(self, e: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(station, right offset, distance) of the nearest point of this element."""
        if self.radius_m <= 0:
            dx, dy = self.end_e - self.start_e, self.end_n - self.start_n
            length = math.hypot(dx, dy)
            ux, uy = dx / length, dy / length
            pe, pn = e - self.start_e, n - self.start_n
            along = np.clip(pe * ux + pn * uy, 0.0, length)
            off = pe * uy - pn * ux
            qe, qn = self.start_e + along * ux, self.start_n + along * uy
            return self.start_station_m + along, off, np.hypot(e - qe, n - qn)
        r = self.radius_m
        a0 = math.atan2(self.start_n - self.center_n, self.start_e - self.center_e)
        sweep = self.length_m / r
        sign = -1.0 if self.clockwise else 1.0
        phi = np.arctan2(n - self.center_n, e - self.center_e)
        delta = np.mod(sign * (phi - a0), 2 * math.pi)
        # beyond the arc's ends: the nearer end
        past = delta > sweep
        to_end = delta - sweep
        to_start = 2 * math.pi - delta
        delta = np.where(past, np.where(to_end < to_start, sweep, 0.0), delta)
        ang = a0 + sign * delta
        qe, qn = self.center_e + r * np.cos(ang), self.center_n + r * np.sin(ang)
        rad = np.hypot(e - self.center_e, n - self.center_n)
        # a counter-clockwise arc has its centre on the left: outside = right
        off = (rad - r) if not self.clockwise else (r - rad)
        return self.start_station_m + r * delta, off, np.hypot(e - qe, n - qn)


@dataclass(frozen=True)
class Alignment:
    name: str
    elements: tuple[Element, ...]
    start_station_m: float
    epsg: int | None = None

    def station_offset_grid(self, e_m: Any, n_m: Any) -> tuple[np.ndarray, np.ndarray]:
        e = np.asarray(e_m, dtype=np.float64)
        n = np.asarray(n_m, dtype=np.float64)
        best_d = np.full(e.shape, np.inf)
        station = np.full(e.shape, np.nan)
        offset = np.full(e.shape, np.nan)
        for el in self.elements:
            st, off, d = el.project(e, n)
            better = d < best_d - 1e-9
            best_d = np.where(better, d, best_d)
            station = np.where(better, st, station)
            offset = np.where(better, off, offset)
        return station, offset

    @property
    def end_station_m(self) -> float:
        last = self.elements[-1]
        return last.start_station_m + last.length_m

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "start_station_m": self.start_station_m,
            "epsg": self.epsg,
            "elements": [
                [
                    el.start_e,
                    el.start_n,
                    el.end_e,
                    el.end_n,
                    el.start_station_m,
                    el.length_m,
                    el.center_e,
                    el.center_n,
                    el.radius_m,
                    el.clockwise,
                ]
                for el in self.elements
            ],
        }

    @classmethod
    def from_dict(cls, d: dict) -> Alignment:
        try:
            elements = tuple(_element_from_row(row) for row in d["elements"])
            return cls(str(d["name"]), elements, float(d["start_station_m"]), d.get("epsg") or None)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise StationingError(f"The stored alignment is damaged ({exc}).") from None


def _element_from_row(row: list) -> Element:
    v = [float(x) for x in row[:9]]
    return Element(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], bool(row[9]))


@dataclass(frozen=True)
class AlignmentStationing:
    """Stations of a job's local points along an alignment, through the job's georeference."""

    alignment: Alignment
    georef: Georeference

    def station_offset(self, x_m: Any, y_m: Any) -> tuple[np.ndarray, np.ndarray]:
        e, n = self.georef.to_crs(x_m, y_m)
        u = self.georef.unit_m
        return self.alignment.station_offset_grid(e * u, n * u)

    def describe(self) -> str:
        a = self.alignment
        return (
            f"alignment {a.name!r}, stations {a.start_station_m:.3f}-{a.end_station_m:.3f} m, "
            f"{len(a.elements)} elements"
        )

    def to_dict(self) -> dict:
        return {"kind": "alignment", "alignment": self.alignment.to_dict()}


Stationing = StationLine | AlignmentStationing


def stationing_from_dict(d: Any, georef: Georeference | None) -> Stationing:
    """Read a stored stationing (job_meta "stationing")."""
    if not isinstance(d, dict) or d.get("kind") not in ("line", "alignment"):
        raise StationingError("The stored stationing is not a line or an alignment.")
    if d["kind"] == "line":
        try:
            return StationLine(
                float(d.get("start_station_m", 0.0)),
                float(d.get("direction_deg", 0.0)),
                float(d.get("origin_x_m", 0.0)),
                float(d.get("origin_y_m", 0.0)),
            )
        except (TypeError, ValueError) as exc:
            raise StationingError(f"The stored stationing is damaged ({exc}).") from None
    if georef is None:
        raise StationingError(
            "The job's stationing follows an alignment, but the job has no georeference to "
            "place it; georeference the job again."
        )
    return AlignmentStationing(Alignment.from_dict(d.get("alignment") or {}), georef)


# ----------------------------------------------------------------------------- LandXML
def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _children(el: ET.Element, name: str) -> list[ET.Element]:
    return [c for c in el if _local(c.tag) == name]


def _point(el: ET.Element | None, what: str, unit: float, path: Path) -> tuple[float, float]:
    """LandXML point text 'N E [Z]' -> (easting, northing) in metres."""
    if el is None or not (el.text or "").split():
        raise StationingError(f"{path.name}: an alignment element has no {what} point.")
    parts = (el.text or "").split()
    try:
        n, e = float(parts[0]), float(parts[1])
    except (ValueError, IndexError):
        raise StationingError(
            f"{path.name}: the {what} point {el.text!r} is not 'northing easting'."
        ) from None
    return e * unit, n * unit


def read_landxml(path: str | os.PathLike, name: str | None = None) -> Alignment:
    """The (first, or the named) alignment of a LandXML file."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise StationingError(f"LandXML file {path} not found.") from None
    except (ET.ParseError, OSError) as exc:
        raise StationingError(f"{path.name} is not a readable XML file ({exc}).") from None
    if _local(root.tag) != "LandXML":
        raise StationingError(f"{path.name} is not a LandXML file (its root is {root.tag!r}).")
    unit = 1.0
    epsg = None
    for el in root.iter():
        tag = _local(el.tag)
        if tag in ("Metric", "Imperial") and el.get("linearUnit"):
            key = el.get("linearUnit", "").replace(" ", "").lower()
            if key not in _LANDXML_UNITS:
                raise StationingError(f"{path.name}: unknown linear unit {el.get('linearUnit')!r}.")
            unit = _LANDXML_UNITS[key]
        if tag == "CoordinateSystem" and el.get("epsgCode"):
            try:
                epsg = int(el.get("epsgCode", ""))
            except ValueError:
                epsg = None
    aligns = [el for el in root.iter() if _local(el.tag) == "Alignment"]
    if not aligns:
        raise StationingError(
            f"{path.name} has no alignment (no <Alignment> element): export the road's centre "
            "line from the design software as a LandXML alignment."
        )
    if name is not None:
        named = [a for a in aligns if a.get("name") == name]
        if not named:
            names = ", ".join(repr(a.get("name", "")) for a in aligns)
            raise StationingError(f"{path.name} has no alignment {name!r}; it has {names}.")
        aligns = named
    al = aligns[0]
    geom = next((c for c in al if _local(c.tag) == "CoordGeom"), None)
    if geom is None or not len(geom):
        raise StationingError(
            f"{path.name}: alignment {al.get('name', '')!r} has no geometry (<CoordGeom>)."
        )
    try:
        station = float(al.get("staStart", "0") or 0) * unit
    except ValueError:
        raise StationingError(
            f"{path.name}: staStart {al.get('staStart')!r} is no number."
        ) from None
    start_station = station
    elements: list[Element] = []
    for el in geom:
        tag = _local(el.tag)
        start = _point(next(iter(_children(el, "Start")), None), "Start", unit, path)
        end = _point(next(iter(_children(el, "End")), None), "End", unit, path)
        if tag == "Line":
            length = math.hypot(end[0] - start[0], end[1] - start[1])
            if length <= 1e-9:
                continue
            elements.append(Element(start[0], start[1], end[0], end[1], station, length))
        elif tag == "Curve":
            center = _point(next(iter(_children(el, "Center")), None), "Center", unit, path)
            r = math.hypot(start[0] - center[0], start[1] - center[1])
            cw = (el.get("rot") or "").lower() == "cw"
            a0 = math.atan2(start[1] - center[1], start[0] - center[0])
            a1 = math.atan2(end[1] - center[1], end[0] - center[0])
            sweep = ((a0 - a1) if cw else (a1 - a0)) % (2 * math.pi)
            if r <= 1e-9 or sweep <= 1e-12:
                continue
            length = r * sweep
            elements.append(
                Element(
                    start[0], start[1], end[0], end[1], station, length, center[0], center[1], r, cw
                )
            )
        else:
            raise StationingError(
                f"{path.name}: alignment element <{tag}> is not supported (lines and circular "
                "curves only); ask for the alignment with spirals replaced by arcs."
            )
        station += elements[-1].length_m
    if not elements:
        raise StationingError(f"{path.name}: alignment {al.get('name', '')!r} has no elements.")
    return Alignment(al.get("name", "") or path.stem, tuple(elements), start_station, epsg)


def alignment_stationing(
    path: str | os.PathLike, georef: Georeference | None, name: str | None = None
) -> AlignmentStationing:
    alignment = read_landxml(path, name)
    if georef is None:
        raise StationingError(
            "A LandXML alignment is in grid coordinates: georeference the job first, in the "
            "alignment's coordinate system."
        )
    if alignment.epsg and f"EPSG:{alignment.epsg}" != georef.crs:
        raise StationingError(
            f"The alignment is in EPSG:{alignment.epsg} but the job is georeferenced in "
            f"{georef.crs}; georeference the job in the alignment's system."
        )
    return AlignmentStationing(alignment, georef)


# ----------------------------------------------------------------------------- formatting
def format_station(station_m: float, imperial: bool = False, decimals: int | None = None) -> str:
    """`1+234.567` (metric: km + m) or `40+50.12` (US: hundreds of feet + feet)."""
    if not math.isfinite(station_m):
        return "-"
    if imperial:
        value, base, dec = station_m / US_FOOT_M, 100, 2 if decimals is None else decimals
    else:
        value, base, dec = station_m, 1000, 3 if decimals is None else decimals
    sign = "-" if value < 0 else ""
    value = round(abs(value), dec)
    major = int(value // base)
    minor = value - major * base
    width = (3 if base == 1000 else 2) + (dec + 1 if dec else 0)
    return f"{sign}{major}+{minor:0{width}.{dec}f}"


def parse_station(text: str, imperial: bool = False) -> float:
    """'1+234.5' (km + m; hundreds of US feet + feet when imperial) or a plain number -> metres."""
    raw = text.strip()
    try:
        if "+" in raw.lstrip("+-"):
            sign = -1.0 if raw.startswith("-") else 1.0
            major, minor = raw.lstrip("+-").split("+", 1)
            value = sign * (float(major) * (100 if imperial else 1000) + float(minor))
        else:
            value = float(raw)
    except ValueError:
        raise StationingError(
            f"A station must be written such as 1+234.5 or a number (got {text!r})."
        ) from None
    return value * US_FOOT_M if imperial else value
