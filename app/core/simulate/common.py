"""What the roller scenes (scenarios.py) and the street scenes (city/) share."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from app.core.errors import RollerPathError

if TYPE_CHECKING:
    from app.core.evaluation.metrics import Trajectory
    from app.core.passmap import PassMapConfig
    from app.core.simulate.render import Pose

# Bump when the rendering or the scenes change: cached renders (the demo) are then redone.
# 7: rollers start off the mat direction (seeded start yaw), optional camera mount yaw, the
# street scenes.
RENDERER_VERSION = 7

# A seeded start yaw is drawn with a magnitude in this range (degrees) and a random sign:
# real rollers start a little off the mat direction, never exactly parallel.
START_YAW_RANGE_DEG = (0.4, 2.0)


class SimulationError(RollerPathError):
    """A synthetic scene cannot be made or written (bad option, disk problem)."""


class SimulationCancelled(SimulationError):
    """Writing a scene was stopped on request; nothing was left behind."""


def seeded_start_yaw(world_seed: int, seed: int) -> float:
    """The start yaw (degrees, within +-2) of a scene: fixed by its world seed and seed."""
    rng = np.random.default_rng([int(world_seed), int(seed), 9001])
    lo, hi = START_YAW_RANGE_DEG
    return float(rng.choice([-1.0, 1.0]) * rng.uniform(lo, hi))


MAX_CAMERA_LEVER_M = 5.0


def check_lever(lever_m: float) -> None:
    if not (math.isfinite(lever_m) and abs(lever_m) <= MAX_CAMERA_LEVER_M):
        raise SimulationError(
            f"The camera's distance ahead of the axle it turns about must be between "
            f"-{MAX_CAMERA_LEVER_M:g} and {MAX_CAMERA_LEVER_M:g} m (got {lever_m})."
        )


def camera_ahead_of_axle(
    x: np.ndarray, y: np.ndarray, heading_deg: np.ndarray, lever_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """The camera's foot point when it rides `lever_m` ahead of the axle its frame turns about.

    A vehicle's wheels (a roller's drums) roll without slipping sideways, so the axle a frame
    turns about moves along the frame's axis; a point L ahead of it on the same frame (the
    cab's camera) also swings sideways by L times the turn: a car's roof camera 1.6 m ahead
    of its rear axle moves 80 mm sideways a frame at 30 deg/s and 10 frames/s. x, y is the
    axle's path, heading the frame's (degrees, CCW from +y)."""
    h = np.radians(heading_deg)
    return x - lever_m * np.sin(h), y + lever_m * np.cos(h)


def check_yaws(start_yaw_deg: float | None, mount_yaw_deg: float) -> None:
    if start_yaw_deg is not None and not (
        math.isfinite(start_yaw_deg) and abs(start_yaw_deg) <= 10
    ):
        raise SimulationError(
            f"The start yaw must be between -10 and 10 degrees (got {start_yaw_deg})."
        )
    if not (math.isfinite(mount_yaw_deg) and abs(mount_yaw_deg) <= 10):
        raise SimulationError(
            f"The camera mount yaw must be between -10 and 10 degrees (got {mount_yaw_deg})."
        )


def jitter(n: int, rms_deg: float, rng: np.random.Generator) -> np.ndarray:
    """Per-frame angle jitter: an AR(1) process (correlated over a few frames), given RMS."""
    if rms_deg <= 0 or n == 0:
        return np.zeros(n)
    a = 0.55
    e = rng.standard_normal(n) * math.sqrt(1 - a * a)
    out = np.empty(n)
    out[0] = rng.standard_normal()
    for i in range(1, n):
        out[i] = a * out[i - 1] + e[i]
    out *= rms_deg / max(float(np.sqrt(np.mean(out**2))), 1e-9)
    return out


def run_options(scenario: Any) -> dict[str, Any]:
    """The setup.json entries of a scene's run options and its yaws (the same in every scene)."""
    return {
        "vibration_deg": scenario.vibration_deg,
        "moving_objects": scenario.moving_objects,
        "seed": scenario.seed,
        "start_yaw_deg": round(scenario.start_yaw_deg, 6),
        "mount_yaw_deg": scenario.mount_yaw_deg,
        "camera_pan_deg": round(scenario.start_yaw_deg + scenario.mount_yaw_deg, 6),
    }


def passmap_config_of(setup: dict[str, Any]) -> PassMapConfig:
    """The pass-map configuration a scene's setup.json records (its truth pass map's)."""
    from app.core.passmap import PassMapConfig

    return PassMapConfig(
        cell_size_m=setup["cell_size_m"],
        roller_width_m=setup["roller_width_m"],
        required_passes=setup["required_passes"],
        reference_offset_m=setup["reference_offset_m"],
    )


def check_run_options(vibration_deg: float, seconds: float | None) -> None:
    """The run options every scene takes: vibration 0-5 degrees RMS, a positive duration."""
    if not (0 <= vibration_deg <= 5):
        raise SimulationError(
            f"Vibration must be between 0 and 5 degrees RMS (got {vibration_deg})."
        )
    if seconds is not None and not (seconds > 0):
        raise SimulationError(f"--seconds must be positive (got {seconds}).")


def check_image_size(width: int, height: int) -> None:
    if not (64 <= width <= 4096 and 48 <= height <= 4096):
        raise SimulationError(f"Image size {width}x{height} is not supported.")


def start_yaw_of(spec: Any, seed: int) -> float:
    """The spec's start yaw, or the seeded one of its world seed and the scene's seed."""
    if spec.start_yaw_deg is not None:
        return float(spec.start_yaw_deg)
    return seeded_start_yaw(spec.world_seed, seed)


def cut_to(truth: Trajectory, seconds: float | None, fps: float) -> Trajectory:
    """The truth cut short after `seconds` (at least two frames), or all of it."""
    if seconds is None:
        return truth
    n = max(2, min(len(truth), int(math.floor(seconds * fps)) + 1))
    return truth.slice(0, n)


def truth_pose(truth: Trajectory, i: int, mount_yaw_deg: float) -> Pose:
    """The camera's pose at frame i in the homography frame: the vehicle's position, its
    heading plus the camera's mount yaw (the truth's heading is the vehicle's), the jitter."""
    from app.core.simulate.render import Pose

    return Pose(
        float(truth.x_m[i]),
        float(truth.y_m[i]),
        float(truth.heading_deg[i]) + mount_yaw_deg,
        float(truth.extra["pitch_jitter_deg"][i]),
        float(truth.extra["roll_jitter_deg"][i]),
    )


def rectangle_picks(
    project: Callable[[np.ndarray], np.ndarray],
    d1: float,
    w: float,
    d2_m: float,
    d3: float,
    size: tuple[int, int],
    not_in_view: str,
    margin: float = 4.0,
) -> tuple[np.ndarray, float]:
    """The picked rectangle (x from -d1 to w - d1, y from d2 to d2 + d3) seen in the frame-0
    image: the nearest of a few distances d2 whose corners are all in view, at least `margin`
    pixels inside (picks a user can see and click); (raw pixel corners, d2)."""
    iw, ih = size
    for d2 in (d2_m, d2_m * 1.25, d2_m * 1.5, d2_m * 2.0):
        ground = np.array(
            [[-d1, d2, 0.0], [w - d1, d2, 0.0], [w - d1, d2 + d3, 0.0], [-d1, d2 + d3, 0.0]]
        )
        picks = project(ground)
        if (
            np.all(np.isfinite(picks))
            and np.all(picks >= margin)
            and np.all(picks[:, 0] < iw - margin)
            and np.all(picks[:, 1] < ih - margin)
        ):
            return picks, d2
    raise SimulationError(not_in_view)
