"""Synthetic infrared roller scenes with exact ground truth.

    from app.core.simulate import make_scenario, write_scenario
    sc = make_scenario("freeway-night", vibration_deg=0.3, moving_objects=True, seconds=60)
    sc.truth            # metrics.Trajectory: frame, time_s, x_m, y_m, heading_deg (+ extras)
    sc.setup            # the setup.json content (rectangle picks, d1/d2/d3, region rows, ...)
    frame = sc.render_frame(0)      # grey uint8 H x W, deterministic for the seed
    write_scenario(sc, "out/")      # video.avi, truth.csv, calibration.yaml, setup.json, pass map

What is modelled (render.py, textures.py): a ray-cast flat ground with world-fixed textures
(hot smooth mat with ragged, cooler edges and cold spots; old concrete or asphalt lanes with
joints, cracks, patches, worn paint, a rumble strip; shoulders, gravel, grass), pre-filtered
per image row so the far field does not alias; a background on a cylinder (tree crowns,
houses, warehouses, towers; almost uniform at night) with true parallax; street lights or
power poles standing on the ground; optionally a paver ahead (the mat ends at its screed), a
worker walking on the shoulder and traffic in the open lanes; barrel lens distortion, optics
blur and vignetting, a scene-responsive drifting automatic gain, fixed-pattern and temporal
noise, camera pitch/roll jitter. Trajectories (trajectory.py) follow rolling patterns.

Conventions: ground frame x right, y forward (the paving direction), z up; heading 0 = +y,
positive counter-clockwise; the origin is the camera's foot point at frame 0. The mat runs
along +y between x = -d1 and x = W - d1. The setup's picks are the rectangle's corners seen
through the frame-0 camera without vibration (frame 0 has no jitter). The truth's extra
columns: speed_m_s, pass (1-based, 0 before the first), direction (+1 forward, -1 back,
0 standing), pitch_jitter_deg, roll_jitter_deg.
"""

from app.core.simulate.render import (
    Box,
    Pose,
    Renderer,
    camera_rotation,
    ground_homography,
    project_world,
)
from app.core.simulate.scenarios import (
    RENDERER_VERSION,
    SCENARIOS,
    Scenario,
    ScenarioSpec,
    SimulationCancelled,
    SimulationError,
    make_scenario,
    scenario_names,
    write_scenario,
)

__all__ = [
    "RENDERER_VERSION",
    "SCENARIOS",
    "Box",
    "Pose",
    "Renderer",
    "Scenario",
    "ScenarioSpec",
    "SimulationCancelled",
    "SimulationError",
    "camera_rotation",
    "ground_homography",
    "make_scenario",
    "project_world",
    "scenario_names",
    "write_scenario",
]
