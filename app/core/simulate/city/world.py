"""The street world's pieces: roads in their own frame, solid objects, the world container and raster helpers."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from app.core.simulate.city.spec import (
    MAP_RES_M,
    ROAD_B_LENGTH_M,
    ROAD_C,
    SIDEWALK_R,
    TURN_RADIUS_M,
    CityLook,
)


# ===================================================================== world
@dataclass(frozen=True)
class Road:
    """A straight road: its lane centre line is x = centre (axis 'y') or y = centre (axis 'x'),
    driven towards +axis; it runs from a0 to a1 along its axis."""

    axis: str
    centre: float
    a0: float
    a1: float
    surface: str
    marks: tuple[float, float]  # along-range of the lane lines
    zebra_at: tuple[float, ...] = ()
    stop_at: tuple[float, ...] = ()

    def local(self, gx: np.ndarray, gy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(along, across-to-the-right) coordinates of ground points."""
        if self.axis == "y":
            return gy, gx - self.centre
        return gx, self.centre - gy

    def world(self, a: float, c: float) -> tuple[float, float]:
        if self.axis == "y":
            return self.centre + c, a
        return a, self.centre - c

    def rect(self, c0: float, c1: float, a0=None, a1=None) -> tuple[float, float, float, float]:
        """World (x0, x1, y0, y1) of a band of the road."""
        a0 = self.a0 if a0 is None else a0
        a1 = self.a1 if a1 is None else a1
        xa, ya = self.world(a0, c0)
        xb, yb = self.world(a1, c1)
        return min(xa, xb), max(xa, xb), min(ya, yb), max(ya, yb)

    def normal_right(self) -> tuple[float, float]:
        return (1.0, 0.0) if self.axis == "y" else (0.0, -1.0)


@dataclass
class Solid:
    """An object to draw: a box (buildings, poles, cars) or a tree crown sprite."""

    kind: str  # box | tree
    x0: float = 0.0
    x1: float = 0.0
    y0: float = 0.0
    y1: float = 0.0
    z0: float = 0.0
    z1: float = 0.0
    value: float = 0.0
    textures: tuple | None = None  # (x-facing pyramid, y-facing pyramid) for buildings
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    sprite: int = 0
    # parts of one object (a car's body, cabin, underside) are ordered by the anchor's
    # distance, then drawn bottom to top by layer (the cabin over the body's roof)
    anchor: Solid | None = None
    layer: int = 0

    def nearest_distance(self, px: float, py: float) -> float:
        if self.anchor is not None:
            return self.anchor.nearest_distance(px, py)
        if self.kind == "tree":
            return math.hypot(self.centre[0] - px, self.centre[1] - py) - self.radius
        dx = max(self.x0 - px, 0.0, px - self.x1)
        dy = max(self.y0 - py, 0.0, py - self.y1)
        return math.hypot(dx, dy)


@dataclass
class CityWorld:
    look: CityLook
    roads: list[Road]
    x0: float
    y0: float
    raster: list[np.ndarray]  # levels of the (rows, cols, 4) uint8 world raster
    zone: np.ndarray  # (rows, cols) uint8: 0 off road, 1 road, 2 sidewalk (raised)
    grain: list[np.ndarray]
    cracks: list[np.ndarray]
    solids: list[Solid]
    sprites: list[tuple[np.ndarray, np.ndarray]]  # tree crowns: (value, alpha)
    sky: np.ndarray  # panorama at infinity: rows = elevation, columns = azimuth
    sky_el0: float  # elevation of the top row (rad)
    sky_res: float  # radians per panorama pixel
    sun_dir: np.ndarray  # unit vector towards the sun
    lamps: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


def _roads(spec_surfaces: tuple[str, str, str]) -> list[Road]:
    r = TURN_RADIUS_M
    l2 = ROAD_B_LENGTH_M
    xc = 2 * r + l2
    a = Road("y", 0.0, -220.0, r - ROAD_C[0], spec_surfaces[0], (-220.0, -11.0), (-9.0,), (-4.0,))
    b = Road(
        "x",
        r,
        -60.0,
        xc + ROAD_C[1],
        spec_surfaces[1],
        (SIDEWALK_R[1] + 1.0, r + l2 - 11.0),
        (r + l2 - 9.0,),
        (r + l2 - 4.0,),
    )
    c = Road("y", xc, r - ROAD_C[1], 2 * r + 260.0, spec_surfaces[2], (r + 12.0, 2 * r + 260.0))
    return [a, b, c]


def _to_px(world: tuple[float, float], x0: float, y0: float) -> tuple[float, float]:
    return (world[0] - x0) / MAP_RES_M, (world[1] - y0) / MAP_RES_M


def _fill_rect(img, rect, value, x0, y0):
    xa, xb, ya, yb = rect
    c0 = max(0, int(round((xa - x0) / MAP_RES_M)))
    c1 = min(img.shape[1], int(round((xb - x0) / MAP_RES_M)))
    r0 = max(0, int(round((ya - y0) / MAP_RES_M)))
    r1 = min(img.shape[0], int(round((yb - y0) / MAP_RES_M)))
    if c1 > c0 and r1 > r0:
        img[r0:r1, c0:c1] = value


def _poly_px(points, x0, y0) -> np.ndarray:
    pts = [
        (int(round((x - x0) / MAP_RES_M * 16)), int(round((y - y0) / MAP_RES_M * 16)))
        for x, y in points
    ]
    return np.array(pts, np.int32)
