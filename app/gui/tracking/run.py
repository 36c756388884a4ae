"""The worker side of a tracking run started from the tracking form (no widgets, no Qt).

`run_tracking(request, control)` runs in the form's `GeneratorWorker`: it starts the job with
`app.core.jobs.setup.open_job` (rendering the demo scene on first use, opening the source and
the recorder), yields `JobReady`, and then the run's updates in `UpdateBatch`es: at most ~60 a
second, each carrying only the newest camera image, so that a fast replay cannot flood the GUI
thread. `RunControl` carries the stop flag and the preparation message; everything else the
form asks while the run goes (pause, new zone, preset, region rows) goes to the `JobRun`.

A radiometric run (the job's `thermal` recorder) ends with `ThermalFinal`: the temperatures are
written where the run was recorded (the archive job's metadata `thermal`, as `track
--radiometric --archive` does, or the job folder's temperature files) and each zone's final
layers and statistics go to the form, computed here rather than in the GUI thread.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.core.passmap import PassMapConfig
from app.gui.tracking.job_setup import RunRequest, job_plan

log = logging.getLogger(__name__)

BATCH_INTERVAL_S = 1 / 60
GUI_BREATH_S = 0.003

__all__ = ["JobReady", "RunControl", "RunRequest", "ThermalFinal", "UpdateBatch", "run_tracking"]


# ---------------------------------------------------------------------- messages from the worker
@dataclass(frozen=True)
class JobReady:
    job: Any  # the JobRun (its request methods are thread-safe)
    recorded_in: str
    inputs: Any  # app.core.jobs.setup.JobInputs
    passmap_config: PassMapConfig


@dataclass(frozen=True)
class ThermalFinal:
    layers: dict  # zone -> app.core.thermal.recorder.CellLayers
    statistics: dict  # zone -> temperature statistics (pct_area_compacted_above_cessation ...)
    cell_size_m: float
    cessation_c: float
    saved_to: str = ""  # where the temperatures were recorded, in words
    problem: str = ""  # why they were not


@dataclass(frozen=True)
class UpdateBatch:
    updates: tuple  # JobUpdate, oldest first; only the newest result keeps its image


class RunControl:
    """Shared between the GUI and the worker: the stop flag and the preparation message."""

    def __init__(self) -> None:
        self.stop = threading.Event()
        self.progress_text = ""

    def should_stop(self) -> bool:
        return self.stop.is_set()

    def progress(self, fraction: float | None, message: str = "") -> None:
        """The core's progress shape, shown in the banner while the demo scene renders."""
        if fraction is not None:
            self.progress_text = f"Preparing the demo scene… {100 * fraction:.0f} %"
        elif message:
            self.progress_text = f"Preparing the demo scene… {message}"


def run_tracking(request: RunRequest, control: RunControl) -> Iterator[object]:
    """Worker thread: set the run up, then yield batches of its updates."""
    from app.core.jobs.setup import open_job

    control.progress_text = "Opening the source…"
    job = open_job(job_plan(request, control.progress, control.should_stop))
    try:
        yield JobReady(job, job.recorded_in, job.inputs, job.inputs.passmap_config)
        batch: list = []
        last = time.monotonic()
        for update in job.updates(control.should_stop):
            batch.append(update)
            now = time.monotonic()
            if (
                update.event is not None
                or update.grid is not None
                or update.result is None
                or update.final
                or now - last >= BATCH_INTERVAL_S
            ):
                yield UpdateBatch(_strip_images(batch))
                batch = []
                last = now
                if not request.realtime:
                    # a replay as fast as the tracker goes would hold the GIL nearly all the
                    # time and starve the GUI thread: leave it a moment per batch (~60/s)
                    time.sleep(GUI_BREATH_S)
        if batch:
            yield UpdateBatch(_strip_images(batch))
        rec = getattr(job, "thermal", None)
        if rec is not None:
            yield thermal_final(job, rec)
    finally:
        job.discard("stopped")  # stopped before the run began: close what it would have closed


def _strip_images(batch: list) -> tuple:
    """Keep the camera image only on the newest result (the only one shown)."""
    out = list(batch)
    seen = False
    for i in range(len(out) - 1, -1, -1):
        r = out[i].result
        if r is None or getattr(r, "frame", None) is None:
            continue
        if seen:
            out[i] = dataclasses.replace(out[i], result=dataclasses.replace(r, frame=None))
        seen = True
    return tuple(out)


def thermal_final(job: Any, rec: Any) -> ThermalFinal:
    """Record a finished run's temperatures where the run was recorded; the final layers."""
    layers, stats = {}, {}
    saved, problem = "", ""
    try:
        for zone in list(getattr(rec, "zones", None) or [None]):
            kw = {} if zone is None else {"zone": zone}
            res = rec.results(**kw)
            layers[zone] = rec.layers(res)
            stats[zone] = rec.statistics(res)
        saved = save_thermal(job, rec)
    except Exception as exc:  # the pass map is recorded; say why the temperatures are not
        log.exception("temperatures not recorded")
        problem = f"the temperatures were not recorded: {exc}"
    return ThermalFinal(
        layers, stats, float(rec.cell), float(rec.config.cessation_temp_c), saved, problem
    )


def save_thermal(job: Any, rec: Any) -> str:
    """The temperatures into the archive job's metadata (or the job folder's files)."""
    from app.core.jobs.output import archive_temperatures
    from app.core.thermal import output

    name = archive_temperatures(job, rec)
    if name is not None:
        return f"archive job “{name}”"
    arch = getattr(job, "archive_recorder", None)
    folder = getattr(arch, "folder", None)
    if folder is not None:
        output.write_outputs(rec, Path(folder))
        return f"job folder {folder}"
    return ""
