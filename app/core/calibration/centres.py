"""Sub-pixel centroids of the dots of a found circle grid, with no sizes or levels to tune.

Each dot is measured as the centroid of its *coverage*: per pixel, how much of it the dot
covers, `(board - I) / (board - dot)` clipped to [0, 1], where the board level is a plane fitted
to a ring just outside the dot and the dot level a plane fitted to its core (so vignetting and
uneven heating, which tilt both levels, do not pull the centre). Blur spreads the coverage
symmetrically across the edge, so the coverage centroid is the centroid of the dot's region in
the image (of the distorted conic, which is what `conic.py` predicts), and its sum is the
region's area. Pixels of neighbouring dots are masked out of the ring and of the dot.

Impulse pixels (hot or dead) are replaced by their 3x3 median before anything is measured.
"""

from __future__ import annotations

import cv2
import numpy as np


def despeckle(grey: np.ndarray) -> np.ndarray:
    """The image with isolated hot or dead pixels replaced by their 3x3 median."""
    med = cv2.medianBlur(grey, 3)
    diff = np.abs(grey.astype(np.int16) - med.astype(np.int16))
    noise = 1.4826 * float(np.median(diff)) + 1.0
    impulses = diff > max(8.0 * noise, 24.0)
    if not impulses.any():
        return grey
    out = grey.copy()
    out[impulses] = med[impulses]
    return out


def _rho(xx: np.ndarray, yy: np.ndarray, centre, axes, angle_deg: float) -> np.ndarray:
    """Normalised elliptical radius (1 on the ellipse of full axes `axes`)."""
    t = np.radians(angle_deg)
    c, s = np.cos(t), np.sin(t)
    dx, dy = xx - centre[0], yy - centre[1]
    u = (dx * c + dy * s) / max(axes[0] / 2.0, 0.5)
    v = (-dx * s + dy * c) / max(axes[1] / 2.0, 0.5)
    return np.sqrt(u * u + v * v)


def _robust_plane(values: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray | None:
    if values.size < 6:
        return None
    a = np.column_stack([xs, ys, np.ones_like(xs)])
    keep = np.ones(values.size, bool)
    coef = None
    for _ in range(3):
        if keep.sum() < 6:
            break
        coef, *_ = np.linalg.lstsq(a[keep], values[keep], rcond=None)
        res = values - a @ coef
        mad = 1.4826 * float(np.median(np.abs(res[keep]))) + 0.5
        new = np.abs(res) < 3.0 * mad
        if np.array_equal(new, keep):
            break
        keep = new
    return coef


def _noise(values: np.ndarray) -> float:
    if values.size < 4:
        return 0.0
    return 1.4826 * float(np.median(np.abs(values - np.median(values))))


def _edge_distance(xx, yy, centre, axes, angle_deg: float) -> np.ndarray:
    """Approximate distance (px) of each pixel beyond the ellipse's edge (negative inside)."""
    rho = np.maximum(_rho(xx, yy, centre, axes, angle_deg), 1e-6)
    d = np.hypot(xx - centre[0], yy - centre[1])
    return d * (1.0 - 1.0 / rho)


def _edge_blur(win: np.ndarray, cover: np.ndarray, contrast: float) -> float:
    """The rim's blur (Gaussian sigma, px) from its steepest gradients: a blurred step of height
    C and sigma s has a largest slope of C / (s sqrt(2 pi)). Not cut short by the mask, so it
    tells a soft view from a sharp one however far the blur reaches."""
    gx = cv2.Sobel(win, cv2.CV_64F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(win, cv2.CV_64F, 0, 1, ksize=3) / 8.0
    rim = (cover > 0.2) & (cover < 0.8)
    if rim.sum() < 4 or contrast <= 0:
        return float("nan")
    steep = float(np.percentile(np.hypot(gx, gy)[rim], 90))
    return float(np.clip(contrast / (np.sqrt(2 * np.pi) * max(steep, 1e-6)), 0.3, 50.0))


def coverage_centroid(
    dark: np.ndarray,
    index: int,
    centres: np.ndarray,
    axes: np.ndarray,
    angles: np.ndarray,
    follow_blur: bool = False,
) -> tuple[np.ndarray, float, float] | None:
    """(centroid, area px^2, edge blur sigma px) of dot `index` in `dark` (dots darker than the
    board), or None.

    `follow_blur`: the dot's mask reaches 2.5 measured blur widths beyond its edge, so the
    whole blurred dot is measured (its area is then the dot's true area, which the distorted-
    conic correction needs, and its centroid that of the dot's region); otherwise a fixed few
    pixels (less noise, but the area of a soft dot comes out too small).

    `centres` (N,2), `axes` (N,2) full ellipse axes (major, minor) and `angles` (N,) deg are the
    rough ellipses of all the grid's dots. A pixel belongs to the dot it is closest to (distance
    beyond each dot's edge), so the blurred rims of close neighbours are split between them;
    the dot's own rim is followed out to 2.5 blur widths, measured on the first pass.
    """
    h, w = dark.shape
    c = np.asarray(centres[index], np.float64)
    ax = np.asarray(axes[index], np.float64).copy()
    ang = float(angles[index])
    scale = 1.0  # the rough ellipses' size against the measured area
    sigma = 1.5
    result = None
    span = ax[0] / 2.0 + (2.5 * 25 + 1.5 if follow_blur else max(3.5, 0.22 * ax[1] / 2.0)) * 2
    others_idx = [
        j
        for j in np.flatnonzero(np.hypot(*(centres - c).T) - axes[:, 0] * 0.6 < span + 10)
        if j != index
    ]
    for _ in range(2):
        reach = 2.5 * sigma + 1.5 if follow_blur else max(3.5, 0.22 * ax[1] / 2.0)
        ring_w = max(3.0, 0.25 * ax[1] / 2.0)
        half = int(np.ceil(ax[0] / 2.0 + reach + 2 * ring_w)) + 2
        x0, y0 = max(int(np.floor(c[0])) - half, 0), max(int(np.floor(c[1])) - half, 0)
        x1, y1 = min(int(np.floor(c[0])) + half + 1, w), min(int(np.floor(c[1])) + half + 1, h)
        if x1 - x0 < 5 or y1 - y0 < 5:
            return None
        win = dark[y0:y1, x0:x1].astype(np.float64)
        yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float64)
        own = _edge_distance(xx, yy, c, ax, ang)
        other = np.full(win.shape, np.inf)
        for j in others_idx:
            other = np.minimum(
                other, _edge_distance(xx, yy, centres[j], axes[j] * scale, float(angles[j]))
            )
        mine = own < other
        ring = (own >= reach) & (own < reach + ring_w) & (other >= reach)
        if ring.sum() < 20:
            ring = (own >= reach) & (own < reach + 2 * ring_w) & (other >= reach)
        rho = _rho(xx, yy, c, ax, ang)
        core = (rho < 0.5) & mine
        board = _robust_plane(win[ring], xx[ring], yy[ring])
        if board is None or core.sum() < 1:
            return None
        board_lvl = board[0] * xx + board[1] * yy + board[2]
        if core.sum() >= 150:  # a plane only where it is well determined (big dots)
            dot = _robust_plane(win[core], xx[core], yy[core])
            if dot is None:
                return None
            dot_lvl = dot[0] * xx + dot[1] * yy + dot[2]
        else:
            dot_lvl = np.full(win.shape, float(np.median(win[core])))
        contrast = board_lvl - dot_lvl
        if float(np.median(contrast[core])) < 2.0:
            return None
        cover = np.clip((board_lvl - win) / np.maximum(contrast, 1e-6), 0.0, 1.0)
        cover[(own >= reach) | ~mine] = 0.0
        # the noise of the board alone gives small coverages all round: below its level the
        # coverage is taken as none (the rims' own values are far above it)
        floor = 2.0 * _noise(win[ring]) / max(float(np.median(contrast[core])), 1e-6)
        cover[cover < floor] = 0.0
        total = float(cover.sum())
        if total <= 0:
            return None
        new = np.array([(cover * xx).sum() / total, (cover * yy).sum() / total])
        if np.hypot(*(new - centres[index])) > max(ax[1] / 2.0, 1.5):
            return None
        moved = float(np.hypot(*(new - c)))
        c = new
        # the ellipse rescaled to the measured area, and the blur of its rim: a Gaussian-blurred
        # edge of sigma s has integral(cover (1 - cover)) = s / sqrt(pi)
        grow = float(np.sqrt(total / max(np.pi * ax[0] * ax[1] / 4.0, 1e-9)))
        ax = ax * grow
        scale *= grow
        a, b = max(ax[0] / 2.0, 0.5), max(ax[1] / 2.0, 0.5)
        perimeter = np.pi * (3 * (a + b) - np.sqrt((3 * a + b) * (a + 3 * b)))
        sigma = float(np.clip(np.sqrt(np.pi) * (cover * (1.0 - cover)).sum() / perimeter, 0.3, 25))
        result = (new, total, _edge_blur(win, cover, float(np.median(contrast[core]))))
        if moved < 0.01 and abs(grow - 1.0) < 0.01:
            break
    return result


def measure_centroids(
    dark: np.ndarray,
    centres: np.ndarray,
    axes: np.ndarray,
    angles: np.ndarray,
    follow_blur: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(centroids (N,2), areas (N,), blur sigmas (N,), ok (N,) bool) of all the grid's dots; a
    dot that cannot be measured keeps its rough centre (ok False, area and blur NaN)."""
    n = len(centres)
    out = np.asarray(centres, np.float64).copy()
    areas = np.full(n, np.nan)
    blur = np.full(n, np.nan)
    ok = np.zeros(n, bool)
    for i in range(n):
        m = coverage_centroid(dark, i, np.asarray(centres, np.float64), axes, angles, follow_blur)
        if m is not None:
            out[i], areas[i], blur[i], ok[i] = m[0], m[1], m[2], True
    return out, areas, blur, ok
