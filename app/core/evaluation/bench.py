"""The benchmark: simulated site scenarios through every preset, scored against the truth.

The cases: the four roller sites (each starting off the mat direction: the simulator's seeded
start yaw of 0.4-2 degrees), by day and night, as rendered and with vibration or moving
objects, and the car-like street scenes (city-car: up to 10 m/s and two 90-degree turns at
30 deg/s; city-roller: the same street at roller speeds). Every case reports the per-pass and
cumulative distance errors, the largest lateral error, the pass-map agreement, the heading
error at the first frame (the camera's pan against the picked rectangle) and at the last (after
the turns), the frames the tracker held, and frames per CPU-second. All in the homography's
frame (DESIGN.md, Conventions).

Each case renders a simulator scenario once (cached in user_data_dir()/bench/, keyed by the
scenario, its options and a hash of the simulator's source, so a changed simulator renders
afresh), then runs the real pipeline on its video file, decoding included, exactly as the
`track` command does: `open_source` -> `JobRun` (Tracker -> PassMap). The estimate is scored
with `app.core.evaluation.metrics.evaluate` (DESIGN.md's metrics). OpenCV runs single-threaded
(cv2.setNumThreads(1)) so frames per second are per core.

Also here: a speed check of the high preset at 320x240 and at 1280x720 (an upscaled clip, with
the camera matrix and the ground picks scaled to match) and a memory check that streams a long
synthetic source (a short clip played forwards and backwards, so the roller goes to and fro
like on a site, with no jump at the seams) and samples the resident memory.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import math
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.core import paths
from app.core.camera import CameraModel, load_camera, save_camera
from app.core.errors import RollerPathError
from app.core.frames.sources import FrameSource, open_source
from app.core.jobs.output import ground_from_setup, load_setup
from app.core.jobs.session import JobRun
from app.core.passmap import PassMapConfig

log = logging.getLogger(__name__)

SITE_SCENARIOS = ("freeway-day-a", "freeway-day-b", "county-day", "freeway-night")
CAR_SCENARIOS = ("city-car", "city-roller")
DEFAULT_SCENARIOS = SITE_SCENARIOS + CAR_SCENARIOS
VARIANTS: dict[str, dict[str, Any]] = {
    "base": {},
    "vibration": {"vibration_deg": 0.3},
    "moving": {"moving_objects": True},
    # the camera yawed 1.5 degrees on its mount (the tracker is told, as a user would be)
    "mount": {"mount_yaw_deg": 1.5},
}
DEFAULT_VARIANTS = ("base", "vibration", "moving")
PRESET_NAMES = ("auto", "low", "medium", "high")

QUICK_SCENARIOS = ("freeway-day-a", "freeway-night", "city-car")
QUICK_VARIANTS = ("base", "vibration")
QUICK_PRESETS = ("auto", "high")
QUICK_SECONDS = 30.0

Progress = Callable[[str], None]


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
    folder = cache_root() / f"{name}-{variant}-{width}x{height}-{tag}-{key}"
    if (folder / "video.avi").is_file() and (folder / ".complete").is_file():
        return folder
    if progress:
        progress(f"rendering {name} ({variant}, {tag}, {width}x{height}) ...")
    tmp = folder.with_name(folder.name + f".tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    started = time.perf_counter()
    scenario = sim.make_scenario(
        name,
        vibration_deg=options.get("vibration_deg", 0.0),
        moving_objects=options.get("moving_objects", False),
        seed=seed,
        **({"mount_yaw_deg": options["mount_yaw_deg"]} if "mount_yaw_deg" in options else {}),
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
        progress(f"  rendered in {time.perf_counter() - started:.0f} s")
    return folder


# ===================================================================== one case
@dataclass
class CaseResult:
    scenario: str
    variant: str
    preset: str
    frames: int = 0
    frames_per_second: float = 0.0  # wall clock
    frames_per_cpu_second: float = 0.0  # this thread's CPU time: one core, whatever the load
    metrics: dict[str, Any] = field(default_factory=dict)
    low_confidence_frames: int = 0
    held_frames: int = 0  # frames whose motion the tracker held (Tracker.stats() or status)
    start_yaw_deg: float = float("nan")  # the truth's heading at frame 0
    error: str = ""

    def as_dict(self) -> dict:
        return {
            "scenario": self.scenario,
            "variant": self.variant,
            "preset": self.preset,
            "frames": self.frames,
            "frames_per_second": round(self.frames_per_second, 1),
            "frames_per_cpu_second": round(self.frames_per_cpu_second, 1),
            "low_confidence_frames": self.low_confidence_frames,
            "held_frames": self.held_frames,
            "start_yaw_deg": None if not math.isfinite(self.start_yaw_deg) else self.start_yaw_deg,
            "error": self.error,
            "meets_target": meets_target(self),
            **{k: v for k, v in self.metrics.items() if k != "per_pass"},
        }


def load_job_inputs(folder: Path) -> tuple[CameraModel, Any, dict, PassMapConfig]:
    """Camera, ground plane, setup and pass-map configuration of a simulator folder."""
    setup = load_setup(folder / "setup.json")
    camera = load_camera(folder / "calibration.yaml")
    ground = ground_from_setup(camera, setup, str(folder / "setup.json"))
    config = PassMapConfig(
        cell_size_m=float(setup.get("cell_size_m", 0.1)),
        roller_width_m=float(setup.get("roller_width_m", 2.0)),
        required_passes=int(setup.get("required_passes", 4)),
        reference_offset_m=float(setup.get("reference_offset_m", 0.0)),
    )
    return camera, ground, setup, config


def track_source(
    source: FrameSource,
    camera: CameraModel,
    ground: Any,
    preset: str,
    passmap_config: PassMapConfig,
    should_stop: Callable[[], bool] | None = None,
    on_update: Callable[[Any], None] | None = None,
    collect: bool = True,
    mount_yaw_deg: float = 0.0,
) -> tuple[dict[str, np.ndarray], JobRun, tuple[float, float]]:
    """Run a source through JobRun: the estimated trajectory arrays, the run, and the wall
    time and this thread's CPU time it took (decoding, tracking and pass map all run here).
    `mount_yaw_deg` (the scene's camera mount yaw, known to the user) goes to the tracker
    where its configuration has that field."""
    import dataclasses

    from app.core.vo.tracker import TrackerConfig

    extra: dict[str, Any] = {}
    if mount_yaw_deg and "mount_yaw_deg" in {f.name for f in dataclasses.fields(TrackerConfig)}:
        extra["mount_yaw_deg"] = float(mount_yaw_deg)
    config = TrackerConfig(
        preset=preset, sky_row=int(ground.sky_row), ground_row=int(ground.ground_row), **extra
    )
    job = JobRun(source, camera, ground, config, passmap_config)
    cols: dict[str, list[float]] = {k: [] for k in ("frame", "time_s", "x_m", "y_m", "heading_deg")}
    held = 0
    started = time.perf_counter()
    cpu_started = time.thread_time()
    for update in job.updates(should_stop):
        r = update.result
        if r is not None:
            status = str(getattr(r, "status", "")).lower()
            held += "held" in status or "jump" in status
            if collect:
                cols["frame"].append(r.index)
                cols["time_s"].append(r.time_s)
                cols["x_m"].append(r.x_m)
                cols["y_m"].append(r.y_m)
                cols["heading_deg"].append(r.heading_deg)
        if on_update is not None:
            on_update(update)
    wall = time.perf_counter() - started
    cpu = time.thread_time() - cpu_started
    out = {k: np.asarray(v) for k, v in cols.items()}
    out["held_by_status"] = np.asarray(held)
    return out, job, (wall, cpu)


def held_frames(job: Any, counted_from_status: int) -> int:
    """Frames the tracker held: its stats() (held_frames) where it has one, else the frames
    whose status said held or jump."""
    stats_fn = getattr(getattr(job, "tracker", None), "stats", None)
    if callable(stats_fn):
        try:
            stats = stats_fn()
        except Exception:  # noqa: BLE001 - a tracker without usable stats: count statuses
            stats = None
        value = stats.get("held_frames") if isinstance(stats, dict) else None
        if value is None and stats is not None:
            value = getattr(stats, "held_frames", None)
        if value is not None:
            return int(value)
    return int(counted_from_status)


def run_case(folder: Path, scenario: str, variant: str, preset: str) -> CaseResult:
    from app.core.evaluation.metrics import Trajectory, evaluate, load_trajectory

    case = CaseResult(scenario, variant, preset)
    try:
        camera, ground, setup, pm_config = load_job_inputs(folder)
        truth = load_trajectory(folder / "truth.csv")
        source = open_source(folder / "video.avi")
        est, job, (wall, cpu) = track_source(
            source,
            camera,
            ground,
            preset,
            pm_config,
            mount_yaw_deg=float(setup.get("mount_yaw_deg", 0.0) or 0.0),
        )
        case.frames = int(len(est["frame"]))
        case.frames_per_second = case.frames / wall if wall > 0 else 0.0
        case.frames_per_cpu_second = case.frames / cpu if cpu > 0 else 0.0
        case.low_confidence_frames = job.summary.low_confidence_frames
        case.held_frames = held_frames(job, int(est["held_by_status"]))
        case.start_yaw_deg = float(truth.heading_deg[0])
        estimate = Trajectory(
            est["frame"], est["time_s"], est["x_m"], est["y_m"], est["heading_deg"]
        )
        case.metrics = evaluate(estimate, truth, pm_config).as_dict()
    except RollerPathError as exc:
        case.error = str(exc)
    except Exception as exc:  # noqa: BLE001 - one broken case must not end the table
        log.exception("bench case %s/%s/%s failed", scenario, variant, preset)
        case.error = f"{type(exc).__name__}: {exc}"
    return case


@contextlib.contextmanager
def single_threaded():
    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


def run_accuracy(
    scenarios: Iterable[str],
    variants: Iterable[str],
    presets: Iterable[str],
    seconds: float | None = None,
    progress: Progress | None = None,
) -> list[CaseResult]:
    out = []
    presets = list(presets)
    with single_threaded():
        for name in scenarios:
            for variant in variants:
                folder = scenario_folder(name, variant, seconds=seconds, progress=progress)
                for preset in presets:
                    case = run_case(folder, name, variant, preset)
                    if progress:
                        m = case.metrics
                        progress(
                            f"{name:14s} {variant:9s} {preset:6s} "
                            + (
                                f"cum {_f(m.get('cumulative_error_pct'))} %  "
                                f"lat {_f(m.get('max_lateral_error_m'), 3)} m  "
                                f"hdg0 {_f(m.get('first_heading_error_deg'), 3)}  "
                                f"hdgN {_f(m.get('final_heading_error_deg'))}  "
                                f"held {case.held_frames}  "
                                f"{case.frames_per_cpu_second:.0f} frames/CPU-s"
                                if not case.error
                                else f"FAILED: {case.error}"
                            )
                        )
                    out.append(case)
    return out


# ===================================================================== speed
def _scaled_inputs(folder: Path, width: int, height: int, out: Path) -> Path:
    """A copy of a scenario folder upscaled to width x height: video, calibration, setup."""
    if (out / ".complete").is_file():
        return out
    tmp = out.with_name(out.name + f".tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    camera = load_camera(folder / "calibration.yaml")
    setup = load_setup(folder / "setup.json")
    sx = width / camera.image_width
    sy = height / camera.image_height
    k = camera.camera_matrix.copy()
    # cv2.resize maps pixel centres: u' = (u + 0.5) * s - 0.5
    k[0, 0] *= sx
    k[1, 1] *= sy
    k[0, 2] = (k[0, 2] + 0.5) * sx - 0.5
    k[1, 2] = (k[1, 2] + 0.5) * sy - 0.5
    scaled = CameraModel(
        width,
        height,
        k,
        camera.distortion_coefficients,
        camera_name=f"{camera.camera_name} scaled to {width}x{height}",
    )
    save_camera(scaled, tmp / "calibration.yaml")
    pts = np.asarray(setup["points_px"], dtype=float)
    pts[:, 0] = (pts[:, 0] + 0.5) * sx - 0.5
    pts[:, 1] = (pts[:, 1] + 0.5) * sy - 0.5
    setup = dict(setup, points_px=pts.tolist(), image_width=width, image_height=height)
    (tmp / "setup.json").write_text(json.dumps(setup, indent=2))
    shutil.copy2(folder / "truth.csv", tmp / "truth.csv")
    src = cv2.VideoCapture(str(folder / "video.avi"))
    fps = src.get(cv2.CAP_PROP_FPS) or 15.0
    writer = cv2.VideoWriter(
        str(tmp / "video.avi"), cv2.VideoWriter.fourcc(*"MJPG"), fps, (width, height), False
    )
    while True:
        ok, frame = src.read()
        if not ok:
            break
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
        writer.write(cv2.resize(grey, (width, height), interpolation=cv2.INTER_LINEAR))
    src.release()
    writer.release()
    (tmp / ".complete").write_text("{}\n")
    shutil.rmtree(out, ignore_errors=True)
    os.replace(tmp, out)
    return out


def run_speed(
    scenario: str = "freeway-day-a",
    seconds: float = 20.0,
    preset: str = "high",
    progress: Progress | None = None,
) -> list[dict]:
    """High-preset frames per second (one core, decoding included) at 320x240 and 1280x720."""
    base = scenario_folder(scenario, "base", seconds=seconds, progress=progress)
    hd = _scaled_inputs(base, 1280, 720, base.with_name(base.name + "-1280x720"))
    rows = []
    with single_threaded():
        for folder, label in ((base, "320x240"), (hd, "1280x720")):
            case = run_case(folder, scenario, label, preset)
            rows.append(
                {
                    "size": label,
                    "preset": preset,
                    "frames": case.frames,
                    "frames_per_second": round(case.frames_per_second, 1),
                    "frames_per_cpu_second": round(case.frames_per_cpu_second, 1),
                    "cumulative_error_pct": case.metrics.get("cumulative_error_pct"),
                    "error": case.error,
                }
            )
            if progress:
                progress(
                    f"speed {label}: {case.frames_per_cpu_second:.0f} frames/CPU-s, "
                    f"{case.frames_per_second:.0f} frames/s wall ({case.frames} frames)"
                )
    return rows


# ===================================================================== memory
def rss_mb() -> float:
    """Resident memory of this process in MB (current where the OS tells it, else peak)."""
    status = Path("/proc/self/status")
    if status.is_file():
        for line in status.read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    try:
        import resource

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0
    except (ImportError, OSError):
        return float("nan")


class PingPongSource(FrameSource):
    """A short clip played forwards, backwards, forwards ... for `total_frames` frames."""

    def __init__(self, clip: list[np.ndarray], fps: float, total_frames: int, description: str):
        super().__init__()
        if len(clip) < 2:
            raise BenchError("The memory check needs a clip of at least two frames.")
        self._clip = clip
        self.fps = fps
        self.frame_count = int(total_frames)
        self.size = (clip[0].shape[1], clip[0].shape[0])
        self.description = description
        self._i = 0

    def _read(self, timeout_s):
        from app.core.frames.sources import Frame

        if self._i >= self.frame_count:
            return None
        period = 2 * (len(self._clip) - 1)
        k = self._i % period
        j = k if k < len(self._clip) else period - k
        frame = Frame(self._i, self._i / self.fps, self._clip[j])
        self._i += 1
        return frame


def run_memory(
    total_frames: int = 108_000,
    scenario: str = "freeway-day-a",
    clip_seconds: float = 20.0,
    preset: str = "high",
    progress: Progress | None = None,
) -> dict:
    """Stream `total_frames` frames through JobRun; resident memory at start, middle and end."""
    folder = scenario_folder(scenario, "base", seconds=clip_seconds, progress=progress)
    camera, ground, _setup, pm_config = load_job_inputs(folder)
    with open_source(folder / "video.avi") as video:
        clip = [f.image for f in video.frames()]
        fps = video.fps
    source = PingPongSource(clip, fps, total_frames, f"{scenario} clip to and fro")
    samples: list[tuple[int, float]] = []
    marks = {1000, total_frames // 4, total_frames // 2, 3 * total_frames // 4, total_frames}
    last_print = [time.monotonic()]

    def watch(update) -> None:
        n = update.frames_done
        if update.result is not None and n in marks:
            samples.append((n, rss_mb()))
        if progress and time.monotonic() - last_print[0] > 10:
            last_print[0] = time.monotonic()
            progress(f"memory check: {n}/{total_frames} frames, {rss_mb():.0f} MB")

    start_mb = rss_mb()
    with single_threaded():
        # collect=False: the bench itself keeps nothing per frame, so growth is the pipeline's
        _est, job, (wall, _cpu) = track_source(
            source, camera, ground, preset, pm_config, on_update=watch, collect=False
        )
    by_frame = dict(samples)
    first = by_frame.get(1000, start_mb)
    middle = by_frame.get(total_frames // 2, float("nan"))
    end = by_frame.get(total_frames, rss_mb())
    return {
        "frames": job.summary.frames,
        "hours_at_fps": round(total_frames / fps / 3600.0, 2),
        "rss_mb_before": round(start_mb, 1),
        "rss_mb_start": round(first, 1),
        "rss_mb_middle": round(middle, 1),
        "rss_mb_end": round(end, 1),
        "rss_mb_growth_start_to_end": round(end - first, 1),
        "samples": [{"frame": n, "rss_mb": round(m, 1)} for n, m in samples],
        "frames_per_second": round(job.summary.frames / wall, 1) if wall > 0 else 0.0,
        "area_rolled_m2": round(job.passmap.statistics().area_rolled_m2, 1),
    }


# ===================================================================== table
def _f(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{float(value):.{digits}f}"


TABLE_HEADER = (
    "| scenario | variant | preset | per-pass err mean % | max % | cumulative % | "
    "max lateral m | map exact % | within-1 % | heading err first frame deg | "
    "heading err last frame deg | held frames | frames/s (1 core) | target |"
)
TABLE_COLUMNS = 14


# Issue 15's figures for auto and high. Roller sites: per pass <= 0.5 %, lateral <= 0.10 m,
# map >= 95 % exact, first-frame heading within 0.1 deg; with vibration or moving objects:
# lateral <= 0.15 m and map >= 90 %. Car-like street scenes: distance error <= 5 %, heading
# <= 2 deg after the turns, no frame held (the simulator puts no jump there).
TARGETS = {
    "pass_max_pct": 0.5,
    "lateral_m": 0.10,
    "exact_pct": 95.0,
    "first_heading_deg": 0.1,
    "variant_lateral_m": 0.15,
    "variant_exact_pct": 90.0,
    "car_distance_pct": 5.0,
    "car_heading_deg": 2.0,
}


def is_car_case(scenario: str) -> bool:
    return scenario.startswith("city-")


def meets_target(case: CaseResult) -> bool | None:
    """True/False for auto and high (None for the other presets, which need only not fail)."""
    if case.preset not in ("auto", "high"):
        return None
    if case.error:
        return False
    m = case.metrics
    t = TARGETS
    try:
        if is_car_case(case.scenario):
            return bool(
                m["cumulative_error_pct"] <= t["car_distance_pct"]
                and abs(m["final_heading_error_deg"]) <= t["car_heading_deg"]
                and case.held_frames == 0
            )
        if case.variant == "base":
            return bool(
                m["pass_length_error_pct_max"] <= t["pass_max_pct"]
                and m["max_lateral_error_m"] <= t["lateral_m"]
                and m["passmap_exact_pct"] >= t["exact_pct"]
                and abs(m["first_heading_error_deg"]) <= t["first_heading_deg"]
            )
        return bool(
            m["max_lateral_error_m"] <= t["variant_lateral_m"]
            and m["passmap_exact_pct"] >= t["variant_exact_pct"]
        )
    except (KeyError, TypeError):  # a metric is missing or None (e.g. no complete pass)
        return False


def format_table(cases: Iterable[CaseResult]) -> str:
    lines = [TABLE_HEADER, "|" + "---|" * TABLE_COLUMNS]
    for c in cases:
        m = c.metrics
        if c.error:
            lines.append(
                f"| {c.scenario} | {c.variant} | {c.preset} | failed: {c.error[:60]} "
                + "| " * (TABLE_COLUMNS - 5)
                + "| no |"
            )
            continue
        verdict = {True: "yes", False: "no", None: ""}[meets_target(c)]
        lines.append(
            f"| {c.scenario} | {c.variant} | {c.preset} "
            f"| {_f(m.get('pass_length_error_pct_mean'))} | {_f(m.get('pass_length_error_pct_max'))} "
            f"| {_f(m.get('cumulative_error_pct'))} | {_f(m.get('max_lateral_error_m'), 3)} "
            f"| {_f(m.get('passmap_exact_pct'), 1)} | {_f(m.get('passmap_within1_pct'), 1)} "
            f"| {_f(m.get('first_heading_error_deg'), 3)} "
            f"| {_f(m.get('final_heading_error_deg'), 2)} | {c.held_frames} "
            f"| {c.frames_per_cpu_second:.0f} | {verdict} |"
        )
    return "\n".join(lines)


def format_speed(rows: Iterable[dict]) -> str:
    lines = [
        "| image size | preset | frames | frames per CPU-second (one core, decoding included) "
        "| frames/s wall clock |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        if r.get("error"):
            lines.append(
                f"| {r['size']} | {r['preset']} | {r['frames']} | failed: {r['error'][:50]} | |"
            )
            continue
        lines.append(
            f"| {r['size']} | {r['preset']} | {r['frames']} | {r['frames_per_cpu_second']:.0f} "
            f"| {r['frames_per_second']:.0f} |"
        )
    return "\n".join(lines)


def format_memory(mem: dict) -> str:
    return (
        f"memory over {mem['frames']} frames ({mem['hours_at_fps']} h at the clip's rate): "
        f"RSS start {mem['rss_mb_start']:.0f} MB, middle {mem['rss_mb_middle']:.0f} MB, end "
        f"{mem['rss_mb_end']:.0f} MB (growth {mem['rss_mb_growth_start_to_end']:+.1f} MB), "
        f"{mem['frames_per_second']:.0f} frames/s"
    )
