"""The archive form's exports panel: one button per export of the selected job (the Veta
final-pass and all-passes files, GeoJSON, KML/KMZ, the cell and trajectory CSVs, the map PNG and
the PDF report), a line that says in which coordinates they are written (the job's stored
georeference, or local metres), and an optional override from a start point (easting,
northing, bearing of the first frame)."""

from __future__ import annotations

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QDoubleSpinBox,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QVBoxLayout,
)

from app.core.archive.exports import Georef, JobData
from app.core.errors import RollerPathError

EXPORT_LABELS = {
    "veta": ("Veta final pass…", "Veta CSV (*.csv)"),
    "veta-all": ("Veta all passes…", "Veta CSV (*.csv)"),
    "geojson": ("GeoJSON…", "GeoJSON (*.geojson *.json)"),
    "kml": ("KML…", "Google Earth (*.kml *.kmz)"),
    "csv": ("Cell CSV…", "CSV (*.csv)"),
    "trajectory": ("Trajectory CSV…", "CSV (*.csv)"),
    "png": ("Map PNG…", "PNG picture (*.png)"),
    "pdf": ("PDF report…", "PDF (*.pdf)"),
}


def coordinates_text(data: JobData) -> str:
    try:
        geo = data.georeference
    except RollerPathError as exc:
        return f"The job's georeference cannot be used ({exc}); exports are in local metres."
    if geo is None:
        return "No georeference: exports in local metres."
    return f"Exports in {geo.crs} ({geo.crs_name}), max. residual {geo.max_residual_m:.3f} m."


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
    georeference_requested = Signal()
    stationing_requested = Signal()

    def __init__(self) -> None:
        super().__init__("Export the selected job")
        outer = QVBoxLayout(self)
        ev = QHBoxLayout()
        outer.addLayout(ev)
        self.export_buttons: dict[str, QPushButton] = {}
        for fmt, (label, _filter) in EXPORT_LABELS.items():
            b = QPushButton(label)
            b.setObjectName(f"export_{fmt}")
            b.clicked.connect(lambda _=False, f=fmt: self.export_requested.emit(f))
            self.export_buttons[fmt] = b
            ev.addWidget(b)
        ev.addStretch(1)
        row = QHBoxLayout()
        outer.addLayout(row)
        self.georef_button = QPushButton("Georeference…")
        self.georef_button.setObjectName("georeference")
        self.georef_button.setToolTip(
            "Fit the job onto a coordinate system (State Plane, UTM ...) from control points"
        )
        self.georef_button.clicked.connect(self.georeference_requested)
        row.addWidget(self.georef_button)
        self.stationing_button = QPushButton("Stationing…")
        self.stationing_button.setObjectName("stationing")
        self.stationing_button.setToolTip("Start station and direction, or a LandXML alignment")
        self.stationing_button.clicked.connect(self.stationing_requested)
        row.addWidget(self.stationing_button)
        self.coordinates = QLabel("")
        self.coordinates.setObjectName("coordinates")
        self.coordinates.setToolTip(
            "Georeference… (or `archive georeference NAME --crs EPSG:… --point …`) puts the "
            "exports in a coordinate system"
        )
        row.addWidget(self.coordinates)
        row.addSpacing(12)
        ev = row
        self.georef_check = QCheckBox("Instead, grid coordinates from a start point:")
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
        for b in (*self.export_buttons.values(), self.georef_button, self.stationing_button):
            b.setEnabled(enabled)

    def buttons_enabled(self) -> bool:
        return all(b.isEnabled() for b in self.export_buttons.values())

    def show_coordinates(self, data: JobData) -> None:
        """Say in which coordinates the job's exports are written (its georeference or not)."""
        self.coordinates.setText(coordinates_text(data))

    def georef(self) -> Georef | None:
        if not self.georef_check.isChecked():
            return None
        return Georef(self.easting.value(), self.northing.value(), self.bearing.value())
