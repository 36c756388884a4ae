"""The frame-source basics: `Frame`, `SourceEvent`, the `FrameSource` base class, image helpers.

Every source yields `Frame`s (index, time stamp, grey uint8 image) from `read()`, and for the
things that happen to a live camera `SourceEvent`s ("lost", "reconnected", "stalled", "ended");
`None` is the end of the source. The kinds of source live beside this module: video files
(`files`), image folders and glob patterns (`folders`), live cameras (`cameras`) and the demo
scene (`demo`); `sources.open_source(spec)` picks one from what the user typed.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.core.errors import SourceError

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


class LimitedSource(FrameSource):
    """Another source, ending after `max_frames` frames (demo previews, tests)."""

    def __init__(self, inner: FrameSource, max_frames: int) -> None:
        super().__init__()
        self.inner = inner
        self.max_frames = int(max_frames)
        self.description = inner.description
        self.fps = inner.fps
        self.size = inner.size
        total = inner.frame_count
        self.frame_count = min(total, self.max_frames) if total else self.max_frames
        self.is_live = inner.is_live
        self._delivered = 0

    def _read(self, timeout_s: float | None) -> Frame | SourceEvent | None:
        if self._delivered >= self.max_frames:
            return None
        item = self.inner.read(timeout_s) if self.is_live else self.inner.read()
        if isinstance(item, Frame):
            self._delivered += 1
        return item

    def _close(self) -> None:
        self.inner.close()


def limit_frames(source: FrameSource, max_frames: int | None) -> FrameSource:
    """`source`, ending after `max_frames` frames (None or 0: unchanged)."""
    return LimitedSource(source, max_frames) if max_frames else source


class ImageIteratorSource(FrameSource):
    """Frames from images made in memory (a rendered scene, tests), at a nominal frame rate."""

    def __init__(
        self,
        images: Iterable[np.ndarray],
        fps: float = DEFAULT_FPS,
        description: str = "images",
        frame_count: int | None = None,
    ) -> None:
        super().__init__()
        self._images = iter(images)
        self.fps = float(fps) if fps and fps > 0 else DEFAULT_FPS
        self.description = description
        self.frame_count = frame_count
        self._index = 0
        self._pending: np.ndarray | None = self._next()
        if self._pending is not None:
            self.size = (self._pending.shape[1], self._pending.shape[0])

    def _next(self) -> np.ndarray | None:
        image = next(self._images, None)
        return None if image is None else to_grey_u8(image)

    def _read(self, timeout_s: float | None) -> Frame | SourceEvent | None:
        image, self._pending = self._pending, None
        if image is None:
            image = self._next()
        if image is None:
            return None
        frame = Frame(self._index, self._index / self.fps, image)
        self._index += 1
        return frame
