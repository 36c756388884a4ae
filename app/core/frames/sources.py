"""Frame sources: video files, image folders or glob patterns, live cameras, the demo scene.

Every source yields `Frame`s (index, time stamp, grey uint8 image) from `read()`, and for the
things that happen to a live camera `SourceEvent`s ("lost", "reconnected", "stalled", "ended");
`None` is the end of the source. `open_source(spec)` picks the kind from the spec.

Time stamps: a video file's come from the container (CAP_PROP_POS_MSEC) when those are sane
(finite and increasing), otherwise from frame index / fps; an image folder's from index / fps;
a camera's from a monotonic clock, relative to its first frame.

A live camera keeps one frame in flight: a grabber thread reads the device as fast as it
delivers and keeps only the newest frame, so a slow consumer processes the most recent view
instead of falling behind (stale frames are dropped and counted). When the device stops
delivering, the grabber reports "lost" once, releases it and reopens it with back-off; when
frames flow again it reports "reconnected" and the frame index keeps counting. A source that
delivers nothing for `stall_timeout_s` reports "stalled". The capture is made by an injectable
`capture_factory`, so all of that is tested with a scripted fake capture, without hardware.
"""

from __future__ import annotations

import collections
import glob
import logging
import math
import re
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np

from app.core.errors import SourceError

log = logging.getLogger(__name__)

VIDEO_SUFFIXES = (
    ".avi",
    ".mp4",
    ".mkv",
    ".mov",
    ".m4v",
    ".wmv",
    ".mpg",
    ".mpeg",
    ".webm",
    ".ts",
    ".mts",
    ".flv",
)
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".pnm", ".webp")
VIDEO_FORMATS_HELP = (
    "video files that FFmpeg reads (" + ", ".join(s.lstrip(".") for s in VIDEO_SUFFIXES) + ")"
)
IMAGE_FORMATS_HELP = "images (" + ", ".join(s.lstrip(".") for s in IMAGE_SUFFIXES) + ")"

DEFAULT_FPS = 15.0  # the FLIR PathFindIR's frame rate; used when a source does not say
EVENT_KINDS = ("lost", "reconnected", "stalled", "ended")


@dataclass(frozen=True)
class Frame:
    index: int
    time_s: float
    image: np.ndarray  # grey uint8, HxW


@dataclass(frozen=True)
class SourceEvent:
    kind: str  # "lost" | "reconnected" | "stalled" | "ended"; "idle" only from read(timeout_s=...)
    message: str = ""


IDLE = SourceEvent("idle", "no frame within the wait time")


def to_grey_u8(image: np.ndarray) -> np.ndarray:
    """Any OpenCV image (grey, BGR, BGRA; 8 or 16 bit; float) as a contiguous grey uint8 array."""
    img = np.asarray(image)
    if img.ndim == 3:
        channels = img.shape[2]
        if channels == 1:
            img = img[:, :, 0]
        elif channels == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        elif channels == 4:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY)
        else:
            raise SourceError(f"Images with {channels} channels are not supported.")
    elif img.ndim != 2:
        raise SourceError(f"Not an image: an array of shape {img.shape}.")
    if img.dtype != np.uint8:
        # Radiometric IR (14/16 bit) or float images: stretch the frame's own range to 8 bits,
        # which is what the camera's automatic gain does for its 8-bit video output.
        img = img.astype(np.float32)
        lo, hi = float(np.min(img)), float(np.max(img))
        scale = 255.0 / (hi - lo) if hi > lo else 0.0
        img = cv2.convertScaleAbs(img, alpha=scale, beta=-lo * scale)
    return np.ascontiguousarray(img)


def natural_key(path: Path | str) -> list:
    """Sort key that orders frame2 before frame10."""
    name = str(path)
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name)]


class FrameSource:
    """Base of all sources. Subclasses implement `_read()` and optionally `_close()`."""

    description: str = ""
    fps: float = DEFAULT_FPS
    size: tuple[int, int] | None = None  # (width, height), once known
    frame_count: int | None = None
    is_live: bool = False

    def __init__(self) -> None:
        self._closed = False

    def read(self, timeout_s: float | None = None) -> Frame | SourceEvent | None:
        """The next frame or event; None at the end.

        `timeout_s` only matters for a live source: when nothing arrives within it, the
        `IDLE` event (kind "idle") is returned so that the caller can check for a stop request.
        """
        if self._closed:
            return None
        return self._read(timeout_s)

    def _read(self, timeout_s: float | None) -> Frame | SourceEvent | None:
        raise NotImplementedError

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._close()

    def _close(self) -> None:
        pass

    @property
    def closed(self) -> bool:
        return self._closed

    def frames(self) -> Iterator[Frame]:
        """Only the frames, until the end (events are skipped)."""
        while True:
            item = self.read()
            if item is None:
                return
            if isinstance(item, Frame):
                yield item

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never raise from a finaliser
            pass

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.description}>"


# ===================================================================== video files
class VideoFileSource(FrameSource):
    """Every frame of a video file, in order, as fast as the caller reads."""

    def __init__(self, path: str | Path, backend: str = "auto", fps: float | None = None):
        super().__init__()
        self.path = Path(path)
        self.description = str(self.path)
        if not self.path.is_file():
            raise SourceError(f"The video file {self.path} does not exist.")
        api = cv2.CAP_FFMPEG if backend in ("auto", "ffmpeg") else cv2.CAP_ANY
        cap = cv2.VideoCapture(str(self.path), api)
        if not cap.isOpened() and api != cv2.CAP_ANY:
            cap = cv2.VideoCapture(str(self.path), cv2.CAP_ANY)
        if not cap.isOpened():
            raise SourceError(
                f"The video file {self.path} cannot be opened: it is damaged or not a video "
                f"format this program reads. Use {VIDEO_FORMATS_HELP}, or a folder of "
                f"{IMAGE_FORMATS_HELP}."
            )
        self._cap = cap
        self.packets = False  # True: JPEG packets decoded straight to grey (MJPG files)
        ok, first = cap.read()
        if not ok or first is None:
            cap.release()
            raise SourceError(
                f"The video file {self.path} opens but holds no readable frame: it is empty or "
                f"damaged. Use {VIDEO_FORMATS_HELP}."
            )
        container_fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        if fps and fps > 0:
            self.fps = float(fps)
        elif math.isfinite(container_fps) and 0.5 <= container_fps <= 1000.0:
            self.fps = container_fps
        else:
            self.fps = DEFAULT_FPS
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        self.frame_count = count if count > 0 else None
        self._pending: np.ndarray | None = first
        self._pending_ms = float(cap.get(cv2.CAP_PROP_POS_MSEC))
        self._index = 0
        self._last_time = -math.inf
        self._use_container_time = fps is None
        grey = to_grey_u8(first)
        self.size = (grey.shape[1], grey.shape[0])
        self._pending = grey
        if backend == "auto" and _fourcc(cap) == "MJPG":
            self._try_packets(grey)

    def _try_packets(self, first_grey: np.ndarray) -> None:
        """Switch an MJPG file to reading raw JPEG packets and decoding them to grey.

        FFmpeg would decode to YUV, OpenCV convert that to BGR and we back to grey; decoding
        the JPEG straight to one channel takes about half the time, which matters when the
        whole pipeline runs at hundreds of frames per second. The first frame must decode to
        the same image (within rounding), otherwise the ordinary path stays.
        """
        try:
            raw = cv2.VideoCapture(str(self.path), cv2.CAP_FFMPEG, [cv2.CAP_PROP_FORMAT, -1])
        except cv2.error:
            return
        if not raw.isOpened():
            return
        ok, packet = raw.read()
        image = _decode_packet(packet) if ok else None
        if (
            image is None
            or image.shape != first_grey.shape
            or cv2.norm(image, first_grey, cv2.NORM_INF) > 3
        ):
            raw.release()
            return
        self._cap.release()
        self._cap = raw
        self.packets = True
        self._pending_ms = float(raw.get(cv2.CAP_PROP_POS_MSEC))

    def _time_for(self, index: int, pos_ms: float) -> float:
        t_index = index / self.fps
        if self._use_container_time and math.isfinite(pos_ms) and pos_ms >= 0:
            t = pos_ms / 1000.0
            # Sane: increasing, and not wildly off the nominal rate (some demuxers report the
            # *next* frame's time, or zeros throughout).
            if t > self._last_time and abs(t - t_index) < max(1.0, 0.05 * t_index):
                return t
        self._use_container_time = False  # once it fails, index / fps for the whole file
        return t_index

    def _read(self, timeout_s: float | None) -> Frame | SourceEvent | None:
        if self._pending is not None:
            image, pos_ms = self._pending, self._pending_ms
            self._pending = None
        else:
            ok, raw = self._cap.read()
            if not ok or raw is None or (self.packets and raw.size == 0):
                return self._end()
            pos_ms = float(self._cap.get(cv2.CAP_PROP_POS_MSEC))
            if self.packets:
                image = _decode_packet(raw)
                if image is None:
                    raise SourceError(
                        f"Frame {self._index} of the video file {self.path} is damaged (its "
                        "JPEG data does not decode)."
                    )
            else:
                image = to_grey_u8(raw)
            if (image.shape[1], image.shape[0]) != self.size:
                raise SourceError(
                    f"The video file {self.path} changes its frame size at frame {self._index} "
                    f"({image.shape[1]}x{image.shape[0]} instead of "
                    f"{self.size[0]}x{self.size[1]})."
                )
        t = self._time_for(self._index, pos_ms)
        self._last_time = t
        frame = Frame(self._index, t, image)
        self._index += 1
        return frame

    def _end(self) -> SourceEvent | None:
        if self.frame_count and self._index < 0.95 * self.frame_count and not self._ended:
            self._ended = True
            return SourceEvent(
                "ended",
                f"The video {self.path.name} ended at frame {self._index} of the "
                f"{self.frame_count} its header announces; the file may be truncated.",
            )
        return None

    _ended = False

    def _close(self) -> None:
        self._cap.release()


def _fourcc(cap: Any) -> str:
    code = int(cap.get(cv2.CAP_PROP_FOURCC) or 0)
    try:
        return code.to_bytes(4, "little").decode("ascii").upper()
    except (UnicodeDecodeError, OverflowError):
        return ""


def _decode_packet(packet: np.ndarray | None) -> np.ndarray | None:
    if packet is None or packet.size < 4:
        return None
    try:
        image = cv2.imdecode(packet.reshape(-1), cv2.IMREAD_GRAYSCALE)
    except cv2.error:
        return None
    return image if image is not None and image.size else None


# ===================================================================== image folders
class ImageSequenceSource(FrameSource):
    """Images of a folder or a glob pattern, in natural order, at a nominal frame rate."""

    def __init__(self, files: Sequence[Path], description: str, fps: float | None = None):
        super().__init__()
        self.files = list(files)
        self.description = description
        self.fps = float(fps) if fps and fps > 0 else DEFAULT_FPS
        self.frame_count = len(self.files)
        self._index = 0
        self._pending: np.ndarray | None = self._load(0)
        self.size = (self._pending.shape[1], self._pending.shape[0])

    @classmethod
    def from_folder(cls, folder: Path, fps: float | None = None) -> ImageSequenceSource:
        files = sorted(
            (p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES),
            key=natural_key,
        )
        if not files:
            raise SourceError(
                f"The folder {folder} holds no images. Use a folder of {IMAGE_FORMATS_HELP}, a "
                f"pattern such as {folder / 'frame_*.png'}, or one of {VIDEO_FORMATS_HELP}."
            )
        return cls(files, str(folder), fps)

    @classmethod
    def from_pattern(cls, pattern: str, fps: float | None = None) -> ImageSequenceSource:
        files = sorted(
            (
                Path(p)
                for p in glob.glob(pattern)
                if Path(p).is_file() and Path(p).suffix.lower() in IMAGE_SUFFIXES
            ),
            key=natural_key,
        )
        if not files:
            raise SourceError(
                f"No images match the pattern {pattern}. Use a pattern of {IMAGE_FORMATS_HELP} "
                "such as frames/frame_*.png."
            )
        return cls(files, pattern, fps)

    def _load(self, index: int) -> np.ndarray:
        path = self.files[index]
        try:
            data = np.fromfile(str(path), dtype=np.uint8)  # works with non-ASCII Windows paths
            raw = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
        except (OSError, cv2.error):
            raw = None
        if raw is None:
            raise SourceError(
                f"The image {path} (frame {index} of {self.description}) cannot be read: it is "
                f"damaged or not an image. Remove it or replace it; readable formats: "
                f"{IMAGE_FORMATS_HELP}."
            )
        image = to_grey_u8(raw)
        size = (image.shape[1], image.shape[0])
        if self.size is not None and size != self.size:
            raise SourceError(
                f"The image {path} is {size[0]}x{size[1]} pixels but the images before it in "
                f"{self.description} are {self.size[0]}x{self.size[1]}; all frames of a "
                "sequence must have the same size."
            )
        return image

    def _read(self, timeout_s: float | None) -> Frame | SourceEvent | None:
        if self._index >= len(self.files):
            return None
        if self._pending is not None:
            image, self._pending = self._pending, None
        else:
            image = self._load(self._index)
        frame = Frame(self._index, self._index / self.fps, image)
        self._index += 1
        return frame


# ===================================================================== cameras
class Capture(Protocol):
    """What the camera source needs of a cv2.VideoCapture (and what a test fake provides)."""

    def isOpened(self) -> bool: ...  # noqa: N802 - OpenCV's names
    def read(self) -> tuple[bool, np.ndarray | None]: ...
    def get(self, prop: int) -> float: ...
    def set(self, prop: int, value: float) -> bool: ...
    def release(self) -> None: ...


CaptureFactory = Callable[[int, int], Capture]  # (camera index, OpenCV API preference)

CAMERA_BACKEND_APIS = {
    "any": (cv2.CAP_ANY,),
    "dshow": (cv2.CAP_DSHOW,),
    "msmf": (cv2.CAP_MSMF,),
    "v4l2": (cv2.CAP_V4L2,),
}


def camera_apis(backend: str) -> tuple[int, ...]:
    """OpenCV API preferences to try, in order, for a camera backend setting."""
    if backend == "auto":
        if sys.platform.startswith("win"):
            return (cv2.CAP_MSMF, cv2.CAP_DSHOW, cv2.CAP_ANY)
        if sys.platform == "darwin":
            return (cv2.CAP_AVFOUNDATION, cv2.CAP_ANY)
        return (cv2.CAP_V4L2, cv2.CAP_ANY)
    try:
        return CAMERA_BACKEND_APIS[backend]
    except KeyError:
        raise SourceError(
            f"Unknown camera backend {backend!r}; use one of auto, "
            + ", ".join(CAMERA_BACKEND_APIS)
            + "."
        ) from None


def open_camera_capture(index: int, backend: str = "auto") -> cv2.VideoCapture:
    """Camera `index` through the first of the backend's OpenCV APIs that opens it.

    The returned capture is not opened when none of them could open the camera.
    """
    cap = cv2.VideoCapture()
    for api in camera_apis(backend):
        cap = cv2.VideoCapture(int(index), api)
        if cap.isOpened():
            return cap
        cap.release()
    return cap


def opencv_capture(index: int, api: int) -> Capture:
    cap = cv2.VideoCapture(index, api)
    if cap.isOpened():
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # not every backend honours it; the grabber copes
    return cap


class CameraSource(FrameSource):
    """A live camera, read by a grabber thread that keeps only the newest frame."""

    is_live = True

    def __init__(
        self,
        index: int,
        backend: str = "auto",
        capture_factory: CaptureFactory | None = None,
        stall_timeout_s: float = 5.0,
        reconnect_delays_s: Sequence[float] = (0.25, 0.5, 1.0, 2.0, 4.0),
        give_up_after_s: float | None = None,
        fps: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__()
        self.index_number = int(index)
        self.backend = backend
        self.description = f"camera {self.index_number}" + (
            f" ({backend})" if backend != "auto" else ""
        )
        self._factory = capture_factory or opencv_capture
        self._apis = camera_apis(backend)
        self.stall_timeout_s = float(stall_timeout_s)
        self._delays = tuple(reconnect_delays_s) or (1.0,)
        self.give_up_after_s = give_up_after_s
        self._clock = clock
        self.dropped_frames = 0

        self._lock = threading.Condition()
        self._latest: tuple[np.ndarray, float] | None = None
        self._events: collections.deque[SourceEvent] = collections.deque()
        self._stop = threading.Event()
        self._finished = False  # the grabber gave up: end of source after the queued events
        self._delivered = 0
        self._t0: float | None = None
        self._last_delivery = clock()
        self._stalled = False
        self._lost = False  # between "lost" and "reconnected": no "stalled" on top

        self._cap, self._api = self._open_first()
        reported = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        if fps and fps > 0:
            self.fps = float(fps)
        elif math.isfinite(reported) and 1.0 <= reported <= 1000.0:
            self.fps = reported
        else:
            self.fps = DEFAULT_FPS
        self._thread = threading.Thread(
            target=self._grab_loop, name=f"rollerpath-camera-{self.index_number}", daemon=True
        )
        self._thread.start()

    # ------------------------------------------------------------ opening
    def _try_open(self) -> tuple[Capture, int] | None:
        for api in self._apis:
            try:
                cap = self._factory(self.index_number, api)
            except Exception as exc:  # noqa: BLE001 - a driver may throw anything
                log.info("camera %s api %s failed to open: %s", self.index_number, api, exc)
                continue
            if cap is not None and cap.isOpened():
                return cap, api
            if cap is not None:
                cap.release()
        return None

    def _open_first(self) -> tuple[Capture, int]:
        opened = self._try_open()
        if opened is None:
            raise SourceError(
                f"Camera {self.index_number} cannot be opened (backend {self.backend}). Check "
                "that it is connected and not in use by another program, try another camera "
                "index, or another capture backend in the settings (auto, dshow, msmf, v4l2, "
                "any)."
            )
        return opened

    # ------------------------------------------------------------ grabber thread
    def _post_event(self, kind: str, message: str) -> None:
        with self._lock:
            if kind == "lost":
                self._lost = True
            self._events.append(SourceEvent(kind, message))
            self._lock.notify_all()

    def _grab_loop(self) -> None:
        cap = self._cap
        while not self._stop.is_set():
            try:
                ok, raw = cap.read() if cap is not None else (False, None)
            except Exception as exc:  # noqa: BLE001
                log.info("camera %s read raised %s", self.index_number, exc)
                ok, raw = False, None
            if self._stop.is_set():
                break
            if ok and raw is not None:
                stamp = self._clock()
                try:
                    image = to_grey_u8(raw)
                except SourceError:
                    continue
                with self._lock:
                    if self._latest is not None:
                        self.dropped_frames += 1
                    self._latest = (image, stamp)
                    self._lock.notify_all()
                continue
            # The device stopped delivering: report once, then reopen with back-off.
            log.warning("camera %s lost", self.index_number)
            self._post_event(
                "lost",
                f"Camera {self.index_number} stopped delivering frames (disconnected?); "
                "trying to reconnect.",
            )
            if cap is not None:
                try:
                    cap.release()
                except Exception:  # noqa: BLE001
                    pass
            cap = self._reconnect()
            self._cap = cap
            if cap is None:
                break
        if self._cap is not None:
            try:
                self._cap.release()
            except Exception:  # noqa: BLE001
                pass
            self._cap = None

    def _reconnect(self) -> Capture | None:
        started = self._clock()
        attempt = 0
        while not self._stop.is_set():
            delay = self._delays[min(attempt, len(self._delays) - 1)]
            if self._stop.wait(delay):
                return None
            attempt += 1
            opened = self._try_open()
            if opened is not None:
                cap, _api = opened
                # Opening is not enough: wait for a real frame before calling it back.
                ok, raw = (False, None)
                try:
                    ok, raw = cap.read()
                except Exception:  # noqa: BLE001
                    ok = False
                if ok and raw is not None:
                    stamp = self._clock()
                    log.warning(
                        "camera %s reconnected after %d attempts", self.index_number, attempt
                    )
                    with self._lock:
                        self._lost = False
                        self._events.append(
                            SourceEvent(
                                "reconnected",
                                f"Camera {self.index_number} is back after {attempt} attempt"
                                f"{'s' if attempt != 1 else ''}.",
                            )
                        )
                        self._latest = (to_grey_u8(raw), stamp)
                        self._lock.notify_all()
                    return cap
                cap.release()
            if self.give_up_after_s is not None and self._clock() - started > self.give_up_after_s:
                with self._lock:
                    self._events.append(
                        SourceEvent(
                            "ended",
                            f"Camera {self.index_number} did not come back within "
                            f"{self.give_up_after_s:g} s; the job ends here.",
                        )
                    )
                    self._finished = True
                    self._lock.notify_all()
                return None
        return None

    # ------------------------------------------------------------ consumer side
    def _read(self, timeout_s: float | None) -> Frame | SourceEvent | None:
        deadline = None if timeout_s is None else self._clock() + timeout_s
        with self._lock:
            while True:
                if self._events:
                    event = self._events.popleft()
                    if event.kind == "reconnected":
                        self._last_delivery = self._clock()
                        self._stalled = False
                    return event
                if self._latest is not None:
                    image, stamp = self._latest
                    self._latest = None
                    if self._t0 is None:
                        self._t0 = stamp
                        self.size = (image.shape[1], image.shape[0])
                    frame = Frame(self._delivered, stamp - self._t0, image)
                    self._delivered += 1
                    self._last_delivery = self._clock()
                    self._stalled = False
                    return frame
                if self._finished or self._stop.is_set():
                    return None
                now = self._clock()
                stall_at = self._last_delivery + self.stall_timeout_s
                if not self._stalled and not self._lost and now >= stall_at:
                    self._stalled = True
                    return SourceEvent(
                        "stalled",
                        f"Camera {self.index_number} delivered no frame for "
                        f"{self.stall_timeout_s:g} s.",
                    )
                if deadline is not None and now >= deadline:
                    return IDLE
                wait = 0.05
                if not self._stalled:
                    wait = min(wait, max(stall_at - now, 0.001))
                if deadline is not None:
                    wait = min(wait, max(deadline - now, 0.001))
                self._lock.wait(wait)

    def _close(self) -> None:
        self._stop.set()
        with self._lock:
            self._lock.notify_all()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=3.0)
        if self._thread.is_alive():
            log.warning("camera %s grabber did not stop within 3 s", self.index_number)


# ===================================================================== opening by spec
def demo_video(progress: Callable[[float, str], None] | None = None) -> Path:
    """The built-in demo scene's video file (rendered and cached on first use)."""
    try:
        from app.core.frames.demo import demo_job
    except ImportError as exc:
        raise SourceError("The built-in demo scene is not available in this build.") from exc
    folder = Path(demo_job(progress) if progress is not None else demo_job())
    video = folder / "video.avi"
    if not video.is_file():
        raise SourceError(f"The demo scene in {folder} has no video.avi; delete that folder.")
    return video


def _has_glob(text: str) -> bool:
    return any(ch in text for ch in "*?[")


def open_source(spec: str | int | Path, backend: str = "auto", **kw: Any) -> FrameSource:
    """Open a frame source.

    spec: a video file; a folder of images (or a simulator folder holding one video); a glob
    pattern of images; a camera index (int or digits, e.g. "0"); or "demo".
    backend: camera capture backend (auto, dshow, msmf, v4l2, any).
    kw: fps (folders, or to override a video's); progress (the demo, while it renders on
    first use); for cameras capture_factory, stall_timeout_s, reconnect_delays_s,
    give_up_after_s.
    """
    fps = kw.pop("fps", None)
    if isinstance(spec, bool):
        raise SourceError(f"Not a frame source: {spec!r}.")
    if isinstance(spec, int) or (isinstance(spec, str) and spec.strip().isdigit()):
        return CameraSource(int(spec), backend=backend, fps=fps, **kw)
    progress = kw.pop("progress", None)  # demo: progress(fraction, message) while rendering
    if kw:
        raise SourceError(f"Options {', '.join(sorted(kw))} only apply to a camera source.")
    if isinstance(spec, str) and spec.strip().lower() == "demo":
        source = VideoFileSource(demo_video(progress), fps=fps)
        source.description = "demo"
        return source
    text = str(spec)
    path = Path(text).expanduser()
    if path.is_dir():
        # A folder with one video (a simulator folder: video.avi beside its truth_passmap.png)
        # means that video; otherwise its images are the frames.
        videos = sorted(
            p for p in path.iterdir() if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES
        )
        if len(videos) == 1:
            return VideoFileSource(videos[0], fps=fps)
        if any(p.suffix.lower() in IMAGE_SUFFIXES for p in path.iterdir() if p.is_file()):
            return ImageSequenceSource.from_folder(path, fps)
        if len(videos) > 1:
            raise SourceError(
                f"The folder {path} holds several videos ({', '.join(v.name for v in videos)}); "
                "name the one to use."
            )
        return ImageSequenceSource.from_folder(path, fps)  # raises: no images
    if path.is_file():
        suffix = path.suffix.lower()
        if suffix in IMAGE_SUFFIXES:
            raise SourceError(
                f"{path} is a single image, not a video. Give its folder, or a pattern such "
                f"as {path.parent / ('*' + path.suffix)}, to track a sequence of images."
            )
        return VideoFileSource(path, fps=fps)
    if _has_glob(text):
        return ImageSequenceSource.from_pattern(text, fps)
    raise SourceError(
        f"{text} does not exist. Give a video file, a folder of images, a pattern such as "
        "frames/*.png, a camera index such as 0, or demo."
    )
