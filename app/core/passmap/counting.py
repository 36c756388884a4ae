"""Counting passes: the drum's swept cells between poses (PassMap), sub-stepped in heading."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from app.core.passmap.grid import (
    _EPS,
    MAX_STEP_M,
    MAX_SUBSTEP_DEG,
    TILE,
    PassGrid,
    PassMapConfig,
    PassMapError,
)
from app.core.passmap.stats import PassMapStats, grid_statistics

log = logging.getLogger(__name__)


def _forward(heading_deg: float) -> tuple[float, float]:
    h = math.radians(heading_deg)
    return -math.sin(h), math.cos(h)  # heading 0 = +y, positive = counter-clockwise


@dataclass
class _Pose:
    rx: float  # reference point
    ry: float
    heading_deg: float


class PassMap:
    """Incremental pass counter: feed one pose per frame, in order."""

    def __init__(self, config: PassMapConfig = PassMapConfig()) -> None:
        config.validate()
        self.config = config
        self._tiles: dict[tuple[int, int], np.ndarray] = {}
        self._last: _Pose | None = None  # the pose the last sweep ended at
        self._prev: _Pose | None = None  # the previous frame's pose
        self._cached: PassGrid | None = None
        self.steps = 0  # frame steps processed (for diagnostics)
        self.skipped_steps = 0  # non-finite poses or impossible jumps

    # ------------------------------------------------------------------ feeding poses
    def reset(self) -> None:
        """Start a new rolling zone: forget all counts and the previous pose."""
        self._tiles.clear()
        self._last = None
        self._prev = None
        self._cached = None

    def break_chain(self) -> None:
        """Forget the previous pose (e.g. after a tracking reset) without clearing counts."""
        self._last = None
        self._prev = None

    def update(self, x_m: float, y_m: float, heading_deg: float) -> None:
        x, y, h = float(x_m), float(y_m), float(heading_deg)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(h)):
            # a lost pose must not paint a line from nowhere: skip it and restart the chain
            self.skipped_steps += 1
            self._last = None
            self._prev = None
            return
        fx, fy = _forward(h)
        off = self.config.reference_offset_m
        pose = _Pose(x + off * fx, y + off * fy, h)
        prev, self._prev = self._prev, pose
        last = self._last
        if last is None or prev is None:
            self._last = pose
            return
        if math.hypot(pose.rx - prev.rx, pose.ry - prev.ry) > MAX_STEP_M:
            self.skipped_steps += 1
            self._last = pose  # restart the chain after the jump
            log.warning(
                "pass map: skipped a %.1f m jump in one frame",
                math.dist((pose.rx, pose.ry), (prev.rx, prev.ry)),
            )
            return
        if self._along_track_motion(last, pose) < self.config.jitter_m:
            # within the dead band (jitter of a standing or creeping roller): no sweep, but a
            # sideways move of the line along itself is followed (it sweeps nothing)
            fx, fy = _forward(last.heading_deg)
            side = (pose.rx - last.rx) * fy - (pose.ry - last.ry) * fx
            self._last = _Pose(last.rx + side * fy, last.ry - side * fx, last.heading_deg)
            return
        self.steps += 1
        self._last = pose
        self._sweep(last, pose)

    def _along_track_motion(self, a: _Pose, b: _Pose) -> float:
        """How far the drum line's ends moved along a's heading from a to b (the larger)."""
        if self.config.jitter_m <= 0:
            return math.inf
        half = self.config.roller_width_m / 2
        fax, fay = _forward(a.heading_deg)
        fbx, fby = _forward(b.heading_deg)
        worst = 0.0
        for side in (-1.0, 1.0):
            # end point = ref + side * half * right, right = (fy, -fx)
            ax, ay = a.rx + side * half * fay, a.ry - side * half * fax
            bx, by = b.rx + side * half * fby, b.ry - side * half * fbx
            worst = max(worst, abs((bx - ax) * fax + (by - ay) * fay))
        return worst

    def update_many(self, xs, ys, headings) -> None:
        xs = np.asarray(xs, dtype=float).ravel()
        ys = np.asarray(ys, dtype=float).ravel()
        hs = np.asarray(headings, dtype=float).ravel()
        if not (xs.size == ys.size == hs.size):
            raise PassMapError(
                f"update_many needs equally long x, y and heading arrays (got {xs.size}, "
                f"{ys.size}, {hs.size})."
            )
        for x, y, h in zip(xs.tolist(), ys.tolist(), hs.tolist()):
            self.update(x, y, h)

    # ------------------------------------------------------------------ the sweep
    def _sweep(self, a: _Pose, b: _Pose) -> None:
        dh = (b.heading_deg - a.heading_deg + 180.0) % 360.0 - 180.0
        n_sub = min(72, max(1, math.ceil(abs(dh) / MAX_SUBSTEP_DEG)))
        if n_sub == 1:
            cells = self._crossed(a.rx, a.ry, a.heading_deg, b.rx, b.ry, a.heading_deg + dh)
        else:
            # big heading change: split into sub-steps along the constant-curvature (SE(2)
            # geodesic) motion between the two poses, so a turn sweeps an arc, not a chord
            poses = [_interpolate(a, b, dh, k / n_sub) for k in range(n_sub + 1)]
            parts = [self._crossed(*p0, *p1) for p0, p1 in zip(poses, poses[1:])]
            ix = np.concatenate([p[0] for p in parts])
            iy = np.concatenate([p[1] for p in parts])
            if ix.size:
                # a cell swept twice within one frame step counts once
                pairs = np.unique(np.stack([ix, iy], axis=1), axis=0)
                ix, iy = pairs[:, 0], pairs[:, 1]
            cells = (ix, iy)
        if cells[0].size:
            self._add(cells[0], cells[1])

    def _crossed(self, ax, ay, ah, bx, by, bh) -> tuple[np.ndarray, np.ndarray]:
        """Global indices of the cell centres that the reference line crosses from a to b."""
        c = self.config.cell_size_m
        half = self.config.roller_width_m / 2
        fax, fay = _forward(ah)
        fbx, fby = _forward(bh)
        # right = forward rotated clockwise by 90 deg: (fy, -fx)
        ends_x = (ax + half * fay, ax - half * fay, bx + half * fby, bx - half * fby)
        ends_y = (ay - half * fax, ay + half * fax, by - half * fbx, by + half * fbx)
        # one cell of margin: with a heading change the drum ends move on arcs that bulge a
        # little outside the box of the four end points
        ix0 = math.ceil(min(ends_x) / c) - 1
        ix1 = math.floor(max(ends_x) / c) + 1
        iy0 = math.ceil(min(ends_y) / c) - 1
        iy1 = math.floor(max(ends_y) / c) + 1
        empty = (np.empty(0, np.int64), np.empty(0, np.int64))
        if ix1 < ix0 or iy1 < iy0:
            return empty
        gx = np.arange(ix0, ix1 + 1, dtype=np.int64)
        gy = np.arange(iy0, iy1 + 1, dtype=np.int64)
        px = (gx * c)[None, :]
        py = (gy * c)[:, None]
        d_a = (px - ax) * fax + (py - ay) * fay
        d_b = (px - bx) * fbx + (py - by) * fby
        ahead_a = d_a > _EPS
        ahead_b = d_b > _EPS
        cross = ahead_a != ahead_b
        if not cross.any():
            return empty
        rr, cc = np.nonzero(cross)
        da = d_a[rr, cc]
        db = d_b[rr, cc]
        denom = da - db
        t = np.where(np.abs(denom) > 1e-12, da / np.where(denom == 0, 1.0, denom), 0.5)
        t = np.clip(t, 0.0, 1.0)
        rx = ax + t * (bx - ax)
        ry = ay + t * (by - ay)
        h = np.radians(ah + t * (bh - ah))
        # lateral offset = (p - ref) . right, right = (cos h, sin h)
        lat = (px[0, cc] - rx) * np.cos(h) + (py[rr, 0] - ry) * np.sin(h)
        inside = (lat >= -half - _EPS) & (lat < half - _EPS)
        return gx[cc[inside]], gy[rr[inside]]

    def _add(self, ix: np.ndarray, iy: np.ndarray) -> None:
        self._cached = None
        tx = np.floor_divide(ix, TILE)
        ty = np.floor_divide(iy, TILE)
        lx = ix - tx * TILE
        ly = iy - ty * TILE
        if tx.min() == tx.max() and ty.min() == ty.max():
            groups = [((int(ty[0]), int(tx[0])), slice(None))]
        else:
            keys = ty * (1 << 32) + tx
            groups = []
            for key in np.unique(keys):
                sel = keys == key
                groups.append(((int(ty[sel][0]), int(tx[sel][0])), sel))
        for key, sel in groups:
            tile = self._tiles.get(key)
            if tile is None:
                tile = np.zeros((TILE, TILE), dtype=np.int32)
                self._tiles[key] = tile
            # each cell appears at most once per step, so plain fancy-index += is exact
            tile[ly[sel], lx[sel]] += 1

    # ------------------------------------------------------------------ results
    def grid(self) -> PassGrid:
        """A snapshot (copy) cropped to the rolled cells; shape (0, 0) when nothing is rolled."""
        if self._cached is not None:
            g = self._cached
            return PassGrid(g.counts.copy(), g.x0_m, g.y0_m, g.cell_size_m)
        c = self.config.cell_size_m
        keys = [k for k, t in self._tiles.items() if t.any()]
        if not keys:
            grid = PassGrid(np.zeros((0, 0), dtype=np.int32), 0.0, 0.0, c)
        else:
            ty0 = min(k[0] for k in keys)
            ty1 = max(k[0] for k in keys)
            tx0 = min(k[1] for k in keys)
            tx1 = max(k[1] for k in keys)
            full = np.zeros(((ty1 - ty0 + 1) * TILE, (tx1 - tx0 + 1) * TILE), dtype=np.int32)
            for ty, tx in keys:
                r, cc = (ty - ty0) * TILE, (tx - tx0) * TILE
                full[r : r + TILE, cc : cc + TILE] = self._tiles[(ty, tx)]
            rows = np.flatnonzero(full.any(axis=1))
            cols = np.flatnonzero(full.any(axis=0))
            r0, r1, c0, c1 = rows[0], rows[-1], cols[0], cols[-1]
            counts = full[r0 : r1 + 1, c0 : c1 + 1].copy()
            ix0 = tx0 * TILE + int(c0)
            iy0 = ty0 * TILE + int(r0)
            grid = PassGrid(counts, _centre(ix0, c), _centre(iy0, c), c)
        self._cached = grid
        return PassGrid(grid.counts.copy(), grid.x0_m, grid.y0_m, grid.cell_size_m)

    def statistics(self) -> PassMapStats:
        return grid_statistics(self.grid(), self.config.required_passes, self.config.over_margin)

    def count_at(self, x_m: float, y_m: float) -> int:
        c = self.config.cell_size_m
        ix, iy = int(round(x_m / c)), int(round(y_m / c))
        tile = self._tiles.get((iy // TILE, ix // TILE))
        if tile is None:
            return 0
        return int(tile[iy % TILE, ix % TILE])


def _interpolate(a: _Pose, b: _Pose, dh_deg: float, t: float) -> tuple[float, float, float]:
    """Pose at fraction t of the screw motion a -> b (the reference point and heading)."""
    if t <= 0.0:
        return a.rx, a.ry, a.heading_deg
    if t >= 1.0:
        return b.rx, b.ry, a.heading_deg + dh_deg
    phi = math.radians(dh_deg)
    ca, sa = math.cos(math.radians(a.heading_deg)), math.sin(math.radians(a.heading_deg))
    # displacement in a's own frame (rotation by the heading maps (0, 1) to forward)
    dx, dy = b.rx - a.rx, b.ry - a.ry
    vx, vy = ca * dx + sa * dy, -sa * dx + ca * dy
    if abs(phi) < 1e-9:
        wx, wy = t * vx, t * vy
    else:
        # v = V(phi) u  ->  u = V(phi)^-1 v ;  at t: V(t phi) t u
        s, c = math.sin(phi) / phi, (1 - math.cos(phi)) / phi
        det = s * s + c * c
        ux, uy = (s * vx + c * vy) / det, (-c * vx + s * vy) / det
        tp = t * phi
        st, ct = math.sin(tp) / tp, (1 - math.cos(tp)) / tp
        wx, wy = t * (st * ux - ct * uy), t * (ct * ux + st * uy)
    return a.rx + ca * wx - sa * wy, a.ry + sa * wx + ca * wy, a.heading_deg + t * dh_deg


def _centre(index: int, cell: float) -> float:
    # round so that centres print as 0.3, not 0.30000000000000004
    return round(index * cell, 9)


def passmap_from_trajectory(xs, ys, headings, config: PassMapConfig = PassMapConfig()) -> PassMap:
    pm = PassMap(config)
    pm.update_many(xs, ys, headings)
    return pm
