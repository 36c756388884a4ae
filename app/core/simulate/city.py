"""Street scenes seen by a car-like camera: to test the tracker on what real roads show.

A camera 1.65 m high, nearly level (1 degree down), 1226x370 pixels, fx = fy = 707, 10 frames
per second (the geometry of a car's dashboard camera). The route: a straight along road A, a
90-degree right turn onto road B, a straight, a 90-degree left turn onto road C and a last
straight; a car drives it at up to 10 m/s and turns at 30 deg/s, a roller variant at 3-12 km/h.

The world (all world-fixed, deterministic for a seed), in world metres (x right, y along road
A, z up):
- the ground: road surfaces with a 10 cm raster (albedo with patches, sealed cracks, stains,
  low-texture stretches of fresh asphalt; the sunlit share with the shadows of buildings,
  trees, poles and parked cars; pools of street light at night), a periodic 1 cm aggregate
  grain and a 2 cm crack tile (hairline cracks, potholes, manhole covers), and analytic,
  anti-aliased paint: lane lines, dashed centre lines, parking bays, stop lines, zebra
  crossings (repeated stripes). Kerbs are real 12 cm steps (sidewalk tops are raised, the
  kerb faces are seen);
- objects on the ground: buildings 10-60 m away with window grids (repeated patterns),
  street trees (close, with parallax), lamp posts, parked cars (off the road plane) and, with
  moving objects, oncoming traffic;
- the sky at infinity: gradient, clouds and a far skyline (truly distant features);
- a visible-light sensor: blur, vignetting, exposure drift, noise; at night headlights light
  a fixed patch of the image (an image-fixed brightness pattern).

Truth (metrics.Trajectory) in the homography frame of DESIGN.md: the picked rectangle is the
car's lane on road A (its centre dashed line and its edge line), so y runs along road A; the
origin is the camera's foot point at frame 0; heading CCW from +y (the car starts a little
off the lane direction: the start yaw). The truth's pitch/roll columns hold the body's pitch
under acceleration and roll in the turns (plus any vibration).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from app.core.camera import CameraModel
from app.core.evaluation.metrics import Trajectory
from app.core.simulate.common import (
    RENDERER_VERSION,
    SimulationError,
    check_yaws,
    jitter,
    seeded_start_yaw,
)
from app.core.simulate.render import Pose, camera_rotation
from app.core.simulate.textures import periodic_noise, smooth_noise

MAP_RES_M = 0.1  # the world raster (albedo, texture amplitude, sunlit, street light)
GRAIN_RES_M = 0.01
GRAIN_SIZE = 1024
CRACK_RES_M = 0.02
CRACK_SIZE = 2048
FACADE_RES_M = 0.05
KERB_M = 0.12
TURN_RADIUS_M = 9.5  # both turns: 30 deg/s at 5 m/s
ROAD_B_LENGTH_M = 100.0  # the straight between the turns (fixes where road C is)
MAX_LEAD_M = 120.0  # the longest straight before the first turn ...
MAX_TAIL_M = 100.0  # ... and after the second
NEAR_M = 0.5  # near clipping plane of objects
FAR_M = 3000.0

# cross-section of every road, c = metres to the right of the driving lane's centre line
ROAD_C = (-5.5, 4.2)  # road surface (kerb to kerb, with the parking lane on the right)
SIDEWALK_R = (4.2, 7.4)
SIDEWALK_L = (-8.7, -5.5)
LANE_HALF_M = 1.75  # the picked lane: its centre line (left) and edge line (right)


@dataclass(frozen=True)
class CityLook:
    """Lighting and surface brightness (grey counts under full light) of a street scene."""

    name: str
    sun: float  # direct light share (0: overcast or night)
    ambient: float  # light in the shade
    sun_azimuth_deg: float  # direction to the sun, clockwise from +y
    sun_elevation_deg: float
    sky_top: float
    sky_horizon: float
    clouds: float
    asphalt: float
    sidewalk: float
    verge: float
    kerb: float
    marking: float
    grain: float  # aggregate texture amplitude
    crack: float
    patch: float
    building: tuple[float, float]
    window: tuple[float, float]
    tree: float
    car: tuple[float, float]
    street_lights: float  # added light under the lamps (share of full light)
    headlights: float
    lamp: float  # brightness of the lamp heads
    noise: float
    exposure_drift: float


LOOKS = {
    "sunny": CityLook(
        "sunny",
        0.62,
        0.38,
        215.0,
        38.0,
        150.0,
        205.0,
        14.0,
        128.0,
        165.0,
        105.0,
        175.0,
        225.0,
        13.0,
        -30.0,
        18.0,
        (110.0, 215.0),
        (45.0, 140.0),
        80.0,
        (40.0, 230.0),
        0.0,
        0.0,
        120.0,
        1.8,
        0.06,
    ),
    "overcast": CityLook(
        "overcast",
        0.0,
        0.92,
        0.0,
        60.0,
        185.0,
        215.0,
        8.0,
        118.0,
        150.0,
        98.0,
        140.0,
        200.0,
        8.0,
        -22.0,
        11.0,
        (100.0, 185.0),
        (55.0, 120.0),
        72.0,
        (45.0, 200.0),
        0.0,
        0.0,
        110.0,
        2.2,
        0.04,
    ),
    "dusk": CityLook(
        "dusk",
        0.55,
        0.32,
        110.0,
        9.0,
        95.0,
        190.0,
        10.0,
        120.0,
        150.0,
        95.0,
        150.0,
        205.0,
        10.0,
        -26.0,
        14.0,
        (90.0, 190.0),
        (40.0, 170.0),
        60.0,
        (40.0, 210.0),
        0.15,
        0.0,
        200.0,
        2.6,
        0.08,
    ),
    "night": CityLook(
        "night",
        0.0,
        0.10,
        0.0,
        -30.0,
        12.0,
        32.0,
        0.0,
        120.0,
        140.0,
        90.0,
        140.0,
        210.0,
        9.0,
        -30.0,
        12.0,
        (60.0, 110.0),
        (20.0, 200.0),
        40.0,
        (30.0, 150.0),
        0.85,
        1.1,
        250.0,
        3.5,
        0.03,
    ),
}

# asphalt kinds: grain amplitude factor, cracks (share of the crack tile), patches per 100 m
SURFACES = {
    "worn": (1.0, 1.0, 6.0),
    "coarse": (1.7, 0.5, 2.0),
    "fresh": (0.25, 0.05, 0.0),  # fresh, smooth asphalt: low texture
    "concrete": (0.7, 0.3, 1.0),  # with transverse joints every 5 m (a repeated pattern)
}


@dataclass(frozen=True)
class CitySpec:
    name: str
    description: str
    look: str = "sunny"
    surfaces: tuple[str, str, str] = ("worn", "coarse", "worn")  # roads A, B, C
    world_seed: int = 1
    lead_m: float = 120.0  # straight on road A before the first turn
    tail_m: float = 100.0  # straight on road C after the second turn
    speeds_m_s: tuple[float, float, float] = (10.0, 8.5, 10.0)  # on the three straights
    turn_speed_m_s: float = TURN_RADIUS_M * math.radians(30.0)
    accel_m_s2: float = 2.0
    decel_m_s2: float = 2.5
    start_still_s: float = 1.0
    end_still_s: float = 1.0
    fps: float = 10.0
    image_size: tuple[int, int] = (1226, 370)
    fx_px: float = 707.0
    camera_height_m: float = 1.65
    tilt_deg: float = 1.0
    body_pitch_deg_per_m_s2: float = 0.12  # the body dives when braking
    body_roll_deg_per_m_s2: float = 0.10  # and leans out of a turn
    start_yaw_deg: float | None = None
    mount_yaw_deg: float = 0.0
    roller_width_m: float = 1.8
    required_passes: int = 1
    d2_m: float = 8.0
    d3_m: float = 10.0
    kind: str = "city"


CITY_SCENARIOS: dict[str, CitySpec] = {
    s.name: s
    for s in (
        CitySpec(
            "city-car",
            "Street, car-like camera (1.65 m, 1226x370, 10 frames/s), sunny with hard "
            "shadows: up to 10 m/s, two 90-degree turns at 30 deg/s, 350 m",
        ),
        CitySpec(
            "city-roller",
            "The city-car street at roller speeds (3-12 km/h, turns at 5 deg/s), same camera",
            lead_m=50.0,
            tail_m=40.0,
            speeds_m_s=(12.0 / 3.6, 8.0 / 3.6, 10.0 / 3.6),
            turn_speed_m_s=3.0 / 3.6,
            accel_m_s2=0.5,
            decel_m_s2=0.6,
        ),
        CitySpec(
            "city-car-overcast",
            "Another street under an overcast sky (no shadows, low contrast), coarse and "
            "fresh low-texture asphalt and concrete slabs; car speeds and turns",
            look="overcast",
            surfaces=("coarse", "fresh", "concrete"),
            world_seed=2,
            speeds_m_s=(9.0, 10.0, 8.0),
        ),
        CitySpec(
            "city-car-dusk",
            "A third street at dusk: low sun, long shadows, lamps on, fresh asphalt; car "
            "speeds and turns",
            look="dusk",
            surfaces=("fresh", "worn", "coarse"),
            world_seed=3,
        ),
        CitySpec(
            "city-car-night",
            "A fourth street at night: headlights and street lights only; car speeds and turns",
            look="night",
            surfaces=("worn", "concrete", "fresh"),
            world_seed=4,
            speeds_m_s=(9.0, 9.0, 9.0),
        ),
    )
}


# ===================================================================== route (truth)
def _route_samples(spec: CitySpec, yaw_deg: float, ds: float = 0.05):
    """Fine samples of the route in world metres: x, y, heading (deg), speed limit (m/s)."""
    r = TURN_RADIUS_M
    parts_x: list[np.ndarray] = []
    parts_y: list[np.ndarray] = []
    parts_h: list[np.ndarray] = []
    parts_v: list[np.ndarray] = []

    def add(x, y, h, v):
        parts_x.append(np.asarray(x, float))
        parts_y.append(np.asarray(y, float))
        parts_h.append(np.asarray(h, float))
        parts_v.append(np.full(len(np.atleast_1d(x)), float(v)))

    # straight 1 along +y from (0, -lead) to (0, 0); the start yaw steered back within 20 m
    lead = spec.lead_m
    y = np.arange(0.0, lead, ds) - lead
    d = y + lead
    length = min(20.0, 0.5 * lead)
    dc = np.clip(d, 0.0, length)
    k = math.tan(math.radians(yaw_deg))
    x = -k * dc * (1.0 - dc / length) ** 3
    slope = np.where(d < length, -k * (1.0 - dc / length) ** 2 * (1.0 - 4.0 * dc / length), 0.0)
    add(x, y, -np.degrees(np.arctan(slope)), spec.speeds_m_s[0])
    # right turn about (r, 0): from angle pi down to pi/2
    n = max(8, int(0.5 * math.pi * r / ds))
    th = np.linspace(math.pi, 0.5 * math.pi, n, endpoint=False)
    add(r + r * np.cos(th), r * np.sin(th), np.degrees(th - math.pi), spec.turn_speed_m_s)
    # straight 2 along +x at y = r
    xs = np.arange(0.0, ROAD_B_LENGTH_M, ds) + r
    add(xs, np.full_like(xs, r), np.full_like(xs, -90.0), spec.speeds_m_s[1])
    # left turn about (r + L2, 2r): from angle -pi/2 up to 0
    ph = np.linspace(-0.5 * math.pi, 0.0, n, endpoint=False)
    cx = r + ROAD_B_LENGTH_M
    add(cx + r * np.cos(ph), 2 * r + r * np.sin(ph), np.degrees(ph), spec.turn_speed_m_s)
    # straight 3 along +y
    ys = np.arange(0.0, spec.tail_m + ds / 2, ds) + 2 * r
    add(np.full_like(ys, cx + r), ys, np.zeros_like(ys), spec.speeds_m_s[2])
    return (
        np.concatenate(parts_x),
        np.concatenate(parts_y),
        np.concatenate(parts_h),
        np.concatenate(parts_v),
    )


def _speed_profile(s: np.ndarray, limit: np.ndarray, accel: float, decel: float) -> np.ndarray:
    """Speed along the path: the limit, reached and left with bounded acceleration."""
    v = limit.copy()
    ds = np.diff(s)
    v[0] = 0.0
    for i in range(1, len(v)):
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * accel * ds[i - 1]))
    v[-1] = 0.0
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * decel * ds[i]))
    return v


def city_trajectory(spec: CitySpec, yaw_deg: float) -> tuple[Trajectory, tuple[float, float]]:
    """The true trajectory (homography frame: origin at the start) and the start's world
    position; extras: speed, acceleration, yaw rate, pass, direction."""
    wx, wy, wh, lim = _route_samples(spec, yaw_deg)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(wx), np.diff(wy)))])
    v = _speed_profile(s, lim, spec.accel_m_s2, spec.decel_m_s2)
    vm = 0.5 * (v[1:] + v[:-1])
    dt = np.diff(s) / np.maximum(vm, 1e-3)
    t_move = np.concatenate([[0.0], np.cumsum(dt)])
    t_path = t_move + spec.start_still_s
    duration = float(t_path[-1]) + spec.end_still_s
    n = int(math.floor(duration * spec.fps)) + 1
    times = np.arange(n) / spec.fps
    sf = np.interp(times, t_path, s)
    x = np.interp(sf, s, wx)
    y = np.interp(sf, s, wy)
    h = np.interp(sf, s, wh)
    speed = np.interp(times, t_path, v, left=0.0, right=0.0)
    accel = np.gradient(speed, times) if n > 2 else np.zeros(n)
    yaw_rate = np.gradient(h, times) if n > 2 else np.zeros(n)
    moving = speed > 1e-6
    start = (float(x[0]), float(y[0]))
    truth = Trajectory(
        np.arange(n),
        times,
        x - start[0],
        y - start[1],
        h,
        {
            "speed_m_s": speed,
            "accel_m_s2": accel,
            "yaw_rate_deg_s": yaw_rate,
            "pass": np.where(times >= spec.start_still_s, 1, 0).astype(np.int64),
            "direction": moving.astype(np.int64),
        },
    )
    return truth, start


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


def _facade(
    width_m: float, height_m: float, rng: np.random.Generator, look: CityLook
) -> np.ndarray:
    """A building face (uint8, rows from the top): wall, floors of windows, a ground floor."""
    w = max(8, int(round(width_m / FACADE_RES_M)))
    h = max(8, int(round(height_m / FACADE_RES_M)))
    base = rng.uniform(*look.building)
    img = np.full((h, w), base, np.float32)
    img += smooth_noise((h, w), rng, 40.0) * 6.0
    img += rng.standard_normal((h, w)).astype(np.float32) * rng.uniform(2.0, 7.0)
    if rng.random() < 0.4:  # brick courses
        rows = np.arange(h)
        img[(rows % 2) == 0] -= 4.0
    floor_h = rng.uniform(2.9, 3.6) / FACADE_RES_M
    win_w = rng.uniform(0.9, 1.6) / FACADE_RES_M
    win_h = rng.uniform(1.2, 1.7) / FACADE_RES_M
    pitch = rng.uniform(2.3, 3.6) / FACADE_RES_M
    cols = max(1, int((w - pitch * 0.4) // pitch))
    margin = (w - cols * pitch) / 2.0
    floors = max(1, int(h // floor_h))
    lo, hi = look.window
    for f in range(floors):
        top = h - (f + 1) * floor_h + 0.35 * floor_h
        if top < 2:
            continue
        ground = f == 0
        for c in range(cols):
            left = margin + c * pitch + 0.5 * (pitch - win_w)
            ww = win_w * (1.8 if ground and rng.random() < 0.5 else 1.0)
            hh = win_h * (1.4 if ground else 1.0)
            value = rng.uniform(lo, hi)
            x0, x1 = int(left), int(min(w - 1, left + ww))
            y0, y1 = int(top), int(min(h - 1, top + hh))
            if x1 - x0 < 2 or y1 - y0 < 2:
                continue
            img[y0 - 1 : y1 + 1, x0 - 1 : x1 + 1] = base + 25.0  # frame
            img[y0:y1, x0:x1] = value + rng.standard_normal() * 3.0
            if rng.random() < 0.5:  # a sash bar
                xm = (x0 + x1) // 2
                img[y0:y1, xm : xm + 1] = base + 15.0
    img[:2] = base - 20.0  # the roof edge
    return np.clip(img, 0, 255).astype(np.uint8)


def _pyramid(img: np.ndarray, levels: int = 5) -> list[np.ndarray]:
    out = [img]
    for _ in range(levels):
        h, w = out[-1].shape[:2]
        if h < 4 or w < 4:
            break
        out.append(
            cv2.resize(out[-1], (max(1, w // 2), max(1, h // 2)), interpolation=cv2.INTER_AREA)
        )
    return out


def _tree_sprites(rng: np.random.Generator, look: CityLook, n: int = 4):
    out = []
    size = 96
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    rr = np.hypot(xx - size / 2 + 0.5, yy - size / 2 + 0.5) / (size / 2)
    for _ in range(n):
        edge = (
            smooth_noise((size, size), rng, 6.0) * 0.12
            + smooth_noise((size, size), rng, 2.0) * 0.08
        )
        alpha = np.clip((1.0 - rr + edge) * 6.0, 0.0, 1.0).astype(np.float32)
        leaves = (
            smooth_noise((size, size), rng, 2.5) * 12.0 + smooth_noise((size, size), rng, 9.0) * 8.0
        )
        lit = (1.0 - (yy / size)) * 18.0 * (look.sun > 0)
        value = np.clip(look.tree + leaves + lit, 0, 255).astype(np.float32)
        out.append((value, alpha))
    return out


def _sky(look: CityLook, rng: np.random.Generator):
    """A panorama at infinity: elevation -4..36 degrees, 0.1 degree per pixel."""
    res = math.radians(0.1)
    el_top = math.radians(36.0)
    h, w = 400, 3600
    el = el_top - (np.arange(h) + 0.5) * res
    grad = look.sky_horizon + (look.sky_top - look.sky_horizon) * np.clip(el / el_top, 0, 1) ** 0.7
    img = np.repeat(grad[:, None], w, axis=1).astype(np.float32)
    if look.clouds > 0:
        clouds = smooth_noise((h, w), rng, 60.0) * 0.7 + smooth_noise((h, w), rng, 15.0) * 0.3
        img += (look.clouds * np.clip(clouds, -1.5, 2.5)).astype(np.float32) * (el > 0)[:, None]
    # a far skyline (hills, towers, masts): features at infinity
    prof = smooth_noise((1, w), rng, 300.0)[0] * 0.6 + 1.2
    for _ in range(28):
        c = int(rng.integers(0, w))
        width = int(rng.integers(6, 40))
        prof[c : c + width] += rng.uniform(1.0, 5.0)
    top_rows = (el_top - np.radians(prof)) / res
    rows = np.arange(h)[:, None]
    hill = rows >= top_rows[None, :]
    far = look.sky_horizon * 0.8 + 8.0 * np.sin(np.arange(w) * 0.21)[None, :] * (look.sun > 0)
    img = np.where(hill, far, img).astype(np.float32)
    if look.name == "night":  # distant lit windows
        for _ in range(400):
            r = int(rng.integers(int((el_top - math.radians(3.0)) / res), h))
            c = int(rng.integers(0, w))
            if hill[r, c]:
                img[r, c] = rng.uniform(90, 200)
    return img, el_top, res


def build_city(
    spec: CitySpec, seed: int, start_world: tuple[float, float], moving: bool
) -> CityWorld:
    rng = np.random.default_rng([spec.world_seed, seed, 3131])
    look = LOOKS[spec.look]
    roads = _roads(spec.surfaces)
    x0, x1 = -45.0, 2 * TURN_RADIUS_M + ROAD_B_LENGTH_M + 50.0
    # the extent covers the longest route, so that the same world seed builds the same street
    # whatever the lead and tail (city-roller drives the city-car street)
    y0, y1 = -MAX_LEAD_M - 20.0, 2 * TURN_RADIUS_M + MAX_TAIL_M + 130.0
    cols = int(round((x1 - x0) / MAP_RES_M))
    rows = int(round((y1 - y0) / MAP_RES_M))
    zone = np.zeros((rows, cols), np.uint8)
    albedo = np.full((rows, cols), look.verge, np.float32)
    albedo += smooth_noise((rows, cols), rng, 30.0) * 8.0
    amp = np.full((rows, cols), 0.9, np.float32)
    for rd in roads:
        for band in (SIDEWALK_L, SIDEWALK_R):
            rect = rd.rect(*band)
            _fill_rect(zone, rect, 2, x0, y0)
            _fill_rect(albedo, rect, look.sidewalk, x0, y0)
            _fill_rect(amp, rect, 0.5, x0, y0)
    for rd in roads:
        rect = rd.rect(*ROAD_C)
        _fill_rect(zone, rect, 1, x0, y0)
        _fill_rect(albedo, rect, look.asphalt, x0, y0)
        gfac = SURFACES[rd.surface][0]
        _fill_rect(amp, rect, gfac, x0, y0)
    road = zone == 1
    side = zone == 2
    crack_q = np.zeros((rows, cols), np.uint8)
    # paver joints on the sidewalks (every 0.3 m: a fine repeated pattern)
    rr, cc = np.nonzero(side)
    joint = ((rr % 3) == 0) | ((cc % 3) == 0)
    albedo[rr[joint], cc[joint]] -= 14.0
    # large-scale variation of the road (wear, tyre tracks, repairs)
    albedo += road * smooth_noise((rows, cols), rng, 60.0) * 7.0
    for rd in roads:
        gfac, cfac, patches = SURFACES[rd.surface]
        _fill_rect(crack_q, rd.rect(*ROAD_C), int(round(63 * min(1.0, cfac))), x0, y0)
        length = rd.a1 - rd.a0
        for _ in range(int(patches * length / 100.0)):
            a = rng.uniform(rd.a0, rd.a1)
            c = rng.uniform(ROAD_C[0], ROAD_C[1] - 1.0)
            la, lc = rng.uniform(1.0, 8.0), rng.uniform(0.8, 3.5)
            value = look.patch * rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.2)
            rect = rd.rect(c, min(ROAD_C[1], c + lc), a, a + la)
            xa, xb, ya, yb = rect
            sl = (
                slice(max(0, int((ya - y0) / MAP_RES_M)), max(0, int((yb - y0) / MAP_RES_M))),
                slice(max(0, int((xa - x0) / MAP_RES_M)), max(0, int((xb - x0) / MAP_RES_M))),
            )
            albedo[sl] += value
            amp[sl] *= rng.uniform(0.5, 1.6)
        # sealed cracks: long dark tar lines, wavy
        for _ in range(int(cfac * length / 12.0)):
            a = rng.uniform(rd.a0, rd.a1)
            c = rng.uniform(ROAD_C[0], ROAD_C[1])
            pts = []
            ang = rng.uniform(-0.6, 0.6) + (0.0 if rng.random() < 0.6 else math.pi / 2)
            for _k in range(int(rng.integers(6, 30))):
                pts.append(rd.world(a, c))
                ang += rng.normal(0.0, 0.25)
                a += 0.5 * math.cos(ang)
                c += 0.5 * math.sin(ang)
            cv2.polylines(
                albedo, [_poly_px(pts, x0, y0)], False, look.asphalt - 45.0, 1, cv2.LINE_AA, 4
            )
        # concrete: transverse joints every 5 m across the road
        if rd.surface == "concrete":
            for a in np.arange(rd.a0, rd.a1, 5.0):
                pts = [rd.world(a, ROAD_C[0]), rd.world(a, ROAD_C[1])]
                cv2.polylines(
                    albedo, [_poly_px(pts, x0, y0)], False, look.asphalt - 40.0, 1, cv2.LINE_AA, 4
                )
    # oil stains in the lane centres
    for rd in roads:
        for _ in range(int((rd.a1 - rd.a0) / 6.0)):
            a = rng.uniform(rd.a0, rd.a1)
            c = rng.choice([0.0, -3.5]) + rng.normal(0.0, 0.3)
            px = _to_px(rd.world(a, c), x0, y0)
            cv2.ellipse(
                albedo,
                (int(px[0]), int(px[1])),
                (int(rng.integers(2, 7)), int(rng.integers(3, 12))),
                0.0 if rd.axis == "y" else 90.0,
                0,
                360,
                look.asphalt - rng.uniform(8, 25),
                -1,
                cv2.LINE_AA,
            )

    # ---- objects: buildings, trees, lamp posts, parked cars
    solids: list[Solid] = []
    footprints: list[tuple[float, float, float, float]] = []
    clear = [rd.rect(SIDEWALK_L[0] - 1.0, SIDEWALK_R[1] + 1.0) for rd in roads]

    def free(rect, margin=0.5) -> bool:
        xa, xb, ya, yb = rect
        for ca, cb, da, db in clear + footprints:
            if xa < cb + margin and xb > ca - margin and ya < db + margin and yb > da - margin:
                return False
        return True

    for rd in roads:
        for sidesign in (1.0, -1.0):
            for row_c in ((9.5, 16.0), (28.0, 45.0)):
                a = rd.a0 + rng.uniform(0, 8)
                while a < rd.a1:
                    width = rng.uniform(8.0, 24.0)
                    depth = rng.uniform(8.0, 18.0)
                    front = rng.uniform(*row_c) + (1.0 if sidesign < 0 else 0.0)
                    c0 = sidesign * front
                    c1 = sidesign * (front + depth)
                    rect = rd.rect(min(c0, c1), max(c0, c1), a, a + width)
                    if free(rect) and rng.random() < 0.85:
                        height = (
                            rng.uniform(6.0, 24.0) if row_c[0] < 20 else rng.uniform(12.0, 40.0)
                        )
                        xa, xb, ya, yb = rect
                        tex_x = _pyramid(_facade(yb - ya, height, rng, look))  # faces normal to x
                        tex_y = _pyramid(_facade(xb - xa, height, rng, look))  # faces normal to y
                        solids.append(
                            Solid("box", xa, xb, ya, yb, 0.0, height, 0.0, (tex_x, tex_y))
                        )
                        footprints.append(rect)
                    a += width + rng.uniform(1.5, 10.0)
    # street trees on the sidewalks and in the front yards, lamp posts
    lamps = []
    for rd in roads:
        for c_tree in (6.4, -7.7, 11.5, -12.0):
            a = rd.a0 + rng.uniform(0, 10)
            while a < rd.a1:
                xw, yw = rd.world(a, c_tree + rng.normal(0, 0.2))
                in_road = any(
                    q.rect(*ROAD_C)[0] - 0.5 < xw < q.rect(*ROAD_C)[1] + 0.5
                    and q.rect(*ROAD_C)[2] - 0.5 < yw < q.rect(*ROAD_C)[3] + 0.5
                    for q in roads
                )
                in_house = any(
                    fa - 1 < xw < fb + 1 and ga - 1 < yw < gb + 1 for fa, fb, ga, gb in footprints
                )
                if (
                    not in_road
                    and not in_house
                    and rng.random() < (0.75 if abs(c_tree) < 9 else 0.4)
                ):
                    radius = rng.uniform(1.6, 3.6)
                    zc = radius + rng.uniform(2.2, 4.0)
                    solids.append(
                        Solid(
                            "box",
                            xw - 0.15,
                            xw + 0.15,
                            yw - 0.15,
                            yw + 0.15,
                            0.0,
                            zc - 0.6 * radius,
                            look.tree * 0.7,
                        )
                    )
                    solids.append(
                        Solid(
                            "tree",
                            centre=(xw, yw, zc),
                            radius=radius,
                            sprite=int(rng.integers(0, 4)),
                        )
                    )
                a += rng.uniform(8.0, 15.0)
        for a in np.arange(rd.a0 + rng.uniform(0, 30), rd.a1, 30.0):
            for c_pole, arm in ((4.6, -1.4), (-5.9, 1.4)):
                xw, yw = rd.world(a + (15.0 if c_pole < 0 else 0.0), c_pole)
                in_road = any(
                    q.rect(*ROAD_C)[0] < xw < q.rect(*ROAD_C)[1]
                    and q.rect(*ROAD_C)[2] < yw < q.rect(*ROAD_C)[3]
                    for q in roads
                )
                if in_road:
                    continue
                solids.append(
                    Solid("box", xw - 0.08, xw + 0.08, yw - 0.08, yw + 0.08, 0.0, 7.0, 95.0)
                )
                hx, hy = rd.world(a + (15.0 if c_pole < 0 else 0.0), c_pole + arm)
                solids.append(
                    Solid(
                        "box",
                        min(xw, hx) - 0.1,
                        max(xw, hx) + 0.1,
                        min(yw, hy) - 0.1,
                        max(yw, hy) + 0.1,
                        6.85,
                        7.05,
                        look.lamp,
                    )
                )
                lamps.append((hx, hy))
    # parked cars in the parking lanes (not in front of junctions or crossings)
    for rd in roads:
        a = rd.marks[0] + rng.uniform(0, 5)
        while a < rd.marks[1] - 5.0:
            length = rng.uniform(4.0, 4.9)
            near_cross = any(abs(a - z) < 8.0 for z in rd.zebra_at + rd.stop_at)
            if rng.random() < 0.6 and not near_cross:
                value = rng.uniform(*look.car)
                c0, c1 = 2.15, 3.95
                xa, xb, ya, yb = rd.rect(c0, c1, a, a + length)
                body = Solid("box", xa, xb, ya, yb, 0.3, 1.0, value, layer=1)
                solids.append(body)
                if rd.axis == "y":
                    cab = (xa + 0.15, xb - 0.15, ya + 1.0, yb - 1.1)
                else:
                    cab = (xa + 1.0, xb - 1.1, ya + 0.15, yb - 0.15)
                solids.append(Solid("box", *cab, 1.0, 1.45, value * 0.55, anchor=body, layer=2))
                solids.append(
                    Solid(
                        "box",
                        xa + 0.05,
                        xb - 0.05,
                        ya + 0.05,
                        yb - 0.05,
                        0.0,
                        0.3,
                        25.0,
                        anchor=body,
                    )
                )
                footprints_car = (xa, xb, ya, yb)
                _fill_rect(albedo, footprints_car, look.asphalt * 0.35, x0, y0)
            a += length + rng.uniform(0.8, 6.0)

    # ---- light: the sun's shadows, street lights
    el = math.radians(look.sun_elevation_deg)
    az = math.radians(look.sun_azimuth_deg)
    sun_dir = np.array([math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)])
    sunlit = np.ones((rows, cols), np.float32)
    crowns = np.zeros((rows, cols), np.float32)
    if look.sun > 0 and el > 0:
        off = -sun_dir[:2] / math.tan(el)  # ground offset of the shadow per metre of height
        for sd in solids:
            if sd.kind == "tree":
                cxw, cyw, zc = sd.centre
                px = _to_px((cxw + off[0] * zc, cyw + off[1] * zc), x0, y0)
                axes = (
                    int(sd.radius / MAP_RES_M),
                    int(sd.radius / MAP_RES_M / max(0.35, math.sin(el)) * 0.8),
                )
                ang = math.degrees(math.atan2(off[1], off[0])) + 90.0
                cv2.ellipse(
                    crowns, (int(px[0]), int(px[1])), axes, ang, 0, 360, 1.0, -1, cv2.LINE_AA
                )
                continue
            base = [(sd.x0, sd.y0), (sd.x1, sd.y0), (sd.x1, sd.y1), (sd.x0, sd.y1)]
            top = [(x + off[0] * sd.z1, y + off[1] * sd.z1) for x, y in base]
            hull = cv2.convexHull(_poly_px(base + top, x0, y0))
            cv2.fillConvexPoly(sunlit, hull, 0.0, cv2.LINE_AA, 4)
        # dappled light through the crowns, soft penumbrae
        holes = np.clip(smooth_noise((rows, cols), rng, 4.0) * 0.6 - 0.2, 0.0, 1.0)
        sunlit = np.minimum(sunlit, 1.0 - crowns * (1.0 - holes))
        sunlit = cv2.GaussianBlur(sunlit, (5, 5), 1.2)
    light = np.zeros((rows, cols), np.float32)
    lamp_arr = np.asarray(lamps, float).reshape(-1, 2)
    if look.street_lights > 0 and len(lamp_arr):
        sigma = 6.0 / MAP_RES_M
        g1 = np.asarray(cv2.getGaussianKernel(int(6 * sigma) | 1, sigma), np.float64)
        blob = (g1 @ g1.T).astype(np.float32)
        blob /= blob.max()
        half = blob.shape[0] // 2
        for lx, ly in lamp_arr:
            pc, pr = _to_px((lx, ly), x0, y0)
            c0, r0 = int(pc) - half, int(pr) - half
            ca, ra = max(0, c0), max(0, r0)
            cb, rb = min(cols, c0 + blob.shape[1]), min(rows, r0 + blob.shape[0])
            if cb > ca and rb > ra:
                light[ra:rb, ca:cb] += blob[ra - r0 : rb - r0, ca - c0 : cb - c0]
        light = np.clip(light * look.street_lights, 0.0, 1.5)
    zone = (zone | (crack_q * road).astype(np.uint8) << 2).astype(np.uint8)
    # pack: albedo (counts), grain amplitude (x100), sunlit (x255), street light (x150)
    raster = np.dstack(
        [
            np.clip(albedo, 0, 255),
            np.clip(amp * 100.0, 0, 255),
            np.clip(sunlit * 255.0, 0, 255),
            np.clip(light * 150.0, 0, 255),
        ]
    ).astype(np.uint8)
    levels: list[np.ndarray] = [raster]
    for _ in range(6):
        h, w = levels[-1].shape[:2]
        half_size = (max(1, w // 2), max(1, h // 2))
        levels.append(np.asarray(cv2.resize(levels[-1], half_size, interpolation=cv2.INTER_AREA)))

    # ---- fine tiles: aggregate grain, cracks and manholes
    grain = periodic_noise(GRAIN_SIZE, rng, 0.012, 0.06, GRAIN_RES_M) * 0.8
    grain += periodic_noise(GRAIN_SIZE, rng, 0.08, 0.6, GRAIN_RES_M) * 0.45
    crack = np.zeros((CRACK_SIZE, CRACK_SIZE), np.float32)
    for _ in range(260):
        p = rng.uniform(0, CRACK_SIZE, 2)
        ang = rng.uniform(0, 2 * math.pi)
        walk: list[np.ndarray] = []
        for _k in range(int(rng.integers(10, 80))):
            walk.append(p.copy())
            ang += rng.normal(0.0, 0.35)
            p += 3.0 * np.array([math.cos(ang), math.sin(ang)])
        poly = np.round(np.array(walk) * 16).astype(np.int32) % (CRACK_SIZE * 16)
        # split where the walk wraps round the tile
        jumps = np.nonzero(np.abs(np.diff(poly, axis=0)).max(axis=1) > CRACK_SIZE * 8)[0]
        for seg in np.split(poly, jumps + 1):
            if len(seg) > 1:
                cv2.polylines(crack, [seg], False, -1.0, 1, cv2.LINE_AA, 4)
    for _ in range(25):  # potholes and ravelled spots
        ctr = (int(rng.integers(20, CRACK_SIZE - 20)), int(rng.integers(20, CRACK_SIZE - 20)))
        cv2.ellipse(
            crack,
            ctr,
            (int(rng.integers(4, 15)), int(rng.integers(4, 15))),
            float(rng.uniform(0, 180)),
            0,
            360,
            -0.8,
            -1,
            cv2.LINE_AA,
        )
    for _ in range(6):  # manhole covers (a bright ring and a ribbed lid)
        mx, my = int(rng.integers(40, CRACK_SIZE - 40)), int(rng.integers(40, CRACK_SIZE - 40))
        cv2.circle(crack, (mx, my), 16, 1.2, 2, cv2.LINE_AA)
        for k in range(-12, 13, 4):
            cv2.line(crack, (mx - 12, my + k), (mx + 12, my + k), 0.6, 1, cv2.LINE_AA)
    grain_lv = _pyramid(grain, 9)
    crack_lv = _pyramid(crack, 9)
    sky, el0, sres = _sky(look, rng)
    return CityWorld(
        look,
        roads,
        x0,
        y0,
        levels,
        zone,
        grain_lv,
        crack_lv,
        solids,
        _tree_sprites(rng, look),
        sky,
        el0,
        sres,
        sun_dir,
        lamp_arr,
    )


# ===================================================================== rendering
def _coverage(c: np.ndarray, f: np.ndarray, c0: float, c1: float) -> np.ndarray:
    """Share of a pixel footprint [c - f/2, c + f/2] inside [c0, c1]."""
    lo = np.maximum(c - 0.5 * f, c0)
    hi = np.minimum(c + 0.5 * f, c1)
    return np.clip((hi - lo) / f, 0.0, 1.0)


def _bounding_spheres(solids: list[Solid]) -> tuple[np.ndarray, np.ndarray]:
    centres = np.zeros((len(solids), 3))
    radii = np.zeros(len(solids))
    for i, sd in enumerate(solids):
        if sd.kind == "tree":
            centres[i] = sd.centre
            radii[i] = sd.radius
        else:
            centres[i] = ((sd.x0 + sd.x1) / 2, (sd.y0 + sd.y1) / 2, (sd.z0 + sd.z1) / 2)
            radii[i] = 0.5 * math.sqrt(
                (sd.x1 - sd.x0) ** 2 + (sd.y1 - sd.y0) ** 2 + (sd.z1 - sd.z0) ** 2
            )
    return centres, radii


def _paint(rd: Road, gx: np.ndarray, gy: np.ndarray, fx: np.ndarray, fy: np.ndarray):
    """Paint coverage (0..1) of one road's markings at ground points (1-D arrays)."""
    a, c = rd.local(gx, gy)
    fc, fa = (fx, fy) if rd.axis == "y" else (fy, fx)
    out = np.zeros(gx.shape, np.float32)
    m0, m1 = rd.marks
    sel = np.flatnonzero((a >= m0 - 4.0) & (a <= m1 + 4.0) & (c > -5.6) & (c < 4.3))
    if sel.size == 0:
        return out
    a, c, fc, fa = a[sel], c[sel], fc[sel], fa[sel]
    along = ((a >= m0) & (a <= m1)).astype(np.float32)
    cov = _coverage(c, fc, LANE_HALF_M - 0.07, LANE_HALF_M + 0.08)  # edge line
    cov += _coverage(c, fc, -5.31, -5.19)  # left edge line
    near = np.abs(c + LANE_HALF_M) < 0.5
    if np.any(near):
        phase = np.mod(a[near] - m0, 9.0)
        dash = _coverage(phase, fa[near], 0.0, 3.0) + _coverage(phase, fa[near], 9.0, 12.0)
        cov[near] += _coverage(c[near], fc[near], -LANE_HALF_M - 0.06, -LANE_HALF_M + 0.06) * dash
    bays = c > 1.8
    if np.any(bays):  # parking bays: short transverse lines every 5.5 m
        cov[bays] += _coverage(np.mod(a[bays] - m0, 5.5), fa[bays], 0.0, 0.1) * _coverage(
            c[bays], fc[bays], 1.9, 4.1
        )
    cov *= along
    for za in rd.zebra_at:  # a zebra crossing: stripes along the road, a repeated pattern
        zone = (a > za - 1.0) & (a < za + 4.0)
        if np.any(zone):
            cz, fz = c[zone], fc[zone]
            zs = _coverage(np.mod(cz + 5.0, 1.0), fz, 0.0, 0.5) * _coverage(cz, fz, -5.0, 1.6)
            cov[zone] += zs * _coverage(a[zone], fa[zone], za, za + 3.0)
    for st in rd.stop_at:
        zone = (a > st - 1.0) & (a < st + 1.5)
        if np.any(zone):
            cov[zone] += _coverage(a[zone], fa[zone], st, st + 0.4) * _coverage(
                c[zone], fc[zone], -LANE_HALF_M, LANE_HALF_M
            )
    out[sel] = np.minimum(cov, 1.0)
    return out


def _clip_near(q: np.ndarray) -> np.ndarray:
    """Clip a polygon (N, 3 camera coordinates) to depth >= NEAR_M."""
    out = []
    n = len(q)
    for i in range(n):
        a, b = q[i], q[(i + 1) % n]
        ina, inb = a[2] >= NEAR_M, b[2] >= NEAR_M
        if ina:
            out.append(a)
        if ina != inb:
            t = (NEAR_M - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out)


class CityRenderer:
    def __init__(
        self, camera: CameraModel, world: CityWorld, height_m: float, tilt_deg: float, seed: int
    ):
        self.camera = camera
        self.world = world
        self.height_m = height_m
        self.tilt_deg = tilt_deg
        w, h = camera.image_width, camera.image_height
        self.width, self.height = w, h
        uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        kinv = np.linalg.inv(camera.camera_matrix)
        rays = np.stack([uu.ravel(), vv.ravel(), np.ones(w * h)]).T @ kinv.T
        self._rays = np.ascontiguousarray(rays.T, dtype=np.float32)
        # rows that can see the ground (with a margin for pitch and roll)
        horizon = camera.cy - camera.fy * math.tan(math.radians(tilt_deg))
        self.g0 = max(0, int(horizon - 0.06 * h))
        self.sky_rows = min(h, int(horizon + 0.06 * h) + 1)
        # per-row texture levels from the nominal footprint (geometric mean of across/along)
        v = np.arange(h) + 0.5
        ang = np.arctan((v - camera.cy) / camera.fy) + math.radians(tilt_deg)
        dist = np.where(ang > 1e-3, height_m / np.tan(np.maximum(ang, 1e-3)), FAR_M)
        across = dist / camera.fx
        along = dist**2 / (camera.fy * height_m)
        self._foot = np.sqrt(across * np.minimum(along, 50 * across)).astype(np.float64)
        self._dist = dist
        rng = np.random.default_rng([seed, 5151])
        self._fpn = (rng.standard_normal((h, w)) * 0.5).astype(np.float32)
        self._noise = np.empty((h, w), np.float32)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (w / 2)) ** 2
        self._vignette = (1.0 - 0.12 * r2).astype(np.float32)
        self._phase = rng.uniform(0, 2 * math.pi, 2)
        self._headlight = self._headlight_map() if world.look.headlights > 0 else None
        self._bounds = _bounding_spheres(world.solids)
        self._raster_bands = self._bands(MAP_RES_M, len(world.raster) - 1)
        self._grain_bands = self._bands(GRAIN_RES_M, len(world.grain) - 1)
        self._crack_bands = self._bands(CRACK_RES_M, len(world.cracks) - 1)

    def _bands(self, res: float, max_level: int):
        """Row bands [r0, r1) of equal level and the per-row share of the next level."""
        lam = np.log2(np.maximum(self._foot, res) / res)
        lvl = np.clip(np.floor(lam), 0, max_level).astype(int)
        wgt = np.clip(lam - lvl, 0.0, 1.0)
        wgt[lvl >= max_level] = 0.0
        out = []
        r = self.g0
        while r < self.height:
            r1 = r + 1
            while r1 < self.height and lvl[r1] == lvl[r]:
                r1 += 1
            out.append((r, r1, int(lvl[r]), wgt[r:r1].astype(np.float32)[:, None]))
            r = r1
        return out

    def _headlight_map(self) -> np.ndarray:
        gx, gy, t = self._ground(Pose(0.0, 0.0, 0.0), self.height_m)[:3]
        lat = np.abs(gx)
        ahead = gy
        beam = np.exp(-((lat / (0.28 * np.maximum(ahead, 0.1) + 1.2)) ** 2))
        fall = np.clip(ahead / 5.0, 0, 1) ** 2 * np.minimum(
            1.0, (14.0 / np.maximum(ahead, 1.0)) ** 2
        )
        return (beam * fall * (t < FAR_M)).astype(np.float32)

    def _ground(self, pose: Pose, z_plane: float, d: np.ndarray | None = None):
        if d is None:
            rot = camera_rotation(
                pose.heading_deg, self.tilt_deg + pose.pitch_jitter_deg, pose.roll_jitter_deg
            )
            d = rot.astype(np.float32) @ self._rays[:, self.g0 * self.width :]
        dz = d[2]
        down = dz < -1e-6
        t = np.where(down, z_plane / np.where(down, -dz, 1.0), np.float32(FAR_M))
        t = np.minimum(t, FAR_M).astype(np.float32)
        shape = (self.height - self.g0, self.width)
        gx = (pose.x_m + t * d[0]).reshape(shape)
        gy = (pose.y_m + t * d[1]).reshape(shape)
        return gx, gy, t.reshape(shape), d

    def _sample_raster(
        self,
        levels,
        gx,
        gy,
        res,
        x0,
        y0,
        bands,
        interp=cv2.INTER_LINEAR,
        border=cv2.BORDER_REPLICATE,
    ):
        out = None
        for r0, r1, lv, wgt in bands:
            a, b = r0 - self.g0, r1 - self.g0
            xs, ys = gx[a:b], gy[a:b]
            vals = []
            for k in (lv, lv + 1) if lv + 1 < len(levels) and np.any(wgt > 0) else (lv,):
                rl = res * 2**k
                mx = ((xs - x0) * (1.0 / rl) - 0.5).astype(np.float32)
                my = ((ys - y0) * (1.0 / rl) - 0.5).astype(np.float32)
                vals.append(
                    cv2.remap(levels[k], mx, my, interp, borderMode=border).astype(np.float32)
                )
            v = (
                vals[0]
                if len(vals) == 1
                else vals[0] + (wgt[..., None] if vals[0].ndim == 3 else wgt) * (vals[1] - vals[0])
            )
            if out is None:
                out = np.empty((self.height - self.g0,) + v.shape[1:], np.float32)
            out[a:b] = v
        return out

    def _sample_tile(self, levels, gx, gy, res, bands, angle_deg=0.0, offset=(0.0, 0.0)):
        size = levels[0].shape[0]
        ca, sa = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
        out = np.zeros(gx.shape, np.float32)
        if angle_deg:
            u_all = ca * gx - sa * gy + np.float32(offset[0])
            v_all = sa * gx + ca * gy + np.float32(offset[1])
        else:
            u_all, v_all = gx, gy
        for r0, r1, lv, wgt in bands:
            a, b = r0 - self.g0, r1 - self.g0
            vals = []
            for k in (lv, lv + 1) if lv + 1 < len(levels) else (lv,):
                n = levels[k].shape[0]
                rl = res * size / n
                period = n * rl
                # whole periods off, so that nearly all coordinates are inside the tile
                ub, vb = u_all[a:b], v_all[a:b]
                su = math.floor(float(ub.min()) / period) * period
                sv = math.floor(float(vb.min()) / period) * period
                u = (ub - np.float32(su)) * np.float32(1.0 / rl) - np.float32(0.5)
                v = (vb - np.float32(sv)) * np.float32(1.0 / rl) - np.float32(0.5)
                vals.append(
                    cv2.remap(levels[k], u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
                )
            out[a:b] = vals[0] if len(vals) == 1 else vals[0] + wgt * (vals[1] - vals[0])
        return out

    def render(self, pose: Pose, t_s: float, movers: list[Solid]) -> np.ndarray:
        world = self.world
        look = world.look
        img = np.empty((self.height, self.width), np.float32)
        gx0, gy0, t0, d = self._ground(pose, self.height_m)
        gx1, gy1, _t1, _ = self._ground(pose, self.height_m - KERB_M, d)
        zone_map = world.zone
        zx = lambda x: ((x - world.x0) / MAP_RES_M - 0.5).astype(np.float32)  # noqa: E731
        zy = lambda y: ((y - world.y0) / MAP_RES_M - 0.5).astype(np.float32)  # noqa: E731
        z1 = np.asarray(
            cv2.remap(
                zone_map, zx(gx1), zy(gy1), cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE
            ),
            np.uint8,
        )
        z0 = np.asarray(
            cv2.remap(
                zone_map, zx(gx0), zy(gy0), cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE
            ),
            np.uint8,
        )
        top = (z1 & 3) == 2
        kerb = (~top) & ((z0 & 3) == 2)
        gx = np.where(top, gx1, gx0)
        gy = np.where(top, gy1, gy0)
        ras = self._sample_raster(
            world.raster, gx, gy, MAP_RES_M, world.x0, world.y0, self._raster_bands
        )
        albedo = ras[..., 0]
        amp = ras[..., 1] * 0.01
        sunlit = ras[..., 2] * (1.0 / 255.0)
        street = ras[..., 3] * (1.0 / 150.0)
        grain = self._sample_tile(world.grain, gx, gy, GRAIN_RES_M, self._grain_bands)
        crack = self._sample_tile(
            world.cracks, gx, gy, CRACK_RES_M, self._crack_bands, 23.0, (11.0, 5.0)
        )
        road = (z0 & 3) == 1
        value = albedo + amp * look.grain * grain
        # cracks on the road (by the road's surface kind)
        share = (z0 >> 2).astype(np.float32) * np.float32(-look.crack / 63.0)
        value += share * crack
        # paint, on the road pixels only
        gxu = np.abs(np.diff(gx, axis=1, append=gx[:, -1:]))
        gxv = np.abs(np.diff(gx, axis=0, append=gx[-1:]))
        gyu = np.abs(np.diff(gy, axis=1, append=gy[:, -1:]))
        gyv = np.abs(np.diff(gy, axis=0, append=gy[-1:]))
        idx = np.flatnonzero(road)
        fx = np.clip((gxu + gxv).ravel()[idx], 0.004, 2.0)
        fy = np.clip((gyu + gyv).ravel()[idx], 0.004, 2.0)
        rx, ry = gx.ravel()[idx], gy.ravel()[idx]
        paint = np.zeros(idx.size, np.float32)
        for rd in world.roads:
            paint = np.maximum(paint, _paint(rd, rx, ry, fx, fy))
        flat = value.ravel()
        flat[idx] += paint * (look.marking - flat[idx])
        value = np.where(kerb, np.float32(look.kerb), value)
        light = look.ambient + look.sun * sunlit + street
        if self._headlight is not None:
            light = light + look.headlights * self._headlight
        value *= light
        # haze
        haze = 1.0 - np.exp(-t0 / 900.0)
        value += haze * (look.sky_horizon - value)
        img[self.g0 :] = value
        # sky at infinity
        rows = self.sky_rows
        rot = camera_rotation(
            pose.heading_deg, self.tilt_deg + pose.pitch_jitter_deg, pose.roll_jitter_deg
        )
        ds = rot.astype(np.float32) @ self._rays[:, : rows * self.width]
        az = np.arctan2(ds[0], ds[1])
        el = np.arctan2(ds[2], np.hypot(ds[0], ds[1]))
        sky = world.sky
        mx = (np.mod(az, 2 * np.pi) * (sky.shape[1] / (2 * np.pi))).astype(np.float32)
        my = np.clip((world.sky_el0 - el) / world.sky_res - 0.5, 0, sky.shape[0] - 1).astype(
            np.float32
        )
        skyv = cv2.remap(
            sky,
            mx.reshape(rows, -1),
            my.reshape(rows, -1),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_WRAP,
        )
        sel = np.ones((rows, self.width), bool)
        sel[self.g0 :] = t0[: rows - self.g0] >= FAR_M * 0.999
        np.copyto(img[:rows], skyv, where=sel)
        self._draw_solids(img, pose, rot, movers)
        return img

    # ------------------------------------------------------------------ objects
    def _draw_solids(self, img, pose: Pose, rot: np.ndarray, movers: list[Solid]) -> None:
        world = self.world
        cam = np.array([pose.x_m, pose.y_m, self.height_m])
        k = self.camera.camera_matrix
        solids = list(world.solids) + list(movers)
        centres, radii = self._bounds
        if movers:
            mc, mr = _bounding_spheres(list(movers))
            centres, radii = np.vstack([centres, mc]), np.concatenate([radii, mr])
        q = (centres - cam) @ rot  # camera coordinates of the bounding spheres
        slack = radii * 1.5
        tan_u = (self.width / 2 + 2) / k[0, 0]
        tan_v = (self.height / 2 + 2) / k[1, 1]
        seen = (
            (q[:, 2] > -radii)
            & (np.abs(q[:, 0]) < q[:, 2] * tan_u + slack)
            & (np.abs(q[:, 1]) < q[:, 2] * tan_v + slack)
            & (radii * k[0, 0] > 0.3 * np.maximum(q[:, 2], 1e-3))  # at least a third of a pixel
            & (q[:, 2] < 320.0)
        )
        items = []
        for j in np.flatnonzero(seen):
            sd = solids[j]
            if sd.kind == "tree" and q[j, 2] < sd.radius + NEAR_M:
                continue
            items.append((sd.nearest_distance(pose.x_m, pose.y_m), sd))
        items.sort(key=lambda it: (-it[0], it[1].layer))
        look = world.look
        sun = world.sun_dir
        lit = 0.25 if look.headlights > 0 else 0.0
        # every visible face, far to near: (kind, corners (4, 3), value or texture, shade)
        order: list[tuple[str, Solid, Any, float]] = []
        quads: list[list[tuple[float, float, float]]] = []
        for _dist, sd in items:
            if sd.kind == "tree":
                order.append(("tree", sd, None, 0.0))
                continue
            xs, ys = (sd.x0, sd.x1), (sd.y0, sd.y1)
            faces = []
            # vertical faces whose outside the camera is on
            if cam[0] < sd.x0:
                faces.append(((sd.x0, sd.y1), (sd.x0, sd.y0), (-1.0, 0.0), 0))
            if cam[0] > sd.x1:
                faces.append(((sd.x1, sd.y0), (sd.x1, sd.y1), (1.0, 0.0), 0))
            if cam[1] < sd.y0:
                faces.append(((sd.x0, sd.y0), (sd.x1, sd.y0), (0.0, -1.0), 1))
            if cam[1] > sd.y1:
                faces.append(((sd.x1, sd.y1), (sd.x0, sd.y1), (0.0, 1.0), 1))
            for (ax, ay), (bx, by), normal, which in faces:
                shade = (
                    look.ambient
                    + look.sun * max(0.0, normal[0] * sun[0] + normal[1] * sun[1]) * 1.3
                    + lit
                )
                quads.append([(ax, ay, sd.z1), (bx, by, sd.z1), (bx, by, sd.z0), (ax, ay, sd.z0)])
                if sd.textures is not None:
                    order.append(("tex", sd, sd.textures[which], shade))
                else:
                    order.append(("flat", sd, sd.value * shade, 0.0))
            if cam[2] > sd.z1:
                quads.append(
                    [
                        (xs[0], ys[0], sd.z1),
                        (xs[1], ys[0], sd.z1),
                        (xs[1], ys[1], sd.z1),
                        (xs[0], ys[1], sd.z1),
                    ]
                )
                value = (sd.value if sd.textures is None else look.building[0] * 0.8) * (
                    look.ambient + look.sun * sun[2] * 1.2
                )
                order.append(("flat", sd, value, 0.0))
        if quads:
            corners_all = np.asarray(quads, float)  # (F, 4, 3)
            q_all = (corners_all - cam) @ rot  # camera coordinates
            z = q_all[..., 2]
            inside = z.min(axis=1) >= NEAR_M
            zs = np.where(z > 1e-6, z, 1.0)
            uv_all = q_all[..., :2] / zs[..., None] * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]]
        face = 0
        for kind, sd, what, shade in order:
            if kind == "tree":
                self._draw_tree(img, sd, cam, rot, k)
                continue
            fi = face
            face += 1
            if inside[fi]:
                got = self._box(uv_all[fi])
                q = q_all[fi]
            else:
                got = self._polygon(corners_all[fi], cam, rot, k)
                if got is not None:
                    q = got[2]
                    got = (got[0], got[1])
            if got is None:
                continue
            uv, box = got
            if kind == "flat":
                self._blend(img, uv, box, float(what))
            else:
                self._draw_textured(img, corners_all[fi], what, shade, cam, rot, k, uv, box, q)

    def _box(self, uv: np.ndarray):
        """(uv, pixel box) of a polygon in front of the camera, None when off-screen."""
        lo = np.floor(uv.min(axis=0)).astype(int) - 1
        hi = np.ceil(uv.max(axis=0)).astype(int) + 2
        x0, y0 = max(0, int(lo[0])), max(0, int(lo[1]))
        x1, y1 = min(self.width, int(hi[0])), min(self.height, int(hi[1]))
        if x1 <= x0 or y1 <= y0:
            return None
        return np.clip(uv, -3e4, 3e4), (x0, y0, x1, y1)

    def _blend(self, img, uv, box, value) -> None:
        x0, y0, x1, y1 = box
        mask = self._mask(uv, box)
        sub = img[y0:y1, x0:x1]
        sub += mask * (value - sub)

    def _polygon(self, corners, cam, rot, k):
        q = (corners - cam) @ rot  # camera coordinates
        q = _clip_near(q)
        if len(q) < 3:
            return None
        uv = (q[:, :2] / q[:, 2:3]) * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]]
        lo = np.floor(uv.min(axis=0)).astype(int) - 1
        hi = np.ceil(uv.max(axis=0)).astype(int) + 2
        x0, y0 = max(0, lo[0]), max(0, lo[1])
        x1, y1 = min(self.width, hi[0]), min(self.height, hi[1])
        if x1 <= x0 or y1 <= y0:
            return None
        uv = np.clip(uv, -3e4, 3e4)
        return uv, (x0, y0, x1, y1), q

    def _mask(self, uv, box):
        x0, y0, x1, y1 = box
        mask = np.zeros((y1 - y0, x1 - x0), np.float32)
        pts = np.round((uv - [x0, y0]) * 16).astype(np.int32)
        cv2.fillConvexPoly(mask, pts, 1.0, cv2.LINE_AA, 4)
        return mask

    def _draw_textured(self, img, corners, pyramid, shade, cam, rot, k, uv, box, q):
        x0, y0, x1, y1 = box
        depth = float(np.mean(q[:, 2]))
        lvl = int(
            np.clip(
                math.floor(math.log2(max(1.0, depth / (k[0, 0] * FACADE_RES_M)))),
                0,
                len(pyramid) - 1,
            )
        )
        tex = pyramid[lvl]
        a = corners[0]  # top-left of the texture
        u_axis = corners[1] - corners[0]  # a new array (corners stays as it is)
        width_m = float(np.linalg.norm(u_axis))
        u_axis /= max(width_m, 1e-9)
        th, tw = tex.shape
        ru = width_m / tw
        rv = (corners[0, 2] - corners[3, 2]) / th
        basis = np.column_stack(
            [ru * u_axis, [0.0, 0.0, -rv], a - cam + 0.5 * ru * u_axis + [0.0, 0.0, -0.5 * rv]]
        )
        m = k @ rot.T @ basis
        shift = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
        warped = cv2.warpPerspective(
            tex,
            shift @ m,
            (x1 - x0, y1 - y0),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        ).astype(np.float32)
        mask = self._mask(uv, box)
        sub = img[y0:y1, x0:x1]
        sub += mask * (warped * shade - sub)

    def _draw_tree(self, img, sd: Solid, cam, rot, k):
        q = (np.array(sd.centre) - cam) @ rot
        if q[2] < NEAR_M + sd.radius:
            return
        u = k[0, 0] * q[0] / q[2] + k[0, 2]
        v = k[1, 1] * q[1] / q[2] + k[1, 2]
        r_px = k[0, 0] * sd.radius / q[2]
        size = int(math.ceil(2 * r_px)) + 2
        x0, y0 = int(math.floor(u - size / 2)), int(math.floor(v - size / 2))
        if x0 >= self.width or y0 >= self.height or x0 + size <= 0 or y0 + size <= 0 or size < 2:
            return
        value, alpha = self.world.sprites[sd.sprite]
        interp = cv2.INTER_AREA if size < value.shape[0] else cv2.INTER_LINEAR
        val = cv2.resize(value, (size, size), interpolation=interp)
        alp = cv2.resize(alpha, (size, size), interpolation=interp)
        shade = self.world.look.ambient + self.world.look.sun * 0.8
        if self.world.look.headlights > 0:
            shade += 0.25
        ax, ay = max(0, x0), max(0, y0)
        bx, by = min(self.width, x0 + size), min(self.height, y0 + size)
        sub = img[ay:by, ax:bx]
        a = alp[ay - y0 : by - y0, ax - x0 : bx - x0]
        sub += a * (val[ay - y0 : by - y0, ax - x0 : bx - x0] * shade - sub)

    # ------------------------------------------------------------------ sensor
    def sensor(self, img: np.ndarray, t_s: float, noise_sigma: float) -> np.ndarray:
        img = cv2.GaussianBlur(img, (3, 3), 0.7)
        img *= self._vignette
        drift = 1.0 + self.world.look.exposure_drift * math.sin(
            2 * math.pi * t_s / 23.0 + self._phase[0]
        )
        mean = float(img[::8, ::8].mean())
        gain = drift * (115.0 / max(mean, 1.0)) ** 0.25
        cv2.randn(self._noise, np.zeros(1), np.full(1, float(noise_sigma)))
        out = img * gain + self._fpn + self._noise
        return np.clip(out, 0, 255).astype(np.uint8)


# ===================================================================== the scenario
class CityScenario:
    """A street scene: camera, truth, setup and frames (rendered on demand); the same
    interface as scenarios.Scenario where write_scenario and the bench use it."""

    def __init__(
        self,
        spec: CitySpec,
        vibration_deg: float = 0.0,
        moving_objects: bool = False,
        seed: int = 0,
        seconds: float | None = None,
        width: int | None = None,
        height: int | None = None,
    ) -> None:
        if not (0 <= vibration_deg <= 5):
            raise SimulationError(
                f"Vibration must be between 0 and 5 degrees RMS (got {vibration_deg})."
            )
        if seconds is not None and not (seconds > 0):
            raise SimulationError(f"--seconds must be positive (got {seconds}).")
        if spec.look not in LOOKS:
            raise SimulationError(f"Unknown look {spec.look!r}; choose one of {', '.join(LOOKS)}.")
        bad = [s for s in spec.surfaces if s not in SURFACES]
        if bad:
            raise SimulationError(
                f"Unknown road surface(s) {', '.join(bad)}; choose from {', '.join(SURFACES)}."
            )
        if not (5.0 <= spec.lead_m <= MAX_LEAD_M and 5.0 <= spec.tail_m <= MAX_TAIL_M):
            raise SimulationError("The street route needs a lead of 5-120 m and a tail of 5-100 m.")
        check_yaws(spec.start_yaw_deg, spec.mount_yaw_deg)
        iw, ih = spec.image_size
        width = iw if width is None else int(width)
        height = ih if height is None else int(height)
        if not (64 <= width <= 4096 and 48 <= height <= 4096):
            raise SimulationError(f"Image size {width}x{height} is not supported.")
        self.spec = spec
        self.name = spec.name
        self.vibration_deg = float(vibration_deg)
        self.moving_objects = bool(moving_objects)
        self.seed = int(seed)
        self.fps = float(spec.fps)
        sx, sy = width / iw, height / ih
        k = np.array(
            [
                [spec.fx_px * sx, 0.0, width / 2.0 - 0.5],
                [0.0, spec.fx_px * sy, height / 2.0 - 0.5],
                [0.0, 0.0, 1.0],
            ]
        )
        self.camera = CameraModel(
            width,
            height,
            k,
            np.zeros((1, 5)),
            avg_reprojection_error=0.0,
            camera_name=f"simulated car camera ({spec.name})",
            extra={"simulated": 1},
        )
        self.tilt_deg = float(spec.tilt_deg)
        self.height_m = float(spec.camera_height_m)
        self.start_yaw_deg = (
            float(spec.start_yaw_deg)
            if spec.start_yaw_deg is not None
            else seeded_start_yaw(spec.world_seed, self.seed)
        )
        self.mount_yaw_deg = float(spec.mount_yaw_deg)
        truth, start = city_trajectory(spec, self.start_yaw_deg)
        if seconds is not None:
            n = max(2, min(len(truth), int(math.floor(seconds * self.fps)) + 1))
            truth = truth.slice(0, n)
        n = len(truth)
        rng = np.random.default_rng([self.seed, 556])
        acc = truth.extra["accel_m_s2"]
        lat = truth.extra["speed_m_s"] * np.radians(truth.extra["yaw_rate_deg_s"])
        pitch = -spec.body_pitch_deg_per_m_s2 * acc + jitter(n, self.vibration_deg, rng)
        roll = -spec.body_roll_deg_per_m_s2 * lat + jitter(n, self.vibration_deg, rng)
        pitch[0] = 0.0
        roll[0] = 0.0
        truth.extra["pitch_jitter_deg"] = pitch
        truth.extra["roll_jitter_deg"] = roll
        self.truth = truth
        self.frame_count = n
        self.start_world = start
        self.d1_m = LANE_HALF_M
        self.world = build_city(spec, self.seed, start, self.moving_objects)
        self.renderer = CityRenderer(
            self.camera, self.world, self.height_m, self.tilt_deg, self.seed
        )
        self._traffic = self._plan_traffic()
        self.setup = self._make_setup()

    def pose(self, i: int) -> Pose:
        """The camera's pose at frame i in the homography frame (heading + mount yaw)."""
        tr = self.truth
        return Pose(
            float(tr.x_m[i]),
            float(tr.y_m[i]),
            float(tr.heading_deg[i]) + self.mount_yaw_deg,
            float(tr.extra["pitch_jitter_deg"][i]),
            float(tr.extra["roll_jitter_deg"][i]),
        )

    def world_pose(self, i: int) -> Pose:
        p = self.pose(i)
        return Pose(
            p.x_m + self.start_world[0],
            p.y_m + self.start_world[1],
            p.heading_deg,
            p.pitch_jitter_deg,
            p.roll_jitter_deg,
        )

    def project(self, i: int, points_xyz: np.ndarray) -> np.ndarray:
        """Points in the homography frame -> pixels of frame i (NaN behind the camera)."""
        p = self.pose(i)
        rot = camera_rotation(p.heading_deg, self.tilt_deg + p.pitch_jitter_deg, p.roll_jitter_deg)
        q = (np.asarray(points_xyz, float).reshape(-1, 3) - [p.x_m, p.y_m, self.height_m]) @ rot
        k = self.camera.camera_matrix
        z = np.where(q[:, 2] > 1e-6, q[:, 2], np.nan)
        return np.stack([k[0, 0] * q[:, 0] / z + k[0, 2], k[1, 1] * q[:, 1] / z + k[1, 2]], axis=1)

    def _plan_traffic(self):
        if not self.moving_objects:
            return []
        rng = np.random.default_rng([self.seed, 778])
        out = []
        for rd in self.world.roads:
            for _ in range(6):
                out.append(
                    (
                        rd,
                        rng.uniform(-40.0, 120.0),
                        rng.uniform(8.0, 13.0),
                        rng.uniform(*self.world.look.car),
                    )
                )
        return out

    def movers(self, t_s: float) -> list[Solid]:
        """Oncoming cars in the other lane of every road (off the road plane, moving)."""
        out = []
        for rd, t0, v, value in self._traffic:
            a = rd.a1 - v * (t_s - t0 + 20.0)
            if not rd.a0 + 5 < a < rd.a1 - 5:
                continue
            xa, xb, ya, yb = rd.rect(-4.4, -2.6, a - 2.2, a + 2.2)
            body = Solid("box", xa, xb, ya, yb, 0.3, 1.0, value, layer=1)
            out.append(body)
            cab = rd.rect(-4.25, -2.75, a - 1.1, a + 0.9)
            out.append(
                Solid(
                    "box",
                    cab[0],
                    cab[1],
                    cab[2],
                    cab[3],
                    1.0,
                    1.45,
                    value * 0.55,
                    anchor=body,
                    layer=2,
                )
            )
        return out

    def render_frame(self, i: int) -> np.ndarray:
        if not 0 <= i < self.frame_count:
            raise IndexError(i)
        t = float(self.truth.time_s[i])
        cv2.setRNGSeed(int((self.seed * 1_000_003 + i * 7919 + 29) % (2**31 - 1)))
        img = self.renderer.render(self.world_pose(i), t, self.movers(t))
        return self.renderer.sensor(img, t, self.world.look.noise)

    def iter_frames(self) -> Iterator[np.ndarray]:
        for i in range(self.frame_count):
            yield self.render_frame(i)

    def _make_setup(self) -> dict:
        spec = self.spec
        w = 2 * LANE_HALF_M
        d1, d3 = self.d1_m, spec.d3_m
        iw, ih = self.camera.image_width, self.camera.image_height
        for d2 in (spec.d2_m, spec.d2_m * 1.25, spec.d2_m * 1.5, spec.d2_m * 2.0):
            ground = np.array(
                [[-d1, d2, 0.0], [w - d1, d2, 0.0], [w - d1, d2 + d3, 0.0], [-d1, d2 + d3, 0.0]]
            )
            picks = self.project(0, ground)
            if (
                np.all(np.isfinite(picks))
                and np.all(picks >= 4)
                and np.all(picks[:, 0] < iw - 4)
                and np.all(picks[:, 1] < ih - 4)
            ):
                break
        else:
            raise SimulationError(
                "The lane's edges do not fit in the camera's view for the homography picks."
            )
        horizon = self.camera.cy - self.camera.fy * math.tan(math.radians(self.tilt_deg))
        return {
            "scenario": spec.name,
            "description": spec.description,
            "kind": "city",
            "image_width": iw,
            "image_height": ih,
            "fps": self.fps,
            "points_px": [[round(float(u), 3), round(float(v), 3)] for u, v in picks],
            "points_order": "near-left, near-right, far-right, far-left (raw pixels): the car's "
            "lane on road A, its dashed centre line and its edge line",
            "lane_width_m": w,
            "d1_m": d1,
            "d2_m": d2,
            "d3_m": d3,
            "camera_height_m": self.height_m,
            "tilt_deg": self.tilt_deg,
            "horizon_row": round(horizon, 3),
            "sky_row": int(round(horizon - 0.06 * ih)),
            "ground_row": int(round(horizon + 0.125 * ih)),
            "roller_width_m": spec.roller_width_m,
            "required_passes": spec.required_passes,
            "cell_size_m": 0.1,
            "reference_offset_m": 0.0,
            "coverage_length_m": round(self.truth.path_length_m(), 3),
            "passes": 1,
            "frame_count": self.frame_count,
            "duration_s": round(float(self.truth.time_s[-1]), 4),
            "lighting": spec.look,
            "site": "city",
            "surfaces": list(spec.surfaces),
            "max_speed_m_s": round(float(np.max(self.truth.extra["speed_m_s"])), 3),
            "turn_rate_deg_s": round(float(np.max(np.abs(self.truth.extra["yaw_rate_deg_s"]))), 3),
            "vibration_deg": self.vibration_deg,
            "moving_objects": self.moving_objects,
            "seed": self.seed,
            "start_yaw_deg": round(self.start_yaw_deg, 6),
            "mount_yaw_deg": self.mount_yaw_deg,
            "camera_pan_deg": round(self.start_yaw_deg + self.mount_yaw_deg, 6),
            "ground_frame": "homography: y along the picked lane edges, x right, origin at the "
            "camera foot point at frame 0; heading CCW from +y, the vehicle's",
            "renderer_version": RENDERER_VERSION,
        }

    def passmap_config(self):
        from app.core.passmap import PassMapConfig

        s = self.setup
        return PassMapConfig(
            cell_size_m=s["cell_size_m"],
            roller_width_m=s["roller_width_m"],
            required_passes=s["required_passes"],
            reference_offset_m=s["reference_offset_m"],
        )
