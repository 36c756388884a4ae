"""What a tracking run needs besides its frames, found for the source the operator chose.

Runs in the tracking form's worker thread (the demo scene may be rendered on first use), never
touches a widget, and imports no Qt: it is plain Python next to the form that uses it.

* The built-in demo and any simulator folder (a video beside `calibration.yaml` and
  `setup.json`) bring their own calibration, ground plane and roller set-up.
* A camera, another video or an image folder use the calibration and homography files chosen
  last (settings `last_calibration`, `last_homography`); without a homography there is no way to
  turn pixels into metres, so the run is refused with a message that says where to make one.

When the archive module is missing or the archive cannot be opened, `FolderRecorder` keeps the
run anyway: trajectory CSV and each zone's pass map (CSV + PNG) in
`user_data_dir()/jobs/<timestamp>/`, written atomically when the run ends.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.core import paths
from app.core.camera import CameraModel, load_camera
from app.core.errors import RollerPathError, SourceError
from app.core.fileio import atomic_write_text
from app.core.passmap import PassGrid, PassMapStats, save_passmap_csv, save_passmap_png
from app.core.settings import Settings

log = logging.getLogger(__name__)

SOURCE_KINDS = ("demo", "camera", "video", "folder")


@dataclass(frozen=True)
class SourceChoice:
    kind: str  # demo | camera | video | folder
    value: str = ""  # camera index, file or folder
    max_frames: int | None = None  # stop after this many frames (demo previews, tests)

    def spec(self) -> str:
        if self.kind == "demo":
            return "demo"
        if not self.value.strip():
            what = {"camera": "a camera number", "video": "a video file", "folder": "a folder"}
            raise SourceError(f"Choose {what.get(self.kind, 'a source')} first.")
        return self.value.strip()


@dataclass
class JobSetup:
    camera: CameraModel
    ground: Any  # app.core.ground.GroundPlane
    setup: dict = field(default_factory=dict)  # simulator setup.json, if any
    calibration_file: str = ""
    homography_file: str = ""
    folder: Path | None = None  # the scene folder of the demo / a simulator video


def _scene_folder(path: Path) -> Path | None:
    folder = path if path.is_dir() else path.parent
    if (folder / "setup.json").is_file() and (folder / "calibration.yaml").is_file():
        return folder
    return None


def setup_from_scene(folder: Path) -> JobSetup:
    """Calibration, ground plane and roller set-up of a simulator / demo folder."""
    from app.core.jobs.output import ground_from_setup, load_setup

    setup = load_setup(folder / "setup.json")
    camera = load_camera(folder / "calibration.yaml")
    ground = ground_from_setup(camera, setup, str(folder / "setup.json"))
    return JobSetup(camera, ground, setup, str(folder / "calibration.yaml"), "", folder)


def resolve_setup(
    choice: SourceChoice,
    settings: Settings,
    progress: Callable | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> JobSetup:
    """Camera model and ground plane for the chosen source (may render the demo: slow once)."""
    if choice.kind == "demo":
        try:
            from app.core.frames.demo import demo_job
        except ImportError as exc:
            raise SourceError(
                "The built-in demo scene is not available in this build (app.core.frames.demo is missing)."
            ) from exc
        import inspect

        kwargs: dict[str, Any] = {"progress": progress}
        if should_stop is not None and "should_stop" in inspect.signature(demo_job).parameters:
            kwargs["should_stop"] = should_stop
        return setup_from_scene(Path(demo_job(**kwargs)))
    if choice.kind in ("video", "folder"):
        folder = _scene_folder(Path(choice.spec()).expanduser())
        if folder is not None:
            return setup_from_scene(folder)
    from app.core.ground import load_ground

    calibration = settings.last_calibration or str(paths.default_calibration_file())
    camera = load_camera(calibration)
    if not settings.last_homography:
        raise RollerPathError(
            "No ground plane yet: open “Ground Plane (homography)” from the start window, pick "
            "the mat edges and save, then start tracking again."
        )
    ground = load_ground(settings.last_homography)
    return JobSetup(camera, ground, {}, calibration, settings.last_homography, None)


# ---------------------------------------------------------------------- fallback recording
class FolderRecorder:
    """The `Recorder` protocol without the archive: a folder per job, written at the end."""

    def __init__(self, folder: Path | None = None, metadata: dict | None = None) -> None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.folder = Path(folder) if folder else paths.user_data_dir() / "jobs" / stamp
        self.metadata = dict(metadata or {})
        self.rows: list[str] = []
        self.events: list[tuple[float, str, str]] = []
        self.zones: dict[int, tuple[PassGrid, PassMapStats]] = {}
        self.status = "recording"
        self._zone = 1

    def on_frame(self, result: Any) -> None:
        self.rows.append(
            f"{result.index},{result.time_s:.4f},{result.x_m:.4f},{result.y_m:.4f},"
            f"{result.heading_deg:.3f},{self._zone},{result.n_features},{result.confidence:.3f}"
        )

    def on_event(self, kind: str, message: str = "") -> None:
        self.events.append((time.time(), kind, message))
        if kind == "new_zone":
            self._zone += 1

    def on_passmap(self, zone: int, grid: PassGrid, stats: PassMapStats) -> None:
        self.zones[zone] = (grid, stats)

    def close(self, status: str) -> None:
        self.status = status
        f = self.folder
        header = "frame,time_s,x_m,y_m,heading_deg,zone,n_features,confidence"
        atomic_write_text(f / "trajectory.csv", "\n".join([header, *self.rows]) + "\n")
        required = int(self.metadata.get("required_passes", 4))
        for zone, (grid, _stats) in self.zones.items():
            save_passmap_csv(grid, f / f"passmap_zone{zone}.csv")
            save_passmap_png(grid, f / f"passmap_zone{zone}.png", required, scale=4)
        info = {
            "status": status,
            "metadata": self.metadata,
            "events": [{"time": t, "kind": k, "message": m} for t, k, m in self.events],
            "zones": {
                str(z): s.__dict__ | {"histogram": {str(k): v for k, v in s.histogram.items()}}
                for z, (_g, s) in self.zones.items()
            },
        }
        atomic_write_text(f / "job.json", json.dumps(info, indent=2, default=str) + "\n")
        log.info("job recorded in %s (%s)", f, status)


def make_recorder(settings: Settings, name: str, **metadata: Any) -> tuple[Any, str]:
    """The archive's recorder when possible, else a job folder; and where it records."""
    try:
        from app.core.archive.store import Archive
    except ImportError:
        rec = FolderRecorder(metadata=metadata)
        return rec, f"job folder {rec.folder}"
    try:
        archive = Archive.open(settings.archive_file())
        try:
            rec = archive.start_job(archive.unique_name(name), **metadata)
        finally:
            archive.close()
        return rec, f"archive job “{rec.name}”"
    except RollerPathError as exc:
        log.warning("archive unavailable (%s); recording to a job folder", exc)
        rec = FolderRecorder(metadata=metadata)
        return rec, f"job folder {rec.folder} (archive unavailable: {exc})"


def limit_frames(source: Any, max_frames: int | None) -> Any:
    """`source`, ending after `max_frames` frames (None: unchanged)."""
    if not max_frames:
        return source
    from app.core.frames.sources import Frame, FrameSource

    class _Limited(FrameSource):
        def __init__(self) -> None:
            super().__init__()
            self.inner = source
            self.description = source.description
            self.fps = source.fps
            self.size = source.size
            total = source.frame_count
            self.frame_count = min(total, max_frames) if total else max_frames
            self.is_live = source.is_live
            self._delivered = 0

        def _read(self, timeout_s: float | None) -> Any:
            if self._delivered >= max_frames:
                return None
            item = self.inner.read(timeout_s) if self.is_live else self.inner.read()
            if isinstance(item, Frame):
                self._delivered += 1
            return item

        def _close(self) -> None:
            self.inner.close()

    return _Limited()
