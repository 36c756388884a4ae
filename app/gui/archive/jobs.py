"""The archive form's job table: a searchable, sortable list of the jobs with rename, delete,
edit details and "track a new video with these settings".

The search is the archive's own (`Archive.list_jobs(search=...)`, the same as `archive list
--search`): words are looked for in the name, site, project, lot, roller, operator ... and
`field:value` narrows to one field (lot:12 lift:2 recorded:2026-06). The table is a QTableView
over a QSortFilterProxyModel so that every column sorts by its value, not its text.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import pyqtgraph as pg
from PySide6.QtCore import QSortFilterProxyModel, Qt, Signal
from PySide6.QtGui import QStandardItem, QStandardItemModel
from PySide6.QtWidgets import (
    QAbstractItemView,
    QHBoxLayout,
    QHeaderView,
    QLineEdit,
    QPushButton,
    QTableView,
    QVBoxLayout,
    QWidget,
)

from app.core.archive.records import JobInfo
from app.core.errors import RollerPathError
from app.core.fileio import atomic_write_text
from app.core.thermal.output import ARCHIVE_KEY
from app.gui.archive.format import ArchiveUnits
from app.gui.style import status_colour

log = logging.getLogger(__name__)

COLUMNS = (
    "Name",
    "Status",
    "Started (UTC)",
    "Frames",
    "Distance",
    "Site",
    "Project",
    "Lot",
    "Lift",
    "Recorded (UTC)",
)
SORT_ROLE = Qt.ItemDataRole.UserRole + 1
NAME_ROLE = Qt.ItemDataRole.UserRole + 2


class _Item(QStandardItem):
    def __init__(self, text: str, sort_value: Any = None, name: str = "") -> None:
        super().__init__(text)
        self.setEditable(False)
        self.setData(text.lower() if sort_value is None else sort_value, SORT_ROLE)
        self.setData(name, NAME_ROLE)


class JobTable(QWidget):
    """Search box, job table and the job actions. `selected(name)` when a job is picked."""

    selected = Signal(str)
    search_changed = Signal(str)

    def __init__(self, units: ArchiveUnits, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.units = units
        lv = QVBoxLayout(self)
        lv.setContentsMargins(0, 0, 0, 0)
        self.search = QLineEdit()
        self.search.setObjectName("search")
        self.search.setPlaceholderText("Search jobs: name, site, project… or lot:12 lift:2")
        self.search.setToolTip(
            "Words are looked for in the name, site, project, lot, lane, mix, roller, operator, "
            "status and notes; field:value looks in one field only (project:, lot:, lift:, "
            "lane:, mix:, roller:, operator:, site:, status:, recorded:2026-06-03)."
        )
        self.search.setClearButtonEnabled(True)
        lv.addWidget(self.search)
        self.model = QStandardItemModel(0, len(COLUMNS), self)
        self.model.setHorizontalHeaderLabels(list(COLUMNS))
        self.proxy = QSortFilterProxyModel(self)
        self.proxy.setSourceModel(self.model)
        self.proxy.setSortRole(SORT_ROLE)
        self.search.textChanged.connect(self.search_changed)
        self.table = self._make_table()
        lv.addWidget(self.table, 1)

        actions = QHBoxLayout()
        self.rename_button = QPushButton("Rename…")
        self.delete_button = QPushButton("Delete…")
        self.edit_button = QPushButton("Edit details…")
        self.edit_button.setObjectName("edit_details")
        self.edit_button.setToolTip("Project, lot, lift, lane, mix, roller ID, operator, times")
        self.track_button = QPushButton("Track a new video with these settings")
        self.track_button.setObjectName("track_again")
        for b in (self.rename_button, self.delete_button, self.edit_button, self.track_button):
            actions.addWidget(b)
        lv.addLayout(actions)

    def _make_table(self) -> QTableView:
        table = QTableView()
        table.setObjectName("jobs")
        table.setModel(self.proxy)
        table.setSortingEnabled(True)
        table.sortByColumn(2, Qt.SortOrder.DescendingOrder)
        table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        table.verticalHeader().setVisible(False)
        table.setAlternatingRowColors(True)
        header = table.horizontalHeader()
        header.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        header.setSectionResizeMode(0, QHeaderView.ResizeMode.Interactive)
        header.setStretchLastSection(True)
        header.resizeSection(0, 165)
        table.setWordWrap(False)
        table.setTextElideMode(Qt.TextElideMode.ElideRight)
        table.selectionModel().selectionChanged.connect(self._selection_changed)
        table.doubleClicked.connect(lambda *_: self._selection_changed())
        table.setMinimumHeight(150)
        return table

    def set_actions_enabled(self, enabled: bool) -> None:
        for b in (self.rename_button, self.delete_button, self.edit_button, self.track_button):
            b.setEnabled(enabled)

    def set_jobs(self, jobs: list[JobInfo]) -> None:
        """Show these jobs, keeping the selected one selected."""
        keep = self.selected_name()
        self.table.setSortingEnabled(False)
        self.model.removeRows(0, self.model.rowCount())
        for job in jobs:
            self.model.appendRow(self._row(job))
        self.table.setSortingEnabled(True)
        if keep:
            self.select_job(keep)

    def clear(self) -> None:
        self.model.removeRows(0, self.model.rowCount())

    def _row(self, job: JobInfo) -> list[QStandardItem]:
        started = job.started_iso.replace("T", " ")[:16]
        status = _Item(job.status, name=job.name)
        status.setForeground(pg.mkColor(status_colour(job.status)))  # light or night
        dist = job.distance_m
        name = _Item(job.name, name=job.name)
        name.setToolTip(f"{job.name}\n{job.source}" if job.source else job.name)
        return [
            name,
            status,
            _Item(started, job.started_at or job.created_at, job.name),
            _Item(f"{job.frames:,}", job.frames, job.name),
            _Item(self.units.dist(dist), dist, job.name),
            _Item(job.site, name=job.name),
            _Item(job.project, name=job.name),
            _Item(job.lot, name=job.name),
            _Item("" if job.lift is None else str(job.lift), job.lift or -1, job.name),
            _Item(job.recorded_iso.replace("T", " ")[:16], job.recorded_at or 0.0, job.name),
        ]

    def job_names(self) -> list[str]:
        """Names in the table's current (sorted, filtered) order."""
        return [self.proxy.index(r, 0).data(NAME_ROLE) for r in range(self.proxy.rowCount())]

    def selected_name(self) -> str | None:
        rows = self.table.selectionModel().selectedRows()
        return rows[0].data(NAME_ROLE) if rows else None

    def select_job(self, name: str) -> bool:
        for r in range(self.proxy.rowCount()):
            if self.proxy.index(r, 0).data(NAME_ROLE) == name:
                self.table.selectRow(r)
                return True
        return False

    def _selection_changed(self, *_a: object) -> None:
        name = self.selected_name()
        if name is not None:
            self.selected.emit(name)


def apply_job_settings(job: JobInfo, settings: Any, folder: Path, meta: Any = None) -> dict:
    """Put a job's roller, passes, cells and preset into the app's settings and write its
    calibration / homography snapshots (and, for a radiometric job, its counts -> °C
    conversion from `meta`) back to files in `folder` (the settings then point at them), so
    that a new run starts like this one; returns the job's settings."""
    out = job.settings()
    for key in ("roller_width_m", "required_passes", "cell_size_m"):
        if key in out:
            setattr(settings, key, type(getattr(settings, key))(out[key]))
    if out.get("preset") in ("auto", "low", "medium", "high"):
        settings.preset = out["preset"]
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in job.name)[:60]
    for key, attr in (("calibration", "last_calibration"), ("homography", "last_homography")):
        text = getattr(job, key)
        if text.lstrip().startswith("%YAML"):
            path = folder / f"{safe}_{key}.yaml"
            try:
                atomic_write_text(path, text)
                setattr(settings, attr, str(path))
                out[f"{key}_file"] = str(path)
            except RollerPathError as exc:
                log.warning("could not restore the %s snapshot: %s", key, exc)
    stored = meta.get(ARCHIVE_KEY) if isinstance(meta, dict) else None
    text = stored.get("conversion_yaml", "") if isinstance(stored, dict) else ""
    if isinstance(text, str) and text.lstrip().startswith("%YAML"):
        path = folder / f"{safe}_radiometric.yaml"
        try:
            atomic_write_text(path, text)
            settings.last_radiometric = str(path)
            out["radiometric_file"] = str(path)
        except RollerPathError as exc:
            log.warning("could not restore the radiometric conversion: %s", exc)
    return out
