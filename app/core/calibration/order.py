"""Finding and ordering a circle grid among candidate blobs, from neighbour geometry alone.

1. **Lattice growth.** From a seed blob, its two nearest non-collinear neighbours give a local
   lattice basis. The lattice is grown breadth-first: the position of each next node is
   predicted by an affine fit to the already assigned nodes around it (so perspective and a
   strong barrel distortion, which bend the grid slowly, are followed), and the blob nearest to
   the prediction, of a similar size, is taken when it lies within a fraction of the local
   spacing. A symmetric grid is a square lattice in the image; an asymmetric grid is one too,
   with the diagonal neighbours as its basis.
2. **Matching the board.** The grown lattice coordinates are matched to the board's grid
   coordinates under each of the 8 turns and mirrors of the square lattice. A match must cover
   the whole board with no node left over; a lattice larger than the board means the pattern
   size is wrong (reported as such).
3. **Orientation.** A mirrored match is the board seen from behind and is dropped. What remains
   are the board's own symmetries: one order for an asymmetric grid with an odd number of rows,
   two (180 degrees) for a rectangular symmetric grid, four (90 degrees) for a square one. The
   order whose board x axis points closest to the image's x axis is chosen; when two orders are
   about equally close (a board rolled near 90 or 45 degrees) the view is marked ambiguous and
   the calibration settles it from the poses of the other views (`solve.resolve_orientation`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from app.core.calibration.patterns import PatternSpec

# the 8 turns and mirrors of the square lattice, as integer 2x2 matrices
_DIHEDRAL = [
    np.array(m, dtype=np.int64)
    for m in (
        [[1, 0], [0, 1]],
        [[0, -1], [1, 0]],
        [[-1, 0], [0, -1]],
        [[0, 1], [-1, 0]],
        [[1, 0], [0, -1]],
        [[-1, 0], [0, 1]],
        [[0, 1], [1, 0]],
        [[0, -1], [-1, 0]],
    )
]
AMBIGUOUS_MARGIN_DEG = 20.0


@dataclass
class GridMatch:
    """A grid found among the candidates: the blob index of every board point, in board order."""

    order: np.ndarray  # (N,) candidate indices, board order
    alternatives: list[np.ndarray] = field(default_factory=list)  # other orders (symmetries)
    ambiguous: bool = False
    note: str = ""


class GridProblem(Exception):
    """A lattice was found that does not match the board (wrong size): the message says so."""


def grid_coordinates(pattern: PatternSpec) -> np.ndarray:
    """(N,2) integer board coordinates of the points in board order (x along a row)."""
    cols, rows = pattern.size
    out = []
    for i in range(rows):
        for j in range(cols):
            out.append((2 * j + i % 2, i) if pattern.kind == "acircles" else (j, i))
    return np.array(out, dtype=np.int64)


@lru_cache(maxsize=64)
def _permutations(kind: str, cols: int, rows: int, mirrors: bool) -> tuple[tuple[int, ...], ...]:
    """The point permutations of the turns (and with `mirrors`, the reflections: the board
    seen from behind) that map the grid onto itself."""
    pattern = PatternSpec(kind, cols, rows, 1.0)
    g = grid_coordinates(pattern)
    index = {tuple(p): i for i, p in enumerate(g)}
    perms = []
    for m in _DIHEDRAL if mirrors else _DIHEDRAL[:4]:
        q = g @ m.T
        q = q - q.min(axis=0) + g.min(axis=0)
        perm = [index.get(tuple(p), -1) for p in q]
        if -1 not in perm:
            perms.append(tuple(perm))
    return tuple(perms)


def board_relabelings(pattern: PatternSpec) -> list[np.ndarray]:
    """Like `board_symmetries`, with the mirrors too (the board seen from behind)."""
    return [np.array(p) for p in _permutations(pattern.kind, *pattern.size, True)]


def board_symmetries(pattern: PatternSpec) -> list[np.ndarray]:
    """Permutations p (identity first) with point i of one order = point p[i] of the other,
    for every turn of the board onto itself."""
    return [np.array(p) for p in _permutations(pattern.kind, *pattern.size, False)]


def _lattice_basis(pattern: PatternSpec) -> np.ndarray:
    """Board grid coordinates of lattice coordinates (a, b): grid = B @ (a, b)."""
    if pattern.kind == "acircles":
        return np.array([[1, 1], [-1, 1]], dtype=np.int64)  # (1,-1) and (1,1) diagonals
    return np.eye(2, dtype=np.int64)


def _grow(
    pts: np.ndarray, sizes: np.ndarray, seed: int, nbrs: np.ndarray, limit: int
) -> dict[tuple[int, int], int] | None:
    """Lattice coordinates -> candidate index, grown from `seed`."""
    p0 = pts[seed]
    cand = [j for j in nbrs[seed] if j != seed]
    if len(cand) < 2:
        return None
    a = cand[0]
    va = pts[a] - p0
    la = float(np.hypot(*va))
    if la <= 0:
        return None
    b = None
    for j in cand[1:6]:
        vb = pts[j] - p0
        lb = float(np.hypot(*vb))
        cos = abs(float(va @ vb)) / (la * lb + 1e-12)
        if cos < 0.5 and lb < 1.8 * la:
            b = j
            break
    if b is None:
        return None
    vb = pts[b] - p0
    if va[0] * vb[1] - va[1] * vb[0] < 0:  # keep (a, b) right-handed in the image
        a, b = b, a
        va, vb = vb, va
    nodes: dict[tuple[int, int], int] = {(0, 0): seed, (1, 0): a, (0, 1): b}
    used = {seed, a, b}
    queue = deque([(0, 0), (1, 0), (0, 1)])
    while queue:
        node = queue.popleft()
        for d in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            target = (node[0] + d[0], node[1] + d[1])
            if target in nodes:
                continue
            guess, step = _predict(pts, nodes, target, va, vb)
            if guess is None:
                continue
            dist = np.hypot(*(pts - guess).T)
            j = int(np.argmin(dist))
            if dist[j] > 0.4 * step or j in used:
                continue
            ref = sizes[nodes[node]]
            if not 0.25 < sizes[j] / max(ref, 1e-9) < 4.0:
                continue
            nodes[target] = j
            used.add(j)
            queue.append(target)
            if len(nodes) > limit:
                return nodes
    return nodes


def _predict(
    pts: np.ndarray,
    nodes: dict[tuple[int, int], int],
    target: tuple[int, int],
    va: np.ndarray,
    vb: np.ndarray,
) -> tuple[np.ndarray | None, float]:
    """Predicted image position of lattice node `target` from its assigned neighbours."""
    near = []
    for r in (1, 2):
        near = [
            (k, nodes[k])
            for k in (
                (target[0] + dx, target[1] + dy)
                for dx in range(-r, r + 1)
                for dy in range(-r, r + 1)
            )
            if k in nodes
        ]
        if len(near) >= 4:
            break
    if not near:
        return None, 0.0
    lat = np.array([k for k, _ in near], dtype=np.float64)
    img = pts[[j for _, j in near]]
    if len(near) >= 5 and np.linalg.matrix_rank(lat - lat.mean(axis=0)) == 2:
        # a local homography follows a steep perspective, where the spacing grows from one
        # node to the next (an affine fit would fall short of the near, large dots)
        hom, _ = cv2.findHomography(lat, img, 0)
        if hom is not None and np.all(np.isfinite(hom)):
            q = np.array(
                [target, (target[0] + 1, target[1]), (target[0], target[1] + 1)], np.float64
            )
            proj = cv2.perspectiveTransform(q.reshape(-1, 1, 2), hom).reshape(-1, 2)
            step = float(min(np.hypot(*(proj[1] - proj[0])), np.hypot(*(proj[2] - proj[0]))))
            if np.all(np.isfinite(proj)) and step > 0:
                return proj[0], step
    if len(near) >= 3 and np.linalg.matrix_rank(lat - lat.mean(axis=0)) == 2:
        # local affine fit, weighted towards the closest nodes
        w = 1.0 / (np.abs(lat - np.asarray(target)).sum(axis=1))
        a = np.column_stack([lat, np.ones(len(lat))]) * w[:, None]
        coef, *_ = np.linalg.lstsq(a, img * w[:, None], rcond=None)
        guess = np.array([target[0], target[1], 1.0]) @ coef
        step = float(min(np.hypot(*coef[0]), np.hypot(*coef[1])))
        return guess, step
    # one line of nodes so far: extrapolate with the seed's basis, along the line if possible
    k, j = near[0]
    step_a, step_b = va, vb
    for kk, jj in near[1:]:
        dk = (kk[0] - k[0], kk[1] - k[1])
        if dk == (1, 0) or dk == (-1, 0):
            step_a = (pts[jj] - pts[j]) * dk[0]
        if dk == (0, 1) or dk == (0, -1):
            step_b = (pts[jj] - pts[j]) * dk[1]
    guess = pts[j] + (target[0] - k[0]) * step_a + (target[1] - k[1]) * step_b
    return guess, float(min(np.hypot(*step_a), np.hypot(*step_b)))


def _match_board(
    nodes: dict[tuple[int, int], int], pts: np.ndarray, pattern: PatternSpec
) -> list[np.ndarray] | None:
    """Every front-facing board order the lattice matches (candidate indices, board order).

    A lattice with a few stray nodes beside the board (a blob that happens to sit where a grid
    point would) still matches; None when the lattice holds the board in more than one place
    (it is a larger grid).
    """
    grid = grid_coordinates(pattern)
    n = len(grid)
    if len(nodes) < n:
        return []
    strays = len(nodes) - n
    if strays > max(2, min(pattern.cols, pattern.rows) // 2):
        return None
    lat = np.array(list(nodes.keys()), dtype=np.int64)
    idx = np.array(list(nodes.values()), dtype=np.int64)
    basis = _lattice_basis(pattern)
    out = []
    subsets = set()
    for m in _DIHEDRAL:
        g = lat @ (basis @ m).T
        where = {tuple(p): j for p, j in zip(g, idx)}
        starts = (
            {tuple(p - grid[0]) for p in g} if strays else {tuple(g.min(axis=0) - grid.min(axis=0))}
        )
        for t in starts:
            order = [where.get((int(x + t[0]), int(y + t[1]))) for x, y in grid]
            if any(j is None for j in order):
                continue
            arr = np.array(order, dtype=np.int64)
            if _front_facing(pts[arr], pattern):
                out.append(arr)
                subsets.add(frozenset(order))
    if len(subsets) > 1:
        return None
    return out


def _axes(points: np.ndarray, pattern: PatternSpec) -> tuple[np.ndarray, np.ndarray]:
    """The board's x and y axes in the image (least-squares affine fit of the points)."""
    g = grid_coordinates(pattern).astype(np.float64)
    a = np.column_stack([g, np.ones(len(g))])
    coef, *_ = np.linalg.lstsq(a, points, rcond=None)
    return coef[0], coef[1]


def _front_facing(points: np.ndarray, pattern: PatternSpec) -> bool:
    ex, ey = _axes(points, pattern)
    return float(ex[0] * ey[1] - ex[1] * ey[0]) > 0


def x_axis_angle_deg(points: np.ndarray, pattern: PatternSpec) -> float:
    """Angle of the board's x axis in the image, degrees in (-180, 180]."""
    ex, _ = _axes(np.asarray(points, np.float64), pattern)
    return float(np.degrees(np.arctan2(ex[1], ex[0])))


def choose_orientation(
    orders: list[np.ndarray], pts: np.ndarray, pattern: PatternSpec
) -> GridMatch:
    """Pick the order whose board x axis is closest to the image's x axis."""
    angles = [abs(x_axis_angle_deg(pts[o], pattern)) for o in orders]
    rank = np.argsort(angles)
    best = orders[int(rank[0])]
    others = [orders[int(i)] for i in rank[1:]]
    ambiguous = len(orders) > 1 and angles[int(rank[1])] - angles[int(rank[0])] < 2 * (
        AMBIGUOUS_MARGIN_DEG
    )
    note = ""
    if ambiguous:
        note = (
            f"the board is turned about {angles[int(rank[0])]:.0f} degrees in the image, so its "
            "orientation cannot be told from this view alone"
        )
    return GridMatch(best, others, ambiguous, note)


def find_grid(pts: np.ndarray, sizes: np.ndarray, pattern: PatternSpec) -> GridMatch | None:
    """The pattern among candidate centres `pts` (M,2) with sizes (M,), or None.

    Raises GridProblem when a regular lattice of a different size is found instead.
    """
    n = pattern.point_count
    m = len(pts)
    if m < n:
        return None
    pts = np.asarray(pts, np.float64)
    sizes = np.asarray(sizes, np.float64)
    d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    k = min(m, 9)
    nbrs = np.argsort(d, axis=1)[:, :k]
    # seeds: blobs whose size is typical of a group of n similar ones, most typical first
    med = np.median(sizes)
    seeds = sorted(range(m), key=lambda i: abs(np.log(max(sizes[i], 1e-9) / max(med, 1e-9))))
    larger: tuple[int, int] | None = None
    tried = 0
    for s in seeds:
        if tried > 60:
            break
        tried += 1
        nodes = _grow(pts, sizes, s, nbrs, 4 * n)
        if nodes is None or len(nodes) < n:
            continue
        orders = _match_board(nodes, pts, pattern)
        if orders is None:
            lat = np.array(list(nodes.keys()))
            span = tuple(int(v) for v in np.ptp(lat @ _lattice_basis(pattern).T, axis=0) + 1)
            if pattern.kind == "acircles":
                span = ((span[0] + 1) // 2, span[1])
            larger = larger or (span[0], span[1])
            continue
        if orders:
            return choose_orientation(orders, pts, pattern)
    if larger is not None:
        raise GridProblem(
            f"a regular grid of about {larger[0]}x{larger[1]} circles was found, not "
            f"{pattern.cols}x{pattern.rows}: check the pattern size"
        )
    return None
