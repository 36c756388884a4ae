"""What the roller scenes (scenarios.py) and the street scenes (city.py) share."""

from __future__ import annotations

import math

import numpy as np

from app.core.errors import RollerPathError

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
