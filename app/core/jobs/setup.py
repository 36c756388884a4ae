"""The one job set-up: inputs -> pass-map config -> tracker config -> recorder -> `JobRun`.

The command line (`track`), the tracking form and the self-test describe a run as a `JobPlan`
and start it with `open_job(plan)`. The set-up happens in this order, and each step's choice
follows the same rule for every caller:

1. The source opens first, so a bad source is named before anything else ("demo" is the
   built-in scene, rendered on first use: `app.core.frames.demo`).
2. The inputs: the calibration is the plan's file, else the simulator folder's
   calibration.yaml, else the settings' last calibration (when that file still exists), else
   the shipped default camera. The ground plane is the plan's homography file, else the
   simulator setup's picks (setup.json beside the video), else (when the plan allows it) the
   settings' last homography; without one the run is refused with the plan's hint.
3. The pass-map config: each figure given in the plan, else the simulator setup's, else the
   settings'.
4. The tracker config: the preset and region rows (default: the homography's suggestion),
   checked against the image height, plus the roller profile of the settings (maximum speed
   and turn rate).
5. The image sizes of calibration, homography and source must agree (`check_sizes`).
6. The recorder: the plan's own recorders plus the archive (a named job in a given archive, or
   a uniquely named job in the settings' archive falling back to a job folder).

`resolve_job(plan)` does steps 1-5 and returns `JobInputs`; `open_job(plan, inputs)` adds the
recorder and returns the `JobRun`. On any error everything opened so far is closed again.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.core import paths
from app.core.camera import CameraModel, load_camera
from app.core.errors import RollerPathError
from app.core.frames.base import FrameSource, limit_frames
from app.core.ground import GroundPlane, PickInputs, load_ground
from app.core.jobs.output import (
    FolderRecorder,
    MultiRecorder,
    find_setup,
    ground_from_setup,
    load_setup,
)
from app.core.jobs.session import JobRun, Recorder, check_sizes
from app.core.passmap import PassMapConfig
from app.core.progress import Progress
from app.core.settings import Settings

log = logging.getLogger(__name__)

NO_HOMOGRAPHY_HINT = (
    "No ground plane: give the homography file made with the ground-plane form or "
    "`python -m app homography`."
)
# the job details an operator may give (recorded in the archive's job metadata)
JOB_DETAILS = ("project", "lot", "lift", "lane", "mix", "roller", "operator", "site", "notes")


@dataclass
class JobPlan:
    """Everything a run needs, as the caller chose it; None means "the usual default"."""

    source: Any  # a spec ("demo", a file, folder, pattern or camera index) or a FrameSource
    settings: Settings = field(default_factory=Settings)
    calibration: str | Path | None = None
    homography: str | Path | None = None
    use_last_homography: bool = False  # fall back to settings.last_homography (the forms)
    no_homography_hint: str = NO_HOMOGRAPHY_HINT
    camera: CameraModel | None = None  # ready-made inputs (tests, the self-test) ...
    ground: GroundPlane | None = None  # ... instead of files
    scene: dict | None = None  # a simulator setup given directly
    preset: str | None = None
    overrides: dict = field(default_factory=dict)  # tuned parameters of the preset
    sky_row: int | None = None
    ground_row: int | None = None
    roller_width_m: float | None = None
    required_passes: int | None = None
    cell_size_m: float | None = None
    reference_offset_m: float | None = None
    camera_lever_m: float | None = None  # the camera ahead of its turning axle (m)
    over_margin: int | None = None
    fps: float | None = None
    backend: str | None = None
    max_frames: int | None = None  # the source ends after this many frames
    realtime: bool = False
    recorders: Sequence[Any] = ()  # recorders of the caller (trajectory file ...)
    archive: str | Path | None = None  # record into this archive ...
    job_name: str | None = None  # ... as this job (exactly this name)
    record_to_settings_archive: bool = False  # or: the settings' archive, a unique name
    details: dict = field(default_factory=dict)  # job details: project, lot, operator ...
    keep_results: bool = False
    tracker_factory: Callable[..., Any] | None = None
    progress: Progress | None = None  # while the demo scene renders
    should_stop: Callable[[], bool] | None = None
    radiometric: Any = None  # counts -> C conversion (R.yaml or Conversion): temperatures


@dataclass
class JobInputs:
    """What `resolve_job` found for a plan."""

    source: FrameSource
    camera: CameraModel
    ground: GroundPlane
    passmap_config: PassMapConfig
    tracker_config: Any  # app.core.vo.tracker.TrackerConfig
    preset: str
    calibration_file: Path | None
    homography_file: Path | None
    ground_source: str  # where the ground plane came from, in words
    scene: dict = field(default_factory=dict)  # the simulator setup (setup.json), if any
    scene_file: Path | None = None
    warnings: list[str] = field(default_factory=list)
    thermal: Any = None  # the radiometric conversion in use (app.core.thermal), or None

    @property
    def sky_row(self) -> int:
        return int(self.tracker_config.sky_row)

    @property
    def ground_row(self) -> int:
        return int(self.tracker_config.ground_row)

    @property
    def scene_folder(self) -> Path | None:
        return self.scene_file.parent if self.scene_file else None


# ---------------------------------------------------------------------- step 1: the source
def open_frames(plan: JobPlan) -> FrameSource:
    """The plan's source, opened (the demo resolved, the frame limit applied)."""
    from app.core.frames.demo import is_demo, open_demo
    from app.core.frames.sources import open_source

    spec = plan.source
    if isinstance(spec, FrameSource):
        source = spec
    elif is_demo(spec):
        source = open_demo(plan.progress, plan.should_stop, fps=plan.fps)
    else:
        from app.core.thermal import attach

        backend = plan.backend or plan.settings.camera_backend
        kw = {"fps": plan.fps} if plan.fps else {}
        source = attach.open_source(
            spec, plan.radiometric, plan.fps, lambda: open_source(spec, backend=backend, **kw), []
        )
    return limit_frames(source, plan.max_frames)


# ---------------------------------------------------------------------- step 2: the inputs
def _calibration(plan: JobPlan, scene_file: Path | None, warnings: list[str]) -> Path:
    if plan.calibration:
        return Path(plan.calibration)
    if scene_file is not None and (scene_file.parent / "calibration.yaml").is_file():
        return scene_file.parent / "calibration.yaml"
    last = plan.settings.last_calibration
    if last and Path(last).is_file():
        return Path(last)
    if last:
        warnings.append(
            f"the last calibration {last} no longer exists; using the shipped default camera"
        )
    return paths.default_calibration_file()


def _ground(
    plan: JobPlan, camera: CameraModel, scene: dict, scene_file: Path | None
) -> tuple[GroundPlane, Path | None, str]:
    if plan.ground is not None:
        return plan.ground, None, "given"
    if plan.homography:
        path = Path(plan.homography)
        return load_ground(path), path, str(path)
    if scene:
        where = str(scene_file) if scene_file else "the simulator setup"
        return ground_from_setup(camera, scene, where), None, f"built from {where}"
    if plan.use_last_homography and plan.settings.last_homography:
        path = Path(plan.settings.last_homography)
        return load_ground(path), path, str(path)
    raise RollerPathError(plan.no_homography_hint)


def _pick(value: Any, scene: dict, key: str, default: Any) -> Any:
    if value is not None:
        return value
    if key in scene:
        return type(default)(scene[key])
    return default


def passmap_config_for(plan: JobPlan, scene: dict) -> PassMapConfig:
    s = plan.settings
    config = PassMapConfig(
        cell_size_m=_pick(plan.cell_size_m, scene, "cell_size_m", float(s.cell_size_m)),
        roller_width_m=_pick(plan.roller_width_m, scene, "roller_width_m", float(s.roller_width_m)),
        required_passes=_pick(
            plan.required_passes, scene, "required_passes", int(s.required_passes)
        ),
        reference_offset_m=_pick(plan.reference_offset_m, scene, "reference_offset_m", 0.0),
    )
    if plan.over_margin is not None:
        config = dataclasses.replace(config, over_margin=int(plan.over_margin))
    try:
        config.validate()
    except RollerPathError:
        raise
    except ValueError as exc:
        raise RollerPathError(str(exc)) from exc
    return config


def tracker_config_for(
    plan: JobPlan, camera: CameraModel, ground: GroundPlane, scene: dict | None = None
) -> Any:
    from app.core.vo.tracker import TrackerConfig

    preset = plan.preset or plan.settings.preset
    sky_row = plan.sky_row if plan.sky_row is not None else int(ground.sky_row)
    ground_row = plan.ground_row if plan.ground_row is not None else int(ground.ground_row)
    height = camera.image_height
    if not (0 < sky_row <= ground_row < height):
        raise RollerPathError(
            f"Sky row {sky_row} and ground row {ground_row} must satisfy 0 < sky row <= ground "
            f"row < {height} (the image height)."
        )
    from app.core.units import kmh_to_mps

    s = plan.settings
    return TrackerConfig(
        preset=preset,
        sky_row=sky_row,
        ground_row=ground_row,
        max_speed_mps=kmh_to_mps(float(s.roller_max_speed_kmh)),
        max_turn_rate_dps=float(s.roller_max_turn_rate_dps),
        # the camera's yaw on its mount, known to the user (a simulator setup records it)
        mount_yaw_deg=float((scene or {}).get("mount_yaw_deg") or 0.0),
        # the camera's distance ahead of its turning axle: the caller's, the one a simulator
        # setup records, or the roller profile's
        camera_lever_m=_pick(
            plan.camera_lever_m, scene or {}, "camera_lever_m", float(s.roller_camera_lever_m)
        ),
    )


def resolve_job(plan: JobPlan) -> JobInputs:
    """Steps 1-5: open the source, find the inputs, build and check the configurations."""
    source = open_frames(plan)  # a bad source is named first
    try:
        return _resolve_with(plan, source)
    except BaseException:
        source.close()
        raise


def _resolve_with(plan: JobPlan, source: FrameSource) -> JobInputs:
    warnings: list[str] = []
    scene_file = None if plan.scene is not None else _scene_file(plan.source)
    scene = dict(plan.scene if plan.scene is not None else {})
    if scene_file is not None:
        scene = load_setup(scene_file)
    cal_path: Path | None = None
    if plan.camera is not None:
        camera = plan.camera
    else:
        cal_path = _calibration(plan, scene_file, warnings)
        camera = load_camera(cal_path)
    ground, hom_path, ground_source = _ground(plan, camera, scene, scene_file)
    passmap_config = passmap_config_for(plan, scene)
    tracker_config = tracker_config_for(plan, camera, ground, scene)
    check_sizes(camera, ground, source.size)
    from app.core.thermal import attach

    thermal = attach.resolve(plan.radiometric, source, plan.source, warnings)
    return JobInputs(
        source=source,
        camera=camera,
        ground=ground,
        passmap_config=passmap_config,
        tracker_config=tracker_config,
        preset=str(tracker_config.preset),
        calibration_file=cal_path,
        homography_file=hom_path,
        ground_source=ground_source,
        scene=scene,
        scene_file=scene_file,
        warnings=warnings,
        thermal=thermal,
    )


def _scene_file(spec: Any) -> Path | None:
    if isinstance(spec, FrameSource):
        return None
    return find_setup(spec)


# ---------------------------------------------------------------------- step 6: the recorder
def job_metadata(plan: JobPlan, inputs: JobInputs) -> dict[str, Any]:
    """The job's metadata for the archive: set-up, snapshots of the input files, details."""
    pm = inputs.passmap_config
    meta: dict[str, Any] = {
        "source": inputs.source.description,
        "roller_width_m": pm.roller_width_m,
        "required_passes": pm.required_passes,
        "cell_size_m": pm.cell_size_m,
        "reference_offset_m": pm.reference_offset_m,
        "preset": inputs.preset,
    }
    if inputs.calibration_file is not None:
        meta["calibration"] = str(inputs.calibration_file)  # the archive keeps a snapshot
    if inputs.homography_file is not None:
        meta["homography"] = str(inputs.homography_file)
    lane = inputs.scene.get("lane_width_m")
    if lane is None:
        lane = _lane_width(inputs.ground)
    if lane is not None:
        meta["lane_width_m"] = float(lane)
    if inputs.scene.get("scenario"):
        meta.setdefault("site", str(inputs.scene["scenario"]))
    for key, value in plan.details.items():
        if value not in (None, ""):
            meta[key] = value
    if "recorded_at" not in meta:
        guess = _recording_time_guess(inputs.source)
        if guess is not None:
            meta["recorded_at"] = guess
            meta["recorded_at_guessed"] = True
    return meta


def _recording_time_guess(source: FrameSource) -> float | None:
    """A video file's recording time, guessed (its modification time minus its length)."""
    from app.core.frames.base import LimitedSource
    from app.core.frames.files import VideoFileSource, recording_time_guess

    while isinstance(source, LimitedSource):
        source = source.inner
    if isinstance(source, VideoFileSource):
        return recording_time_guess(source.path)
    return None


def _lane_width(ground: GroundPlane) -> float | None:
    inputs = ground.inputs
    return float(inputs.lane_width_m) if isinstance(inputs, PickInputs) else None


def open_recorder(plan: JobPlan, inputs: JobInputs) -> tuple[Any, str]:
    """The archive recorder the plan asks for (or None) and where it records, in words."""
    if plan.archive is None and not plan.record_to_settings_archive:
        return None, "not recorded"
    from app.core.archive.details import DETAILS, check_details

    # wrong details are the user's to fix, not a reason to record elsewhere
    check_details({k: v for k, v in plan.details.items() if k in DETAILS})
    if plan.archive is not None:
        from app.core.archive.store import Archive

        with Archive.open(plan.archive) as archive:
            rec = archive.start_job(plan.job_name or "job", **job_metadata(plan, inputs))
        return rec, f"archive job “{rec.name}”"
    return _settings_archive_recorder(plan, inputs)


def _settings_archive_recorder(plan: JobPlan, inputs: JobInputs) -> tuple[Any, str]:
    from app.core.archive.store import Archive

    meta = job_metadata(plan, inputs)
    name = plan.job_name or inputs.source.description or "job"
    try:
        with Archive.open(plan.settings.archive_file()) as archive:
            rec = archive.start_job(archive.unique_name(name), **meta)
        return rec, f"archive job “{rec.name}”"
    except RollerPathError as exc:
        log.warning("archive unavailable (%s); recording to a job folder", exc)
        folder_rec = FolderRecorder(metadata=meta)
        return folder_rec, f"job folder {folder_rec.folder} (archive unavailable: {exc})"


def open_job(plan: JobPlan, inputs: JobInputs | None = None) -> JobRun:
    """The `JobRun` of a plan (resolving it first unless `inputs` are given).

    The run carries `inputs` (what was found), `recorded_in` (the archive job or folder, in
    words) and `archive_recorder` (None when not recorded).
    """
    inputs = inputs if inputs is not None else resolve_job(plan)
    archive_recorder = None
    try:
        tuned = None
        if plan.overrides:  # checked before anything is recorded
            from app.core.vo.frame import tuned_preset

            tuned = tuned_preset(inputs.preset, plan.overrides)
        archive_recorder, where = open_recorder(plan, inputs)
        recorders: list[Recorder] = [r for r in plan.recorders if r is not None]
        if archive_recorder is not None:
            recorders.append(archive_recorder)
        recorder: Recorder | None = None
        if len(recorders) == 1:
            recorder = recorders[0]
        elif recorders:
            recorder = MultiRecorder(*recorders)
        job = JobRun(
            inputs.source,
            inputs.camera,
            inputs.ground,
            inputs.tracker_config,
            inputs.passmap_config,
            recorder=recorder,
            realtime=plan.realtime,
            keep_results=plan.keep_results,
            tracker_factory=plan.tracker_factory,
        )
    except BaseException:
        inputs.source.close()
        if archive_recorder is not None:
            archive_recorder.close("failed")
        raise
    if tuned is not None:
        # applied before the first frame (requests are taken between frames)
        job.set_preset(tuned)
    from app.core.thermal import attach

    attach.attach(job, inputs.thermal, plan.settings)
    job.inputs = inputs
    job.recorded_in = where
    job.archive_recorder = archive_recorder
    return job
