"""One accuracy case: track a rendered scenario's video through the real pipeline and score it."""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.core.camera import CameraModel, load_camera
from app.core.errors import RollerPathError
from app.core.evaluation.bench.cases import scenario_folder
from app.core.evaluation.bench.report import _f, meets_target
from app.core.jobs.output import ground_from_setup, load_setup
from app.core.jobs.session import JobRun
from app.core.jobs.setup import JobPlan, open_job, passmap_config_for
from app.core.passmap import PassMapConfig
from app.core.progress import Progress
from app.core.trajectory import POSE_COLUMNS

log = logging.getLogger(__name__)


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
    """Camera, ground plane, setup and pass-map configuration of a simulator folder, by the
    job set-up's rules (app.core.jobs.setup)."""
    setup = load_setup(folder / "setup.json")
    camera = load_camera(folder / "calibration.yaml")
    ground = ground_from_setup(camera, setup, str(folder / "setup.json"))
    return camera, ground, setup, passmap_config_for(JobPlan(source=folder), setup)


def open_case_job(source: Any, preset: str, **plan: Any) -> JobRun:
    """The `JobRun` of a bench case through the one job set-up (`JobPlan` -> `open_job`): a
    simulator video finds its calibration.yaml and setup.json (ground picks, pass-map figures,
    camera mount yaw) beside it; a ready-made source takes `camera`, `ground` and `scene`.
    The settings are the defaults (never the user's settings file), nothing is recorded."""
    return open_job(JobPlan(source=source, preset=preset, **plan))


def track_job(
    job: JobRun,
    should_stop: Callable[[], bool] | None = None,
    on_update: Callable[[Any], None] | None = None,
    collect: bool = True,
) -> tuple[dict[str, np.ndarray], tuple[float, float]]:
    """Run a job: the estimated trajectory arrays, and the wall time and this thread's CPU
    time it took (decoding, tracking and pass map all run here)."""
    cols: dict[str, list[float]] = {k: [] for k in POSE_COLUMNS}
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
    return out, (wall, cpu)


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
        truth = load_trajectory(folder / "truth.csv")
        job = open_case_job(folder / "video.avi", preset)
        pm_config = job.inputs.passmap_config
        est, (wall, cpu) = track_job(job)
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
    seed: int = 0,
) -> list[CaseResult]:
    """Every scenario x variant x preset case, rendered with the simulator's `seed` (0: the
    bench's own renders; others: the same sites with other textures, start yaws, speeds)."""
    out: list[CaseResult] = []
    scenarios, variants, presets = list(scenarios), list(variants), list(presets)
    total = len(scenarios) * len(variants) * len(presets)
    with single_threaded():
        for name in scenarios:
            for variant in variants:
                folder = scenario_folder(
                    name, variant, seconds=seconds, seed=seed, progress=progress
                )
                for preset in presets:
                    case = run_case(folder, name, variant, preset)
                    if progress:
                        m = case.metrics
                        progress(
                            None,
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
                            ),
                        )
                    out.append(case)
                    if progress:
                        progress(len(out) / max(1, total), "")
    return out
