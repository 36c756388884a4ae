"""The worker side of a tracking run started from the tracking form (no widgets, no Qt).

`run_tracking(request, control)` runs in the form's `GeneratorWorker`: it finds the camera
model and ground plane for the chosen source (rendering the demo scene on first use), opens the
source and the recorder (archive, or a job folder), builds the `JobRun`, yields `JobReady`, and
then the run's updates in `UpdateBatch`es: at most ~60 a second, each carrying only the newest
camera image, so that a fast replay cannot flood the GUI thread. `RunControl` carries what the
GUI asks between frames beyond JobRun's own requests: stop, and region rows dragged in the view.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.core.passmap import PassMapConfig
from app.gui.job_setup import JobSetup, SourceChoice, limit_frames, make_recorder, resolve_setup

BATCH_INTERVAL_S = 1 / 60
GUI_BREATH_S = 0.003


# ---------------------------------------------------------------------- messages from the worker
@dataclass(frozen=True)
class JobReady:
    job: Any  # the JobRun (its request methods are thread-safe)
    recorded_in: str
    setup: JobSetup
    passmap_config: PassMapConfig


@dataclass(frozen=True)
class UpdateBatch:
    updates: tuple  # JobUpdate, oldest first; only the newest result keeps its image


@dataclass
class RunRequest:
    choice: SourceChoice
    settings: Any
    passmap_config: PassMapConfig
    preset: str
    overrides: dict
    rows: tuple[int, int] | None
    realtime: bool
    record: bool
    source_factory: Callable[[], Any] | None = None  # tests: a ready FrameSource ...
    setup: JobSetup | None = None  # ... with its camera and ground plane
    tracker_factory: Callable[..., Any] | None = None


class RunControl:
    """Shared between the GUI and the worker: stop flag, preparation message, region rows."""

    def __init__(self) -> None:
        self.stop = threading.Event()
        self.progress_text = ""
        self._lock = threading.Lock()
        self._rows: tuple[int, int] | None = None

    def should_stop(self) -> bool:
        return self.stop.is_set()

    def request_rows(self, sky_row: int, ground_row: int) -> None:
        with self._lock:
            self._rows = (int(sky_row), int(ground_row))

    def take_rows(self) -> tuple[int, int] | None:
        with self._lock:
            rows, self._rows = self._rows, None
        return rows


def apply_regions(tracker: Any, sky_row: int, ground_row: int) -> None:
    """Move the sky / ground rows of a running tracker (worker thread, between frames)."""
    setter = getattr(tracker, "set_regions", None)
    if setter is not None:
        setter(sky_row, ground_row)
        return
    h = int(tracker.height)
    sky = int(np.clip(sky_row, 0, h))
    ground = int(np.clip(ground_row, sky, h))
    tracker.sky_row, tracker.ground_row = sky, ground
    features = tracker.features
    features.sky_row, features.ground_row = sky, ground
    features.set_preset(features.preset)  # rebuilds the detection cells for the new regions


class _LiveTracker:
    """The engine's tracker, plus region rows dragged in the view applied between frames."""

    def __init__(self, inner: Any, control: RunControl) -> None:
        self.inner = inner
        self.control = control

    def process(self, image: np.ndarray, time_s: float | None = None) -> Any:
        rows = self.control.take_rows()
        if rows is not None:
            apply_regions(self.inner, *rows)
        return self.inner.process(image, time_s)

    def set_preset(self, name_or_preset: Any) -> None:
        self.inner.set_preset(name_or_preset)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def _tracker_factory(request: RunRequest, control: RunControl) -> Callable[..., Any]:
    def make(camera: Any, ground: Any, config: Any) -> _LiveTracker:
        if request.tracker_factory is not None:
            inner = request.tracker_factory(camera, ground, config)
        else:
            from app.core.vo.tracker import Tracker

            inner = Tracker(camera, ground, config)
        return _LiveTracker(inner, control)

    return make


def _progress_callback(control: RunControl) -> Callable[..., None]:
    def progress(*args: Any, **_kw: Any) -> None:
        if len(args) >= 2 and all(isinstance(a, (int, float)) for a in args[:2]) and args[1]:
            control.progress_text = f"Preparing the demo scene… {100 * args[0] / args[1]:.0f} %"
        elif args and isinstance(args[0], float) and args[0] <= 1.0:
            control.progress_text = f"Preparing the demo scene… {100 * args[0]:.0f} %"
        elif args:
            control.progress_text = f"Preparing the demo scene… {args[-1]}"

    return progress


def run_tracking(request: RunRequest, control: RunControl) -> Iterator[object]:
    """Worker thread: set the run up, then yield batches of its updates."""
    from app.core.frames.sources import open_source
    from app.core.jobs.session import JobRun
    from app.core.vo.tracker import TrackerConfig

    control.progress_text = "Opening the source…"
    if request.source_factory is not None:
        setup = request.setup
        source = request.source_factory()
    else:
        setup = resolve_setup(
            request.choice, request.settings, _progress_callback(control), control.should_stop
        )
        control.progress_text = "Opening the source…"
        source = open_source(request.choice.spec(), backend=request.settings.camera_backend)
    source = limit_frames(source, request.choice.max_frames)
    pm_config = request.passmap_config
    if setup.setup.get("reference_offset_m") is not None and request.choice.kind == "demo":
        pm_config = dataclasses.replace(
            pm_config, reference_offset_m=float(setup.setup["reference_offset_m"])
        )
    sky, ground_row = request.rows if request.rows else (None, None)
    # Tuned parameters go in as a whole Preset (below), not as config overrides: the tracker
    # re-applies config overrides on every preset change, which would undo later edits.
    tracker_config = TrackerConfig(preset=request.preset, sky_row=sky, ground_row=ground_row)
    recorder, where = None, "not recorded"
    try:
        if request.record:
            meta = dict(
                source=source.description,
                roller_width_m=pm_config.roller_width_m,
                required_passes=pm_config.required_passes,
                cell_size_m=pm_config.cell_size_m,
                reference_offset_m=pm_config.reference_offset_m,
                preset=request.preset,
            )
            if setup.calibration_file:
                meta["calibration"] = setup.calibration_file
            if setup.homography_file:
                meta["homography"] = setup.homography_file
            if "lane_width_m" in setup.setup:
                meta["lane_width_m"] = setup.setup["lane_width_m"]
            name = f"{source.description or 'job'} {time.strftime('%Y-%m-%d %H:%M:%S')}"
            recorder, where = make_recorder(request.settings, name, **meta)
        job = JobRun(
            source,
            setup.camera,
            setup.ground,
            tracker_config,
            pm_config,
            recorder=recorder,
            realtime=request.realtime,
            tracker_factory=_tracker_factory(request, control),
        )
        if request.overrides:
            from app.core.vo.features import PRESETS

            # applied before the first frame (requests are taken between frames)
            job.set_preset(PRESETS[request.preset].with_overrides(dict(request.overrides)))
    except BaseException:
        source.close()
        if recorder is not None:
            recorder.close("failed")
        raise
    started = False
    try:
        yield JobReady(job, where, setup, pm_config)
        started = True
        batch: list = []
        last = time.monotonic()
        for update in job.updates(control.should_stop):
            batch.append(update)
            now = time.monotonic()
            if (
                update.event is not None
                or update.grid is not None
                or update.result is None
                or update.final
                or now - last >= BATCH_INTERVAL_S
            ):
                yield UpdateBatch(_strip_images(batch))
                batch = []
                last = now
                if not request.realtime:
                    # a replay as fast as the tracker goes would hold the GIL nearly all the
                    # time and starve the GUI thread: leave it a moment per batch (~60/s)
                    time.sleep(GUI_BREATH_S)
        if batch:
            yield UpdateBatch(_strip_images(batch))
    finally:
        if not started:  # stopped before the run began: close what it would have closed
            source.close()
            if recorder is not None:
                recorder.close("stopped")


def _strip_images(batch: list) -> tuple:
    """Keep the camera image only on the newest result (the only one shown)."""
    out = list(batch)
    seen = False
    for i in range(len(out) - 1, -1, -1):
        r = out[i].result
        if r is None or getattr(r, "frame", None) is None:
            continue
        if seen:
            out[i] = dataclasses.replace(out[i], result=dataclasses.replace(r, frame=None))
        seen = True
    return tuple(out)
