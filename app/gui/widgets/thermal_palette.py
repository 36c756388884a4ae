"""The map's temperature layers: what they show, their colours, and where their data comes from.

Four layers share the map (`LAYERS`): the pass count (the usual map), the temperature at the
first pass and at the last pass of each cell, and the number of passes made below the
cessation temperature. The temperatures are surface temperatures from a radiometric camera
(app.core.thermal).

* Temperatures: blue below the cessation temperature (dark for the coldest, pale just below
  it), pale yellow through orange to red above it, so the colour alone says which side of
  cessation a cell was on. The scale stretches over the job's own temperatures (1st to 99th
  percentile, to whole 10 °C, and always cessation ± 10 °C): a mat that is 65-75 °C
  everywhere still shows its cold edges. Without temperatures yet it is 60-160 °C.
* Passes below cessation: 0 (not flagged) pale, then each further pass darker (orange, red,
  dark red for 3 and more), told apart by lightness as well as by hue.
* A rolled cell without a temperature (the camera never saw it, or its counts were outside the
  calibrated range) is grey in every temperature layer.

`ThermalLayers` holds one zone's per-cell values, from a live `ThermalRecorder`
(`from_recorder`) or from an archived job's metadata (`from_meta`). Qt-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.core import units as U
from app.core.thermal.output import temperature_zones, zone_payload
from app.core.thermal.palette import (  # noqa: F401 - the map's colours, shared with the PDF and KML
    BELOW_COLOURS,
    COLD_RAMP,
    HOT_RAMP,
    NO_READING,
    RGB,
    SCALE_HI_C,
    SCALE_LO_C,
    below_classes,
    below_rgb,
    data_scale_range,
    scale_range,
    temperature_rgb,
)

PASSES, FIRST, LAST, BELOW = "passes", "first", "last", "below"
LAYERS: tuple[tuple[str, str], ...] = (
    (PASSES, "Pass count"),
    (FIRST, "Temperature at first pass"),
    (LAST, "Temperature at last pass"),
    (BELOW, "Passes below cessation"),
)
LAYER_LABELS = dict(LAYERS)
TEMPERATURE_LAYERS = (FIRST, LAST)

NO_TEMPERATURES_TIP = (
    "No temperatures for this job: they need a 16-bit (radiometric) source and its counts → °C "
    "calibration (R.yaml, under “Temperatures” in Start Tracking)."
)


def histogram_bars(
    histogram: Any, lo_c: float, hi_c: float, cessation_c: float, units: str
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray] | None:
    """The bars of a temperature histogram (app.core.thermal.recorder.temperature_statistics'
    [{"from_c", "to_c", "passes"}]) in the display units: (centres, passes, width, colours in
    the map's palette); None when it is empty or unreadable."""
    try:
        lo = np.array([float(b["from_c"]) for b in histogram])
        hi = np.array([float(b["to_c"]) for b in histogram])
        n = np.array([int(b["passes"]) for b in histogram])
    except (KeyError, TypeError, ValueError):
        return None
    if not n.size or n.sum() <= 0:
        return None
    mid = (lo + hi) / 2
    colours = temperature_rgb(mid, lo_c, hi_c, cessation_c)
    width = float(np.median(hi - lo)) * (1.8 if units == U.IMPERIAL else 1.0)
    return np.asarray(U.temperature(mid, units)), n, width, colours


@dataclass
class ThermalLayers:
    """One zone's per-cell temperature layers (rows: rolled cells), in the job's ground frame."""

    x_m: np.ndarray
    y_m: np.ndarray
    first_c: np.ndarray
    last_c: np.ndarray
    below_count: np.ndarray
    cell_size_m: float
    cessation_c: float = 80.0
    summary: dict = field(default_factory=dict)  # the archived statistics, when known
    passes: np.ndarray | None = None  # each cell's pass count, when known

    def __len__(self) -> int:
        return int(self.x_m.size)

    @property
    def has_values(self) -> bool:
        return bool(np.isfinite(self.first_c).any() or np.isfinite(self.last_c).any())

    def values(self, layer: str) -> np.ndarray:
        if layer == FIRST:
            return self.first_c
        if layer == LAST:
            return self.last_c
        if layer == BELOW:
            return self.below_count
        raise ValueError(f"not a temperature layer: {layer!r}")

    def scale_range(self) -> tuple[float, float]:
        """The colour scale (°C) of these layers: both temperature layers share it."""
        return data_scale_range(np.r_[self.first_c, self.last_c], self.cessation_c)

    def indices(self) -> tuple[np.ndarray, np.ndarray]:
        c = self.cell_size_m
        return np.rint(self.x_m / c).astype(np.int64), np.rint(self.y_m / c).astype(np.int64)

    def pct_compacted_above(self, required_passes: int) -> float | None:
        """% of the rolled area compacted above cessation: the summary's figure when known,
        else from the layers (cells whose passes above cessation reach the required passes;
        a pass without a temperature does not count as above)."""
        value = self.summary.get("pct_area_compacted_above_cessation")
        if isinstance(value, (int, float)):
            return float(value)
        if not len(self):
            return None
        passes = self.passes
        if passes is None:
            return None
        measured = np.isfinite(self.first_c)
        above = np.where(measured, passes - self.below_count, 0)
        return 100.0 * float(np.sum(above >= required_passes)) / len(self)

    # ------------------------------------------------------------------ sources
    @classmethod
    def from_cell_layers(
        cls, lay: Any, cell_size_m: float, cessation_c: float, summary: dict | None = None
    ) -> ThermalLayers:
        """From app.core.thermal.recorder.CellLayers."""
        return cls(
            np.asarray(lay.x_m, float),
            np.asarray(lay.y_m, float),
            np.asarray(lay.first_c, float),
            np.asarray(lay.last_c, float),
            np.asarray(lay.below_count, np.int64),
            float(cell_size_m),
            float(cessation_c),
            dict(summary or {}),
            np.asarray(lay.passes, np.int64),
        )

    @classmethod
    def from_recorder(cls, rec: Any, zone: int | None = None) -> ThermalLayers | None:
        """A live recorder's layers now (its thread-safe `live_layers` when it has one)."""
        live = getattr(rec, "live_layers", None)
        try:
            lay = live(zone) if callable(live) else rec.layers()
        except RuntimeError:  # the worker changed the recorder under our feet: next time
            return None
        if lay is None:
            return None
        cess = float(getattr(getattr(rec, "config", None), "cessation_temp_c", 80.0))
        return cls.from_cell_layers(lay, float(rec.cell), cess)

    @classmethod
    def from_meta(cls, meta: Any, zone: int | None = None) -> ThermalLayers | None:
        """From an archived job's metadata (key `thermal`), zone's layers (None: zone 1); None
        for a job without temperatures there (or unreadable ones). A job archived before zones
        were kept holds one block, shown for every zone (app.core.thermal.output.zone_payload)."""
        block = zone_payload(meta, 1 if zone is None else int(zone))
        if block is None:
            return None
        try:
            cells = block["cells"]
            cell = float(block["cell_size_m"])
            summary = block.get("summary") or {}
            cess = float(summary.get("cessation_temp_c", 80.0))

            def col(key: str) -> np.ndarray:
                return np.array([np.nan if v is None else v for v in cells[key]], float)

            out = cls(
                col("x_m"),
                col("y_m"),
                col("first_pass_c"),
                col("last_pass_c"),
                np.asarray(cells["passes_below_cessation"], np.int64),
                cell,
                cess,
                dict(summary) if isinstance(summary, dict) else {},
            )
            temps = cells.get("pass_temps_c")
            if isinstance(temps, list) and len(temps) == len(out):
                out.passes = np.array([len(t) for t in temps], np.int64)
        except (KeyError, TypeError, ValueError):
            return None
        if not (out.x_m.size == out.y_m.size == out.first_c.size == out.below_count.size):
            return None
        if not math.isfinite(cell) or cell <= 0:
            return None
        return out


def live_layers(rec: Any, with_histogram: bool = False) -> ThermalLayers | None:
    """A running recorder's layers of its current zone (any thread; None while nothing of the
    zone is rolled). `with_histogram`: also its statistics (the temperature at each pass in
    5 °C bands, % compacted above cessation) in `summary`, from one pass over the results."""
    cess = float(getattr(getattr(rec, "config", None), "cessation_temp_c", 80.0))
    if not with_histogram:
        return ThermalLayers.from_recorder(rec)
    from app.core.thermal.recorder import cell_layers, temperature_statistics

    res = rec.results()
    if res.temp_c.size == 0:
        return None
    stats = temperature_statistics(res, int(rec.passmap_config.required_passes))
    return ThermalLayers.from_cell_layers(cell_layers(res), float(rec.cell), cess, stats)


def job_has_temperatures(meta: Any) -> bool:
    """Whether an archived job recorded temperatures (for any zone)."""
    return bool(temperature_zones(meta))
