"""Pass counting on a cell grid: how many times the roller went over each point of the mat.

Definition (DESIGN.md, "Pass map"). The roller's *reference line* is a segment `roller_width_m`
long, perpendicular to the heading, centred on the *reference point* = the camera foot point
plus `reference_offset_m` ahead along the heading (the drums are not under the camera). A cell
gets one pass each time that line sweeps over the cell's centre:

* the centre's signed along-track distance to the line, `d = (p - ref) . forward`, changes sign
  between two consecutive poses (ahead `d > 0` -> not ahead `d <= 0`, or back), and
* at the moment of crossing (linear interpolation of the pose) the centre's lateral offset from
  the reference point lies in `[-W/2, +W/2)`.

So driving forward over a cell counts it once however small the steps (the half-open sign test
makes a centre that lies exactly on the line between two steps count in one step only);
reversing back over it counts again; standing still changes no sign and adds nothing; a frame
step that sweeps a cell twice (a sharp pivot, split into sub-steps) still counts it once. Ties
on the width (cell centres exactly on a drum edge) are half-open too, so two strips that just
touch do not both count their shared edge line.

Dead band (`jitter_m`, default 5 cm, half a cell). A tracked pose is noisy: a roller standing
or creeping forward shows steps back and forth of a few centimetres, and by the bare definition
each of them would sweep a thin band again (the map turns into stripes of extra passes). So the
line only sweeps once its ends have moved `jitter_m` along-track from where the last sweep
ended; a sideways move of the line along itself is followed without sweeping (it sweeps nothing).
Smooth motion gives the same counts as without the band, except that at a reversal the last
`jitter_m` before the turn-around point may miss its second pass. `jitter_m=0` is the bare
definition.

Extent is unbounded: counts live in 128 x 128-cell tiles in a dict keyed by tile index, and cell
(ix, iy) has its centre at (ix * cell_size_m, iy * cell_size_m). Each step touches only the cells
inside the bounding box of the two reference lines, vectorised with numpy: a few tens of
microseconds per frame at 0.1 m cells.

Colours (`grid_to_rgb`): white = never rolled; red (1st pass) -> orange -> yellow -> green at
the required count; green stays up to required + over_margin; beyond that a distinct purple
("over-rolled": too much rolling crushes the aggregate). Statistics count shares of the rolled
area: below (1 .. required-1), at (required .. required+over_margin), above (over-rolled).

CSV format (`save_passmap_csv` / `load_passmap_csv`), sparse so a long road stays small::

    # rollerpath-passmap 1
    # cell_size_m=0.1
    # x0_m=-1.2
    # y0_m=0.1
    # rows=300
    # cols=25
    x_m,y_m,pass_count
    -1.2,0.1,1
    ...

The header gives the grid's shape and the centre of cell [0, 0] (row 0 = smallest y); the body
lists every cell with a non-zero count by its centre in metres (cells not listed are 0). Files
are written atomically.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.core.errors import RollerPathError
from app.core.fileio import atomic_path, atomic_write_text

log = logging.getLogger(__name__)

TILE = 128  # cells per tile side
_EPS = 1e-9  # metres: tie tolerance for centres exactly on a line or a drum edge
MAX_STEP_M = 25.0  # a pose jump longer than this in one frame is not a roller moving: skip it
MAX_SUBSTEP_DEG = 5.0  # heading change per sub-step, so the linear crossing model holds
CSV_MAGIC = "# rollerpath-passmap 1"


class PassMapError(RollerPathError):
    """Bad pass-map settings or an unreadable pass-map file."""


@dataclass(frozen=True)
class PassMapConfig:
    cell_size_m: float = 0.1
    roller_width_m: float = 2.0
    required_passes: int = 4
    reference_offset_m: float = 0.0  # reference line's distance ahead (+) of the camera foot
    over_margin: int = 2  # counts > required + margin are "over-rolled"
    # dead band (m): the drum line must move this far along-track from where the last sweep
    # ended before it sweeps again, so pose jitter of a standing or creeping roller adds no
    # passes; 0 = sweep every frame step
    jitter_m: float = 0.05

    def validate(self) -> None:
        problems = []
        if not (math.isfinite(self.cell_size_m) and self.cell_size_m > 0):
            problems.append(
                f"cell size must be a positive number of metres (got {self.cell_size_m})"
            )
        if not (math.isfinite(self.roller_width_m) and self.roller_width_m > 0):
            problems.append(f"roller width must be positive (got {self.roller_width_m} m)")
        if int(self.required_passes) != self.required_passes or self.required_passes < 1:
            problems.append(
                f"required passes must be a whole number >= 1 (got {self.required_passes})"
            )
        if int(self.over_margin) != self.over_margin or self.over_margin < 0:
            problems.append(
                f"over-rolling margin must be a whole number >= 0 (got {self.over_margin})"
            )
        if not (math.isfinite(self.jitter_m) and 0 <= self.jitter_m <= 1.0):
            problems.append(f"dead band must be between 0 and 1 m (got {self.jitter_m})")
        if not math.isfinite(self.reference_offset_m):
            problems.append("reference offset must be a finite number of metres")
        if problems:
            raise PassMapError("Invalid pass-map settings: " + "; ".join(problems) + ".")


@dataclass(frozen=True)
class PassGrid:
    counts: np.ndarray  # int, (rows, cols); row = y index (row 0 = smallest y), col = x index
    x0_m: float  # centre of cell [0, 0]
    y0_m: float
    cell_size_m: float

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.counts.shape)  # type: ignore[return-value]

    def index_origin(self) -> tuple[int, int]:
        """Global cell indices (ix, iy) of cell [0, 0]."""
        return int(round(self.x0_m / self.cell_size_m)), int(round(self.y0_m / self.cell_size_m))

    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the cells' outer edges."""
        rows, cols = self.counts.shape
        h = self.cell_size_m / 2
        return (
            self.x0_m - h,
            self.y0_m - h,
            self.x0_m + (cols - 1) * self.cell_size_m + h,
            self.y0_m + (rows - 1) * self.cell_size_m + h,
        )

    def count_at(self, x_m: float, y_m: float) -> int:
        """Pass count of the cell containing ground point (x_m, y_m); 0 outside the grid."""
        ix0, iy0 = self.index_origin()
        c = int(round(x_m / self.cell_size_m)) - ix0
        r = int(round(y_m / self.cell_size_m)) - iy0
        rows, cols = self.counts.shape
        if 0 <= r < rows and 0 <= c < cols:
            return int(self.counts[r, c])
        return 0


@dataclass(frozen=True)
class PassMapStats:
    area_rolled_m2: float
    pct_below: float  # of the rolled area: 1 .. required-1 passes
    pct_at: float  # required .. required + over_margin
    pct_above: float  # over-rolled: > required + over_margin
    histogram: dict[int, int]  # pass count -> number of cells (counts >= 1 only)
    cells_rolled: int
    required_passes: int
    over_margin: int = 2
    cell_size_m: float = 0.1


def grid_statistics(grid: PassGrid, required_passes: int, over_margin: int = 2) -> PassMapStats:
    """Coverage figures of a grid (the same numbers `PassMap.statistics` gives)."""
    counts = np.asarray(grid.counts)
    rolled = counts[counts > 0]
    n = int(rolled.size)
    values, freq = np.unique(rolled, return_counts=True)
    histogram = {int(v): int(f) for v, f in zip(values, freq)}
    if n:
        below = int(np.count_nonzero(rolled < required_passes))
        above = int(np.count_nonzero(rolled > required_passes + over_margin))
        at = n - below - above
        pct = (100.0 * below / n, 100.0 * at / n, 100.0 * above / n)
    else:
        pct = (0.0, 0.0, 0.0)
    return PassMapStats(
        area_rolled_m2=n * grid.cell_size_m**2,
        pct_below=pct[0],
        pct_at=pct[1],
        pct_above=pct[2],
        histogram=histogram,
        cells_rolled=n,
        required_passes=int(required_passes),
        over_margin=int(over_margin),
        cell_size_m=grid.cell_size_m,
    )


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


# ---------------------------------------------------------------------- colours
WHITE = (255, 255, 255)
OVER_ROLLED = (128, 50, 200)  # purple: beyond required + margin
_RAMP = (  # (position 0..1 from first pass to required, RGB)
    (0.0, (215, 30, 30)),
    (0.35, (245, 130, 25)),
    (0.7, (245, 215, 40)),
    (1.0, (30, 160, 60)),
)


def pass_colour(count: int, required_passes: int, over_margin: int = 2) -> tuple[int, int, int]:
    """Display colour of one pass count (the legend uses it too)."""
    if count <= 0:
        return WHITE
    if count > required_passes + over_margin:
        return OVER_ROLLED
    if count >= required_passes:
        return _RAMP[-1][1]
    t = 0.0 if required_passes <= 1 else (count - 1) / (required_passes - 1)
    for (p0, c0), (p1, c1) in zip(_RAMP, _RAMP[1:]):
        if t <= p1:
            f = (t - p0) / (p1 - p0)
            return tuple(int(round(a + f * (b - a))) for a, b in zip(c0, c1))  # type: ignore[return-value]
    return _RAMP[-1][1]


def colour_table(required_passes: int, over_margin: int = 2) -> np.ndarray:
    """(required + margin + 2, 3) uint8: row k = colour of count k; the last row = over-rolled."""
    n = required_passes + over_margin + 2
    return np.array([pass_colour(k, required_passes, over_margin) for k in range(n)], np.uint8)


def grid_to_rgb(grid: PassGrid, required_passes: int, over_margin: int = 2) -> np.ndarray:
    """HxWx3 uint8 picture of the counts; row 0 = LARGEST y (forward up), white never rolled."""
    lut = colour_table(required_passes, over_margin)
    idx = np.clip(np.asarray(grid.counts), 0, len(lut) - 1)
    return np.ascontiguousarray(lut[idx][::-1])


# ---------------------------------------------------------------------- files
def save_passmap_csv(grid: PassGrid, path: str | os.PathLike) -> Path:
    path = Path(path)
    counts = np.asarray(grid.counts)
    rows, cols = counts.shape
    lines = [
        CSV_MAGIC,
        f"# cell_size_m={grid.cell_size_m!r}",
        f"# x0_m={grid.x0_m!r}",
        f"# y0_m={grid.y0_m!r}",
        f"# rows={rows}",
        f"# cols={cols}",
        "x_m,y_m,pass_count",
    ]
    rr, cc = np.nonzero(counts)
    c = grid.cell_size_m
    ix0, iy0 = grid.index_origin()
    for r, k in zip(rr.tolist(), cc.tolist()):
        lines.append(f"{_centre(ix0 + k, c):g},{_centre(iy0 + r, c):g},{int(counts[r, k])}")
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def load_passmap_csv(path: str | os.PathLike) -> PassGrid:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise PassMapError(f"The pass-map file {path} does not exist.") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise PassMapError(f"The pass-map file {path} cannot be read: {exc}.") from exc
    lines = text.splitlines()
    if not lines or lines[0].strip() != CSV_MAGIC:
        raise PassMapError(
            f"{path} is not a RollerPath pass-map CSV (its first line should be '{CSV_MAGIC}')."
        )
    header: dict[str, str] = {}
    body_start = None
    for n, line in enumerate(lines[1:], start=2):
        s = line.strip()
        if s.startswith("#"):
            if "=" in s:
                key, _, value = s[1:].partition("=")
                header[key.strip()] = value.strip()
            continue
        if s.replace(" ", "") != "x_m,y_m,pass_count":
            raise PassMapError(f"{path} line {n}: expected the column header 'x_m,y_m,pass_count'.")
        body_start = n
        break
    if body_start is None:
        raise PassMapError(f"{path} has no 'x_m,y_m,pass_count' column header.")
    try:
        cell = float(header["cell_size_m"])
        x0 = float(header["x0_m"])
        y0 = float(header["y0_m"])
        rows = int(header["rows"])
        cols = int(header["cols"])
    except KeyError as exc:
        raise PassMapError(f"{path}: the header lacks {exc.args[0]}.") from exc
    except ValueError as exc:
        raise PassMapError(f"{path}: a header value is not a number ({exc}).") from exc
    if not (cell > 0 and rows >= 0 and cols >= 0 and math.isfinite(x0) and math.isfinite(y0)):
        raise PassMapError(f"{path}: the header has an invalid cell size or grid shape.")
    counts = np.zeros((rows, cols), dtype=np.int32)
    grid = PassGrid(counts, x0, y0, cell)
    ix0, iy0 = grid.index_origin()
    for n, line in enumerate(lines[body_start:], start=body_start + 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split(",")
        try:
            if len(parts) != 3:
                raise ValueError("expected 3 values")
            x, y, k = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError as exc:
            raise PassMapError(
                f"{path} line {n}: '{s}' is not 'x_m,y_m,pass_count' ({exc})."
            ) from exc
        c = int(round(x / cell)) - ix0
        r = int(round(y / cell)) - iy0
        if not (0 <= r < rows and 0 <= c < cols):
            raise PassMapError(
                f"{path} line {n}: cell ({x}, {y}) lies outside the grid in the header."
            )
        if k < 0:
            raise PassMapError(f"{path} line {n}: a pass count cannot be negative ({k}).")
        counts[r, c] = k
    return grid


def save_passmap_png(
    grid: PassGrid,
    path: str | os.PathLike,
    required_passes: int,
    over_margin: int = 2,
    scale: int = 1,
) -> Path:
    """The colour map as a PNG, forward (largest y) up; `scale` pixels per cell."""
    path = Path(path)
    rgb = grid_to_rgb(grid, required_passes, over_margin)
    if rgb.size == 0:
        rgb = np.full((1, 1, 3), 255, np.uint8)
    if scale > 1:
        rgb = np.repeat(np.repeat(rgb, scale, axis=0), scale, axis=1)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
            raise PassMapError(f"Could not encode the pass-map picture {path}.")
    return path


def compare_grids(truth: PassGrid, estimate: PassGrid) -> tuple[float, float]:
    """(% of truth-rolled cells with the exact count, % within +-1), cells aligned by position.

    When the truth rolled nothing: (100, 100) if the estimate rolled nothing either, else (0, 0).
    """
    if not math.isclose(truth.cell_size_m, estimate.cell_size_m, rel_tol=1e-9):
        raise PassMapError(
            f"Cannot compare pass maps with different cell sizes ({truth.cell_size_m} m and "
            f"{estimate.cell_size_m} m); compute both with the same cell size."
        )
    t = np.asarray(truth.counts)
    rr, cc = np.nonzero(t)
    if rr.size == 0:
        return (100.0, 100.0) if not np.any(estimate.counts) else (0.0, 0.0)
    tix0, tiy0 = truth.index_origin()
    eix0, eiy0 = estimate.index_origin()
    er = rr + (tiy0 - eiy0)
    ec = cc + (tix0 - eix0)
    e = np.asarray(estimate.counts)
    inside = (er >= 0) & (er < e.shape[0]) & (ec >= 0) & (ec < e.shape[1])
    est = np.zeros(rr.size, dtype=np.int64)
    est[inside] = e[er[inside], ec[inside]]
    diff = np.abs(est - t[rr, cc])
    n = rr.size
    return 100.0 * np.count_nonzero(diff == 0) / n, 100.0 * np.count_nonzero(diff <= 1) / n


__all__ = [
    "PassGrid",
    "PassMap",
    "PassMapConfig",
    "PassMapError",
    "PassMapStats",
    "colour_table",
    "compare_grids",
    "grid_statistics",
    "grid_to_rgb",
    "load_passmap_csv",
    "pass_colour",
    "passmap_from_trajectory",
    "save_passmap_csv",
    "save_passmap_png",
]
