"""The archive form, "View the Archive": browse recorded jobs, replay them, export reports.

Left: the job table (app.gui.archive.jobs: search, sort, rename, delete, "track a new video
with these settings") and below it the job's details, coverage statistics and pass histogram
(app.gui.archive.details). Middle: the job's pass map (the tracking form's MapView) with a
replay slider that moves the roller along the recorded path (app.gui.archive.replay_panel over
the Qt-free app.core.archive.replay). Right: speed, heading, feature count
and confidence over time (app.gui.archive.plots). Bottom: exports (app.gui.archive.exports_panel).

Loading a job and writing exports run in a worker thread (`FunctionWorker`); the GUI thread only
draws. The core does the work: app.core.archive.store (the store), app.core.archive.exports
(the exports), app.gui.reports.pdf for the PDF.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from pathlib import Path
from typing import Any

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QApplication,
    QFileDialog,
    QHBoxLayout,
    QInputDialog,
    QLabel,
    QMessageBox,
    QPushButton,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

from app.core import paths
from app.core.archive.exports import FORMAT_SUFFIX, JobData, export_job, load_job_data
from app.core.archive.store import Archive
from app.core.errors import RollerPathError
from app.gui.archive.demo import make_demo_archive, prepare_for_screenshot
from app.gui.archive.details import JobDetails
from app.gui.archive.details_editor import DetailsEditor
from app.gui.archive.exports_panel import EXPORT_LABELS, ExportsPanel
from app.gui.archive.format import ArchiveUnits
from app.gui.archive.jobs import JobTable, apply_job_settings
from app.gui.archive.plots import JobPlots
from app.gui.archive.replay_panel import ReplayPanel
from app.gui.context import AppContext
from app.gui.errors import show_error, show_exception
from app.gui.style import set_tone
from app.gui.worker import FunctionWorker

log = logging.getLogger(__name__)

_LAST_EXPORT_FOLDER: list[Path | None] = [None]  # the export dialogs' folder, for the session
__all__ = ["ArchiveForm", "create", "make_demo_archive", "prepare_for_screenshot"]


class ArchiveForm(QWidget):
    job_loaded = Signal(object)  # JobData, after the worker has loaded a job
    export_done = Signal(object)  # Path of a finished export

    def __init__(self, ctx: AppContext, archive_path: str | os.PathLike | None = None) -> None:
        super().__init__()
        self.ctx = ctx
        self.units = ctx.settings.units
        self.fmt = ArchiveUnits(self.units)
        self.setObjectName("archive")
        self.setWindowTitle("View the Archive — RollerPath")
        self.archive: Archive | None = None
        self.data: JobData | None = None
        self.last_job_settings: dict | None = None
        self.last_export: Path | None = None
        self._workers: list[FunctionWorker] = []
        self._loading_name: str | None = None

        outer = QVBoxLayout(self)
        outer.setContentsMargins(8, 8, 8, 6)
        outer.setSpacing(6)
        outer.addLayout(self._build_top())
        splitter = QSplitter(Qt.Orientation.Horizontal)
        outer.addWidget(splitter, 1)

        left = QWidget()
        lv = QVBoxLayout(left)
        lv.setContentsMargins(0, 0, 0, 0)
        self.jobs = JobTable(self.fmt)
        self.jobs.selected.connect(self._job_selected)
        self.jobs.rename_button.clicked.connect(self.ask_rename)
        self.jobs.delete_button.clicked.connect(self.ask_delete)
        self.jobs.track_button.clicked.connect(self.track_with_settings)
        self.jobs.edit_button.clicked.connect(lambda: self.edit_details())
        self.jobs.search_changed.connect(lambda _text: self.refresh())
        lv.addWidget(self.jobs, 3)
        self.details = JobDetails(self.fmt)
        lv.addWidget(self.details, 4)
        splitter.addWidget(left)
        self.replay_panel = ReplayPanel(self.units, self.fmt)
        self.replay_panel.zone_shown.connect(self._zone_shown)
        self.replay_panel.map_view.layer_changed.connect(self._layer_shown)
        splitter.addWidget(self.replay_panel)
        self.plots = JobPlots(self.fmt)
        self.replay_panel.time_changed.connect(self.plots.set_time)
        splitter.addWidget(self.plots)
        splitter.setStretchFactor(0, 3)
        splitter.setStretchFactor(1, 4)
        splitter.setStretchFactor(2, 3)
        splitter.setSizes([610, 470, 300])

        self.exports = ExportsPanel()
        self.exports.export_requested.connect(self._ask_export)
        self.exports.georeference_requested.connect(self.edit_georeference)
        self.exports.stationing_requested.connect(self.edit_stationing)
        outer.addWidget(self.exports)
        self.status = QLabel()
        self.status.setObjectName("status")
        self.status.setWordWrap(True)
        outer.addWidget(self.status)

        self._set_job_actions(False)
        self.resize(1400, 860)
        if archive_path or not ctx.screenshot_mode:  # a screenshot shows a demo archive instead
            self.set_archive(archive_path or ctx.settings.archive_file())

    # ------------------------------------------------------------------ layout
    def _build_top(self) -> QHBoxLayout:
        top = QHBoxLayout()
        self.archive_label = QLabel()
        self.archive_label.setObjectName("archive_path")
        self.archive_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        top.addWidget(QLabel("Archive:"))
        top.addWidget(self.archive_label, 1)
        self.open_button = QPushButton("Open archive…")
        self.open_button.clicked.connect(self._choose_archive)
        top.addWidget(self.open_button)
        self.refresh_button = QPushButton("Refresh")
        self.refresh_button.clicked.connect(self.refresh)
        top.addWidget(self.refresh_button)
        return top

    # ------------------------------------------------------------------ helpers
    def _set_job_actions(self, enabled: bool) -> None:
        self.jobs.set_actions_enabled(enabled)
        self.exports.set_buttons_enabled(enabled)

    def _say(self, text: str, error: bool = False) -> None:
        set_tone(self.status, "error" if error else None)
        self.status.setText(text)

    # ------------------------------------------------------------------ archive
    def set_archive(self, path: str | os.PathLike) -> bool:
        """Open an archive file (created when missing); False with a message when refused."""
        self.replay_panel.stop()
        if self.archive is not None:
            self.archive.close()
            self.archive = None
        self.archive_label.setText(str(path))
        try:
            self.archive = Archive.open(path)
        except RollerPathError as exc:
            self.jobs.clear()
            self._clear_job()
            self._say(str(exc), error=True)
            return False
        notes = self.archive.interrupted_on_open
        self._say(
            f"Marked interrupted (the recording program ended): {', '.join(notes)}."
            if notes
            else ""
        )
        self.refresh()
        return True

    def _choose_archive(self) -> None:
        start = str(Path(self.archive_label.text()).parent)
        path, _ = QFileDialog.getOpenFileName(
            self,
            "Open an archive",
            start,
            "RollerPath archive (*.rollerpath *.sqlite *.db);;All files (*)",
        )
        if path:
            self.set_archive(path)

    def refresh(self) -> None:
        """Re-read the job list, keeping the selected job selected."""
        if self.archive is None:
            return
        search = self.jobs.search.text()
        try:
            jobs = self.archive.list_jobs(search=search)
        except RollerPathError as exc:
            self._say(str(exc), error=True)
            return
        self.jobs.set_jobs(jobs)
        if self.archive.damaged_jobs:
            self._say(" ".join(self.archive.damaged_jobs), error=True)
        elif not jobs and not search.strip():
            self._say("The archive has no jobs yet: record one from “Start Tracking”.")

    def job_names(self) -> list[str]:
        """Names in the table's current (sorted, filtered) order."""
        return self.jobs.job_names()

    def selected_name(self) -> str | None:
        return self.jobs.selected_name()

    def select_job(self, name: str) -> bool:
        return self.jobs.select_job(name)

    # ------------------------------------------------------------------ one job
    def _job_selected(self, name: str) -> None:
        if self.data is not None and self.data.job.name == name:
            return
        self.load_job(name)

    def load_job(self, name: str) -> None:
        """Load a job in a worker; `job_loaded` fires when it is shown."""
        if self.archive is None:
            return
        self.replay_panel.stop()
        self._loading_name = name
        self._say(f"Loading “{name}”…")
        worker = FunctionWorker(load_job_data, self.archive, name)
        worker.returned.connect(self._job_ready)
        worker.errored.connect(lambda exc: self._failed("Open job", exc))
        self._start(worker)

    def _start(self, worker: FunctionWorker) -> None:
        self._workers.append(worker)
        worker.done.connect(
            lambda w=worker: self._workers.remove(w) if w in self._workers else None
        )
        worker.start()

    def _failed(self, title: str, exc: BaseException) -> None:
        self._say(str(exc) if isinstance(exc, RollerPathError) else f"{title} failed: {exc}", True)
        if not isinstance(exc, RollerPathError) or not self.ctx.screenshot_mode:
            show_exception(self, title, exc)

    def _job_ready(self, data: JobData) -> None:
        if data is None or data.job.name != self._loading_name:
            return  # a newer selection is on its way
        self.data = data
        self._show_job(data)
        self._say(f"“{data.job.name}”: {len(data.samples):,} frames, {len(data.zones)} zone(s).")
        self.job_loaded.emit(data)

    def _clear_job(self) -> None:
        self.data = None
        self.replay_panel.clear()
        self.plots.clear_data()
        self.details.clear()
        self._set_job_actions(False)

    def _show_job(self, data: JobData) -> None:
        self._set_job_actions(True)
        self.exports.show_coordinates(data)
        self.plots.show_samples(data.samples)
        self.replay_panel.show_job(data)
        zone = self.replay_panel.shown_zone
        self.details.show_job(data, zone if zone is not None else data.main_zone())

    def _layer_shown(self, layer: str) -> None:
        """A temperature layer on the map: the details show the temperature histogram."""
        self.details.set_layer(layer)
        if self.data is not None:
            self.details.show_job(self.data, self.replay_panel.shown_zone)

    def _zone_shown(self, zone: int | None) -> None:
        if self.data is not None and len(self.data.zones) > 1:
            self.details.show_job(self.data, zone)

    # ------------------------------------------------------------------ actions
    def confirm(self, title: str, text: str) -> bool:
        """Ask a yes/no question (No is the default)."""
        answer = QMessageBox.question(
            self,
            title,
            text,
            QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No,
            QMessageBox.StandardButton.No,
        )
        return answer == QMessageBox.StandardButton.Yes

    def ask_rename(self) -> None:
        name = self.selected_name()
        if not name:
            return
        new, ok = QInputDialog.getText(self, "Rename job", "New name:", text=name)
        if ok and new.strip() and new.strip() != name:
            self.rename_job(name, new)

    def rename_job(self, old: str, new: str) -> bool:
        if self.archive is None:
            return False
        try:
            job = self.archive.rename(old, new)
        except RollerPathError as exc:
            self._say(str(exc), error=True)
            show_error(self, "Rename job", str(exc))
            return False
        self.data = None
        self.refresh()
        self.select_job(job.name)
        self._say(f"Renamed “{old}” to “{job.name}”.")
        return True

    def ask_delete(self) -> None:
        name = self.selected_name()
        if not name or self.archive is None:
            return
        job = self.archive.find_job(name)
        frames = f" ({job.frames:,} frames)" if job else ""
        if self.confirm(
            "Delete job",
            f"Delete the job “{name}”{frames} and all its data from the archive? "
            "This cannot be undone; export it first if you need a copy.",
        ):
            self.delete_job(name)

    def delete_job(self, name: str) -> bool:
        if self.archive is None:
            return False
        try:
            self.archive.delete(name)
        except RollerPathError as exc:
            self._say(str(exc), error=True)
            show_error(self, "Delete job", str(exc))
            return False
        self._clear_job()
        self.refresh()
        self._say(f"Deleted “{name}”.")
        return True

    def edit_details(self, show: bool = True) -> DetailsEditor | None:
        """The details editor of the selected job (run modally when `show`); the table and the
        details follow what was saved."""
        if self.data is None or self.archive is None:
            return None
        editor = DetailsEditor(self.archive, self.data.job, self)
        editor.accepted.connect(lambda: self._details_saved(editor))
        if show:
            editor.exec()
        return editor

    def _details_saved(self, editor: DetailsEditor) -> None:
        job = editor.saved
        if job is None or self.data is None:
            return
        self.data = dataclasses.replace(self.data, job=job)
        self.refresh()
        self.details.show_job(self.data, self.replay_panel.shown_zone)
        self._say(f"Details of “{job.name}” saved.")

    def edit_georeference(self) -> None:
        """The georeference dialog (app.gui.reports.georef_dialog) for the selected job; the job is
        reloaded when a new one was stored."""
        from app.gui.reports import georef_dialog as georef_dialog

        if self.data is not None and self.archive is not None:
            data = self.data
            zone = self.replay_panel.shown_zone
            grid = data.grids.get(zone) if zone is not None else None
            if grid is None and data.grids:
                grid = data.grids[max(data.grids)]
            path = (data.samples.x_m, data.samples.y_m)
            if (
                georef_dialog.edit_georeference(self, self.archive, data.job, grid, path)
                is not None
            ):
                self.reload_job()

    def edit_stationing(self) -> None:
        from app.gui.reports import georef_dialog as georef_dialog

        if self.data is not None and self.archive is not None:
            imperial = self.units == "imperial"
            done = georef_dialog.edit_stationing(self, self.archive, self.data.job, imperial)
            if done is not None:
                self.reload_job()

    def reload_job(self) -> None:
        """Load the selected job again (its georeference, stationing or details changed)."""
        if self.data is not None:
            name, self.data = self.data.job.name, None
            self.load_job(name)

    def track_with_settings(self) -> dict | None:
        """Open the tracking form with the selected job's roller, passes, cells, preset and its
        calibration / homography (written back to files from the archived snapshots): they are
        put into the settings the tracking form starts from."""
        if self.data is None:
            return None
        job = self.data.job
        s = self.ctx.settings
        settings = apply_job_settings(
            job, s, paths.user_data_dir() / "from_archive", getattr(self.data, "meta", None)
        )
        self.last_job_settings = settings
        if self.ctx.open_form is not None:
            self.ctx.open_form("tracking")
        self._say(
            f"Tracking settings taken from “{job.name}”: roller {self.fmt.dist(s.roller_width_m)}, "
            f"{s.required_passes} passes, {self.fmt.cell(s.cell_size_m)} cells, preset {s.preset}."
        )
        return settings

    # ------------------------------------------------------------------ exports
    def _ask_export(self, fmt: str) -> None:
        if self.data is None:
            return
        label, file_filter = EXPORT_LABELS[fmt]
        safe = "".join(c if c.isalnum() or c in "-_ " else "_" for c in self.data.job.name).strip()
        stem = {
            "csv": f"{safe}_cells",
            "trajectory": f"{safe}_trajectory",
            "veta": f"{safe}_veta_final",
            "veta-all": f"{safe}_veta_all",
        }.get(fmt, safe)
        start = str(self.export_folder() / f"{stem}{FORMAT_SUFFIX[fmt]}")
        path, _ = QFileDialog.getSaveFileName(
            self, f"Export {label.rstrip('…')}", start, file_filter
        )
        if path:
            self.export(fmt, path)

    def export_folder(self) -> Path:
        """Where the export dialog opens: the folder of the last export (this session, or the
        one the settings keep from an earlier one), else the home folder."""
        for folder in (
            self.last_export.parent if self.last_export else None,
            _LAST_EXPORT_FOLDER[0],
            getattr(self.ctx.settings, "last_export_folder", None),
        ):
            if folder and Path(folder).is_dir():
                return Path(folder)
        return Path.home()

    def export(self, fmt: str, path: str | os.PathLike) -> None:
        """Write an export in a worker; `export_done(path)` when it is written."""
        if self.data is None:
            return
        path = Path(path)
        if not path.suffix:
            path = path.with_suffix(FORMAT_SUFFIX[fmt])
        data, georef = self.data, self.exports.georef()
        zone = self.replay_panel.shown_zone
        if fmt == "pdf":
            from app.gui.reports.pdf import write_pdf_report

            worker = FunctionWorker(write_pdf_report, data, path, zone, georef, self.units)
        else:
            feet = self.units == "imperial"
            worker = FunctionWorker(export_job, data, fmt, path, georef, zone, feet)
        self._say(f"Writing {path.name}…")
        self.exports.set_buttons_enabled(False)
        worker.returned.connect(self._exported)
        worker.errored.connect(lambda exc: self._failed("Export", exc))
        worker.done.connect(lambda: self._set_job_actions(self.data is not None))
        self._start(worker)

    def _exported(self, path: Path) -> None:
        self.last_export = Path(path)
        _LAST_EXPORT_FOLDER[0] = self.last_export.parent
        settings = self.ctx.settings
        if settings.last_export_folder != str(self.last_export.parent):
            settings.last_export_folder = str(self.last_export.parent)  # for the next session
            if not self.ctx.screenshot_mode:
                problem = self.ctx.save_settings()
                if problem:
                    log.warning(problem)
        self._set_job_actions(self.data is not None)
        self._say(f"Wrote {path} ({Path(path).stat().st_size / 1024:,.0f} kB).")
        self.export_done.emit(Path(path))

    def changeEvent(self, event) -> None:  # noqa: N802 (Qt name)
        # coming back to the window: a job may have been recorded or finished meanwhile
        if event.type() == event.Type.ActivationChange and self.isActiveWindow():
            if self.archive is not None and not self._workers:
                self.refresh()
        super().changeEvent(event)

    # ------------------------------------------------------------------ closing
    def wait_for_workers(self, timeout_s: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while self._workers and time.monotonic() < deadline:
            QApplication.processEvents()
            for w in list(self._workers):
                w.wait(20)
        QApplication.processEvents()
        return not self._workers

    def closeEvent(self, event) -> None:  # noqa: N802 (Qt name)
        self.replay_panel.stop()
        for w in list(self._workers):
            w.stop_and_wait(10000)
        QApplication.processEvents()
        if self.archive is not None:
            self.archive.close()
            self.archive = None
        super().closeEvent(event)


def create(ctx: AppContext, **kwargs: Any) -> ArchiveForm:
    return ArchiveForm(ctx, archive_path=kwargs.get("archive_path"))
