"""The site map form: every roller of a site on one map, live from the site's MQTT broker.

The combined pass count (the same colours as the tracking form's map), each georeferenced
roller's drum footprint in its own colour, and a table of the rollers with their link state and
the age of their last message. Rollers without a georeference are listed apart with a note and
never counted. "Record…" stores the combined map as one job in the archive (georeferenced, so
the archive form exports it like any job).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt, QTimer
from PySide6.QtGui import QBrush, QColor
from PySide6.QtWidgets import (
    QGraphicsPolygonItem,
    QHBoxLayout,
    QHeaderView,
    QInputDialog,
    QLabel,
    QLineEdit,
    QMessageBox,
    QPushButton,
    QSplitter,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from app.core.errors import RollerPathError
from app.gui.context import AppContext
from app.gui.widgets.map_view import MapView, _polygon

COLUMNS = ("Roller", "Link", "Last message", "Passes", "In the count")
DRUM_LENGTH_M = 1.2


def _age_text(age: float | None) -> str:
    if age is None:
        return "never"
    return f"{age:.0f} s ago" if age >= 1.0 else "now"


class SiteMapForm(QWidget):
    def __init__(self, ctx: AppContext) -> None:
        super().__init__()
        self.ctx = ctx
        self.setWindowTitle("Site Map: all rollers")
        self.sitemap: Any = None
        self.subscriber: Any = None
        self.origin: tuple[int, int] | None = None
        self._version = -1
        self._footprints: dict[str, QGraphicsPolygonItem] = {}

        s = ctx.settings
        top = QHBoxLayout()
        top.addWidget(QLabel("Broker"))
        self.broker_edit = QLineEdit(
            f"{'mqtts' if s.site_broker_tls else 'mqtt'}://{s.site_broker_host}:{s.site_broker_port}"
        )
        self.broker_edit.setObjectName("broker")
        top.addWidget(self.broker_edit, 2)
        top.addWidget(QLabel("Site"))
        self.site_edit = QLineEdit(s.site_name)
        self.site_edit.setObjectName("site")
        self.site_edit.setPlaceholderText("site name")
        top.addWidget(self.site_edit, 1)
        self.connect_button = QPushButton("Connect")
        self.connect_button.setObjectName("connect")
        self.connect_button.clicked.connect(self.toggle)
        top.addWidget(self.connect_button)
        self.record_button = QPushButton("Record…")
        self.record_button.setObjectName("record")
        self.record_button.setToolTip("Store the combined map as one job in the archive")
        self.record_button.clicked.connect(self.record)
        self.record_button.setEnabled(False)
        top.addWidget(self.record_button)
        self.broker_button = QPushButton("Run the site broker here")
        self.broker_button.setObjectName("run_broker")
        self.broker_button.setToolTip(
            "For a site without a broker: run the embedded one on this laptop (port of the "
            "settings) and point every roller at this laptop's address"
        )
        self.broker_button.clicked.connect(self.toggle_broker)
        top.addWidget(self.broker_button)
        self.embedded: Any = None

        self.status = QLabel("Not connected.")
        self.status.setObjectName("status")
        self.status.setWordWrap(True)

        self.map_view = MapView()
        self.map_view.setObjectName("site_map_view")
        self.map_view.follow.setChecked(False)
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setObjectName("rollers")
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.verticalHeader().setVisible(False)
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        self.table.horizontalHeader().setStretchLastSection(True)
        self.notes = QLabel("")
        self.notes.setObjectName("notes")
        self.notes.setWordWrap(True)
        self.notes.setAlignment(Qt.AlignmentFlag.AlignTop)
        side = QWidget()
        side_layout = QVBoxLayout(side)
        side_layout.setContentsMargins(0, 0, 0, 0)
        side_layout.addWidget(self.table, 2)
        side_layout.addWidget(QLabel("<b>Notes</b> (rollers kept apart, refused messages)"))
        side_layout.addWidget(self.notes, 1)
        split = QSplitter()
        split.addWidget(self.map_view)
        split.addWidget(side)
        split.setStretchFactor(0, 3)
        split.setStretchFactor(1, 2)

        layout = QVBoxLayout(self)
        layout.addLayout(top)
        layout.addWidget(self.status)
        layout.addWidget(split, 1)
        self.timer = QTimer(self)
        self.timer.setInterval(500)
        self.timer.timeout.connect(self.refresh)
        self.resize(1100, 650)

    # ---- the link
    def toggle(self) -> None:
        if self.subscriber is not None:
            self.disconnect_site()
        else:
            self.connect_site()

    def connect_site(self) -> bool:
        from app.core.site.link import BrokerConfig
        from app.core.site.sitemap import SiteMap
        from app.core.site.subscriber import SiteSubscriber

        s = self.ctx.settings
        try:
            config = BrokerConfig.parse(
                self.broker_edit.text(),
                username=s.site_broker_user,
                password=s.site_broker_password,
                ca_file=s.site_broker_ca_file,
            )
            self.sitemap = SiteMap(self.site_edit.text())
        except RollerPathError as exc:
            self.status.setText(f"⚠ {exc}")
            return False
        self.subscriber = SiteSubscriber(config, self.sitemap, name=f"gui-{self.sitemap.site}")
        self.origin = None
        self._version = -1
        self.connect_button.setText("Disconnect")
        self.record_button.setEnabled(True)
        self.timer.start()
        self.refresh()
        return True

    def disconnect_site(self) -> None:
        self.timer.stop()
        if self.subscriber is not None:
            self.subscriber.stop()
            self.subscriber = None
        self.connect_button.setText("Connect")
        self.status.setText("Not connected.")

    def toggle_broker(self) -> bool:
        """Start (or stop) the embedded broker on the settings' port, all interfaces."""
        from app.core.site.embedded import EmbeddedBroker

        if self.embedded is not None:
            self.disconnect_site()
            self.embedded.stop()
            self.embedded = None
            self.broker_button.setText("Run the site broker here")
            return False
        port = self.ctx.settings.site_broker_port
        try:
            self.embedded = EmbeddedBroker(port).start()
        except RollerPathError as exc:
            self.status.setText(f"⚠ {exc}")
            if not self.ctx.screenshot_mode:
                QMessageBox.warning(self, "Site broker", str(exc))
            return False
        self.broker_edit.setText(f"mqtt://127.0.0.1:{port}")
        self.broker_button.setText("Stop the site broker")
        self.status.setText(
            f"The site broker runs on this laptop, port {port}: point every roller at this "
            f"laptop's address (mqtt://THIS-LAPTOP:{port})."
        )
        return True

    def closeEvent(self, event) -> None:  # noqa: N802 - Qt's name
        self.disconnect_site()
        if self.embedded is not None:
            self.embedded.stop()
            self.embedded = None
        super().closeEvent(event)

    # ---- the view
    def refresh(self) -> None:
        sm, sub = self.sitemap, self.subscriber
        if sm is None:
            return
        if sub is not None:
            if sub.problem:
                self.status.setText(f"⚠ {sub.problem}. The rollers' own maps are not affected.")
            else:
                self.status.setText(
                    f"Connected to {sub.config.url}, site “{sm.site}”"
                    + (f" ({sm.crs})" if sm.crs else "")
                    + "."
                )
        rows = sm.snapshot()
        self._fill_table(rows)
        if sm.version != self._version:
            self._version = sm.version
            self._draw(rows)

    def _draw(self, rows: list[dict]) -> None:
        from app.core.site.sitemap import round_origin, shifted

        grid = self.sitemap.grid()
        if grid.counts.size and self.origin is None:
            self.origin = round_origin(grid)
            first = True
            cell = grid.cell_size_m
            e0, n0 = self.origin[0] * cell, self.origin[1] * cell
            self.map_view.plot.setLabel("bottom", f"east of {e0:.0f} m (m), {self.sitemap.crs}")
            self.map_view.plot.setLabel("left", f"north of {n0:.0f} m (m)")
        else:
            first = False
        if self.sitemap.required_passes:
            self.map_view.set_targets(self.sitemap.required_passes)
        if self.origin is not None:
            self.map_view.set_grid(shifted(grid, self.origin))
        for r in rows:
            self._footprint(r)
        if first:
            self.map_view.fit()

    def _footprint(self, r: dict) -> None:
        item = self._footprints.get(r["roller"])
        if item is None:
            item = QGraphicsPolygonItem()
            colour = QColor(*r["colour"])
            item.setPen(pg.mkPen(colour, width=2))
            fill = QColor(colour)
            fill.setAlpha(110)
            item.setBrush(pg.mkBrush(fill))
            self.map_view.plot.addItem(item)
            self._footprints[r["roller"]] = item
        if not r["in_count"] or r["pose"] is None or self.origin is None:
            item.setVisible(False)
            return
        cell = self.sitemap.cell_size_m or 0.1
        x = r["pose"][0] - self.origin[0] * cell
        y = r["pose"][1] - self.origin[1] * cell
        h = math.radians(r["pose"][2])
        fwd = np.array([-math.sin(h), math.cos(h)])
        right = np.array([math.cos(h), math.sin(h)])
        w, d = (r["roller_width_m"] or 2.0) / 2, DRUM_LENGTH_M / 2
        c = np.array([x, y])
        corners = [
            c + sx * w * right + sy * d * fwd
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1))
        ]
        item.setPolygon(_polygon(corners))
        item.setVisible(True)

    def _fill_table(self, rows: list[dict]) -> None:
        self.table.setRowCount(len(rows))
        notes = []
        for i, r in enumerate(rows):
            link = r["state"]
            if link == "offline":
                link = "offline (link lost)"
            values = (
                r["roller"],
                link,
                _age_text(r["age_s"]),
                str(r["pass_messages"]),
                "yes" if r["in_count"] else "no",
            )
            for j, text in enumerate(values):
                item = QTableWidgetItem(text)
                if j == 0:
                    item.setForeground(QBrush(QColor(*r["colour"])))
                    f = item.font()
                    f.setBold(True)
                    item.setFont(f)
                self.table.setItem(i, j, item)
            if r["apart"]:
                notes.append(f"<b>{r['roller']}</b>: {r['apart']}")
            notes.extend(f"{r['roller']}: {n}" for n in r["notes"][-3:])
        notes.extend(self.sitemap.notes[-3:])
        self.notes.setText("<br>".join(notes) if notes else "None.")

    # ---- recording
    def record(self) -> str | None:

        if self.sitemap is None or not self.sitemap.counts:
            QMessageBox.information(self, "Record the site map", "No passes have arrived yet.")
            return None
        name = f"{self.sitemap.site} site map {time.strftime('%Y-%m-%d %H:%M')}"
        if not self.ctx.screenshot_mode:
            name, ok = QInputDialog.getText(self, "Record the site map", "Job name", text=name)
            if not ok or not name.strip():
                return None
        return self.record_as(name)

    def record_as(self, name: str) -> str | None:
        from app.commands.site_map import record_combined, site_origin_grid
        from app.core.passmap import grid_statistics

        grid, origin = site_origin_grid(self.sitemap.grid())
        stats = grid_statistics(grid, self.sitemap.required_passes or 4)
        archive = self.ctx.settings.archive_file()
        try:
            job = record_combined(self.sitemap, grid, stats, origin, str(archive), name)
        except RollerPathError as exc:
            QMessageBox.warning(self, "Record the site map", str(exc))
            return None
        self.status.setText(f"Recorded as job “{job}” in {archive}.")
        return job


def create(ctx: AppContext) -> SiteMapForm:
    return SiteMapForm(ctx)


# ---------------------------------------------------------------------- the tracking map's overlay
class SiteOverlay:
    """The site's combined count drawn under another map (the tracking form's), in that job's
    own local frame: the operator sees the passes of the other rollers as they come.

    `SiteOverlay(tracking_form.map, sitemap, georef)`; the job's georeference maps the site
    frame back onto the local one (rotation and shift: the overlay is turned, not resampled).
    Refreshed once a second while `start()`ed; `stop()` hides it.
    """

    def __init__(self, map_view: MapView, sitemap: Any, georef: Any, opacity: float = 0.45):
        self.map_view = map_view
        self.sitemap = sitemap
        self.georef = georef
        self.image = pg.ImageItem(axisOrder="row-major")
        self.image.setZValue(-20)  # under the job's own cells
        self.image.setOpacity(opacity)
        map_view.plot.addItem(self.image)
        self.timer = QTimer(map_view)
        self.timer.setInterval(1000)
        self.timer.timeout.connect(self.refresh)
        self._version = -1
        self.subscriber: Any = None

    def start(self) -> None:
        self.image.setVisible(True)
        self.refresh()
        self.timer.start()

    def stop(self) -> None:
        self.timer.stop()
        self.image.setVisible(False)

    def close(self) -> None:
        """Stop drawing and end the subscription (when `attach_site_overlay` made one)."""
        self.stop()
        if self.subscriber is not None:
            self.subscriber.stop()
            self.subscriber = None

    def refresh(self) -> None:
        from app.core.passmap import colour_table

        if self.sitemap.version == self._version:
            return
        self._version = self.sitemap.version
        grid = self.sitemap.grid()
        if not grid.counts.size:
            self.image.clear()
            return
        lut = colour_table(self.sitemap.required_passes or 4, 2)
        self.image.setImage(lut[np.clip(grid.counts, 0, len(lut) - 1)], autoLevels=False)
        self.image.setLevels((0, 255))
        self.image.setTransform(self.transform_for(grid))

    def transform_for(self, grid: Any) -> Any:
        """Image pixel (column, row) -> the job's local metres (an affine QTransform)."""
        from PySide6.QtGui import QTransform

        c = grid.cell_size_m
        unit = self.georef.unit_m
        xs = np.array([grid.x0_m - c / 2, grid.x0_m + c / 2, grid.x0_m - c / 2])
        ys = np.array([grid.y0_m - c / 2, grid.y0_m - c / 2, grid.y0_m + c / 2])
        lx, ly = self.georef.to_local(xs / unit, ys / unit)
        return QTransform(
            float(lx[1] - lx[0]),
            float(ly[1] - ly[0]),
            float(lx[2] - lx[0]),
            float(ly[2] - ly[0]),
            float(lx[0]),
            float(ly[0]),
        )


def attach_site_overlay(map_view: MapView, settings: Any, georef: Any) -> SiteOverlay | None:
    """The one-line hook of a tracking map: subscribe to the settings' site and draw its
    combined count under `map_view`, in the job's frame (None without a site name or a
    georeference: the local map stays as it is). `overlay.close()` ends the subscription."""
    from app.core.site.link import BrokerConfig
    from app.core.site.sitemap import SiteMap
    from app.core.site.subscriber import SiteSubscriber

    if georef is None or not settings.site_name:
        return None
    scheme = "mqtts" if settings.site_broker_tls else "mqtt"
    config = BrokerConfig.parse(
        f"{scheme}://{settings.site_broker_host}:{settings.site_broker_port}",
        username=settings.site_broker_user,
        password=settings.site_broker_password,
        ca_file=settings.site_broker_ca_file,
    )
    sitemap = SiteMap(settings.site_name)
    overlay = SiteOverlay(map_view, sitemap, georef)
    overlay.subscriber = SiteSubscriber(config, sitemap, name=f"track-{settings.site_roller_id}")
    overlay.start()
    return overlay
