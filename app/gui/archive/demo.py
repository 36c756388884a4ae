"""The demo archive of the archive form's screenshot and tests: a simulated night job, a longer
day job in two zones, and an interrupted one."""

from __future__ import annotations

import logging
import os
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from PySide6.QtWidgets import QApplication

from app.core.archive.store import Archive
from app.core.archive.trajectories import record_trajectory, synthetic_pattern

if TYPE_CHECKING:
    from app.gui.archive.form import ArchiveForm

log = logging.getLogger(__name__)


def make_demo_archive(folder: str | os.PathLike) -> Path:
    """An archive with a few jobs: a simulated night scene (the simulator's ground truth when
    it is available, else a synthetic back-and-forth pattern), a longer day job in two zones,
    and an interrupted one."""
    db = Path(folder) / "demo-archive.sqlite"
    with Archive.open(db) as archive:
        _night_job(archive)
        _day_job(archive)
        _interrupted_job(archive)
    return db


def _night_path() -> tuple[tuple[np.ndarray, ...], dict]:
    """(time, x, y, heading) and pass-map settings of the night job."""
    try:
        from app.core.simulate import make_scenario

        scenario = make_scenario("demo-night", passes=8)  # 4 passes a strip
    except Exception as exc:  # the simulator is optional here
        log.info("demo archive without the simulator: %s", exc)
        p = synthetic_pattern(pass_length_m=15.0, lanes=2, passes_per_lane=4)
        path = (p["time_s"], p["x_m"], p["y_m"], p["heading_deg"])
        return path, {"lane_width_m": 3.7, "source": "synthetic pattern"}
    truth, setup = scenario.truth, scenario.setup
    meta = {
        "lane_width_m": setup.get("lane_width_m"),
        "roller_width_m": setup.get("roller_width_m", 2.0),
        "required_passes": setup.get("required_passes", 4),
        "cell_size_m": setup.get("cell_size_m", 0.1),
        "reference_offset_m": setup.get("reference_offset_m", 0.0),
        "source": "simulated scene demo-night (ground truth)",
    }
    return (truth.time_s, truth.x_m, truth.y_m, truth.heading_deg), meta


def _night_job(archive: Archive) -> None:
    (t, x, y, h), meta = _night_path()
    rng = np.random.default_rng(7)
    n = len(t)
    features = np.clip(90 + 25 * np.sin(np.arange(n) / 40.0) + rng.normal(0, 8, n), 5, None)
    confidence = np.clip(0.82 + 0.1 * np.sin(np.arange(n) / 25.0) + rng.normal(0, 0.05, n), 0, 1)
    confidence[int(n * 0.62) : int(n * 0.64)] = 0.2  # a short dropout, as a real night has
    record_trajectory(
        archive,
        "I-90 EB night, lift 2",
        t,
        x,
        y,
        h,
        n_features=features.astype(int),
        confidence=confidence,
        site="I-90 km 12.4",
        roller="CB-54 #3",
        operator="M. Rossi",
        project="I-90 EB resurfacing",
        lot="12",
        lift=2,
        lane="EB 1",
        mix="SP-12.5 PG 64-22",
        time_zone="America/Chicago",
        recorded_at=time.time() - 3 * 86400,  # three nights ago
        preset="high",
        **meta,
    )


def _day_job(archive: Archive) -> None:
    day = synthetic_pattern(pass_length_m=40.0, lanes=2, passes_per_lane=5, speed_m_s=1.6)
    n = len(day["time_s"])
    record_trajectory(
        archive,
        "County road 17, base course",
        day["time_s"],
        day["x_m"],
        day["y_m"],
        day["heading_deg"],
        n_features=np.full(n, 140),
        confidence=np.full(n, 0.9),
        zone_starts=(n // 2,),
        site="CR-17",
        roller="HAMM HD+ 120",
        operator="A. Chen",
        lane_width_m=3.3,
        preset="medium",
        source="camera 0",
    )


def _interrupted_job(archive: Archive) -> None:
    short = synthetic_pattern(pass_length_m=12.0, lanes=1, passes_per_lane=2)
    rec = archive.start_job("Freeway ramp C (power cut)", site="I-94 ramp C", roller="CB-54 #1")
    for i in range(len(short["time_s"])):
        rec.on_frame(
            _DemoFrame(
                i, short["time_s"][i], short["x_m"][i], short["y_m"][i], short["heading_deg"][i]
            )
        )
    rec.close("interrupted")


class _DemoFrame:
    def __init__(self, i: int, t: float, x: float, y: float, h: float) -> None:
        self.index, self.time_s, self.x_m, self.y_m, self.heading_deg = (
            i,
            float(t),
            float(x),
            float(y),
            float(h),
        )
        self.speed_m_s, self.distance_m = 1.4, 1.4 * float(t)
        self.n_features, self.confidence, self.low_confidence, self.status = 70, 0.8, False, "ok"


def prepare_for_screenshot(widget: ArchiveForm) -> None:
    """The archive form on the demo archive, the night job replayed to 70 %."""
    folder = Path(tempfile.mkdtemp(prefix="rollerpath-archive-demo-"))
    db = make_demo_archive(folder)
    widget.set_archive(db)
    name = "I-90 EB night, lift 2"
    widget.select_job(name)
    deadline = time.monotonic() + 20
    while (widget.data is None or widget.data.job.name != name) and time.monotonic() < deadline:
        QApplication.processEvents()
        time.sleep(0.01)
    if widget.data is not None:
        panel = widget.replay_panel
        panel.slider.setValue(int(panel.slider.maximum() * 0.7))
        panel.update_map()  # no waiting for the debounce
        panel.map_view.fit()
    for _ in range(10):
        QApplication.processEvents()
