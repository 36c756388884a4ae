"""The tracking form's run, described as a `JobPlan` (no widgets, no Qt).

The form's choices (source kind and value, roller, targets, preset and tuned parameters, region
rows, pacing, job details) become a `app.core.jobs.setup.JobPlan`, and the run is started by
`open_job` exactly as the command line starts it. What is particular to the form:

* the demo and any simulator folder bring their own calibration and ground plane; for the
  demo, also the drum offset of its roller;
* a camera, another video or an image folder use the calibration and homography chosen last
  (settings `last_calibration`, `last_homography`); without a homography the run is refused
  with directions to the ground-plane form;
* a radiometric calibration (R.yaml) chosen in the form goes to `JobPlan.radiometric`: the
  set-up opens the 16-bit source and records temperatures, or warns why it cannot;
* every run is recorded: a uniquely named job in the settings' archive, or a job folder when the
  archive cannot be opened.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from app.core.camera import CameraModel
from app.core.errors import SourceError
from app.core.jobs.setup import JobPlan
from app.core.passmap import PassMapConfig
from app.core.progress import Progress
from app.core.settings import Settings

SOURCE_KINDS = ("demo", "camera", "video", "folder")
NO_GROUND_PLANE = (
    "No ground plane yet: open “Ground Plane (homography)” from the start window, pick the mat "
    "edges and save, then start tracking again."
)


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
    """Ready-made inputs for a run from a given source (tests, previews)."""

    camera: CameraModel
    ground: Any  # app.core.ground.GroundPlane


@dataclass
class RunRequest:
    choice: SourceChoice
    settings: Settings
    passmap_config: PassMapConfig
    preset: str
    overrides: dict
    rows: tuple[int, int] | None
    realtime: bool
    record: bool
    details: dict = field(default_factory=dict)  # project, lot, operator ... for the archive
    source_factory: Callable[[], Any] | None = None  # tests: a ready FrameSource ...
    setup: JobSetup | None = None  # ... with its camera and ground plane
    tracker_factory: Callable[..., Any] | None = None
    radiometric: str | None = None  # counts -> C conversion (R.yaml): temperatures


def job_plan(
    request: RunRequest,
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> JobPlan:
    """The plan of the form's run."""
    choice = request.choice
    pm = request.passmap_config
    source: Any = request.source_factory() if request.source_factory else choice.spec()
    sky, ground_row = request.rows if request.rows else (None, None)
    ready = request.setup
    name = None
    if request.record:
        what = getattr(source, "description", None) or str(source) or "job"
        name = f"{what} {time.strftime('%Y-%m-%d %H:%M:%S')}"
    return JobPlan(
        source=source,
        settings=request.settings,
        use_last_homography=True,
        no_homography_hint=NO_GROUND_PLANE,
        camera=ready.camera if ready else None,
        ground=ready.ground if ready else None,
        scene={} if ready else None,
        preset=request.preset,
        overrides=dict(request.overrides),
        sky_row=sky,
        ground_row=ground_row,
        roller_width_m=pm.roller_width_m,
        required_passes=pm.required_passes,
        cell_size_m=pm.cell_size_m,
        # the demo's roller brings its own drum offset
        reference_offset_m=None if choice.kind == "demo" else pm.reference_offset_m,
        over_margin=pm.over_margin,
        max_frames=choice.max_frames,
        realtime=request.realtime,
        record_to_settings_archive=request.record,
        job_name=name,
        details=dict(request.details),
        tracker_factory=request.tracker_factory,
        progress=progress,
        should_stop=should_stop,
        radiometric=request.radiometric or None,
    )
