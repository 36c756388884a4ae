"""Radiometric (16-bit) sources: the tracker gets an 8-bit view, the raw counts ride along.

A radiometric thermal camera (FLIR A-series, Lepton 3.5, Optris, Seek) gives counts that a
conversion (`app.core.thermal.conversion`) turns into degrees C. The sources here yield
`RadiometricFrame`s: `image` is the usual grey uint8 frame for the tracker, a contrast stretch
of the counts (plateau histogram equalisation smoothed over time, like a camera's automatic
gain: `Stretch`), and `raw` the untouched uint16
counts from which the temperatures are read.

* `RadiometricFolderSource`: 16-bit PNG or TIFF images of a folder (a simulator folder's
  frames16/) or a glob pattern, in natural order, at a nominal frame rate. The next files
  are read and decoded ahead in one background thread (`prefetch`): decoding a 16-bit PNG is
  about a quarter of a frame's work (zlib), and OpenCV decodes without holding Python's
  lock, so beside the tracking it takes less wall time on two cores and no more CPU time.
  The 8-bit view is made in the caller's thread (numpy work there would only contend).
  A video file is read ahead the same way (a camera is not: its frames arrive in time).
* `RadiometricVideoSource`: a video file of raw 16-bit frames (e.g. FFV1 gray16le in .mkv).
* `RadiometricCameraSource`: a live camera whose OpenCV driver hands over raw 16-bit frames
  (CAP_PROP_CONVERT_RGB = 0 and CAP_PROP_FORMAT = -1, where V4L2 returns the Y16 buffer as
  bytes), read by the camera source's grabber: reconnects and stall reports as for any camera.

`open_radiometric(spec)` picks one. A source that turns out to deliver 8-bit frames raises
`NotRadiometricError` (a `SourceError`): the caller then tracks the ordinary source without
temperatures.
"""

from __future__ import annotations

import collections
import glob
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.core.errors import SourceError
from app.core.frames.base import (
    DEFAULT_FPS,
    IMAGE_SUFFIXES,
    VIDEO_SUFFIXES,
    Frame,
    FrameSource,
    SourceEvent,
    natural_key,
)
from app.core.frames.cameras import CameraSource

RADIOMETRIC_SUFFIXES = (".png", ".tif", ".tiff", ".pgm")
RAW_FOLDER = "frames16"
PREFETCH = 3  # frames a file source decodes ahead (0: none)


class NotRadiometricError(SourceError):
    """The source gives 8-bit frames: no temperatures can be read from it."""


@dataclass(frozen=True)
class RadiometricFrame(Frame):
    raw: np.ndarray | None = None  # uint16 counts, HxW


class Stretch:
    """Counts -> 8 bits for the tracker, like a thermal camera's automatic gain.

    `plateau` (default): plateau histogram equalisation, as thermal cameras' own 8-bit video
    does: the histogram of the counts between the frame's 0.5th and 99.5th percentile, each bin
    clipped at `plateau` times the mean bin (so a large uniform area, the sky or the hot mat,
    does not take all the grey levels), its cumulative sum as the grey-level curve. The curve
    is smoothed over frames so a feature keeps its brightness from frame to frame (the
    tracker follows brightness). `linear`: the 1st-99th percentile range, linearly.
    """

    BINS = 256

    def __init__(self, smoothing: float = 0.3, mode: str = "plateau", plateau: float = 2.0):
        self.smoothing = float(smoothing)
        self.mode = mode
        self.plateau = float(plateau)
        self._lo: float | None = None
        self._hi: float | None = None
        self._cdf: np.ndarray | None = None

    def _range(self, sub: np.ndarray, pct: tuple[float, float]) -> tuple[float, float]:
        lo, hi = (float(v) for v in np.percentile(sub, pct))
        if self._lo is None or self._hi is None:
            self._lo, self._hi = lo, hi
        else:
            a = self.smoothing
            self._lo += a * (lo - self._lo)
            self._hi += a * (hi - self._hi)
        return self._lo, max(self._hi, self._lo + 1.0)

    def __call__(self, raw: np.ndarray) -> np.ndarray:
        sub = raw[::4, ::4]
        if self.mode == "linear":
            lo, hi = self._range(sub, (1.0, 99.0))
            scale = 255.0 / (hi - lo)
            return cv2.convertScaleAbs(raw, alpha=scale, beta=-lo * scale)
        lo, hi = self._range(sub, (0.5, 99.5))
        # the counts in 256 bins between lo and hi (saturating), then a grey-level curve
        scale = (self.BINS - 1) / (hi - lo)
        idx = cv2.convertScaleAbs(raw, alpha=scale, beta=-lo * scale)
        hist = np.bincount(idx[::4, ::4].ravel(), minlength=self.BINS).astype(np.float64)
        hist = np.minimum(hist, self.plateau * hist.mean() + 1.0)
        cdf = np.cumsum(hist)
        cdf /= cdf[-1]
        if self._cdf is None:
            self._cdf = cdf
        else:
            self._cdf += self.smoothing * (cdf - self._cdf)
        curve = np.clip(self._cdf * 255.0, 0, 255).astype(np.uint8)
        return cv2.LUT(idx, curve, dst=idx)  # in place: idx is this call's own


def as_counts(image: np.ndarray | None, what: str) -> np.ndarray:
    """A decoded image as uint16 counts; NotRadiometricError for 8-bit images."""
    if image is None:
        raise SourceError(f"{what} cannot be read: it is damaged or not an image.")
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.dtype == np.uint8:
        raise NotRadiometricError(
            f"{what} is an 8-bit image: it holds grey levels, not radiometric counts, so no "
            "temperatures can be read from it."
        )
    if img.ndim != 2:
        raise NotRadiometricError(
            f"{what} has {img.shape[2] if img.ndim == 3 else '?'} channels: radiometric frames "
            "are single-channel 16-bit images."
        )
    if img.dtype != np.uint16:
        raise NotRadiometricError(
            f"{what} holds {img.dtype} values; radiometric frames are 16-bit unsigned counts."
        )
    return np.ascontiguousarray(img)


def _imread(path: Path) -> np.ndarray | None:
    try:
        data = np.fromfile(str(path), dtype=np.uint8)  # non-ASCII Windows paths
        return cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    except (OSError, cv2.error):
        return None


class _ReadAhead:
    """Calls `produce()` (the next frame's counts; None at the end) up to `depth` frames ahead
    in one background thread; `next()` gives them in order, and an error of `produce` is
    raised there when its frame is due."""

    def __init__(self, produce: Callable[[], np.ndarray | None], depth: int) -> None:
        self._produce = produce
        self._depth = max(1, int(depth))
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="radiometric-decode")
        self._ahead: collections.deque[Future[np.ndarray | None]] = collections.deque()
        self._ended = False
        self._worker: int | None = None  # the worker thread's id, once it ran

    def _run(self) -> np.ndarray | None:
        self._worker = threading.get_ident()
        return self._produce()

    def _fill(self) -> None:
        while not self._ended and len(self._ahead) < self._depth:
            self._ahead.append(self._pool.submit(self._run))

    def next(self) -> np.ndarray | None:
        self._fill()
        if not self._ahead:
            return None
        raw = self._ahead.popleft().result()
        if raw is None:
            self._ended = True
        else:
            self._fill()
        return raw

    def close(self) -> None:
        """Stop reading ahead; waits for the frame being read (then nothing runs)."""
        self._ended = True
        for future in self._ahead:
            future.cancel()
        self._ahead.clear()
        # a source left open is finalised by the garbage collector, perhaps in the worker
        # itself, which cannot wait for itself
        self._pool.shutdown(wait=threading.get_ident() != self._worker, cancel_futures=True)


class RadiometricFolderSource(FrameSource):
    """16-bit images of a folder or pattern, in natural order; up to `prefetch` files are
    decoded ahead in a background thread (0: none, everything in the caller's thread)."""

    bit_depth = 16

    def __init__(
        self,
        files: list[Path],
        description: str,
        fps: float | None = None,
        prefetch: int | None = None,
    ):
        super().__init__()
        if not files:
            raise SourceError(f"{description} holds no 16-bit PNG or TIFF images.")
        self.files = files
        self.description = description
        self.fps = float(fps) if fps and fps > 0 else DEFAULT_FPS
        self.frame_count = len(files)
        self.stretch = Stretch()
        self._index = 0
        first = self._load(0)
        self.size = (first.shape[1], first.shape[0])
        self._pending: np.ndarray | None = first
        self.prefetch = max(0, int(PREFETCH if prefetch is None else prefetch))
        self._queued = 0  # frames read so far (by the worker, or here without one)
        self._ahead = (
            _ReadAhead(self._next_counts, self.prefetch)
            if self.prefetch and len(files) > 1
            else None
        )

    def _load(self, index: int) -> np.ndarray:
        path = self.files[index]
        raw = as_counts(_imread(path), f"The image {path}")
        size = (raw.shape[1], raw.shape[0])
        if self.size is not None and size != self.size:
            raise SourceError(
                f"The image {path} is {size[0]}x{size[1]} pixels but the frames before it are "
                f"{self.size[0]}x{self.size[1]}."
            )
        return raw

    def _next_counts(self) -> np.ndarray | None:
        """The next file's counts, None past the last (in the worker, or here without one)."""
        index = self._queued
        if index >= len(self.files):
            return None
        self._queued += 1
        raw, self._pending = self._pending, None
        return raw if raw is not None else self._load(index)

    def _read(self, timeout_s: float | None) -> Frame | SourceEvent | None:
        if self._index >= len(self.files):
            return None
        # a damaged file raises here, when its frame is due
        raw = self._ahead.next() if self._ahead is not None else self._next_counts()
        if raw is None:
            return None
        # the 8-bit view in order, here (it is smoothed over the frames)
        frame = RadiometricFrame(self._index, self._index / self.fps, self.stretch(raw), raw)
        self._index += 1
        return frame

    def _close(self) -> None:
        if self._ahead is not None:
            self._ahead.close()


def driver_counts(raw: np.ndarray, wh: tuple[int, int], what: str) -> np.ndarray:
    """A frame OpenCV handed over with CAP_PROP_CONVERT_RGB = 0 as uint16 counts: a 16-bit Mat,
    or V4L2's Y16 buffer as bytes (CAP_PROP_FORMAT = -1); NotRadiometricError for 8-bit video."""
    w, h = wh
    if raw.dtype == np.uint8 and raw.ndim == 2 and raw.shape[0] == 1 and w and h:
        if raw.size == w * h * 2:
            return raw.view(np.uint16).reshape(h, w).copy()
    return as_counts(raw, f"{what} (its driver gives 8-bit video through OpenCV, not raw counts)")


class RadiometricVideoSource(FrameSource):
    """Raw 16-bit frames of a video file (a live camera: RadiometricCameraSource)."""

    bit_depth = 16

    def __init__(self, spec: str, fps: float | None = None, prefetch: int | None = None):
        super().__init__()
        self.description = str(spec)
        cap = cv2.VideoCapture(str(spec), cv2.CAP_FFMPEG)
        if not cap.isOpened():
            raise SourceError(f"{self.description} cannot be opened as a radiometric source.")
        cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        self._cap = cap
        self._wh = (
            int(cap.get(cv2.CAP_PROP_FRAME_WIDTH) or 0),
            int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT) or 0),
        )
        ok, first = cap.read()
        if not ok or first is None:
            cap.release()
            raise SourceError(f"{self.description} gives no frame.")
        try:
            raw = self._counts(first)
        except SourceError:
            cap.release()
            raise
        self.size = (raw.shape[1], raw.shape[0])
        rate = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = float(fps) if fps and fps > 0 else (rate if 0 < rate < 1000 else DEFAULT_FPS)
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        self.frame_count = n if n > 0 else None
        self.stretch = Stretch()
        self._pending: np.ndarray | None = raw
        self._index = 0
        depth = max(0, int(PREFETCH if prefetch is None else prefetch))
        self._ahead = _ReadAhead(self._next_counts, depth) if depth else None

    def _counts(self, frame: np.ndarray) -> np.ndarray:
        return driver_counts(frame, self._wh, self.description)

    def _next_counts(self) -> np.ndarray | None:
        """The next frame's counts, None at the end (in the worker, or here without one)."""
        raw, self._pending = self._pending, None
        if raw is not None:
            return raw
        ok, img = self._cap.read()
        if not ok or img is None:
            return None
        return self._counts(img)

    def _read(self, timeout_s: float | None) -> Frame | SourceEvent | None:
        raw = self._ahead.next() if self._ahead is not None else self._next_counts()
        if raw is None:
            return None
        frame = RadiometricFrame(self._index, self._index / self.fps, self.stretch(raw), raw)
        self._index += 1
        return frame

    def _close(self) -> None:
        if self._ahead is not None:
            self._ahead.close()  # the worker is done with the capture before it is released
        self._cap.release()


class RadiometricCameraSource(CameraSource):
    """A live radiometric camera through OpenCV (raw 16-bit frames where its driver offers
    them: V4L2's Y16, or a 16-bit Mat): the camera source's grabber, reconnects and stall
    reports, with frames that carry the raw counts and the tracker's 8-bit view."""

    bit_depth = 16

    def __init__(self, index: int, fps: float | None = None, **kw: Any) -> None:
        self.stretch = Stretch()
        self._wh = (0, 0)
        self._checked = False  # the first opening reads one frame to check it is 16-bit
        super().__init__(index, fps=fps, **kw)
        self.description = f"radiometric camera {self.index_number}"

    def _prepare(self, cap: Any) -> None:
        cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        cap.set(cv2.CAP_PROP_FORMAT, -1)
        self._wh = (
            int(cap.get(cv2.CAP_PROP_FRAME_WIDTH) or 0),
            int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT) or 0),
        )
        if self._checked:
            return
        ok, first = cap.read()
        try:
            if not ok or first is None:
                raise SourceError(f"Camera {self.index_number} gives no frame.")
            self._convert(first)
        except SourceError:
            cap.release()
            raise
        self._checked = True

    def _convert(self, raw: np.ndarray) -> np.ndarray:
        return driver_counts(raw, self._wh, f"Camera {self.index_number}")

    def _make_frame(self, index: int, time_s: float, image: np.ndarray) -> Frame:
        return RadiometricFrame(index, time_s, self.stretch(image), image)


def _files(folder: Path) -> list[Path]:
    return sorted(
        (p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in RADIOMETRIC_SUFFIXES),
        key=natural_key,
    )


def open_radiometric(spec: str | int | Path, fps: float | None = None) -> FrameSource:
    """A radiometric source for spec: a simulator folder (its frames16/), a folder or pattern
    of 16-bit images, a video file or a camera index. NotRadiometricError when it gives 8-bit
    frames, SourceError when it cannot be opened."""
    if isinstance(spec, int) or (isinstance(spec, str) and spec.strip().isdigit()):
        return RadiometricCameraSource(int(spec), fps)
    path = Path(str(spec)).expanduser()
    if path.is_dir():
        if (path / RAW_FOLDER).is_dir():
            path = path / RAW_FOLDER
        files = _files(path)
        if not files:
            videos = [p for p in path.iterdir() if p.suffix.lower() in VIDEO_SUFFIXES]
            if len(videos) == 1:
                return RadiometricVideoSource(str(videos[0]), fps)
            raise NotRadiometricError(
                f"The folder {path} holds no 16-bit PNG or TIFF frames (and no {RAW_FOLDER}/ "
                "folder): no temperatures can be read from it."
            )
        return RadiometricFolderSource(files, str(path), fps)
    if path.is_file():
        if path.suffix.lower() in IMAGE_SUFFIXES:
            raise SourceError(f"{path} is a single image; give its folder.")
        return RadiometricVideoSource(str(path), fps)
    if any(ch in str(spec) for ch in "*?["):
        files = sorted(
            (
                Path(p)
                for p in glob.glob(str(spec))
                if Path(p).suffix.lower() in RADIOMETRIC_SUFFIXES
            ),
            key=natural_key,
        )
        return RadiometricFolderSource(files, str(spec), fps)
    raise SourceError(f"{spec} does not exist.")


def looks_16bit(spec: object) -> bool:
    """True when spec is a folder (or simulator folder) whose first image is 16-bit: tracking
    it without a radiometric calibration throws the temperatures away (worth a warning)."""
    if isinstance(spec, FrameSource) or not isinstance(spec, str | Path):
        return False
    path = Path(str(spec)).expanduser()
    if not path.is_dir():
        return False
    if (path / RAW_FOLDER).is_dir():  # a simulator folder: its own images (truth maps) are 8-bit
        return True
    try:
        files = _files(path)
    except OSError:
        return False
    if not files:
        return False
    img = _imread(files[0])
    return img is not None and img.dtype == np.uint16
