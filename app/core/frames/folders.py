"""Image folders and glob patterns: the images in natural order, at a nominal frame rate.

Time stamps are index / fps (15 frames per second unless told). Every image must decode and
have the size of the first one; a damaged or odd-sized image is named in the error.
"""

from __future__ import annotations

import glob
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from app.core.errors import SourceError
from app.core.frames.base import (
    DEFAULT_FPS,
    IMAGE_FORMATS_HELP,
    IMAGE_SUFFIXES,
    VIDEO_FORMATS_HELP,
    Frame,
    FrameSource,
    SourceEvent,
    natural_key,
    to_grey_u8,
)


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
