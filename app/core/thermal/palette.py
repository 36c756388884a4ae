"""The temperature colours: one palette for the map on screen, the PDF report and the KML.

Blue below the cessation temperature (dark for the coldest, pale just below it), pale yellow
through orange to red above it, so the colour alone says which side of cessation a cell was
on. The scale stretches over a job's own temperatures (1st to 99th percentile, to whole 10 °C,
and always cessation ± 10 °C): a mat that is 65-75 °C everywhere still shows its cold edges.
Without temperatures it is 60-160 °C. The passes below cessation: 0 (not flagged) pale, then
each further pass darker. A rolled cell without a temperature is grey. Qt-free.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from app.core.thermal.output import zone_payload

RGB = tuple[int, int, int]

SCALE_LO_C = 60.0  # the scale without any temperatures
SCALE_HI_C = 160.0
NO_READING: RGB = (175, 175, 175)  # rolled, but no temperature
BELOW_COLOURS: tuple[RGB, ...] = (
    (226, 238, 214),  # 0: not flagged
    (250, 170, 80),  # 1
    (214, 60, 40),  # 2
    (110, 16, 40),  # 3 and more
)


def scale_range(cessation_c: float) -> tuple[float, float]:
    """(cold end, hot end) of the colour scale in °C: 60-160, widened to keep cessation on it."""
    lo = SCALE_LO_C
    if cessation_c - 10.0 < lo:
        lo = 10.0 * math.floor((cessation_c - 10.0) / 10.0)
    return lo, max(SCALE_HI_C, lo + 40.0, 10.0 * math.ceil((cessation_c + 10.0) / 10.0))


def data_scale_range(temps_c: Any, cessation_c: float) -> tuple[float, float]:
    """The scale over these temperatures: their 1st-99th percentile and cessation +- 10 °C, out
    to whole 10 °C, at least 30 °C wide (the default scale without any)."""
    t = np.asarray(temps_c, float).reshape(-1)
    t = t[np.isfinite(t)]
    if t.size == 0:
        return scale_range(cessation_c)
    lo = 10.0 * math.floor(min(float(np.percentile(t, 1)), cessation_c - 10.0) / 10.0)
    hi = 10.0 * math.ceil(max(float(np.percentile(t, 99)), cessation_c + 10.0) / 10.0)
    if hi - lo < 30.0:
        hi = lo + 30.0
    return lo, hi


COLD_RAMP: tuple[RGB, ...] = ((30, 50, 140), (90, 140, 220), (185, 215, 245))
HOT_RAMP: tuple[RGB, ...] = ((255, 238, 130), (248, 150, 40), (200, 30, 25))


def _ramp(f: np.ndarray, stops: tuple[RGB, ...]) -> np.ndarray:
    """(N, 3) float colours at positions f in [0, 1] along evenly spaced stops."""
    pos = np.clip(f, 0.0, 1.0) * (len(stops) - 1)
    i = np.minimum(pos.astype(np.int64), len(stops) - 2)
    w = (pos - i)[:, None]
    a = np.asarray(stops, float)
    return a[i] * (1 - w) + a[i + 1] * w


def temperature_rgb(
    temps_c: Any, lo_c: float = SCALE_LO_C, hi_c: float = SCALE_HI_C, cessation_c: float = 80.0
) -> np.ndarray:
    """(N, 3) uint8 colours of temperatures: blues from lo_c up to cessation, yellow to red
    from cessation up to hi_c (clipped at the ends); NaN grey."""
    t = np.asarray(temps_c, np.float64).reshape(-1)
    safe = np.where(np.isfinite(t), t, cessation_c)
    cold = safe < cessation_c
    f_cold = (safe - lo_c) / max(cessation_c - lo_c, 1e-6)
    f_hot = (safe - cessation_c) / max(hi_c - cessation_c, 1e-6)
    rgb = np.where(cold[:, None], _ramp(f_cold, COLD_RAMP), _ramp(f_hot, HOT_RAMP))
    out = np.rint(rgb).astype(np.uint8)
    out[~np.isfinite(t)] = NO_READING
    return out


def below_rgb(counts: Any) -> np.ndarray:
    """(N, 3) uint8 colours of passes-below-cessation counts (3 and more share one)."""
    table = np.array(BELOW_COLOURS, np.uint8)
    c = np.clip(np.asarray(counts, np.int64).reshape(-1), 0, len(BELOW_COLOURS) - 1)
    return table[c]


def below_classes() -> list[tuple[int, str, RGB]]:
    """(count, swatch text, colour) of the below-cessation legend."""
    n = len(BELOW_COLOURS)
    return [
        (k, f"≥{k}" if k == n - 1 else str(k), BELOW_COLOURS[k]) for k in range(len(BELOW_COLOURS))
    ]


def payload_scale(stored: dict | None) -> tuple[float, float, float]:
    """(cold end, hot end, cessation) in °C of one zone's archived temperatures
    (app.core.thermal.output.zone_payload): the scale the map shows for them."""
    summary = (stored or {}).get("summary", {}) or {}
    cess = float(summary.get("cessation_temp_c", 80.0))
    cells = (stored or {}).get("cells", {}) or {}
    temps = [
        v
        for key in ("first_pass_c", "last_pass_c")
        for v in cells.get(key, []) or []
        if isinstance(v, (int, float))
    ]
    lo, hi = data_scale_range(temps, cess)
    return lo, hi, cess


def zone_scale(meta: dict | None, zone: int) -> tuple[float, float, float]:
    """payload_scale of an archived job's zone."""
    return payload_scale(zone_payload(meta, zone))
