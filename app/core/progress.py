"""The one progress-callback shape of the core.

Long core work (rendering a scene, tracking a file, a benchmark, a calibration) reports its
progress through one callable, ``progress(fraction, message)``:

- `fraction`: the share of the work done, 0..1, or None when the work cannot say (a camera, a
  step of unknown length) and only the message is news;
- `message`: a short human line ("rendering frame 120 of 900"), may be empty.

The command line's `app.commands.progress.CliProgress.callback` and the forms' progress bars
both take this shape, so any core function can be driven by either.
"""

from __future__ import annotations

from typing import Protocol


class Progress(Protocol):
    def __call__(self, fraction: float | None, message: str = "") -> None: ...


def scaled(progress: Progress | None, start: float, span: float) -> Progress | None:
    """A progress callback for a sub-task covering [start, start + span] of the whole."""
    if progress is None:
        return None
    outer: Progress = progress

    def inner(fraction: float | None, message: str = "") -> None:
        outer(None if fraction is None else start + span * fraction, message)

    return inner


def no_progress(fraction: float | None, message: str = "") -> None:
    """The callback for work nobody watches."""
