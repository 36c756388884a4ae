"""One tracking run, as a generator: source -> Tracker -> PassMap -> Recorder.

`JobRun.updates()` yields one `JobUpdate` per tracked frame, one per source event (camera lost,
back, stalled), and a heartbeat (result and event both None) about four times a second while
paused or while a live source is silent, so that a caller checking a stop flag between updates
(the GUI's `GeneratorWorker`, the CLI's Ctrl-C) is never stuck. The pass-map grid is attached to
an update about four times per second and to the last update; the coverage statistics are
refreshed at the same moments (building them walks the whole grid, too slow for every frame at
hundreds of frames per second).

Requests from other threads (`new_zone`, `pause`, `resume`, `set_preset`, `set_regions`,
`stop`) are queued
under a lock and applied between frames, and each is recorded as an event. The recorder (the
archive) sees every frame result, every event, the final grid of each zone, and `close()` with
"complete", "stopped" or "failed". Nothing per frame is kept unless `keep_results=True`, so the
memory of a run stays flat however long it lasts.
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import logging
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from app.core.errors import CameraError
from app.core.frames.sources import Frame, FrameSource, SourceEvent
from app.core.passmap import PassGrid, PassMap, PassMapConfig, PassMapStats, grid_statistics

if TYPE_CHECKING:
    from app.core.camera import CameraModel
    from app.core.ground import GroundPlane
    from app.core.vo.tracker import FrameResult, TrackerConfig

log = logging.getLogger(__name__)

GRID_INTERVAL_S = 0.25
HEARTBEAT_S = 0.25

# source event kind -> recorder event kind
RECORDER_EVENT = {
    "lost": "camera_lost",
    "reconnected": "camera_back",
    "stalled": "stalled",
    "ended": "source_ended",
}


class Recorder(Protocol):
    """Receives a run as it happens (implemented by app.core.archive.store.ArchiveRecorder)."""

    def on_frame(self, result: FrameResult) -> None: ...
    def on_event(self, kind: str, message: str = "") -> None: ...
    def on_passmap(self, zone: int, grid: PassGrid, stats: PassMapStats) -> None: ...
    def close(self, status: str) -> None: ...


@dataclass(frozen=True)
class JobUpdate:
    result: FrameResult | None  # None for events and heartbeats
    event: SourceEvent | None
    stats: PassMapStats  # of the current zone, refreshed with the grid
    grid: PassGrid | None  # about 4x per second and on the last update
    zone: int  # 1, 2, ... (new_zone increments)
    frames_done: int
    frames_total: int | None
    fps: float  # frames tracked per wall-clock second, recent average
    paused: bool = False
    final: bool = False  # the last update of the run


def check_sizes(camera: CameraModel, ground: GroundPlane, size: tuple[int, int] | None) -> None:
    """Refuse a calibration, homography and source that do not agree on the image size.

    The one size check of a job: the ground plane's against the calibration's, then the
    frames' against the calibration's (`GroundPlane.check_camera`, `CameraModel.
    check_image_size`), always as a `CameraError`.
    """
    from app.core.ground import GroundPlaneError

    try:
        ground.check_camera(camera)
    except GroundPlaneError as exc:
        raise CameraError(str(exc)) from exc
    if size is not None:
        camera.check_image_size(int(size[0]), int(size[1]), what="The source's frames")


def _without_image(result: Any) -> Any:
    """The result without its frame image (what keeping many results costs least)."""
    if dataclasses.is_dataclass(result) and not isinstance(result, type):
        return dataclasses.replace(result, frame=None)
    clone = copy.copy(result)
    clone.frame = None
    return clone


class _RateMeter:
    """Frames per second over the last couple of seconds."""

    def __init__(self, window_s: float = 2.0) -> None:
        self.window_s = window_s
        self._stamps: collections.deque[float] = collections.deque()

    def tick(self, now: float) -> None:
        self._stamps.append(now)
        while len(self._stamps) > 2 and now - self._stamps[0] > self.window_s:
            self._stamps.popleft()

    def reset(self) -> None:
        self._stamps.clear()

    @property
    def fps(self) -> float:
        if len(self._stamps) < 2:
            return 0.0
        span = self._stamps[-1] - self._stamps[0]
        return (len(self._stamps) - 1) / span if span > 0 else 0.0


@dataclass
class JobSummary:
    """What a finished (or stopped) run did; filled in as it goes."""

    status: str = "running"  # running | complete | stopped | failed
    frames: int = 0
    distance_m: float = 0.0
    low_confidence_frames: int = 0
    zones: int = 1
    elapsed_s: float = 0.0  # wall time spent tracking (pauses excluded)
    processing_s: float = 0.0  # time inside Tracker.process
    events: list[tuple[str, str]] = dataclasses.field(default_factory=list)

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.elapsed_s if self.elapsed_s > 0 else 0.0


@dataclass
class _Loop:
    """The running loop's book-keeping (one per run)."""

    total: int | None
    meter: _RateMeter = dataclasses.field(default_factory=_RateMeter)
    stats: Any = None
    grid: Any = None
    last_grid_at: float = dataclasses.field(default_factory=time.monotonic)
    size_checked: bool = False
    pace_wall0: float | None = None  # realtime pacing: wall clock and media time of a frame
    pace_media0: float = 0.0
    clock0: float = dataclasses.field(default_factory=time.perf_counter)
    paused_s: float = 0.0


class JobRun:
    """One tracking run. Iterate `updates()` once; control it from any thread."""

    def __init__(
        self,
        source: FrameSource,
        camera: CameraModel,
        ground: GroundPlane,
        tracker_config: TrackerConfig | None = None,
        passmap_config: PassMapConfig | None = None,
        recorder: Recorder | None = None,
        realtime: bool = False,
        keep_results: bool = False,
        grid_interval_s: float = GRID_INTERVAL_S,
        tracker_factory: Callable[..., Any] | None = None,
        close_source: bool = True,
    ) -> None:
        self.source = source
        self.camera = camera
        self.ground = ground
        self.tracker_config = tracker_config
        self.passmap_config = passmap_config or PassMapConfig()
        self.recorder = recorder
        self.realtime = bool(realtime)
        self.keep_results = keep_results
        self.grid_interval_s = grid_interval_s
        self.close_source = close_source
        self._tracker_factory = tracker_factory
        self.results: list[FrameResult] = []  # only with keep_results (images dropped)
        self.summary = JobSummary()
        self.tracker: Any = None
        self.passmap = PassMap(self.passmap_config)
        self.zone = 1
        self._lock = threading.Lock()
        self._requests: collections.deque[tuple[str, Any]] = collections.deque()
        self._stop_requested = threading.Event()
        self._paused = False
        self._started = False
        self.inputs: Any = None  # set by app.core.jobs.setup.open_job: what was found
        self.recorded_in = "not recorded"  # where the run is recorded, in words
        self.archive_recorder: Any = None  # the archive's recorder, when recording there
        # per-frame observers (the thermal recorder): on_frame(frame, result) after the pass map
        self.observers: list[Any] = []
        try:
            check_sizes(camera, ground, source.size)  # fail before anything is recorded
        except CameraError:
            if recorder is not None:
                recorder.close("failed")
            if close_source:
                source.close()
            raise

    # ------------------------------------------------------------ thread-safe requests
    def new_zone(self) -> None:
        self._request("new_zone")

    def pause(self) -> None:
        self._request("pause")

    def resume(self) -> None:
        self._request("resume")

    def set_preset(self, name: Any) -> None:
        self._request("preset", name)

    def set_regions(self, sky_row: int, ground_row: int) -> None:
        """Move the sky / ground rows of the running tracker (applied between frames)."""
        self._request("regions", (int(sky_row), int(ground_row)))

    def stop(self) -> None:
        """Ask the run to end after the current frame (status "stopped")."""
        self._stop_requested.set()

    def _request(self, kind: str, value: Any = None) -> None:
        with self._lock:
            self._requests.append((kind, value))

    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def started(self) -> bool:
        return self._started

    def discard(self, status: str = "stopped") -> None:
        """Close a run that never started: its recorder (as `status`) and its source."""
        if self._started:
            return
        self._started = True
        self.summary.status = status
        try:
            if self.recorder is not None:
                self.recorder.close(status)
        finally:
            if self.close_source:
                self.source.close()

    # ------------------------------------------------------------ the run
    def _make_tracker(self) -> Any:
        if self._tracker_factory is not None:
            return self._tracker_factory(self.camera, self.ground, self.tracker_config)
        from app.core.vo.tracker import Tracker, TrackerConfig

        return Tracker(self.camera, self.ground, self.tracker_config or TrackerConfig())

    def _record_event(self, kind: str, message: str = "") -> None:
        self.summary.events.append((kind, message))
        if self.recorder is not None:
            self.recorder.on_event(kind, message)

    def _record_zone(self) -> None:
        if self.recorder is not None:
            self.recorder.on_passmap(self.zone, self.passmap.grid(), self.passmap.statistics())

    def _apply_requests(self) -> None:
        with self._lock:
            pending = list(self._requests)
            self._requests.clear()
        for kind, value in pending:
            if kind == "new_zone":
                self._record_zone()
                self.passmap.reset()
                self.zone += 1
                self.summary.zones = self.zone
                self._record_event("new_zone", f"zone {self.zone}")
            elif kind == "pause" and not self._paused:
                self._paused = True
                self._record_event("pause")
            elif kind == "resume" and self._paused:
                self._paused = False
                self._record_event("resume")
            elif kind == "preset":
                self.tracker.set_preset(value)
                name = getattr(value, "name", value)
                self._record_event("preset", str(name))
            elif kind == "regions":
                self.tracker.set_regions(*value)
                self._record_event("regions", f"sky row {value[0]}, ground row {value[1]}")

    def updates(self, should_stop: Callable[[], bool] | None = None) -> Iterator[JobUpdate]:
        """Run the job, yielding updates; the source is closed at the end."""
        if self._started:
            raise RuntimeError("a JobRun runs once")
        self._started = True
        status = "failed"
        try:
            yield from self._run(should_stop)
            status = self.summary.status
        except (GeneratorExit, KeyboardInterrupt):
            # the consumer stopped iterating (GUI worker quit), or Ctrl-C / a termination
            # signal arrived while a frame was tracked: a stop, not a failure
            status = "stopped"
            raise
        finally:
            self.summary.status = status
            self._finish(status)

    def _finish(self, status: str) -> None:
        try:
            if self.recorder is not None:
                try:
                    self._record_zone()
                    self._record_event("stop", status)
                finally:
                    self.recorder.close(status)
        finally:
            if self.close_source:
                self.source.close()

    def _stats_and_grid(self) -> tuple[PassMapStats, PassGrid]:
        grid = self.passmap.grid()
        stats = grid_statistics(
            grid, self.passmap_config.required_passes, self.passmap_config.over_margin
        )
        return stats, grid

    def _run(self, should_stop: Callable[[], bool] | None) -> Iterator[JobUpdate]:
        source = self.source
        self.tracker = self._make_tracker()
        self._record_event("start", source.description)
        loop = _Loop(total=source.frame_count)
        loop.stats, loop.grid = self._stats_and_grid()
        self.summary.status = "complete"
        while True:
            if self._stop_requested.is_set() or (should_stop is not None and should_stop()):
                self.summary.status = "stopped"
                break
            zone_before = self.zone
            self._apply_requests()
            if self.zone != zone_before:
                loop.stats, loop.grid = self._stats_and_grid()
                loop.last_grid_at = time.monotonic()
                yield self._update(loop, with_grid=True)
            if self._paused:
                update = self._paused_tick(loop)
                if update is None:
                    break
                yield update
                continue
            item = source.read(timeout_s=HEARTBEAT_S) if source.is_live else source.read()
            if item is None:
                break
            if isinstance(item, SourceEvent):
                if item.kind != "idle":
                    self._record_event(RECORDER_EVENT.get(item.kind, item.kind), item.message)
                yield self._update(loop, event=item if item.kind != "idle" else None)
                continue
            yield self._track(loop, item)
        self.summary.elapsed_s = time.perf_counter() - loop.clock0 - loop.paused_s
        loop.stats, loop.grid = self._stats_and_grid()
        yield self._update(loop, with_grid=True, final=True)

    def _update(
        self,
        loop: _Loop,
        result: Any = None,
        event: SourceEvent | None = None,
        with_grid: bool = False,
        final: bool = False,
    ) -> JobUpdate:
        return JobUpdate(
            result=result,
            event=event,
            stats=loop.stats,
            grid=loop.grid if with_grid else None,
            zone=self.zone,
            frames_done=self.summary.frames,
            frames_total=loop.total,
            fps=loop.meter.fps,
            paused=self._paused,
            final=final,
        )

    def _paused_tick(self, loop: _Loop) -> JobUpdate | None:
        """One heartbeat while paused (a live source is drained so its view stays live);
        None when the source ended meanwhile."""
        source = self.source
        pause_start = time.perf_counter()
        time.sleep(HEARTBEAT_S if not source.is_live else 0.0)
        if source.is_live:
            item = source.read(timeout_s=HEARTBEAT_S)
            if isinstance(item, SourceEvent) and item.kind != "idle":
                self._record_event(RECORDER_EVENT.get(item.kind, item.kind), item.message)
                return self._update(loop, event=item)
            if item is None:
                return None
        loop.paused_s += time.perf_counter() - pause_start
        loop.pace_wall0 = None  # pacing restarts after a pause
        loop.meter.reset()
        return self._update(loop)

    def _pace(self, loop: _Loop, frame: Frame) -> None:
        """Real-time pacing of a file source: wait until the frame is due."""
        now = time.perf_counter()
        if loop.pace_wall0 is None:
            loop.pace_wall0, loop.pace_media0 = now, frame.time_s
            return
        due = loop.pace_wall0 + (frame.time_s - loop.pace_media0)
        if due > now:
            time.sleep(due - now)

    def _track(self, loop: _Loop, frame: Frame) -> JobUpdate:
        """One frame through the tracker, the pass map and the recorder."""
        summary = self.summary
        if not loop.size_checked:
            h, w = frame.image.shape[:2]
            check_sizes(self.camera, self.ground, (w, h))
            loop.size_checked = True
        if self.realtime and not self.source.is_live:
            self._pace(loop, frame)
        t0 = time.perf_counter()
        result = self.tracker.process(frame.image, frame.time_s)
        summary.processing_s += time.perf_counter() - t0
        self.passmap.update(result.x_m, result.y_m, result.heading_deg)
        for observer in self.observers:
            observer.on_frame(frame, result)
        if self.recorder is not None:
            self.recorder.on_frame(result)
        summary.frames += 1
        summary.distance_m = float(result.distance_m)
        if result.low_confidence:
            summary.low_confidence_frames += 1
        if self.keep_results:
            self.results.append(_without_image(result))
        now = time.monotonic()
        loop.meter.tick(now)
        with_grid = now - loop.last_grid_at >= self.grid_interval_s
        if with_grid:
            loop.stats, loop.grid = self._stats_and_grid()
            loop.last_grid_at = now
            if self.recorder is not None:
                self.recorder.on_passmap(self.zone, loop.grid, loop.stats)
        summary.elapsed_s = time.perf_counter() - loop.clock0 - loop.paused_s
        return self._update(loop, result=result, with_grid=with_grid)

    # ------------------------------------------------------------ convenience
    def run(self, should_stop: Callable[[], bool] | None = None) -> JobSummary:
        """Run to the end without looking at the updates."""
        for _ in self.updates(should_stop):
            pass
        return self.summary
