"""Synthetic infrared roller scenes with exact ground truth (see scenarios.py, render.py).

from app.core.simulate import make_scenario, write_scenario
sc = make_scenario("freeway-night", vibration_deg=0.3, seconds=60)
write_scenario(sc, "out/")      # video.avi, truth.csv, calibration.yaml, setup.json, pass map
"""

from .render import Box, Pose, Renderer, camera_rotation, ground_homography, project_world
from .scenarios import (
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
