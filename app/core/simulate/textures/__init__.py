"""The procedural world of a synthetic roller scene: ground textures and the distant background.

Everything is world-fixed and deterministic for a seed. The ground is the sum of
- a lateral *profile* (surface kinds across the road: the hot mat, the old lanes, shoulders,
  gravel, grass, continuous paint lines) as a fine 1-D table, pre-filtered per level so that
  the mat edges stay sharp near the camera and do not alias far away;
- a 2-D *macro* texture at 5 cm (joints, cracks, patches, stains, dashed paint, rumble strips
  on the cold pavement; thermal mottling, screed streaks and cold spots on the mat);
- a periodic *grain* tile (aggregate texture, 2 cm texels, a 20 m period hidden under the
  non-periodic macro detail); its amplitude comes from the profile (the mat is thermally
  smooth).
The background is a panorama on a vertical cylinder (tree lines, buildings, distant towers).
Pixel values are in display counts (0-255 after the camera's automatic gain).

Modules: site (looks, road cross-sections), noise (noise generators), ground (World, profile, macro
texture), build (panorama, build_world).
"""

from app.core.simulate.textures.build import build_world
from app.core.simulate.textures.ground import World
from app.core.simulate.textures.noise import downsample, fractal_1d, periodic_noise, smooth_noise
from app.core.simulate.textures.site import (
    DAY,
    GRAIN_A_RES_M,
    GRAIN_SIZE,
    MACRO_RES_M,
    NIGHT,
    PROFILE_RES_M,
    PROFILE_X0_M,
    PROFILE_X1_M,
    RAGGED_RES_M,
    Look,
    Site,
    county_site,
    freeway_site,
)

__all__ = [
    "DAY",
    "GRAIN_A_RES_M",
    "GRAIN_SIZE",
    "Look",
    "MACRO_RES_M",
    "NIGHT",
    "PROFILE_RES_M",
    "PROFILE_X0_M",
    "PROFILE_X1_M",
    "RAGGED_RES_M",
    "Site",
    "World",
    "build_world",
    "county_site",
    "downsample",
    "fractal_1d",
    "freeway_site",
    "periodic_noise",
    "smooth_noise",
]
