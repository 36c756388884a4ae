"""Street scene constants, looks (lighting and surface brightness), road surfaces and the scene specs."""

from __future__ import annotations

import math
from dataclasses import dataclass

from app.core.units import kmh_to_mps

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
    # how far the roof camera rides ahead of the rear axle the car turns about (m): it swings
    # sideways by that times every turn (common.camera_ahead_of_axle). 0 keeps it over the
    # axle; a real car's is 1-2 m (bench variant "lever")
    camera_lever_m: float = 0.0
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
            speeds_m_s=(kmh_to_mps(12.0), kmh_to_mps(8.0), kmh_to_mps(10.0)),
            turn_speed_m_s=kmh_to_mps(3.0),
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
