"""Opening a frame source from what the user typed: a file, a folder, a pattern or a camera.

`open_source(spec)` picks the kind of source from the spec: a video file (`files`), a folder of
images or a glob pattern (`folders`), a camera index (`cameras`). The built-in demo scene is
not a spec of this module: the job set-up (`app.core.jobs.setup`) resolves "demo" through
`app.core.frames.demo`.

The frame types and the kinds of source are importable from here too, as one door to the
package: `Frame`, `SourceEvent`, `FrameSource`, `VideoFileSource`, `ImageSequenceSource`,
`CameraSource` ...
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from app.core.errors import SourceError
from app.core.frames.base import (
    DEFAULT_FPS,
    EVENT_KINDS,
    IDLE,
    IMAGE_FORMATS_HELP,
    IMAGE_SUFFIXES,
    VIDEO_FORMATS_HELP,
    VIDEO_SUFFIXES,
    Frame,
    FrameSource,
    LimitedSource,
    SourceEvent,
    limit_frames,
    natural_key,
    to_grey_u8,
)
from app.core.frames.cameras import (
    CAMERA_BACKEND_APIS,
    CameraSource,
    Capture,
    CaptureFactory,
    camera_apis,
    open_camera_capture,
    opencv_capture,
)
from app.core.frames.files import VideoFileSource
from app.core.frames.folders import ImageSequenceSource

__all__ = [
    "CAMERA_BACKEND_APIS",
    "DEFAULT_FPS",
    "EVENT_KINDS",
    "IDLE",
    "IMAGE_FORMATS_HELP",
    "IMAGE_SUFFIXES",
    "VIDEO_FORMATS_HELP",
    "VIDEO_SUFFIXES",
    "CameraSource",
    "Capture",
    "CaptureFactory",
    "Frame",
    "FrameSource",
    "ImageSequenceSource",
    "LimitedSource",
    "SourceEvent",
    "VideoFileSource",
    "camera_apis",
    "limit_frames",
    "natural_key",
    "open_camera_capture",
    "open_source",
    "opencv_capture",
    "to_grey_u8",
]


def _has_glob(text: str) -> bool:
    return any(ch in text for ch in "*?[")


def open_source(spec: str | int | Path, backend: str = "auto", **kw: Any) -> FrameSource:
    """Open a frame source.

    spec: a video file; a folder of images (or a simulator folder holding one video); a glob
    pattern of images; a camera index (int or digits, e.g. "0").
    backend: camera capture backend (auto, dshow, msmf, v4l2, any).
    kw: fps (folders, or to override a video's); for cameras capture_factory,
    stall_timeout_s, reconnect_delays_s, give_up_after_s.
    """
    fps = kw.pop("fps", None)
    if isinstance(spec, bool):
        raise SourceError(f"Not a frame source: {spec!r}.")
    if isinstance(spec, int) or (isinstance(spec, str) and spec.strip().isdigit()):
        return CameraSource(int(spec), backend=backend, fps=fps, **kw)
    if kw:
        raise SourceError(f"Options {', '.join(sorted(kw))} only apply to a camera source.")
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
