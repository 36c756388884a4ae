"""The archive form's details editor: a dialog to enter or correct a job's details (project,
lot, lift, lane, mix, roller ID, operator, site, site time zone, recording time, notes).

The dialog only collects text; app.core.archive.details checks it when the archive writes it,
and the dialog stays open with that message when a value is refused (nothing is written).
"""

from __future__ import annotations

from typing import Any

from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QFormLayout,
    QLabel,
    QLineEdit,
    QPlainTextEdit,
    QVBoxLayout,
    QWidget,
)

from app.core.archive.details import local_time_input
from app.core.archive.records import JobInfo
from app.core.archive.store import Archive
from app.core.errors import RollerPathError
from app.gui.style import set_tone

TEXT_FIELDS = {
    "project": "Project",
    "lot": "Lot",
    "lift": "Lift (0–999)",
    "lane": "Lane",
    "mix": "Mix",
    "roller": "Roller ID",
    "operator": "Operator",
    "site": "Site",
}
# offered first in the time-zone box; any IANA name can be typed
COMMON_ZONES = (
    "",
    "America/New_York",
    "America/Chicago",
    "America/Denver",
    "America/Phoenix",
    "America/Los_Angeles",
    "America/Anchorage",
    "Pacific/Honolulu",
    "America/Toronto",
    "Europe/London",
    "Europe/Berlin",
    "Europe/Rome",
    "Australia/Sydney",
    "UTC",
)


class DetailsEditor(QDialog):
    """Edit one job's details; `saved` holds the updated JobInfo after OK."""

    def __init__(self, archive: Archive, job: JobInfo, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle(f"Job details — {job.name}")
        self.setObjectName("details_editor")
        self.archive = archive
        self.job = job
        self.saved: JobInfo | None = None
        layout = QVBoxLayout(self)
        form = QFormLayout()
        layout.addLayout(form)
        self.fields: dict[str, QLineEdit] = {}
        for key, label in TEXT_FIELDS.items():
            edit = QLineEdit("" if getattr(job, key) is None else str(getattr(job, key)))
            edit.setObjectName(key)
            self.fields[key] = edit
            form.addRow(label, edit)
        self.time_zone = QComboBox()
        self.time_zone.setObjectName("time_zone")
        self.time_zone.setEditable(True)
        self.time_zone.addItems(list(COMMON_ZONES))
        self.time_zone.setCurrentText(job.time_zone)
        self.time_zone.setToolTip("The site's time zone: exports give local times in it")
        form.addRow("Site time zone", self.time_zone)
        self.recorded_at = QLineEdit(local_time_input(job.recorded_at, job.time_zone))
        self.recorded_at.setObjectName("recorded_at")
        self.recorded_at.setPlaceholderText("YYYY-MM-DD HH:MM:SS (site time), or …Z for UTC")
        form.addRow("Recorded at", self.recorded_at)
        guess = " (a guess from the video file's time)" if job.recorded_at_guessed else ""
        self.recorded_note = QLabel(
            f"When the video was recorded{guess}; processed {job.started_iso.replace('T', ' ')}"
        )
        self.recorded_note.setWordWrap(True)
        form.addRow("", self.recorded_note)
        self.notes = QPlainTextEdit(job.notes)
        self.notes.setObjectName("notes")
        self.notes.setFixedHeight(70)
        form.addRow("Notes", self.notes)
        self.error = QLabel()
        self.error.setObjectName("error")
        self.error.setWordWrap(True)
        set_tone(self.error, "error")
        layout.addWidget(self.error)
        buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        layout.addWidget(buttons)
        self.resize(480, self.sizeHint().height())

    def values(self) -> dict[str, Any]:
        """What the dialog holds, as `Archive.update_job` keywords (changed fields only)."""
        out: dict[str, Any] = {}
        for key, edit in self.fields.items():
            text = edit.text().strip()
            current = getattr(self.job, key)
            if text != ("" if current is None else str(current)):
                out[key] = text
        zone = self.time_zone.currentText().strip()
        if zone != self.job.time_zone:
            out["time_zone"] = zone
        when = self.recorded_at.text().strip()
        if when != local_time_input(self.job.recorded_at, self.job.time_zone) or (
            "time_zone" in out and when
        ):
            out["recorded_at"] = when or None
        notes = self.notes.toPlainText().strip()
        if notes != self.job.notes:
            out["notes"] = notes
        return out

    def accept(self) -> None:  # noqa: D102 - QDialog
        try:
            self.saved = self.archive.update_job(self.job.id, **self.values())
        except RollerPathError as exc:
            self.error.setText(str(exc))
            return
        super().accept()
