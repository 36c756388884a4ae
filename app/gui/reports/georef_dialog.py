"""The Georeference dialog: control points, coordinate system, fit and residuals.

The user enters two or more control points, each a local point of the job (x, y in metres,
typed or handed in by the map: `set_local_point`) with its easting and northing in a chosen
coordinate system, picks the system from a filtered list of the State Plane and UTM systems
(metres and US feet; any other projected EPSG code can be typed), and presses Fit. The dialog
shows each point's residual; one over 0.10 m is marked and explained. The scale is fixed at 1
unless "Fit a scale" is ticked. OK is possible only after a successful fit.

Entry point for the archive form: `edit_georeference(parent, archive, job)` opens the dialog on
the job's stored georeference and stores the new one (job_meta "georeference") on OK; it
returns the new Georeference, or None when the user cancelled. The fitting itself is
app.core.georef (Qt-free).
"""

from __future__ import annotations

from typing import Any

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QAbstractItemView,
    QCheckBox,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from app.core.errors import RollerPathError
from app.core.georef import (
    RESIDUAL_WARN_M,
    ControlPoint,
    Georeference,
    GeorefError,
    crs_name,
    crs_unit_name,
    fit_georeference,
    list_projected_crs,
    normalise_crs,
)

COLUMNS = ("x (m)", "y (m)", "Easting", "Northing", "Residual (m)")
KINDS = (("State Plane and UTM", None), ("State Plane", "state-plane"), ("UTM", "utm"))


class GeorefDialog(QDialog):
    def __init__(
        self,
        parent: QWidget | None = None,
        initial: Georeference | None = None,
        job_name: str = "",
        pass_grid: Any = None,
        path: tuple[Any, Any] | None = None,
    ) -> None:
        super().__init__(parent)
        self.setWindowTitle(f"Georeference {job_name}".strip())
        self.result_georeference: Georeference | None = None
        layout = QVBoxLayout(self)

        intro = QLabel(
            "Give two or more control points: a point of the job in its local metres (for "
            "example the start and the end of a pass at surveyed station marks) and its "
            "easting and northing in the coordinate system below."
        )
        intro.setWordWrap(True)
        layout.addWidget(intro)

        grid = QGridLayout()
        grid.addWidget(QLabel("Coordinate system"), 0, 0)
        self.crs_kind = QComboBox()
        for label, _kind in KINDS:
            self.crs_kind.addItem(label)
        grid.addWidget(self.crs_kind, 0, 1)
        self.crs_filter = QLineEdit()
        self.crs_filter.setPlaceholderText(
            "filter: Texas, UTM zone 15, ftUS, 2277 ... or EPSG:NNNN"
        )
        self.crs_filter.setClearButtonEnabled(True)
        grid.addWidget(self.crs_filter, 0, 2)
        self.crs_list = QListWidget()
        self.crs_list.setMinimumHeight(130)
        self.crs_list.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        grid.addWidget(self.crs_list, 1, 0, 1, 3)
        self.crs_label = QLabel("no system chosen")
        grid.addWidget(self.crs_label, 2, 0, 1, 3)
        layout.addLayout(grid)

        self.points_table = QTableWidget(0, len(COLUMNS))
        self.points_table.setHorizontalHeaderLabels(COLUMNS)
        self.points_table.horizontalHeader().setStretchLastSection(True)
        self.points_table.setMinimumHeight(120)
        self.map = None  # the job's pass map: a click sets the selected point's x, y
        if pass_grid is not None:
            self.map = self._job_map(pass_grid, path)
            pair = QHBoxLayout()
            pair.addWidget(self.points_table, 3)
            side = QVBoxLayout()
            hint = QLabel(
                "Click the map where a control point is (a station mark, the start of a pass): "
                "it sets the selected row's x, y, or adds a row."
            )
            hint.setWordWrap(True)
            side.addWidget(hint)
            side.addWidget(self.map, 1)
            pair.addLayout(side, 2)
            layout.addLayout(pair)
        else:
            layout.addWidget(self.points_table)
        row = QHBoxLayout()
        self.add_point = QPushButton("&Add point")
        self.remove_point = QPushButton("&Remove point")
        self.fit_scale = QCheckBox("Fit a &scale too (normally fixed at 1)")
        self.fit_button = QPushButton("&Fit")
        for w in (self.add_point, self.remove_point, self.fit_scale):
            row.addWidget(w)
        row.addStretch(1)
        row.addWidget(self.fit_button)
        layout.addLayout(row)

        self.result_label = QLabel("Not fitted yet.")
        self.result_label.setWordWrap(True)
        self.result_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        layout.addWidget(self.result_label)

        self.buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        self.ok_button = self.buttons.button(QDialogButtonBox.StandardButton.Ok)
        self.ok_button.setEnabled(False)
        layout.addWidget(self.buttons)

        self.buttons.accepted.connect(self.accept)
        self.buttons.rejected.connect(self.reject)
        self.add_point.clicked.connect(lambda: self.add_point_row())
        self.remove_point.clicked.connect(self._remove_selected)
        self.fit_button.clicked.connect(self.fit)
        self.crs_kind.currentIndexChanged.connect(self._fill_list)
        self.crs_filter.textChanged.connect(self._fill_list)
        self.crs_list.currentItemChanged.connect(self._crs_changed)
        self.points_table.itemChanged.connect(self._invalidate)
        self.fit_scale.toggled.connect(self._invalidate)

        self._fill_list()
        if initial is not None:
            self.set_crs(initial.crs)
            self.fit_scale.setChecked(initial.scale_fitted)
            for p in initial.points:
                self.add_point_row(p.x_m, p.y_m, p.easting, p.northing)
            if len(initial.points) >= 2:
                self.fit()
        while self.points_table.rowCount() < 2:
            self.add_point_row()
        self.resize(640, 560)

    # ---------------------------------------------------------------- systems
    def _fill_list(self) -> None:
        kind = KINDS[self.crs_kind.currentIndex()][1]
        words = self.crs_filter.text().lower().split()
        current = self.crs()
        self.crs_list.blockSignals(True)
        self.crs_list.clear()
        for code, name in list_projected_crs(kind):
            text = f"{code}  {name}"
            if all(w in text.lower() for w in words):
                item = QListWidgetItem(text)
                item.setData(Qt.ItemDataRole.UserRole, code)
                self.crs_list.addItem(item)
                if code == current:
                    self.crs_list.setCurrentItem(item)
        self.crs_list.blockSignals(False)
        self._crs_changed()

    def crs(self) -> str | None:
        """The chosen system: the selected list entry, else an EPSG code typed in the filter."""
        item = self.crs_list.currentItem()
        if item is not None:
            return str(item.data(Qt.ItemDataRole.UserRole))
        text = self.crs_filter.text().strip() if hasattr(self, "crs_filter") else ""
        try:
            return normalise_crs(text) if text else None
        except GeorefError:
            return None

    def set_crs(self, code: str) -> None:
        self.crs_filter.setText(normalise_crs(code).split(":")[1])
        for i in range(self.crs_list.count()):
            item = self.crs_list.item(i)
            if item.data(Qt.ItemDataRole.UserRole) == normalise_crs(code):
                self.crs_list.setCurrentItem(item)
                return

    def _crs_changed(self, *_args: Any) -> None:
        code = self.crs()
        if code is None:
            self.crs_label.setText("no system chosen")
        else:
            try:
                self.crs_label.setText(
                    f"{code}: {crs_name(code)}; eastings/northings in {crs_unit_name(code)}"
                )
            except GeorefError as exc:
                self.crs_label.setText(str(exc))
        self._invalidate()

    # ---------------------------------------------------------------- points
    def add_point_row(
        self,
        x: float | None = None,
        y: float | None = None,
        e: float | None = None,
        n: float | None = None,
    ) -> int:
        self.points_table.blockSignals(True)
        r = self.points_table.rowCount()
        self.points_table.insertRow(r)
        for c, v in enumerate((x, y, e, n)):
            self.points_table.setItem(r, c, QTableWidgetItem("" if v is None else f"{v:.3f}"))
        res = QTableWidgetItem("")
        res.setFlags(res.flags() & ~Qt.ItemFlag.ItemIsEditable)
        self.points_table.setItem(r, 4, res)
        self.points_table.blockSignals(False)
        self._invalidate()
        return r

    def _job_map(self, grid: Any, path: tuple[Any, Any] | None) -> QWidget:
        import pyqtgraph as pg

        from app.gui.widgets.map_view import MapView

        view = MapView(self)
        view.setObjectName("georef_map")
        view.use_as_picker()
        view.set_grid(grid)
        if path is not None:
            view.set_path(*path)
        view.fit()
        view.setMinimumSize(320, 300)
        self._marks = pg.ScatterPlotItem(
            size=13, symbol="+", pen=pg.mkPen((200, 0, 200), width=2), brush=(200, 0, 200)
        )
        view.plot.addItem(self._marks)
        view.point_clicked.connect(self.pick_point)
        self.points_table.itemChanged.connect(lambda _i: self._mark_points())
        return view

    def pick_point(self, x_m: float, y_m: float) -> int:
        """A point picked on the map: into the selected row (a new row when none is
        selected); the next row is selected then, so clicks fill the rows in turn."""
        rows = sorted({i.row() for i in self.points_table.selectedIndexes()})
        row = rows[0] if rows else self.points_table.rowCount()
        self.set_local_point(row, x_m, y_m)
        if row + 1 < self.points_table.rowCount():
            self.points_table.selectRow(row + 1)
        else:
            self.points_table.clearSelection()
        self._mark_points()
        return row

    def _mark_points(self) -> None:
        """The rows' local points as crosses on the map."""
        if self.map is None:
            return
        xs, ys = [], []
        for r in range(self.points_table.rowCount()):
            try:
                x = float(self.points_table.item(r, 0).text())
                y = float(self.points_table.item(r, 1).text())
            except (AttributeError, ValueError):
                continue
            xs.append(x)
            ys.append(y)
        self._marks.setData(xs, ys)

    def set_local_point(self, row: int, x_m: float, y_m: float) -> None:
        """The map's "pick a point": fill a row's local x, y (adds rows as needed)."""
        while self.points_table.rowCount() <= row:
            self.add_point_row()
        self.points_table.item(row, 0).setText(f"{x_m:.3f}")
        self.points_table.item(row, 1).setText(f"{y_m:.3f}")

    def _remove_selected(self) -> None:
        rows = sorted({i.row() for i in self.points_table.selectedIndexes()}, reverse=True)
        for r in rows or [self.points_table.rowCount() - 1]:
            if r >= 0:
                self.points_table.removeRow(r)
        self._invalidate()

    def points(self) -> list[ControlPoint]:
        out = []
        for r in range(self.points_table.rowCount()):
            texts = [
                (
                    self.points_table.item(r, c).text() if self.points_table.item(r, c) else ""
                ).strip()
                for c in range(4)
            ]
            if not any(texts):
                continue
            try:
                out.append(ControlPoint(*(float(t.replace(",", "")) for t in texts)))
            except ValueError:
                raise GeorefError(
                    f"Control point {r + 1} needs four numbers: x, y, easting, northing."
                ) from None
        return out

    # ---------------------------------------------------------------- fit
    def _invalidate(self, *_args: Any) -> None:
        self.result_georeference = None
        if hasattr(self, "ok_button"):
            self.ok_button.setEnabled(False)

    def fit(self) -> Georeference | None:
        try:
            code = self.crs()
            if code is None:
                raise GeorefError(
                    "Choose a coordinate system from the list, or type its EPSG code."
                )
            geo = fit_georeference(self.points(), code, fit_scale=self.fit_scale.isChecked())
        except RollerPathError as exc:
            self.result_label.setStyleSheet("color: #b01010;")
            self.result_label.setText(str(exc))
            self._invalidate()
            return None
        self.points_table.blockSignals(True)
        filled = [
            r
            for r in range(self.points_table.rowCount())
            if any(
                (
                    self.points_table.item(r, c).text() if self.points_table.item(r, c) else ""
                ).strip()
                for c in range(4)
            )
        ]
        for r, res in zip(filled, geo.residuals_m):
            item = self.points_table.item(r, 4)
            item.setText(f"{res:.3f}" + ("  over 0.10" if res > RESIDUAL_WARN_M else ""))
            item.setForeground(
                Qt.GlobalColor.red if res > RESIDUAL_WARN_M else Qt.GlobalColor.black
            )
        self.points_table.blockSignals(False)
        warnings = geo.warnings()
        self.result_label.setStyleSheet("color: #b01010;" if warnings else "")
        self.result_label.setText(
            f"Rotation {geo.rotation_deg:.3f}°, scale {geo.scale:.6f}"
            f"{' (fitted)' if geo.scale_fitted else ' (fixed)'}, largest residual "
            f"{geo.max_residual_m:.3f} m."
            + ("\nWarning: " + "; ".join(warnings) if warnings else "")
        )
        self.result_georeference = geo
        self.ok_button.setEnabled(True)
        return geo


def edit_georeference(
    parent: QWidget | None,
    archive: Any,
    job: Any,
    grid: Any = None,
    path: tuple[Any, Any] | None = None,
) -> Georeference | None:
    """Open the dialog on the job's georeference (with its pass map `grid` and `path` to pick
    the points on); store the new one on OK and return it."""
    from app.core.archive.exports import GEOREF_KEY

    info = archive.get_job(job)
    stored = archive.job_meta(info).get(GEOREF_KEY)
    initial = Georeference.from_dict(stored) if stored else None
    dialog = GeorefDialog(parent, initial, info.name, grid, path)
    if dialog.exec() != QDialog.DialogCode.Accepted or dialog.result_georeference is None:
        return None
    archive.set_job_meta(info, GEOREF_KEY, dialog.result_georeference.to_dict())
    return dialog.result_georeference


# ------------------------------------------------------------------------------------ stationing
class StationingDialog(QDialog):
    """Start station and direction, or a LandXML alignment (through the job's georeference)."""

    def __init__(
        self,
        parent: QWidget | None = None,
        georef: Georeference | None = None,
        initial: dict | None = None,
        imperial: bool = False,
    ) -> None:
        from PySide6.QtWidgets import QDoubleSpinBox, QFormLayout, QRadioButton

        super().__init__(parent)
        self.setWindowTitle("Stationing")
        self.georef = georef
        self.imperial = imperial
        self.result_stationing: Any = None
        layout = QVBoxLayout(self)
        self.use_line = QRadioButton("&Start station and direction")
        self.use_landxml = QRadioButton("&LandXML alignment (needs the georeference)")
        layout.addWidget(self.use_line)
        form = QFormLayout()
        self.start_station = QLineEdit("0+000")
        self.start_station.setToolTip(
            "Station at the origin point: 1+234.5 (metres) or 12+34.5 (hundreds of US feet)"
        )
        form.addRow("Station at the origin", self.start_station)
        self.direction = QDoubleSpinBox(minimum=-360.0, maximum=360.0, decimals=1)
        self.direction.setSuffix(" °")
        self.direction.setToolTip(
            "Direction of growing stations, counter-clockwise from the job's first forward "
            "direction: 0 = forward, 180 = backward"
        )
        form.addRow("Stations grow at", self.direction)
        self.origin_x = QDoubleSpinBox(minimum=-1e6, maximum=1e6, decimals=3)
        self.origin_y = QDoubleSpinBox(minimum=-1e6, maximum=1e6, decimals=3)
        self.origin_x.setSuffix(" m")
        self.origin_y.setSuffix(" m")
        form.addRow("Origin x", self.origin_x)
        form.addRow("Origin y", self.origin_y)
        layout.addLayout(form)
        layout.addWidget(self.use_landxml)
        row = QHBoxLayout()
        self.landxml_path = QLineEdit()
        self.landxml_path.setPlaceholderText("road.xml")
        self.browse = QPushButton("&Browse…")
        row.addWidget(self.landxml_path, 1)
        row.addWidget(self.browse)
        layout.addLayout(row)
        self.result_label = QLabel("")
        self.result_label.setWordWrap(True)
        layout.addWidget(self.result_label)
        self.buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        layout.addWidget(self.buttons)
        self.buttons.accepted.connect(self._accept)
        self.buttons.rejected.connect(self.reject)
        self.browse.clicked.connect(self._browse)
        self.use_line.setChecked(True)
        self.use_landxml.setEnabled(georef is not None)
        if georef is None:
            self.use_landxml.setToolTip(
                "Georeference the job first: the alignment is in grid coordinates."
            )
        if initial and initial.get("kind") == "line":
            from app.core.stationing import format_station

            self.start_station.setText(
                format_station(float(initial.get("start_station_m", 0.0)), imperial)
            )
            self.direction.setValue(float(initial.get("direction_deg", 0.0)))
            self.origin_x.setValue(float(initial.get("origin_x_m", 0.0)))
            self.origin_y.setValue(float(initial.get("origin_y_m", 0.0)))
        elif initial and initial.get("kind") == "alignment" and georef is not None:
            self.use_landxml.setChecked(True)
            self.result_label.setText(f"Now: alignment {initial['alignment'].get('name', '')!r}.")

    def _browse(self) -> None:
        from PySide6.QtWidgets import QFileDialog

        path, _ = QFileDialog.getOpenFileName(
            self, "LandXML alignment", "", "LandXML (*.xml *.landxml)"
        )
        if path:
            self.landxml_path.setText(path)
            self.use_landxml.setChecked(True)

    def build(self) -> Any:
        """The stationing the dialog describes (StationingError / GeorefError on bad input)."""
        from app.core.stationing import StationLine, alignment_stationing, parse_station

        if self.use_landxml.isChecked():
            return alignment_stationing(self.landxml_path.text().strip(), self.georef)
        return StationLine(
            parse_station(self.start_station.text(), self.imperial),
            self.direction.value(),
            self.origin_x.value(),
            self.origin_y.value(),
        )

    def _accept(self) -> None:
        try:
            self.result_stationing = self.build()
        except RollerPathError as exc:
            self.result_label.setStyleSheet("color: #b01010;")
            self.result_label.setText(str(exc))
            return
        self.accept()


def edit_stationing(parent: QWidget | None, archive: Any, job: Any, imperial: bool = False) -> Any:
    """Open the stationing dialog for the job; store the result on OK and return it."""
    from app.core.archive.exports import GEOREF_KEY, STATIONING_KEY

    info = archive.get_job(job)
    meta = archive.job_meta(info)
    geo = Georeference.from_dict(meta[GEOREF_KEY]) if meta.get(GEOREF_KEY) else None
    dialog = StationingDialog(parent, geo, meta.get(STATIONING_KEY), imperial)
    if dialog.exec() != QDialog.DialogCode.Accepted or dialog.result_stationing is None:
        return None
    archive.set_job_meta(info, STATIONING_KEY, dialog.result_stationing.to_dict())
    return dialog.result_stationing
