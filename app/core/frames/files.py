"""Video files: every frame in order, time stamps from the container when they are sane.

A video file's time stamps come from the container (CAP_PROP_POS_MSEC) when those are sane
(finite and increasing), otherwise from frame index / fps. MJPG files are decoded straight to
grey from their JPEG packets. A file that ends well before the frame count its header announces
(a truncated recording) reports an "ended" event saying where it stopped.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.core.errors import SourceError
from app.core.frames.base import (
    DEFAULT_FPS,
    IMAGE_FORMATS_HELP,
    VIDEO_FORMATS_HELP,
    Frame,
    FrameSource,
    SourceEvent,
    to_grey_u8,
)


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
            decoded = _decode_packet(raw) if self.packets else to_grey_u8(raw)
            if decoded is None:  # a damaged (often the last, cut-off) frame: the end
                return self._end(damaged=True)
            image = decoded
            width, height = self.size or (image.shape[1], image.shape[0])
            if (image.shape[1], image.shape[0]) != (width, height):
                raise SourceError(
                    f"The video file {self.path} changes its frame size at frame {self._index} "
                    f"({image.shape[1]}x{image.shape[0]} instead of {width}x{height})."
                )
        t = self._time_for(self._index, pos_ms)
        self._last_time = t
        frame = Frame(self._index, t, image)
        self._index += 1
        return frame

    def _end(self, damaged: bool = False) -> SourceEvent | None:
        """The end of the file: an "ended" event first when it ended early or damaged."""
        if self._ended:
            return None
        self._ended = True
        if damaged:
            self._cap.release()  # nothing after a damaged frame is read
            return SourceEvent(
                "ended",
                f"The video {self.path.name} ended at frame {self._index}: that frame is "
                "damaged (its data does not decode); the file may be truncated. The frames "
                "before it are kept.",
            )
        if self.frame_count and self._index < 0.95 * self.frame_count:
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


def recording_time_guess(path: str | Path) -> float | None:
    """When a video file was probably recorded (epoch seconds): its modification time minus
    its length (a recorder writes the file until the recording ends). None when the file or
    its length cannot be read. Only a guess: copying a file can change its time."""
    path = Path(path)
    try:
        mtime = path.stat().st_mtime
    except OSError:
        return None
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            return None
        frames = float(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0.0)
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    finally:
        cap.release()
    if not (math.isfinite(frames) and math.isfinite(fps)) or frames <= 0 or fps <= 0:
        return None
    return mtime - frames / fps
