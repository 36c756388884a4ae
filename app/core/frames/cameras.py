"""Live cameras: a grabber thread that keeps only the newest frame, with reconnects.

A live camera keeps one frame in flight: a grabber thread reads the device as fast as it
delivers and keeps only the newest frame, so a slow consumer processes the most recent view
instead of falling behind (stale frames are dropped and counted). When the device stops
delivering, the grabber reports "lost" once, releases it and reopens it with back-off; when
frames flow again it reports "reconnected" and the frame index keeps counting. A source that
delivers nothing for `stall_timeout_s` reports "stalled". The capture is made by an injectable
`capture_factory`, so all of that is tested with a scripted fake capture, without hardware.
A camera's time stamps come from a monotonic clock, relative to its first frame.
"""

from __future__ import annotations

import collections
import logging
import math
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Protocol

import cv2
import numpy as np

from app.core.errors import SourceError
from app.core.frames.base import DEFAULT_FPS, IDLE, Frame, FrameSource, SourceEvent, to_grey_u8

log = logging.getLogger(__name__)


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

        self._cap: Capture | None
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

    @property
    def grabbing(self) -> bool:
        """True while the grabber thread runs (it ends when the source is closed)."""
        return self._thread.is_alive()

    # ------------------------------------------------------------ what a frame is
    # (a radiometric camera overrides these: raw counts, and a frame with both views)
    def _prepare(self, cap: Capture) -> None:
        """Set up a just-opened capture."""

    def _convert(self, raw: np.ndarray) -> np.ndarray:
        """A grabbed image as the frame's image (SourceError: skip it); grabber thread."""
        return to_grey_u8(raw)

    def _make_frame(self, index: int, time_s: float, image: np.ndarray) -> Frame:
        """The frame delivered to the reader (reader's thread)."""
        return Frame(index, time_s, image)

    # ------------------------------------------------------------ opening
    def _try_open(self) -> tuple[Capture, int] | None:
        for api in self._apis:
            try:
                cap = self._factory(self.index_number, api)
            except Exception as exc:  # noqa: BLE001 - a driver may throw anything
                log.info("camera %s api %s failed to open: %s", self.index_number, api, exc)
                continue
            if cap is not None and cap.isOpened():
                self._prepare(cap)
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
                    image = self._convert(raw)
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
                        try:
                            self._latest = (self._convert(raw), stamp)
                        except SourceError:  # not a usable frame: the next one will be
                            self._latest = None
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
                    frame = self._make_frame(self._delivered, stamp - self._t0, image)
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
