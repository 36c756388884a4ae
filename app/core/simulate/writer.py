"""Writing a scenario folder: the MJPG video, truth, calibration, setup and the truth pass map."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import cv2

from app.core.camera import save_camera
from app.core.evaluation.metrics import save_trajectory
from app.core.fileio import WriteError, atomic_path, atomic_write_text
from app.core.progress import Progress
from app.core.simulate.city import CityScenario
from app.core.simulate.common import (
    SimulationCancelled,
    SimulationError,
)

if TYPE_CHECKING:
    from app.core.simulate.scenarios import Scenario


# --------------------------------------------------------------------- writing
def _open_writer(path: Path, fps: float, size: tuple[int, int]) -> cv2.VideoWriter:
    fourcc = cv2.VideoWriter.fourcc(*"MJPG")
    writer = cv2.VideoWriter(str(path), fourcc, fps, size, isColor=False)
    if not writer.isOpened():
        raise WriteError(f"OpenCV cannot write an MJPG video at {path}.")
    try:
        writer.set(cv2.VIDEOWRITER_PROP_QUALITY, 95)
    except cv2.error:
        pass
    return writer


def write_scenario(
    scenario: Scenario | CityScenario,
    out_dir: str | os.PathLike,
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
    stats: dict | None = None,
) -> Path:
    """Render and write a scenario folder; returns the folder.

    Files: video.avi (MJPG, grey), truth.csv, calibration.yaml, setup.json, truth_passmap.csv
    and truth_passmap.png. Every file is written under a temporary name and renamed when done;
    a stop request (should_stop() true) raises SimulationCancelled and leaves no video behind.
    `stats` (optional dict) receives render_s, encode_s, frames.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SimulationError(f"Cannot create the folder {out}: {exc.strerror or exc}") from exc
    n = scenario.frame_count
    size = (scenario.camera.image_width, scenario.camera.image_height)
    render_s = 0.0
    encode_s = 0.0
    report_every = max(1, n // 100)

    def complete_video(path: Path) -> None:
        # OpenCV's writer does not report a full disk: it leaves a short file. Read the
        # container's frame count back before the video replaces anything.
        cap = cv2.VideoCapture(str(path))
        try:
            found = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
        finally:
            cap.release()
        if found != n:
            raise WriteError(
                f"Could not write {out / 'video.avi'}: {found} of {n} frames came out (disk full?)."
            )

    with atomic_path(out / "video.avi", verify=complete_video) as tmp:
        writer = _open_writer(tmp, scenario.fps, size)
        try:
            for i in range(n):
                if should_stop is not None and should_stop():
                    raise SimulationCancelled(f"Writing the scene {scenario.name} was stopped.")
                t0 = time.perf_counter()
                frame = scenario.render_frame(i)
                t1 = time.perf_counter()
                writer.write(frame)
                t2 = time.perf_counter()
                render_s += t1 - t0
                encode_s += t2 - t1
                if progress is not None and (i % report_every == 0 or i == n - 1):
                    progress((i + 1) / n, f"rendering frame {i + 1} of {n}")
        finally:
            writer.release()
    save_trajectory(scenario.truth, out / "truth.csv")
    save_camera(scenario.camera, out / "calibration.yaml")
    atomic_write_text(out / "setup.json", json.dumps(scenario.setup, indent=2) + "\n")
    from app.core.passmap import passmap_from_trajectory, save_passmap_csv, save_passmap_png

    tr = scenario.truth
    grid = passmap_from_trajectory(tr.x_m, tr.y_m, tr.heading_deg, scenario.passmap_config()).grid()
    save_passmap_csv(grid, out / "truth_passmap.csv")
    save_passmap_png(grid, out / "truth_passmap.png", scenario.spec.required_passes)
    if progress is not None:
        progress(1.0, f"wrote {n} frames to {out}")
    if stats is not None:
        stats.update({"render_s": render_s, "encode_s": encode_s, "frames": n})
    return out
