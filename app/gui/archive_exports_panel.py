"""The archive form's exports panel: one button per export of the selected job and the
optional georeference from a start point (easting, northing, bearing of the first frame)."""

from __future__ import annotations

from PySide6.QtCore import Signal
from PySide6.QtWidgets import QCheckBox, QDoubleSpinBox, QGroupBox, QHBoxLayout, QPushButton

from app.core.archive.exports import Georef

EXPORT_LABELS = {
    "png": ("Map PNG…", "PNG picture (*.png)"),
    "csv": ("Cell CSV (Veta)…", "CSV (*.csv)"),
    "trajectory": ("Trajectory CSV…", "CSV (*.csv)"),
    "geojson": ("GeoJSON…", "GeoJSON (*.geojson *.json)"),
    "pdf": ("PDF report…", "PDF (*.pdf)"),
}


def _spin(lo: float, hi: float, decimals: int, suffix: str, wrap: bool = False) -> QDoubleSpinBox:
    box = QDoubleSpinBox()
    box.setRange(lo, hi)
    box.setDecimals(decimals)
    box.setSuffix(suffix)
    box.setWrapping(wrap)
    box.setMinimumWidth(110)
    return box


class ExportsPanel(QGroupBox):
    """`export_requested(format)` when a button is pressed."""

    export_requested = Signal(str)

    def __init__(self) -> None:
        super().__init__("Export the selected job")
        ev = QHBoxLayout(self)
        self.export_buttons: dict[str, QPushButton] = {}
        for fmt, (label, _filter) in EXPORT_LABELS.items():
            b = QPushButton(label)
            b.setObjectName(f"export_{fmt}")
            b.clicked.connect(lambda _=False, f=fmt: self.export_requested.emit(f))
            self.export_buttons[fmt] = b
            ev.addWidget(b)
        ev.addSpacing(12)
        self.georef_check = QCheckBox("Grid coordinates from start point:")
        self.georef_check.setToolTip(
            "Rotate and shift the local metres onto a grid (UTM, state plane): the easting and "
            "northing of the first frame's camera foot point and the compass bearing of its "
            "forward direction."
        )
        ev.addWidget(self.georef_check)
        self.easting = _spin(-1e8, 1e8, 3, " m E")
        self.northing = _spin(-1e8, 1e8, 3, " m N")
        self.bearing = _spin(0.0, 360.0, 2, " °", wrap=True)
        for w in (self.easting, self.northing, self.bearing):
            w.setEnabled(False)
            self.georef_check.toggled.connect(w.setEnabled)
            ev.addWidget(w)
        ev.addStretch(1)

    def set_buttons_enabled(self, enabled: bool) -> None:
        for b in self.export_buttons.values():
            b.setEnabled(enabled)

    def buttons_enabled(self) -> bool:
        return all(b.isEnabled() for b in self.export_buttons.values())

    def georef(self) -> Georef | None:
        if not self.georef_check.isChecked():
            return None
        return Georef(self.easting.value(), self.northing.value(), self.bearing.value())
