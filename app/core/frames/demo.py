"""The built-in demo job: a short synthetic night scene, rendered once and cached.

The scene (`demo-night`: a roller doing four short passes on two strips at night, where the
mat edges carry the heading) is written to `user_data_dir()/demo/<key>`, the key naming the
scene and the renderer version, so a new renderer renders it afresh. Rendering goes to a
temporary folder that is renamed into place when complete: an interrupted first run leaves
no half-written demo behind, and two programs starting at once cannot corrupt it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path

from app.core import paths
from app.core.errors import RollerPathError, SourceError
from app.core.frames.base import FrameSource
from app.core.progress import Progress, scaled

DEMO_SCENARIO = "demo-night"
DEMO_SEED = 0
_REQUIRED = ("video.avi", "truth.csv", "calibration.yaml", "setup.json")


class DemoError(RollerPathError):
    """The demo scene could not be rendered or stored."""


def demo_key() -> str:
    from app.core.simulate import RENDERER_VERSION

    return f"{DEMO_SCENARIO}-seed{DEMO_SEED}-r{RENDERER_VERSION}"


def demo_folder() -> Path:
    """Where the demo scene is (or will be) cached."""
    return paths.user_data_dir() / "demo" / demo_key()


def _complete(folder: Path) -> bool:
    return folder.is_dir() and all((folder / name).is_file() for name in _REQUIRED)


def _prune_old(parent: Path, keep: str) -> None:
    """Remove demo scenes of older renderer versions (a few MB each)."""
    for old in parent.glob(f"{DEMO_SCENARIO}-seed*-r*"):
        if old.name != keep and old.is_dir():
            shutil.rmtree(old, ignore_errors=True)


def demo_job(
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> Path:
    """The folder of the demo scene, rendering it first if it is not cached yet.

    progress(fraction 0..1, message) is called while rendering (not at all when cached).
    """
    folder = demo_folder()
    if _complete(folder):
        return folder
    from app.core.simulate import SimulationError, make_scenario, write_scenario

    parent = folder.parent
    tmp = parent / f".{folder.name}.tmp-{os.getpid()}-{int(time.time() * 1000) % 100000}"
    try:
        parent.mkdir(parents=True, exist_ok=True)
        if progress is not None:
            progress(0.0, "preparing the demo scene")
        scenario = make_scenario(DEMO_SCENARIO, seed=DEMO_SEED)
        write_scenario(
            scenario,
            tmp,
            progress=scaled(progress, 0.02, 0.97),
            should_stop=should_stop,
        )
        if _complete(folder):  # another process finished first: keep theirs
            return folder
        if folder.exists():  # an incomplete leftover
            shutil.rmtree(folder, ignore_errors=True)
        os.replace(tmp, folder)
        _prune_old(parent, keep=folder.name)
    except SimulationError:
        raise
    except OSError as exc:
        if _complete(folder):
            return folder
        raise DemoError(
            f"Could not store the demo scene in {parent}: {exc.strerror or exc}. Check that the "
            "folder is writable and the disk has space (about 2 MB)."
        ) from exc
    finally:
        if tmp.exists():
            with contextlib.suppress(OSError):
                shutil.rmtree(tmp, ignore_errors=True)
    if progress is not None:
        progress(1.0, "demo scene ready")
    return folder


DEMO_SPEC = "demo"


def is_demo(spec: object) -> bool:
    """True for the source spec that names the built-in demo scene ("demo", any case)."""
    return isinstance(spec, str) and spec.strip().lower() == DEMO_SPEC


def demo_video(
    progress: Progress | None = None, should_stop: Callable[[], bool] | None = None
) -> Path:
    """The built-in demo scene's video file (rendered and cached on first use)."""
    folder = Path(demo_job(progress, should_stop))
    video = folder / "video.avi"
    if not video.is_file():
        raise SourceError(f"The demo scene in {folder} has no video.avi; delete that folder.")
    return video


def open_demo(
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
    fps: float | None = None,
) -> FrameSource:
    """The demo scene as a frame source (described as "demo")."""
    from app.core.frames.files import VideoFileSource

    source = VideoFileSource(demo_video(progress, should_stop), fps=fps)
    source.description = DEMO_SPEC
    return source


__all__ = [
    "DEMO_SCENARIO",
    "DEMO_SPEC",
    "DemoError",
    "demo_folder",
    "demo_job",
    "demo_key",
    "demo_video",
    "is_demo",
    "open_demo",
]
