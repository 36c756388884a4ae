"""Ray-casting renderer of a roof camera's (infrared) view of a road being rolled.

Every raw pixel has a fixed ray through the lens (its undistorted direction, computed once, so
the lens distortion is exact). Per frame the rays are rotated into the world by the camera's
pose and intersected with the flat ground (z = 0) and with the background cylinder. The ground
is sampled from world-fixed textures (see textures/) at a level pre-filtered for each image
row's footprint on the ground (rip-maps: the footprint is much longer along the road than
across, so the two directions are filtered separately), so the far field does not alias.
Then: moving objects and poles, the optics' blur, the camera's automatic gain drift, fixed-
pattern and temporal sensor noise.

Conventions: ground frame x right, y forward, z up; camera axes x right, y down, z forward;
heading positive counter-clockwise about z; pitch positive = looking further down.

Modules: projection (Pose, Box, rotation, projection, homography), bands (filtered texture bands),
renderer (Renderer).
"""

from app.core.simulate.render.projection import (
    FAR_M,
    Box,
    Pose,
    camera_rotation,
    ground_homography,
    project_world,
)
from app.core.simulate.render.renderer import Renderer

__all__ = [
    "Box",
    "FAR_M",
    "Pose",
    "Renderer",
    "camera_rotation",
    "ground_homography",
    "project_world",
]
