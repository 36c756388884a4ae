"""Georeferencing a job: local ground metres -> a projected coordinate system, and on to WGS84.

A job's positions are metres in its local ground frame (x to the right of the first frame's
forward direction, y forward; DESIGN.md). To put them on a map the user gives two or more
control points: a local point of the job (typed, or picked on the map) and the easting /
northing of the same spot in a projected coordinate system, named by its EPSG code. Typical
points are the start and end of a pass at surveyed station marks.

The fit is a least-squares similarity transform (Umeyama / Horn's closed form in 2-D):

    [E, N] = (s * R(theta) @ [x, y]) / u + [E0, N0]

with R the counter-clockwise rotation by theta = `rotation_deg`, s the dimensionless `scale`
(1 unless `fit_scale`: one camera measures distances well, so a free scale would mostly absorb
survey errors), u the metres per unit of the coordinate system (1 for metre systems,
1200/3937 for US survey feet) and [E0, N0] = (`easting0`, `northing0`) in the system's units.
The fit is done in metres, so the residuals (the distance between each control point's given
position and where the transform puts its local point) are metres whatever the system's
units. A residual over `RESIDUAL_WARN_M` (0.10 m) is a warning: a mistyped point, a wrong
system, or points in feet given to a metre system.

All projections go through pyproj (PROJ); none are written here.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.core.errors import RollerPathError

RESIDUAL_WARN_M = 0.10
MIN_SEPARATION_M = 0.01  # control points closer than this are the same point
US_FOOT_M = 1200.0 / 3937.0


class GeorefError(RollerPathError):
    """A georeference cannot be made or read (unknown system, bad control points, bad file)."""


@dataclass(frozen=True)
class ControlPoint:
    """A local point of the job (metres) and its easting/northing in the chosen system's units."""

    x_m: float
    y_m: float
    easting: float
    northing: float


# --------------------------------------------------------------------------------- systems
_EPSG_RE = re.compile(r"^\s*(?:epsg\s*:\s*)?(\d{4,6})\s*$", re.IGNORECASE)


def normalise_crs(crs: str | int) -> str:
    """'EPSG:NNNN' from 'EPSG:NNNN', 'epsg:nnnn', 'NNNN' or an int; GeorefError otherwise."""
    m = _EPSG_RE.match(str(crs))
    if not m:
        raise GeorefError(
            f"The coordinate system must be an EPSG code such as EPSG:26915 (got {crs!r})."
        )
    return f"EPSG:{int(m.group(1))}"


@functools.lru_cache(maxsize=64)
def _crs(crs: str) -> Any:
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        obj = CRS.from_user_input(crs)
    except CRSError:
        raise GeorefError(
            f"Unknown coordinate system {crs}: there is no such EPSG code. Pick a State Plane "
            "or UTM system from the list, or check the code."
        ) from None
    if not obj.is_projected:
        raise GeorefError(
            f"{crs} ({obj.name}) is not a projected system with eastings and northings; "
            "choose a State Plane or UTM system."
        )
    return obj


def crs_name(crs: str) -> str:
    return str(_crs(normalise_crs(crs)).name)


@functools.lru_cache(maxsize=64)
def crs_unit_m(crs: str) -> float:
    """Metres per unit of the system's easting axis (1.0, or 0.3048006... for US feet)."""
    obj = _crs(normalise_crs(crs))
    axis = obj.axis_info[0]
    factor = float(axis.unit_conversion_factor or 1.0)
    if not math.isfinite(factor) or factor <= 0:
        raise GeorefError(f"{crs} has an unusable axis unit ({axis.unit_name!r}).")
    return factor


def crs_unit_name(crs: str) -> str:
    """'m', 'US ft' or 'ft' (or the unit's own name)."""
    u = crs_unit_m(crs)
    if abs(u - 1.0) < 1e-12:
        return "m"
    if abs(u - US_FOOT_M) < 1e-12:
        return "US ft"
    if abs(u - 0.3048) < 1e-12:
        return "ft"
    return str(_crs(normalise_crs(crs)).axis_info[0].unit_name)


@functools.lru_cache(maxsize=64)
def _transformer(src: str, dst: str) -> Any:
    from pyproj import Transformer

    return Transformer.from_crs(src, dst, always_xy=True)


# --------------------------------------------------------------------------------- transform
@dataclass(frozen=True)
class Georeference:
    """A fitted similarity transform of a job's local metres onto a projected system."""

    crs: str  # "EPSG:NNNN"
    rotation_deg: float  # counter-clockwise, local x axis -> easting axis
    scale: float  # dimensionless; 1.0 unless fitted
    easting0: float  # system units
    northing0: float
    residuals_m: tuple[float, ...] = ()
    scale_fitted: bool = False
    points: tuple[ControlPoint, ...] = ()

    @property
    def unit_m(self) -> float:
        return crs_unit_m(self.crs)

    @property
    def unit_name(self) -> str:
        return crs_unit_name(self.crs)

    @property
    def crs_name(self) -> str:
        return crs_name(self.crs)

    @property
    def max_residual_m(self) -> float:
        return max(self.residuals_m, default=0.0)

    def warnings(self) -> list[str]:
        """One line per control point whose residual is over RESIDUAL_WARN_M."""
        return [
            f"control point {i + 1}: residual {r:.3f} m is over {RESIDUAL_WARN_M:.2f} m "
            "(check its coordinates and the coordinate system)"
            for i, r in enumerate(self.residuals_m)
            if r > RESIDUAL_WARN_M
        ]

    def _matrix(self) -> np.ndarray:
        """2x2 matrix mapping local metres to system units (rotation, scale, unit)."""
        t = math.radians(self.rotation_deg)
        k = self.scale / self.unit_m
        return k * np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])

    def to_crs(self, x_m: Any, y_m: Any) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x_m, dtype=np.float64)
        y = np.asarray(y_m, dtype=np.float64)
        a = self._matrix()
        return (
            self.easting0 + a[0, 0] * x + a[0, 1] * y,
            self.northing0 + a[1, 0] * x + a[1, 1] * y,
        )

    def to_local(self, e: Any, n: Any) -> tuple[np.ndarray, np.ndarray]:
        de = np.asarray(e, dtype=np.float64) - self.easting0
        dn = np.asarray(n, dtype=np.float64) - self.northing0
        inv = np.linalg.inv(self._matrix())
        return inv[0, 0] * de + inv[0, 1] * dn, inv[1, 0] * de + inv[1, 1] * dn

    def to_lonlat(self, x_m: Any, y_m: Any) -> tuple[np.ndarray, np.ndarray]:
        """WGS84 longitude, latitude (degrees) of local points."""
        e, n = self.to_crs(x_m, y_m)
        lon, lat = _transformer(self.crs, "EPSG:4326").transform(e, n)
        return np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)

    def from_lonlat(self, lon: Any, lat: Any) -> tuple[np.ndarray, np.ndarray]:
        e, n = _transformer("EPSG:4326", self.crs).transform(
            np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)
        )
        return self.to_local(e, n)

    def grid_bearing(self, heading_deg: Any) -> np.ndarray:
        """Roller heading (degrees counter-clockwise from the first forward, +y) -> bearing,
        degrees clockwise from grid north."""
        # forward +y maps to the direction rotation_deg + 90 counter-clockwise from east
        ccw_from_east = self.rotation_deg + 90.0 + np.asarray(heading_deg, dtype=np.float64)
        return np.mod(90.0 - ccw_from_east, 360.0)

    def north_in_local(self) -> tuple[float, float]:
        """Unit vector (x, y) of grid north in the local frame (for the map's arrow)."""
        t = math.radians(self.rotation_deg)
        # local = R^T @ (0, 1)
        return math.sin(t), math.cos(t)

    # ---- storage
    def to_dict(self) -> dict:
        return {
            "crs": self.crs,
            "rotation_deg": self.rotation_deg,
            "scale": self.scale,
            "easting0": self.easting0,
            "northing0": self.northing0,
            "residuals_m": list(self.residuals_m),
            "scale_fitted": self.scale_fitted,
            "points": [[p.x_m, p.y_m, p.easting, p.northing] for p in self.points],
        }

    @classmethod
    def from_dict(cls, d: Any) -> Georeference:
        if not isinstance(d, dict):
            raise GeorefError("The stored georeference is not an object.")
        missing = [
            k for k in ("crs", "rotation_deg", "scale", "easting0", "northing0") if k not in d
        ]
        if missing:
            raise GeorefError(f"The stored georeference lacks {', '.join(missing)}.")
        crs = normalise_crs(d["crs"])
        _crs(crs)

        def num(key: str, value: Any) -> float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise GeorefError(f"The stored georeference's {key} is not a number ({value!r}).")
            if not math.isfinite(value):
                raise GeorefError(f"The stored georeference's {key} is not finite.")
            return float(value)

        scale = num("scale", d["scale"])
        if scale <= 0:
            raise GeorefError(f"The stored georeference's scale must be positive (got {scale}).")
        residuals = d.get("residuals_m", [])
        if not isinstance(residuals, list | tuple):
            raise GeorefError("The stored georeference's residuals_m is not a list.")
        points = d.get("points", [])
        if not isinstance(points, list | tuple) or any(
            not isinstance(p, list | tuple) or len(p) != 4 for p in points
        ):
            raise GeorefError("The stored georeference's points must be [x, y, E, N] lists.")
        return cls(
            crs=crs,
            rotation_deg=num("rotation_deg", d["rotation_deg"]),
            scale=scale,
            easting0=num("easting0", d["easting0"]),
            northing0=num("northing0", d["northing0"]),
            residuals_m=tuple(num("residual", r) for r in residuals),
            scale_fitted=bool(d.get("scale_fitted", False)),
            points=tuple(ControlPoint(*(num("point", v) for v in p)) for p in points),
        )

    def describe(self) -> str:
        """One line for reports: system, rotation, scale and the worst residual."""
        return (
            f"{self.crs} {self.crs_name}; rotation {self.rotation_deg:.3f} deg, "
            f"scale {self.scale:.6f}{' (fitted)' if self.scale_fitted else ' (fixed)'}; "
            f"{len(self.residuals_m)} control points, max residual {self.max_residual_m:.3f} m"
        )


def fit_georeference(
    points: Sequence[ControlPoint], crs: str, fit_scale: bool = False
) -> Georeference:
    """Least-squares similarity transform through the control points (see module docstring)."""
    crs = normalise_crs(crs)
    unit = crs_unit_m(crs)  # raises GeorefError for unknown codes
    pts = list(points)
    if len(pts) < 2:
        raise GeorefError(
            f"A georeference needs at least two control points (got {len(pts)}): give the "
            "local x, y and the easting, northing of two or more surveyed marks."
        )
    arr = np.array([[p.x_m, p.y_m, p.easting, p.northing] for p in pts], dtype=np.float64)
    if not np.isfinite(arr).all():
        raise GeorefError("Every control point needs four finite numbers: x, y, easting, northing.")
    local = arr[:, :2]
    grid_m = arr[:, 2:] * unit
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            for what, xy in (("local positions", local), ("eastings/northings", grid_m)):
                if float(np.hypot(*(xy[i] - xy[j]))) < MIN_SEPARATION_M:
                    raise GeorefError(
                        f"Control points {i + 1} and {j + 1} have the same {what}: "
                        "coincident points fix no direction. Use marks some metres apart."
                    )
    lc = local.mean(axis=0)
    gc = grid_m.mean(axis=0)
    p = local - lc
    q = grid_m - gc
    a = float(np.sum(p[:, 0] * q[:, 0] + p[:, 1] * q[:, 1]))
    b = float(np.sum(p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]))
    theta = math.atan2(b, a)
    scale = math.hypot(a, b) / float(np.sum(p * p)) if fit_scale else 1.0
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    shift_m = gc - scale * rot @ lc
    fitted_m = (scale * (rot @ local.T)).T + shift_m
    residuals = tuple(float(r) for r in np.hypot(*(fitted_m - grid_m).T))
    return Georeference(
        crs=crs,
        rotation_deg=math.degrees(theta),
        scale=scale,
        easting0=float(shift_m[0] / unit),
        northing0=float(shift_m[1] / unit),
        residuals_m=residuals,
        scale_fitted=fit_scale,
        points=tuple(ControlPoint(*map(float, row)) for row in arr),
    )


def parse_point(text: str) -> ControlPoint:
    """'X_M,Y_M,E,N' -> ControlPoint (the CLI's --point)."""
    parts = [s.strip() for s in str(text).split(",")]
    try:
        values = [float(s) for s in parts]
    except ValueError:
        values = []
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise GeorefError(
            f"A control point is four numbers X_M,Y_M,EASTING,NORTHING (got {text!r})."
        )
    return ControlPoint(*values)


# --------------------------------------------------------------------------------- picker list
_US_STATES = (
    "Alabama",
    "Alaska",
    "Arizona",
    "Arkansas",
    "California",
    "Colorado",
    "Connecticut",
    "Delaware",
    "Florida",
    "Georgia",
    "Hawaii",
    "Idaho",
    "Illinois",
    "Indiana",
    "Iowa",
    "Kansas",
    "Kentucky",
    "Louisiana",
    "Maine",
    "Maryland",
    "Massachusetts",
    "Michigan",
    "Minnesota",
    "Mississippi",
    "Missouri",
    "Montana",
    "Nebraska",
    "Nevada",
    "New Hampshire",
    "New Jersey",
    "New Mexico",
    "New York",
    "North Carolina",
    "North Dakota",
    "Ohio",
    "Oklahoma",
    "Oregon",
    "Pennsylvania",
    "Rhode Island",
    "South Carolina",
    "South Dakota",
    "Tennessee",
    "Texas",
    "Utah",
    "Vermont",
    "Virginia",
    "Washington",
    "West Virginia",
    "Wisconsin",
    "Wyoming",
    "Puerto Rico",
)
# county / regional systems and national projections that are not State Plane zones
_NOT_STATE_PLANE = re.compile(
    r"WISCRS|InGCS|IaRCS|BLM|Conus|Albers|GIC|LCC|Lambert|Teale|RCS|KS |MnDOT|LDP|Oregon .+ zone"
    r"|Michigan (GeoRef|Oblique)|Great Lakes|Texas (Centric|State Mapping)"
)
_STATE_PLANE_RE = re.compile(
    r"^NAD83(\((HARN|NSRS2007|2011|CORS96)\))? / ("
    + "|".join(re.escape(s) for s in _US_STATES)
    + r")\b"
)
_UTM_RE = re.compile(
    r"^(WGS 84|NAD83(\([^)]+\))?|ETRS89|SIRGAS 2000|NAD83\(CSRS\)(v\d)?) / UTM zone \d+[NS]?\b"
)


def _unit_of_name(name: str) -> str:
    if "(ftUS)" in name:
        return "US ft"
    if "(ft)" in name or "(IFT)" in name:
        return "ft"
    return "m"


@functools.lru_cache(maxsize=4)
def list_projected_crs(kind: str | None = None) -> list[tuple[str, str]]:
    """(code, name) of State Plane (NAD83 datums) and UTM systems, in metres and feet.

    kind: None (both), "state-plane" or "utm". The names say the unit ("(ftUS)" for US survey
    feet); a system's exact unit is `crs_unit_m(code)`.
    """
    if kind not in (None, "state-plane", "utm"):
        raise GeorefError(f"kind must be 'state-plane', 'utm' or None (got {kind!r}).")
    from pyproj.database import query_crs_info
    from pyproj.enums import PJType

    out: list[tuple[str, str]] = []
    for info in query_crs_info(
        auth_name="EPSG", pj_types=PJType.PROJECTED_CRS, allow_deprecated=False
    ):
        name = info.name
        is_utm = bool(_UTM_RE.match(name))
        is_sp = (
            not is_utm
            and "UTM" not in name
            and bool(_STATE_PLANE_RE.match(name))
            and not _NOT_STATE_PLANE.search(name)
        )
        if (kind in (None, "utm") and is_utm) or (kind in (None, "state-plane") and is_sp):
            out.append((f"EPSG:{info.code}", name))
    out.sort(key=lambda item: (item[1], int(item[0].split(":")[1])))
    return out
