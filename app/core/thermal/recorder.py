"""The per-cell temperature recorder: each cell measured ahead of the drum, carried to its passes.

Per frame (`on_frame(frame, result)`), with the raw 16-bit counts and the tracked pose (the
temperatures are read every `measure_interval_s` of frame time, the passes followed on every
frame):

1. The *measured region* is a fixed set of raw pixels: ground pixels between `near_m` (and at
   least 0.5 m ahead of the drum's reference line) and `far_m` ahead of the camera's foot
   point. Their ground points in the first frame's camera (undistorted, through the ground
   homography) are computed once.
2. The pose (x, y, heading) moves them to the ground frame: cell = round(point / cell size).
3. The pixels' counts go through a 65536-entry table (counts -> surface temperature after
   emissivity and reflected temperature; NaN outside the calibrated range). A cell's reading
   in a frame is the mean of its valid pixels; a cell whose pixels are mostly out of range is
   flagged `out_of_range` and that reading is never turned into a temperature.
4. Each cell keeps running sums for a cooling fit: ln(T - T_env) = a + b (t - t_mean), a
   straight-line least-squares fit of its readings with a ridge towards the prior cooling rate
   (b0 = -1 / prior_tau_s), so a cell seen for a few seconds gets its level from its readings
   and its slope mostly from the prior, a cell seen over minutes (several approaches) its own.
5. A `TimedPassMap` gives the time of every pass; `results()` carries each cell's fitted
   curve to those times. Attached to a job (`share_passmap(job)`, done by
   app.core.thermal.attach) that map IS the job's pass map: the job sweeps each step once and
   the recorder stamps the new passes with the frame's time. Alone, the recorder feeds its own.

Zones: the readings (sums) are physical and shared by all zones (a cell cools the same whoever
rolls it); the passes, and so the results and layers, are per zone. A job starts a zone by
resetting its pass map (JobRun on `new_zone`), which is the shared map's zone boundary; a
recorder on its own starts one with `new_zone()`.

Threads: `on_frame` runs in the worker; `live_layers()` (the GUI, about once a second),
`results()`, `layers()` may run in any other thread. All state is read and changed under one
lock, held by the readers only to copy (the pass records) or gather (the cells' sums).

Nothing per frame is kept beyond the sums, so memory grows with the rolled area only.
Surface temperatures: the camera sees the top of the mat.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.core.passmap import PassMapConfig
from app.core.thermal.conversion import Conversion
from app.core.thermal.passes import TimedPassMap

TILE = 128
# sums per cell: n readings, St, Stt, Sy, Sty, ST (plain temperature), n out-of-range
_N, _ST, _STT, _SY, _STY, _STEMP, _BAD = range(7)
_FIELDS = 7


@dataclass(frozen=True)
class ThermalConfig:
    emissivity: float = 0.95
    reflected_temp_c: float = 20.0
    cessation_temp_c: float = 80.0
    # a pass is flagged below cessation when colder than cessation + margin: the flag errs on
    # the safe side by about the measurement's uncertainty (pose error x temperature gradient;
    # the median error of tracked runs is 0.1-0.2 C). Measured on five scenes, 60 and 240 s:
    # margin 0 / 0.1 / 0.2 / 0.3 C gave recall 97.8-99.2 / 98.2-99.4 / 98.3-99.5 / 98.4-99.6 %
    # and false alarms 0.1-0.9 / 0.2-1.5 / 0.3-1.8 / 0.5-2.4 %
    cessation_margin_c: float = 0.2
    env_temp_c: float = 20.0  # the temperature the mat cools towards (air)
    near_m: float = 1.0
    far_m: float = 20.0
    prior_tau_s: float = 1800.0
    ridge_readings: float = 50.0  # the prior slope weighs like this many readings ...
    ridge_span_s: float = 60.0  # ... spread +- this far in time
    bad_fraction: float = 0.5  # a reading with more out-of-range pixels is flagged
    # read the temperatures every this many seconds of frame time: a cell stays in view for
    # several seconds before the drum reaches it (dozens of frames) and the mat cools over
    # minutes, so a few readings a second are all the cooling fit can use; a time, not a
    # frame count, so a 30 frames/s camera reads as often as a 15 frames/s one (the passes
    # are followed on every frame)
    measure_interval_s: float = 0.5

    @classmethod
    def from_settings(cls, settings: Any, conversion: Conversion | None = None) -> ThermalConfig:
        eps = getattr(settings, "emissivity", 0.95)
        refl = getattr(settings, "reflected_temp_c", 20.0)
        if conversion is not None and conversion.emissivity is not None:
            eps = conversion.emissivity
        if conversion is not None and conversion.reflected_temp_c is not None:
            refl = conversion.reflected_temp_c
        return cls(
            emissivity=float(eps),
            reflected_temp_c=float(refl),
            cessation_temp_c=float(getattr(settings, "cessation_temp_c", 80.0)),
            cessation_margin_c=float(getattr(settings, "cessation_margin_c", 0.2)),
        )


@dataclass
class PassTemperatures:
    """Every pass with the cell's temperature then (NaN where none could be given)."""

    x_m: np.ndarray
    y_m: np.ndarray
    number: np.ndarray
    time_s: np.ndarray
    temp_c: np.ndarray
    flag: np.ndarray  # object array: "ok" | "no_reading" | "out_of_range"
    cessation_c: float
    cell_size_m: float
    margin_c: float = 0.0
    zone: np.ndarray | None = None  # per pass, when several zones are put together

    @property
    def below(self) -> np.ndarray:
        """Passes flagged below cessation (colder than cessation + margin)."""
        return np.isfinite(self.temp_c) & (self.temp_c < self.cessation_c + self.margin_c)


@dataclass
class CellLayers:
    """Per-cell map layers (one row per rolled cell)."""

    x_m: np.ndarray
    y_m: np.ndarray
    passes: np.ndarray
    first_c: np.ndarray
    last_c: np.ndarray
    below_count: np.ndarray
    flag: np.ndarray
    extra: dict = field(default_factory=dict)
    zone: np.ndarray | None = None  # per cell, when the passes came from several zones


class ThermalRecorder:
    """Attach to a JobRun (`job.observers`): `on_frame(frame, result)` per tracked frame."""

    def __init__(
        self,
        camera: Any,
        ground: Any,
        conversion: Conversion,
        passmap_config: PassMapConfig,
        config: ThermalConfig | None = None,
    ) -> None:
        self.conversion = conversion
        self.config = config or ThermalConfig()
        self.passmap_config = passmap_config
        self.cell = float(passmap_config.cell_size_m)
        self.lut = conversion.lookup_table(self.config.emissivity, self.config.reflected_temp_c)
        self._tiles: dict[tuple[int, int], np.ndarray] = {}
        self._lock = threading.RLock()
        self.passes = TimedPassMap(passmap_config, lock=self._lock)
        self._shared = False  # True: self.passes is the job's pass map (the job feeds it)
        self._live: tuple[tuple[int, int, int], CellLayers] | None = None
        self._h0: float | None = None
        self._t_ref: float | None = None
        self.frames = 0  # frames measured
        self._last_reading_s = -math.inf
        self.frames_without_raw = 0
        self.warnings: list[str] = []
        self._region(camera, ground)

    # ------------------------------------------------------------------ set-up
    def _region(self, camera: Any, ground: Any) -> None:
        w, h = int(camera.image_width), int(camera.image_height)
        vv, uu = np.mgrid[0:h, 0:w]
        raw = np.stack([uu.ravel(), vv.ravel()], axis=1).astype(np.float64)
        g = ground.to_ground(camera.undistort_points(raw))
        fwd = np.hypot(g[:, 0], g[:, 1])
        near = max(self.config.near_m, self.passmap_config.reference_offset_m + 0.5)
        ok = np.isfinite(g).all(axis=1) & (fwd >= near) & (fwd <= self.config.far_m)
        self.pixels = np.flatnonzero(ok)
        self.local = g[ok].T.copy()  # 2 x N, ground metres in the first frame's camera
        self.local_cells = self.local / self.cell
        self.image_size = (w, h)
        if self.pixels.size == 0:
            self.warnings.append(
                f"no ground pixels lie {near:.1f}-{self.config.far_m:.1f} m ahead of the camera: "
                "no temperatures can be measured with this ground plane"
            )

    def share_passmap(self, job: Any) -> None:
        """Become the job's pass map (before its run starts): the job's `passmap.update` sweeps
        each frame step once for both, its `passmap.reset()` on `new_zone` starts the
        recorder's next zone, and `on_frame` only stamps the new passes with the frame's time."""
        if getattr(job, "started", False):
            raise RuntimeError("the thermal recorder joins a job before its run starts")
        job.passmap = self.passes
        self._shared = True

    # ------------------------------------------------------------------ zones
    @property
    def zone(self) -> int:
        """The current zone (1, 2, ...), the job's zone when attached to one."""
        return self.passes.zone

    @property
    def zones(self) -> list[int]:
        """Every zone so far, 1 .. zone."""
        return list(range(1, self.passes.zone + 1))

    def new_zone(self) -> None:
        """Start a new zone (a recorder on its own; attached to a job, the job does this)."""
        self.passes.reset()

    # ------------------------------------------------------------------ per frame
    def on_frame(self, frame: Any, result: Any) -> None:
        with self._lock:
            self._on_frame(frame, result)

    def _on_frame(self, frame: Any, result: Any) -> None:
        x, y, hd = float(result.x_m), float(result.y_m), float(result.heading_deg)
        t = float(result.time_s)
        if self._shared:
            self.passes.stamp(t)  # the job's pass map swept this step already
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(hd)):
            return
        if self._h0 is None:
            self._h0 = hd
            self._t_ref = t
        if not self._shared:
            self.passes.update_at(t, x, y, hd)
        raw = getattr(frame, "raw", None)
        if raw is None or self.pixels.size == 0:
            self.frames_without_raw += 1
            return
        since = t - self._last_reading_s
        # a millisecond of slack, so that a frame time's rounding never skips the frame due;
        # a clock that went back (a restarted live source) reads at once
        if 0.0 <= since < float(self.config.measure_interval_s) - 1e-3:
            return
        self._last_reading_s = t
        self.frames += 1
        temps = self.lut[np.asarray(raw).reshape(-1)[self.pixels]]  # float32, NaN: outside
        a = math.radians(hd - self._h0)
        ca, sa = math.cos(a), math.sin(a)
        lx, ly = self.local_cells  # in cell sizes
        inv = 1.0 / self.cell
        ix = np.rint(ca * lx - sa * ly + x * inv).astype(np.int64)
        iy = np.rint(sa * lx + ca * ly + y * inv).astype(np.int64)
        ix0, iy0 = int(ix.min()), int(iy.min())
        nx = int(ix.max()) - ix0 + 1
        ny = int(iy.max()) - iy0 + 1
        flat = (iy - iy0) * nx + (ix - ix0)
        valid = np.isfinite(temps)
        size = nx * ny
        n_all = np.bincount(flat, minlength=size)
        if valid.all():  # the usual case: every pixel inside the calibrated range
            n_ok = n_all
            s_t = np.bincount(flat, weights=temps, minlength=size)
        else:
            n_ok = np.bincount(flat[valid], minlength=size)
            s_t = np.bincount(flat[valid], weights=temps[valid], minlength=size)
        # one reading per cell seen: the mean of its valid pixels; flagged when most of its
        # pixels are outside the calibrated range
        bad = (n_all - n_ok) > self.config.bad_fraction * n_all
        good = (n_ok > 0) & ~bad
        mean = s_t / np.maximum(n_ok, 1)
        self._accumulate(iy0, ix0, ny, nx, good, bad, mean, t - (self._t_ref or 0.0))

    def _accumulate(self, iy0, ix0, ny, nx, good, bad, mean, t: float) -> None:
        """Add one frame's readings (dense over the frame's cell box) to the cells' sums."""
        env = self.config.env_temp_c
        g = good.reshape(ny, nx)
        add = np.empty((_FIELDS, ny, nx))  # this frame's terms of every sum
        add[_N] = g
        np.multiply(
            np.log(np.maximum(np.where(good, mean, env + 1.0) - env, 1.0)).reshape(ny, nx),
            add[_N],
            out=add[_SY],
        )
        np.multiply(add[_N], t, out=add[_ST])
        np.multiply(add[_N], t * t, out=add[_STT])
        np.multiply(add[_SY], t, out=add[_STY])
        np.multiply(mean.reshape(ny, nx), add[_N], out=add[_STEMP])
        add[_BAD] = bad.reshape(ny, nx)
        seen = g | bad.reshape(ny, nx)
        for ty in range(iy0 // TILE, (iy0 + ny - 1) // TILE + 1):
            for tx in range(ix0 // TILE, (ix0 + nx - 1) // TILE + 1):
                # the part of the box inside tile (ty, tx)
                r0, r1 = max(iy0, ty * TILE), min(iy0 + ny, (ty + 1) * TILE)
                c0, c1 = max(ix0, tx * TILE), min(ix0 + nx, (tx + 1) * TILE)
                box = (slice(r0 - iy0, r1 - iy0), slice(c0 - ix0, c1 - ix0))
                if not seen[box].any():
                    continue
                tile = self._tiles.get((ty, tx))
                if tile is None:
                    tile = np.zeros((_FIELDS, TILE, TILE))
                    self._tiles[(ty, tx)] = tile
                at = (slice(r0 - ty * TILE, r1 - ty * TILE), slice(c0 - tx * TILE, c1 - tx * TILE))
                tile[(slice(None), *at)] += add[(slice(None), *box)]

    # ------------------------------------------------------------------ results
    def _sums(self, ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
        out = np.zeros((_FIELDS, ix.size))
        tx, ty = np.floor_divide(ix, TILE), np.floor_divide(iy, TILE)
        for k, tile in self._tiles.items():
            sel = (ty == k[0]) & (tx == k[1])
            if sel.any():
                out[:, sel] = tile[:, iy[sel] - k[0] * TILE, ix[sel] - k[1] * TILE]
        return out

    def predict(self, ix: np.ndarray, iy: np.ndarray, time_s: np.ndarray):
        """Temperature of cells (ix, iy) at times time_s (run time); (temp, flag)."""
        with self._lock:
            s = self._sums(ix, iy)
            t_ref = self._t_ref or 0.0
        t = np.asarray(time_s, np.float64) - t_ref
        n = s[_N]
        cfg = self.config
        b0 = -1.0 / cfg.prior_tau_s
        lam = cfg.ridge_readings * cfg.ridge_span_s**2
        with np.errstate(invalid="ignore", divide="ignore"):
            tm = s[_ST] / n
            ym = s[_SY] / n
            stt = s[_STT] - s[_ST] * tm
            sty = s[_STY] - s[_ST] * ym
            slope = (sty + lam * b0) / (stt + lam)
            fitted = cfg.env_temp_c + np.exp(ym + slope * (t - tm))
            plain = s[_STEMP] / n
        # near the environment's temperature the log fit means nothing: the plain mean
        temp = np.where(plain - cfg.env_temp_c > 5.0, fitted, plain)
        flag = np.full(ix.size, "ok", dtype=object)
        none = n <= 0
        temp = np.where(none, np.nan, temp)
        flag[none & (s[_BAD] > 0)] = "out_of_range"
        flag[none & (s[_BAD] <= 0)] = "no_reading"
        return temp, flag

    def results(self, zone: int | None = None) -> PassTemperatures:
        """Every pass of `zone` (None: the current zone) with its temperature."""
        table = self.passes.pass_table(zone)
        temp, flag = self.predict(table.ix, table.iy, table.time_s)
        return PassTemperatures(
            table.x_m,
            table.y_m,
            table.number,
            table.time_s,
            temp,
            flag,
            self.config.cessation_temp_c,
            self.cell,
            self.config.cessation_margin_c,
        )

    def layers(self, res: PassTemperatures | None = None, zone: int | None = None) -> CellLayers:
        return cell_layers(res if res is not None else self.results(zone))

    def statistics(
        self, res: PassTemperatures | None = None, zone: int | None = None
    ) -> dict[str, Any]:
        res = res if res is not None else self.results(zone)
        return temperature_statistics(res, self.passmap_config.required_passes)

    def live_layers(self, zone: int | None = None) -> CellLayers | None:
        """The map layers of `zone` (None: the current one) as they stand, from any thread;
        None while nothing of it is rolled. Cheap to call about once a second: the work is
        proportional to the zone's passes, the lock is held only to copy and gather, and an
        unchanged zone (no new pass, no new reading) gives the layers computed last time (the
        same object: read it, do not change it). 12,600 passes take about 5-9 ms."""
        z = self.zone if zone is None else int(zone)
        with self._lock:
            key = (z, self.passes.rows(z), self.frames)
            cached = self._live
        if key[1] == 0:
            return None
        if cached is not None and cached[0] == key:
            return cached[1]
        lay = cell_layers(self.results(z))
        with self._lock:
            self._live = (key, lay)
        return lay


def join_zones(per_zone: dict[int, PassTemperatures]) -> PassTemperatures:
    """The passes of several zones as one set, each pass tagged with its zone (a cell of two
    zones is two cells of the layers and statistics: another lift, another rolling)."""
    items = sorted(per_zone.items())
    if not items:
        raise ValueError("no zones to join")
    first = items[0][1]

    def cat(name: str) -> np.ndarray:
        return np.concatenate([getattr(r, name) for _, r in items])

    return PassTemperatures(
        cat("x_m"),
        cat("y_m"),
        cat("number"),
        cat("time_s"),
        cat("temp_c"),
        cat("flag"),
        first.cessation_c,
        first.cell_size_m,
        first.margin_c,
        np.concatenate([np.full(r.x_m.size, z, np.int64) for z, r in items]),
    )


def _groups(res: PassTemperatures) -> tuple[np.ndarray, np.ndarray]:
    """(order, new): the passes sorted by zone, cell and number; new marks a cell's first."""
    c = res.cell_size_m
    ix = np.rint(res.x_m / c).astype(np.int64)
    iy = np.rint(res.y_m / c).astype(np.int64)
    zone = res.zone if res.zone is not None else np.zeros(ix.size, np.int64)
    order = np.lexsort((res.number, ix, iy, zone))
    ix, iy, zone = ix[order], iy[order], zone[order]
    new = np.ones(ix.size, bool)
    new[1:] = (ix[1:] != ix[:-1]) | (iy[1:] != iy[:-1]) | (zone[1:] != zone[:-1])
    return order, new


def cell_layers(res: PassTemperatures) -> CellLayers:
    """First-pass and last-pass temperature and passes below cessation, per cell."""
    if res.x_m.size == 0:
        e = np.empty(0)
        return CellLayers(e, e, e.astype(int), e, e, e.astype(int), e.astype(object))
    order, new = _groups(res)
    temp, num = res.temp_c[order], res.number[order]
    flag = res.flag[order]
    below = res.below[order]
    first = np.flatnonzero(new)
    last = np.r_[first[1:] - 1, num.size - 1]
    group = np.cumsum(new) - 1
    below_count = np.bincount(group, weights=below.astype(float)).astype(int)
    return CellLayers(
        x_m=res.x_m[order][first],
        y_m=res.y_m[order][first],
        passes=num[last].astype(int),
        first_c=temp[first],
        last_c=temp[last],
        below_count=below_count,
        flag=flag[first],
        zone=None if res.zone is None else res.zone[order][first],
    )


def temperature_statistics(
    res: PassTemperatures, required_passes: int, bin_c: float = 5.0
) -> dict[str, Any]:
    """Coverage with temperatures: % of the rolled area compacted above cessation (reached the
    required passes while above it), % whose every pass was above it, and a histogram of the
    temperature at each pass."""
    lay = cell_layers(res)
    cells = int(lay.x_m.size)
    measured = np.isfinite(lay.first_c)
    c = res.cell_size_m
    above = np.isfinite(res.temp_c) & ~res.below
    above_count: np.ndarray = np.zeros(0)
    if cells:
        order, new = _groups(res)
        group = np.cumsum(new) - 1
        above_count = np.bincount(group, weights=above[order].astype(float), minlength=cells)
    compacted = above_count >= required_passes
    ok_temps = res.temp_c[np.isfinite(res.temp_c)]
    hist: list[dict[str, float]] = []
    if ok_temps.size:
        lo = math.floor(float(ok_temps.min()) / bin_c) * bin_c
        hi = math.ceil(float(ok_temps.max()) / bin_c) * bin_c + bin_c
        counts, edges = np.histogram(ok_temps, bins=np.arange(lo, hi + 0.5 * bin_c, bin_c))
        hist = [
            {"from_c": float(edges[k]), "to_c": float(edges[k + 1]), "passes": int(counts[k])}
            for k in range(len(counts))
        ]
    passes = int(res.temp_c.size)
    return {
        "cessation_temp_c": res.cessation_c,
        "cessation_margin_c": res.margin_c,
        "cells_rolled": cells,
        "cells_with_temperature": int(measured.sum()),
        "cells_out_of_range": int(np.sum(lay.flag == "out_of_range")),
        "passes": passes,
        "passes_with_temperature": int(ok_temps.size),
        "passes_below_cessation": int(res.below.sum()),
        "pct_area_compacted_above_cessation": round(
            100.0 * float(compacted.sum()) / cells if cells else 0.0, 2
        ),
        "pct_area_all_passes_above_cessation": round(
            100.0 * float(np.sum(measured & (lay.below_count == 0))) / cells if cells else 0.0, 2
        ),
        "area_rolled_m2": round(cells * c * c, 2),
        "histogram_bin_c": bin_c,
        "histogram": hist,
        "note": "surface temperatures (infrared): the core of the lift is hotter",
    }
