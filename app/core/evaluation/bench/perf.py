"""The speed check (320x240 and an upscaled 1280x720 clip) and the memory check (a long ping-pong source)."""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from app.core.camera import CameraModel, load_camera, save_camera
from app.core.evaluation.bench.cases import BenchError, scenario_folder
from app.core.evaluation.bench.run import (
    load_job_inputs,
    open_case_job,
    run_case,
    single_threaded,
    track_job,
)
from app.core.frames.sources import FrameSource, open_source
from app.core.jobs.output import load_setup
from app.core.progress import Progress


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
                    None,
                    f"speed {label}: {case.frames_per_cpu_second:.0f} frames/CPU-s, "
                    f"{case.frames_per_second:.0f} frames/s wall ({case.frames} frames)",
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
    camera, ground, setup, _pm_config = load_job_inputs(folder)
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
            progress(None, f"memory check: {n}/{total_frames} frames, {rss_mb():.0f} MB")

    start_mb = rss_mb()
    with single_threaded():
        # collect=False: the bench itself keeps nothing per frame, so growth is the pipeline's
        job = open_case_job(source, preset, camera=camera, ground=ground, scene=setup)
        _est, (wall, _cpu) = track_job(job, on_update=watch, collect=False)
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
