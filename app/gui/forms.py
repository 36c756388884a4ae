"""The forms of the application and where each one lives.

Each form module defines `create(ctx: AppContext) -> QWidget` and may define
`prepare_for_screenshot(widget) -> None`, which brings the form into a state worth showing
(for example a few seconds into the demo job) before `screenshot` grabs it. A form whose module
does not exist yet is reported as "not available yet" instead of crashing.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType


@dataclass(frozen=True)
class FormInfo:
    name: str
    title: str
    module: str
    summary: str


FORMS: dict[str, FormInfo] = {
    f.name: f
    for f in (
        FormInfo("startup", "Path Count Mapping", "app.gui.startup", "The start window."),
        FormInfo(
            "calibration",
            "Calibrate the Camera",
            "app.gui.calibration.form",
            "Find the lens and sensor parameters from views of a chessboard or circle grid.",
        ),
        FormInfo(
            "homography",
            "Ground Plane (homography)",
            "app.gui.ground.form",
            "Pick a rectangle on the mat edges to relate image pixels to metres on the road.",
        ),
        FormInfo(
            "tracking",
            "Start Tracking",
            "app.gui.tracking.form",
            "Track the roller and paint the pass-count map, live or from a recorded video.",
        ),
        FormInfo(
            "archive",
            "View the Archive",
            "app.gui.archive.form",
            "Browse recorded jobs, replay them, and export QC/QA reports.",
        ),
        FormInfo(
            "site_map",
            "Site Map",
            "app.gui.site.form",
            "Every roller of the site on one map, live from the site's MQTT broker.",
        ),
        FormInfo("help", "Help", "app.gui.help_form", "How to calibrate, set up and track a job."),
    )
}


class FormUnavailable(Exception):
    """The form's module is not part of this build yet."""


def load_form_module(name: str) -> ModuleType:
    info = FORMS.get(name)
    if info is None:
        raise KeyError(f"Unknown form {name!r}; known forms: {', '.join(FORMS)}")
    try:
        return importlib.import_module(info.module)
    except ModuleNotFoundError as exc:
        if exc.name == info.module:
            raise FormUnavailable(f"“{info.title}” is not available in this version yet.") from exc
        raise
