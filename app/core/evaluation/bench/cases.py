"""The benchmark's cases (scenarios, variants, presets) and the cache of rendered scenario folders."""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

from app.core import paths
from app.core.errors import RollerPathError
from app.core.progress import Progress

SITE_SCENARIOS = ("freeway-day-a", "freeway-day-b", "county-day", "freeway-night")
CAR_SCENARIOS = ("city-car", "city-roller")
DEFAULT_SCENARIOS = SITE_SCENARIOS + CAR_SCENARIOS
VARIANTS: dict[str, dict[str, Any]] = {
    "base": {},
    "vibration": {"vibration_deg": 0.3},
    "moving": {"moving_objects": True},
    # the camera yawed 1.5 degrees on its mount (the tracker is told, as a user would be)
    "mount": {"mount_yaw_deg": 1.5},
    # the camera 1.7 m ahead of the axle its frame turns about (a roller's drum, a car's rear
    # axle): it swings sideways with every turn; the base scenes have it over the axle
    "lever": {"camera_lever_m": 1.7},
}
DEFAULT_VARIANTS = ("base", "vibration", "moving")
PRESET_NAMES = ("auto", "low", "medium", "high")

QUICK_SCENARIOS = ("freeway-day-a", "freeway-night", "city-car")
QUICK_VARIANTS = ("base", "vibration")
QUICK_PRESETS = ("auto", "high")
QUICK_SECONDS = 30.0


class BenchError(RollerPathError):
    """The benchmark cannot run (simulator missing, bad option)."""


# ===================================================================== scenario cache
def _simulate():
    try:
        from app.core import simulate
    except ImportError as exc:
        raise BenchError(
            "The simulator (app.core.simulate) is not available; the benchmark needs it."
        ) from exc
    return simulate


# simulator modules that no scene is rendered with (the calibration targets): a change there
# does not make the cached scenes stale
_NOT_SCENE_CODE = frozenset({"targets.py"})


@functools.lru_cache(maxsize=1)
def simulator_version() -> str:
    """The simulator's declared version plus a hash of the source files scenes come from.

    Hashed once per process, right after the import, so the key names the code that renders.
    """
    sim = _simulate()
    declared = str(getattr(sim, "RENDERER_VERSION", getattr(sim, "__version__", "")))
    digest = hashlib.sha256()
    folder = Path(sim.__file__).parent
    for path in sorted(folder.rglob("*.py")):
        if path.name in _NOT_SCENE_CODE:
            continue
        digest.update(path.relative_to(folder).as_posix().encode())
        digest.update(path.read_bytes())
    return f"{declared}+{digest.hexdigest()[:12]}"


def cache_root() -> Path:
    return paths.user_data_dir() / "bench"


def scenario_key(name: str, options: dict[str, Any]) -> str:
    payload = json.dumps(
        {"scenario": name, "options": options, "simulator": simulator_version()}, sort_keys=True
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:12]


def native_size(name: str) -> tuple[int, int]:
    """The image size a scenario is rendered at by default (320x240, a street scene its own)."""
    spec = _simulate().SCENARIOS.get(name)
    size = getattr(spec, "image_size", None)
    return (int(size[0]), int(size[1])) if size else (320, 240)


def scenario_folder(
    name: str,
    variant: str = "base",
    seconds: float | None = None,
    width: int | None = None,
    height: int | None = None,
    seed: int = 0,
    progress: Progress | None = None,
) -> Path:
    """The rendered scenario's folder (video.avi, truth.csv, calibration.yaml, setup.json)."""
    sim = _simulate()
    if name not in sim.SCENARIOS:
        raise BenchError(f"Unknown scenario {name!r}; known: {', '.join(sorted(sim.SCENARIOS))}.")
    if width is None or height is None:
        width, height = native_size(name)
    if variant not in VARIANTS:
        raise BenchError(f"Unknown variant {variant!r}; known: {', '.join(VARIANTS)}.")
    seconds = float(seconds) if seconds else None  # 120 and 120.0 are the same render
    options = dict(VARIANTS[variant], seconds=seconds, width=width, height=height, seed=seed)
    key = scenario_key(name, options)
    tag = f"{int(seconds)}s" if seconds else "full"
    if seed:
        # ahead of the length, so seed 0's stale-render sweep below (its prefix ends in the
        # length) leaves the seeded renders alone, and theirs leaves seed 0's
        tag = f"seed{seed}-{tag}"
    folder = cache_root() / f"{name}-{variant}-{width}x{height}-{tag}-{key}"
    if (folder / "video.avi").is_file() and (folder / ".complete").is_file():
        return folder
    if progress:
        progress(None, f"rendering {name} ({variant}, {tag}, {width}x{height}) ...")
    tmp = folder.with_name(folder.name + f".tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    started = time.perf_counter()
    scenario = sim.make_scenario(
        name,
        vibration_deg=options.get("vibration_deg", 0.0),
        moving_objects=options.get("moving_objects", False),
        seed=seed,
        **{k: options[k] for k in ("mount_yaw_deg", "camera_lever_m") if k in options},
        seconds=seconds,
        width=width,
        height=height,
    )
    sim.write_scenario(scenario, tmp)
    (tmp / ".complete").write_text(json.dumps(options | {"scenario": name}) + "\n")
    shutil.rmtree(folder, ignore_errors=True)
    os.replace(tmp, folder)
    # renders of the same case by an older simulator are stale: remove them (and their
    # upscaled copies) so the cache does not grow with every simulator change
    prefix = f"{name}-{variant}-{width}x{height}-{tag}-"
    for old in cache_root().glob(prefix + "*"):
        if old.is_dir() and not old.name.startswith(folder.name) and ".tmp-" not in old.name:
            shutil.rmtree(old, ignore_errors=True)
    if progress:
        progress(None, f"  rendered in {time.perf_counter() - started:.0f} s")
    return folder
