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

Modules: spec (constants, looks, surfaces, CitySpec, CITY_SCENARIOS), route (the route and the
true trajectory), world (roads, solids, the world container), build (building a world for a
spec), sprites (facades, tree sprites, the sky), paint (road paint and object helpers),
renderer (CityRenderer), scenario (CityScenario).
"""

from app.core.simulate.city.build import build_city
from app.core.simulate.city.renderer import CityRenderer
from app.core.simulate.city.route import city_trajectory
from app.core.simulate.city.scenario import CityScenario
from app.core.simulate.city.spec import (
    CITY_SCENARIOS,
    LANE_HALF_M,
    LOOKS,
    SURFACES,
    CityLook,
    CitySpec,
)
from app.core.simulate.city.world import CityWorld, Road, Solid

__all__ = [
    "CITY_SCENARIOS",
    "LANE_HALF_M",
    "LOOKS",
    "SURFACES",
    "CityLook",
    "CityRenderer",
    "CityScenario",
    "CitySpec",
    "CityWorld",
    "Road",
    "Solid",
    "build_city",
    "city_trajectory",
]
