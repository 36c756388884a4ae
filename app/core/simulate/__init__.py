"""Synthetic infrared roller scenes with exact ground truth.

    from app.core.simulate import make_scenario, write_scenario
    sc = make_scenario("freeway-night", vibration_deg=0.3, moving_objects=True, seconds=60)
    sc.truth            # metrics.Trajectory: frame, time_s, x_m, y_m, heading_deg (+ extras)
    sc.setup            # the setup.json content (rectangle picks, d1/d2/d3, region rows, ...)
    frame = sc.render_frame(0)      # grey uint8 H x W, deterministic for the seed
    write_scenario(sc, "out/")      # video.avi, truth.csv, calibration.yaml, setup.json, pass map

What is modelled (render/, textures/): a ray-cast flat ground with world-fixed textures
(hot smooth mat with ragged, cooler edges and cold spots; old concrete or asphalt lanes with
joints, cracks, patches, worn paint, a rumble strip; shoulders, gravel, grass), pre-filtered
per image row so the far field does not alias; a background on a cylinder (tree crowns,
houses, warehouses, towers; almost uniform at night) with true parallax; street lights or
power poles standing on the ground; optionally a paver ahead (the mat ends at its screed), a
worker walking on the shoulder and traffic in the open lanes; barrel lens distortion, optics
blur and vignetting, a scene-responsive drifting automatic gain, fixed-pattern and temporal
noise, camera pitch/roll jitter. Trajectories (trajectory.py) follow rolling patterns.

Conventions (DESIGN.md): ONE ground frame, the homography's. y along the picked rectangle's
long sides (the mat edges), x right, z up; heading 0 = +y, positive counter-clockwise; the
origin is the camera's foot point at frame 0. The mat runs along +y between x = -d1 and
x = W - d1. A roller starts a little off the mat direction: its heading at frame 0 is the
scene's start yaw (seeded, 0.4-2 degrees either way, or `start_yaw_deg=`), so the truth's
first heading is the start yaw, not zero; it steers back onto its strip line within 20 m. A
camera may be mounted with a yaw against the roller's axis (`mount_yaw_deg=`): the camera's
pan is then start yaw + mount yaw, while the truth's heading stays the roller's. The setup's
picks are the mat rectangle's corners seen through the frame-0 camera (panned, without
vibration), so the homography they give is the mat's frame. setup.json records start_yaw_deg,
mount_yaw_deg and camera_pan_deg. The camera may ride ahead of the axle its frame turns
about (`camera_lever_m=`, a roller's drum, a car's rear axle; 0 by default): the path is the
axle's, and the camera swings sideways by the lever times every turn, as a real cab or roof
camera does; the drum line is that far behind the camera (setup.json's reference_offset_m,
camera_lever_m). The truth's extra columns: speed_m_s, pass (1-based, 0
before the first), direction (+1 forward, -1 back, 0 standing), pitch_jitter_deg,
roll_jitter_deg.

Street scenes (city/; city-car, city-roller, city-car-overcast/-dusk/-night): a car-like
camera (1.65 m, 1226x370, fx 707, 10 frames/s) on a street with two 90-degree turns, lane
markings, cracks, patches, shadows, kerbs, parked cars, buildings and trees at 10-60 m; the
picked rectangle is the car's lane on the first road. Same interface (CityScenario).

Modules: specs (ScenarioSpec, SCENARIOS), scenarios (Scenario, make_scenario), writer
(write_scenario), common (what both kinds of scene share), trajectory (rolling patterns),
render/ (the roller scene renderer), textures/ (its world), city/ (the street scenes), targets
(calibration targets), thermal (the radiometric scene).
"""

from app.core.simulate.city import CityScenario, CitySpec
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
    "CityScenario",
    "CitySpec",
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
