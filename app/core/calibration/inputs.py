"""Calibration views from image files, folders, globs, video files and live cameras.

Images are read with `cv2.imdecode` from bytes (works for any path on Windows). A video gives
frames spread over its length; a camera gives frames grabbed at intervals. With a pattern given,
video and camera frames are kept only when the pattern is in them.
"""

from __future__ import annotations

import glob
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import cv2
import numpy as np

from app.core.calibration.detect import find_pattern, preprocess, to_grey
from app.core.calibration.patterns import CalibrationError, CalibrationOptions, PatternSpec
from app.core.calibration.solve import View
from app.core.frames.sources import open_camera_capture

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp"}
VIDEO_SUFFIXES = {".avi", ".mp4", ".mov", ".mkv", ".mpg", ".mpeg", ".wmv", ".m4v", ".webm"}


def read_image(path: str | Path) -> np.ndarray:
    """A grey uint8 image; CalibrationError naming the file when it cannot be read."""
    path = Path(path)
    try:
        data = np.fromfile(str(path), dtype=np.uint8)
    except OSError as exc:
        raise CalibrationError(f"Could not read the image {path}: {exc.strerror or exc}.") from exc
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise CalibrationError(
            f"Could not read the image {path}: it is not an image file or it is corrupt."
        )
    return to_grey(img)


def expand_inputs(inputs: Iterable[str | Path]) -> list[tuple[str, Path | int]]:
    """Each input as ("image"|"video", path) or ("camera", index), in order."""
    out: list[tuple[str, Path | int]] = []
    for item in inputs:
        text = str(item)
        if text.strip().isdigit() and not Path(text).exists():
            out.append(("camera", int(text)))
            continue
        path = Path(text)
        if path.is_dir():
            files = sorted(
                (p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES),
                key=_natural_key,
            )
            if not files:
                raise CalibrationError(
                    f"The folder {path} has no images ({', '.join(sorted(IMAGE_SUFFIXES))})."
                )
            out.extend(("image", p) for p in files)
        elif path.is_file():
            kind = "video" if path.suffix.lower() in VIDEO_SUFFIXES else "image"
            out.append((kind, path))
        elif any(ch in text for ch in "*?["):
            files = sorted((Path(p) for p in glob.glob(text)), key=_natural_key)
            files = [p for p in files if p.is_file()]
            if not files:
                raise CalibrationError(f"No files match {text}.")
            for p in files:
                kind = "video" if p.suffix.lower() in VIDEO_SUFFIXES else "image"
                out.append((kind, p))
        else:
            raise CalibrationError(
                f"{text} does not exist (give image files, folders, globs, a video or a camera index)."
            )
    return out


def _natural_key(path: Path) -> tuple:
    import re

    parts = re.split(r"(\d+)", path.name)
    return tuple(int(p) if p.isdigit() else p.lower() for p in parts)


def _pattern_points(
    image: np.ndarray, pattern: PatternSpec | None, options: CalibrationOptions
) -> np.ndarray | None:
    """The pattern's points, an empty array when no pattern is asked for, None when not found."""
    if pattern is None:
        return np.zeros((0, 2), np.float32)
    found = find_pattern(preprocess(image, options), pattern)
    return None if found is None else found.points


def _new_pose(points: np.ndarray, kept: list[np.ndarray], size: tuple[int, int]) -> bool:
    """True unless the pattern sits where it was in an already kept frame (a still board)."""
    if not len(points):
        return True
    diag = float(np.hypot(*size))
    for other in kept:
        if other.shape == points.shape:
            moved = np.median(np.linalg.norm(other - points, axis=1))
            if moved < 0.02 * diag:
                return False
    return True


def video_views(
    path: str | Path,
    pattern: PatternSpec | None = None,
    options: CalibrationOptions | None = None,
    max_views: int = 20,
    every: int = 0,
    progress: Callable[[str], None] | None = None,
) -> list[View]:
    """Frames of a video: every `every`-th frame (0: spread ~3 x max_views samples over the video),
    keeping those with the pattern in a new place (a board held still gives one view), then at
    most `max_views` of them spread over the video."""
    options = options or CalibrationOptions()
    path = Path(path)
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise CalibrationError(f"Could not open the video {path} (unknown format or corrupt).")
    try:
        total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        step = every if every > 0 else max(1, total // max(3 * max_views, 1)) if total > 0 else 10
        found: list[View] = []
        kept_points: list[np.ndarray] = []
        index = 0
        while True:
            ok = cap.grab()
            if not ok:
                break
            if index % step == 0:
                ok, frame = cap.retrieve()
                if ok and frame is not None:
                    grey = to_grey(frame)
                    pts = _pattern_points(grey, pattern, options)
                    size = (grey.shape[1], grey.shape[0])
                    if pts is not None and _new_pose(pts, kept_points, size):
                        found.append(View(f"{path.name} frame {index}", grey))
                        kept_points.append(pts)
                    if progress:
                        progress(f"{path.name}: frame {index}, {len(found)} with the pattern")
            index += 1
    finally:
        cap.release()
    if index == 0:
        raise CalibrationError(f"The video {path} has no readable frames.")
    if len(found) > max_views:
        keep = np.linspace(0, len(found) - 1, max_views).round().astype(int)
        found = [found[i] for i in sorted(set(keep))]
    return found


def camera_views(
    index: int,
    pattern: PatternSpec | None = None,
    options: CalibrationOptions | None = None,
    count: int = 15,
    interval_s: float = 1.0,
    timeout_s: float = 120.0,
    backend: str = "auto",
    progress: Callable[[str], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[View]:
    """Grab `count` frames (with the pattern, when given) from a live camera, `interval_s` apart."""
    options = options or CalibrationOptions()
    cap = open_camera_capture(int(index), backend)
    if not cap.isOpened():
        raise CalibrationError(
            f"Could not open camera {index}. Check that it is plugged in and not used by another "
            "program, or try another camera backend in the settings."
        )
    views: list[View] = []
    kept_points: list[np.ndarray] = []
    start = last = time.monotonic()
    try:
        while len(views) < count and time.monotonic() - start < timeout_s:
            if should_stop and should_stop():
                break
            ok, frame = cap.read()
            if not ok or frame is None:
                if time.monotonic() - last > 5.0:
                    raise CalibrationError(f"Camera {index} stopped sending frames.")
                time.sleep(0.05)
                continue
            last_frame_time = time.monotonic()
            if last_frame_time - last < interval_s and views:
                continue
            grey = to_grey(frame)
            pts = _pattern_points(grey, pattern, options)
            size = (grey.shape[1], grey.shape[0])
            if pts is not None and _new_pose(pts, kept_points, size):
                kept_points.append(pts)
                views.append(View(f"camera {index} grab {len(views) + 1}", grey))
                last = last_frame_time
                if progress:
                    progress(f"camera {index}: {len(views)} of {count} views grabbed")
    finally:
        cap.release()
    return views


def load_views(
    inputs: Sequence[str | Path],
    pattern: PatternSpec | None = None,
    options: CalibrationOptions | None = None,
    max_views: int = 20,
    every: int = 0,
    backend: str = "auto",
    progress: Callable[[str], None] | None = None,
) -> list[View]:
    """All views of the inputs, in order. Image files are all kept (a view without the pattern is
    listed and skipped by the calibration); video and camera frames only with the pattern."""
    if not inputs:
        raise CalibrationError(
            "No calibration images given: name image files, folders, globs, a video or a camera index."
        )
    views: list[View] = []
    for kind, item in expand_inputs(inputs):
        if isinstance(item, int):
            views.extend(
                camera_views(
                    item, pattern, options, count=max_views, backend=backend, progress=progress
                )
            )
        elif kind == "image":
            views.append(View(Path(item).name, read_image(item)))
            if progress:
                progress(f"read {Path(item).name}")
        else:
            views.extend(video_views(item, pattern, options, max_views, every, progress))
    names = [v.name for v in views]
    if len(set(names)) != len(names):
        # same file name in different folders: make them unique
        seen: dict[str, int] = {}
        for v in views:
            n = seen.get(v.name, 0)
            seen[v.name] = n + 1
            if n:
                v.name = f"{v.name} ({n + 1})"
    return views
