"""Finding the calibration pattern in one view.

Chessboards: OpenCV's sector-based detector (`findChessboardCornersSB`, accurate sub-pixel
corners), falling back to the classic detector plus `cornerSubPix`.

Circle grids, built for blurry, vignetted, unevenly heated thermal boards, with no blob sizes to
tune by hand:
1. Candidate blobs come from local (adaptive) thresholds at several window sizes and offsets;
   the window sizes and the accepted blob areas follow from the image size and the number of
   points in the grid (a blob cannot be larger than a grid cell of a board that fits the image).
   A blob must look like an ellipse (its area close to that of its fitted ellipse) and be found at
   two or more thresholds.
2. The grid is ordered by OpenCV's `findCirclesGrid`, run on a clean drawing of the candidates
   (equal discs on white), so OpenCV's blob detector never sees the raw image.
3. Each centre is then measured either as the centroid of its thresholded blob (plain), or, with
   ellipse correction, as the centre of an ellipse fitted to the blob's half-contrast contour in a
   4x upsampled window whose background is levelled by a plane fit (sub-pixel, and independent of
   how soft the edge is).
Dots may be dark on bright or bright on dark: the requested polarity is tried first, then the
other one.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from app.core.calibration.patterns import CalibrationOptions, PatternSpec

_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.001)


@dataclass
class Blob:
    centre: np.ndarray  # (2,) px, raw image
    area: float  # px^2
    axes: tuple[float, float]  # full major, minor axis lengths, px
    angle_deg: float
    hits: int = 1


# --------------------------------------------------------------------- preprocessing
def to_grey(image: np.ndarray) -> np.ndarray:
    """Any 8- or 16-bit grey / BGR / BGRA image as grey uint8."""
    img = np.asarray(image)
    if img.ndim == 3:
        if img.shape[2] == 4:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY)
        elif img.shape[2] == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        else:
            img = img[:, :, 0]
    if img.dtype != np.uint8:
        f = img.astype(np.float64)
        lo, hi = np.percentile(f, (0.5, 99.5))
        img = np.clip((f - lo) * 255.0 / max(hi - lo, 1e-9), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(img)


def preprocess(image: np.ndarray, options: CalibrationOptions) -> np.ndarray:
    """The image as shown and searched: grey, optionally equalized (CLAHE) and inverted."""
    grey = to_grey(image)
    if options.equalize:
        level = float(np.clip(options.equalize_level, 0.5, 40.0))
        tiles = max(2, min(grey.shape) // 80)
        grey = cv2.createCLAHE(clipLimit=level, tileGridSize=(tiles, tiles)).apply(grey)
    if options.invert:
        grey = 255 - grey
    return grey


# --------------------------------------------------------------------- chessboard
def find_chessboard(grey: np.ndarray, pattern: PatternSpec) -> np.ndarray | None:
    """Inner corners (N,2) float32 in OpenCV's order, or None."""
    size = pattern.size
    try:
        ok, corners = cv2.findChessboardCornersSB(grey, size, flags=cv2.CALIB_CB_ACCURACY)
    except cv2.error:
        ok, corners = False, None
    if not ok:
        try:
            ok, corners = cv2.findChessboardCornersSB(
                grey,
                size,
                flags=cv2.CALIB_CB_ACCURACY
                | cv2.CALIB_CB_EXHAUSTIVE
                | cv2.CALIB_CB_NORMALIZE_IMAGE,
            )
        except cv2.error:
            ok, corners = False, None
    if not ok:
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        ok, corners = cv2.findChessboardCorners(grey, size, flags=flags)
        if not ok:
            return None
        # window from the corner spacing: about a third of the smallest square, 2..11 px
        pts = corners.reshape(-1, 2)
        step = np.linalg.norm(np.diff(pts.reshape(size[1], size[0], 2), axis=1), axis=2).min()
        half = int(np.clip(step / 3.0, 2, 11))
        corners = cv2.cornerSubPix(grey, corners, (half, half), (-1, -1), _SUBPIX_CRITERIA)
    return corners.reshape(-1, 2).astype(np.float32)


# --------------------------------------------------------------------- circle candidates
def _area_limits(shape: tuple[int, int], pattern: PatternSpec) -> tuple[float, float]:
    h, w = shape
    cells = max((pattern.cols - 1) * (pattern.rows - 1), 1)
    if pattern.kind == "acircles":
        cells = max((2 * pattern.cols - 1) * (pattern.rows - 1) / 2.0, 1)
    # the whole grid fits the image, so one cell is at most image area / cells; a dot is at
    # most about a full circle inscribed in its (nearest-neighbour) cell
    max_area = 0.8 * (w * h) / cells
    min_area = 12.0  # a dot of 4 px diameter; smaller ones cannot be measured anyway
    return min_area, max_area


def find_blobs(grey: np.ndarray, pattern: PatternSpec, dark: bool = True) -> list[Blob]:
    """Ellipse-like blobs darker (or brighter) than their surroundings, merged across thresholds."""
    img = grey if dark else 255 - grey
    h, w = img.shape
    min_area, max_area = _area_limits((h, w), pattern)
    raw = img.astype(np.float32)
    # sensor noise from the median absolute Laplacian; it sets the smallest threshold offset
    lap = cv2.Laplacian(raw, cv2.CV_32F)
    noise = 1.4826 * float(np.median(np.abs(lap - np.median(lap)))) / np.sqrt(20.0)
    spread = float(np.percentile(img, 98) - np.percentile(img, 2))
    # window sizes: a doubling series from small dots (11 px) up to a few of the largest
    # possible grid cells, so that some window fits whatever size the dots have
    cell = np.sqrt(max_area / 0.8)
    blocks = []
    b = 11.0
    while b <= max(cell * 2.4, 11.0):
        blocks.append(int(b) | 1)
        b *= 2.0
    # light smoothing keeps small sharp dots; noisy images also get a stronger one, whose
    # residual noise is about noise / (2 sqrt(pi) sigma)
    sigmas = [0.8] + ([2.0] if noise > 1.5 else [])
    found: list[Blob] = []
    for sigma in sigmas:
        smooth = cv2.GaussianBlur(raw, (0, 0), sigma)
        residual = noise / (2.0 * np.sqrt(np.pi) * sigma)
        offsets = sorted(
            {max(1.5, 3.0 * residual), max(2.0, 0.06 * spread), max(3.0, 0.14 * spread)}
        )
        for block in blocks:
            if sigma > 1.0 and block < 21:
                continue
            local_mean = cv2.boxFilter(smooth, -1, (block, block), borderType=cv2.BORDER_REPLICATE)
            for off in offsets:
                binary = ((smooth < local_mean - off) * 255).astype(np.uint8)
                found.extend(_blobs_in(binary, min_area, max_area, (w, h)))
    return _merge(found)


def _blobs_in(
    binary: np.ndarray, min_area: float, max_area: float, size: tuple[int, int]
) -> list[Blob]:
    # CCOMP: every outer boundary is at the top level, even inside a hole of another region
    contours, hierarchy = cv2.findContours(binary, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    out = []
    w, h = size
    if hierarchy is None:
        return out
    for c, link in zip(contours, hierarchy[0]):
        if link[3] != -1 or len(c) < 6:
            continue
        area = cv2.contourArea(c)
        if area < min_area or area > max_area:
            continue
        (cx, cy), (a1, a2), ang = cv2.fitEllipse(c)
        major, minor = max(a1, a2), min(a1, a2)
        # a blob cut by the image border is no full dot
        reach = 0.5 * major - 2.0
        if cx - reach < 0 or cy - reach < 0 or cx + reach > w - 1 or cy + reach > h - 1:
            continue
        if minor < 2.0 or minor / max(major, 1e-9) < 0.2:
            continue
        ell_area = np.pi * major * minor / 4.0
        if ell_area <= 0 or not 0.8 < area / ell_area < 1.25:
            continue
        hull = cv2.convexHull(c)
        if area / max(cv2.contourArea(hull), 1e-9) < 0.9:
            continue
        m = cv2.moments(c)
        if m["m00"] <= 0:
            continue
        centre = np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])
        out.append(Blob(centre, float(area), (float(major), float(minor)), float(ang)))
    return out


def _merge(blobs: list[Blob]) -> list[Blob]:
    """Group blobs found at several thresholds; keep those found at least twice."""
    if not blobs:
        return []
    order = sorted(range(len(blobs)), key=lambda i: -blobs[i].area)
    cell = 8.0
    buckets: dict[tuple[int, int], list[int]] = {}
    groups: list[list[Blob]] = []
    heads: list[tuple[np.ndarray, float]] = []
    # the first (largest) blob bounds how far a group's head can be
    reach = 1 + int(0.5 * blobs[order[0]].axes[1] // cell)
    for i in order:
        b = blobs[i]
        bx, by = int(b.centre[0] // cell), int(b.centre[1] // cell)
        home = None
        for dx in range(-reach, reach + 1):
            for dy in range(-reach, reach + 1):
                for g in buckets.get((bx + dx, by + dy), ()):
                    c, r = heads[g]
                    if (b.centre[0] - c[0]) ** 2 + (b.centre[1] - c[1]) ** 2 < 0.25 * r * r:
                        home = g
                        break
                if home is not None:
                    break
            if home is not None:
                break
        if home is None:
            groups.append([b])
            heads.append((b.centre, b.axes[1]))
            buckets.setdefault((bx, by), []).append(len(groups) - 1)
        else:
            groups[home].append(b)
    merged = []
    for g in groups:
        if len(g) < 2:
            continue
        cs = np.array([b.centre for b in g])
        areas = np.array([b.area for b in g])
        mid = int(np.argsort(areas)[len(areas) // 2])
        merged.append(
            Blob(
                np.median(cs, axis=0),
                float(np.median(areas)),
                g[mid].axes,
                g[mid].angle_deg,
                len(g),
            )
        )
    return merged


# --------------------------------------------------------------------- grid ordering
_DISC_DETECTOR = None


def _disc_detector():
    global _DISC_DETECTOR
    if _DISC_DETECTOR is None:
        p = cv2.SimpleBlobDetector_Params()
        p.minThreshold, p.maxThreshold, p.thresholdStep = 100, 160, 30
        p.minRepeatability = 1
        p.filterByArea, p.minArea, p.maxArea = True, 20, 400
        p.filterByCircularity = False
        p.filterByInertia = False
        p.filterByConvexity = False
        p.filterByColor, p.blobColor = True, 0
        p.minDistBetweenBlobs = 2
        _DISC_DETECTOR = cv2.SimpleBlobDetector_create(p)
    return _DISC_DETECTOR


def order_grid(blobs: list[Blob], shape: tuple[int, int], pattern: PatternSpec) -> list[int] | None:
    """Indices of the blobs in OpenCV's grid order, or None when no full grid is found.

    The candidates are drawn as equal discs on a clean canvas whose scale puts neighbouring
    discs ~24 px apart, and OpenCV's grid finder orders them.
    """
    if len(blobs) < pattern.point_count:
        return None
    pts = np.array([b.centre for b in blobs], dtype=np.float64)
    # typical neighbour distance among the candidates
    d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    nn = np.min(d, axis=1)
    spacing = float(np.median(nn))
    if not np.isfinite(spacing) or spacing <= 0:
        return None
    scale = 24.0 / spacing
    h, w = shape
    cw, ch = int(w * scale) + 40, int(h * scale) + 40
    if cw * ch > 6000 * 6000:
        return None
    canvas = np.full((ch, cw), 255, np.uint8)
    for c, near in zip(pts, nn):
        r = 0.32 * min(24.0, near * scale)
        if r < 2.5:
            continue
        x, y = c * scale + 20
        cv2.circle(
            canvas,
            (int(round(x * 16)), int(round(y * 16))),
            int(round(r * 16)),
            0,
            -1,
            cv2.LINE_AA,
            4,
        )
    flags = (
        cv2.CALIB_CB_SYMMETRIC_GRID if pattern.kind == "circles" else cv2.CALIB_CB_ASYMMETRIC_GRID
    )
    detector = _disc_detector()
    ok, centres = cv2.findCirclesGrid(canvas, pattern.size, flags=flags, blobDetector=detector)
    if not ok:
        ok, centres = cv2.findCirclesGrid(
            canvas, pattern.size, flags=flags | cv2.CALIB_CB_CLUSTERING, blobDetector=detector
        )
    if not ok or centres is None:
        return None
    grid = (centres.reshape(-1, 2).astype(np.float64) - 20) / scale
    idx = []
    for g in grid:
        j = int(np.argmin(np.linalg.norm(pts - g, axis=1)))
        if np.linalg.norm(pts[j] - g) > 0.25 * spacing:
            return None
        idx.append(j)
    if len(set(idx)) != len(idx):
        return None
    return idx


# --------------------------------------------------------------------- sub-pixel centres
def _plane_fit(values: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    a = np.column_stack([xs, ys, np.ones_like(xs)])
    coef, *_ = np.linalg.lstsq(a, values, rcond=None)
    return coef


def ellipse_centre(
    grey_dark: np.ndarray,
    guess: np.ndarray,
    radius_px: float,
    limit_px: float,
    upsample: int = 4,
) -> np.ndarray | None:
    """Centre of the ellipse fitted to a dark blob's half-contrast contour, or None.

    `grey_dark`: image with the blob darker than its surroundings. `radius_px`: the blob's
    semi-major axis. `limit_px`: how far the window may reach before touching a neighbour.
    """
    h, w = grey_dark.shape
    half = int(np.ceil(min(max(radius_px * 1.9, radius_px + 3), limit_px)))
    x0, y0 = int(round(guess[0])) - half, int(round(guess[1])) - half
    x1, y1 = x0 + 2 * half + 1, y0 + 2 * half + 1
    if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
        return None
    win = grey_dark[y0:y1, x0:x1].astype(np.float32)
    yy, xx = np.mgrid[0 : win.shape[0], 0 : win.shape[1]].astype(np.float32)
    gx, gy = guess[0] - x0, guess[1] - y0
    rr = np.hypot(xx - gx, yy - gy)
    ring = rr > min(radius_px * 1.35, half - 1.0)
    if ring.sum() < 12:
        return None
    coef = _plane_fit(win[ring], xx[ring], yy[ring])
    level = win - (coef[0] * xx + coef[1] * yy + coef[2])  # background -> 0, blob negative
    inner = rr < max(radius_px * 0.4, 1.0)
    depth = float(np.median(level[inner])) if inner.any() else float(level.min())
    if depth >= -3.0:
        return None
    big = cv2.resize(level, None, fx=upsample, fy=upsample, interpolation=cv2.INTER_CUBIC)
    binary = (big < 0.5 * depth).astype(np.uint8)
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    target = np.array([(gx + 0.5) * upsample - 0.5, (gy + 0.5) * upsample - 0.5])
    best = None
    for c in contours:
        if len(c) < 8:
            continue
        if cv2.pointPolygonTest(c, (float(target[0]), float(target[1])), False) >= 0:
            best = c
            break
    if best is None:
        return None
    bx, by, bw, bh = cv2.boundingRect(best)
    if bx <= 0 or by <= 0 or bx + bw >= big.shape[1] or by + bh >= big.shape[0]:
        return None  # the blob runs out of the window: merged with a neighbour or clipped
    pts = best.reshape(-1, 2).astype(np.float32)
    try:
        (ex, ey), _, _ = cv2.fitEllipseDirect(pts)
    except cv2.error:
        return None
    cx = (ex + 0.5) / upsample - 0.5 + x0
    cy = (ey + 0.5) / upsample - 0.5 + y0
    if np.hypot(cx - guess[0], cy - guess[1]) > max(radius_px, 1.5):
        return None
    return np.array([cx, cy])


def weighted_centre(
    grey_dark: np.ndarray, guess: np.ndarray, radius_px: float, limit_px: float
) -> np.ndarray | None:
    """Centroid of a dark blob's depth below its (plane-fitted) background, or None.

    Unbiased for a blob that is symmetric about its centre (a circle seen face-on, as in a
    rectified view), however soft its edge; uses every pixel of the blob, so it is less noisy
    than a contour on small dots.
    """
    h, w = grey_dark.shape
    half = int(np.ceil(limit_px))
    c = np.asarray(guess, np.float64).copy()
    for _ in range(3):
        x0, y0 = int(round(c[0])) - half, int(round(c[1])) - half
        x1, y1 = x0 + 2 * half + 1, y0 + 2 * half + 1
        if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
            return None
        win = grey_dark[y0:y1, x0:x1].astype(np.float64)
        yy, xx = np.mgrid[0 : win.shape[0], 0 : win.shape[1]].astype(np.float64)
        rr = np.hypot(xx - (c[0] - x0), yy - (c[1] - y0))
        ring = (rr > min(radius_px * 1.35, half - 1.0)) & (rr <= half)
        if ring.sum() < 12:
            return None
        coef = _plane_fit(win[ring], xx[ring], yy[ring])
        depth = (coef[0] * xx + coef[1] * yy + coef[2]) - win  # blob positive
        inner = rr < max(radius_px * 0.4, 1.0)
        peak = float(np.median(depth[inner])) if inner.any() else float(depth.max())
        if peak <= 3.0:
            return None
        wts = np.clip(depth / peak, 0.0, 1.0)
        wts[rr > min(radius_px * 1.3, half)] = 0.0
        total = wts.sum()
        if total <= 0:
            return None
        new = np.array([(wts * xx).sum() / total + x0, (wts * yy).sum() / total + y0])
        if np.hypot(*(new - guess)) > max(radius_px, 1.5):
            return None
        if np.hypot(*(new - c)) < 1e-3:
            c = new
            break
        c = new
    return c


# --------------------------------------------------------------------- one view
@dataclass
class PatternFound:
    points: np.ndarray  # (N,2) float32 raw px in OpenCV order
    dark: bool = True  # circle grids: the dots were dark in the searched image
    radii_px: np.ndarray | None = None  # circle grids: semi-major axis per point
    ellipse_points: np.ndarray | None = None  # circle grids with ellipse=True: ellipse centres


MAX_SEARCH_SIDE_PX = 1280  # larger views are searched at this size, measured at full size


def find_circle_grid(
    grey: np.ndarray, pattern: PatternSpec, ellipse: bool, prefer_dark: bool = True
) -> PatternFound | None:
    scale = min(1.0, MAX_SEARCH_SIDE_PX / float(max(grey.shape)))
    work = grey
    if scale < 1.0:
        work = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    for dark in (prefer_dark, not prefer_dark):
        blobs = find_blobs(work, pattern, dark=dark)
        idx = order_grid(blobs, work.shape, pattern)
        if idx is None:
            continue
        chosen = [blobs[i] for i in idx]
        pts = (np.array([b.centre for b in chosen], dtype=np.float64) + 0.5) / scale - 0.5
        radii = np.array([b.axes[0] / 2.0 for b in chosen]) / scale
        img = grey if dark else 255 - grey
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
        np.fill_diagonal(d, np.inf)
        limits = 0.5 * d.min(axis=1) + radii * 0.3
        if scale < 1.0:
            # centroids measured again at full resolution
            for i, (p, r, lim) in enumerate(zip(pts.copy(), radii, limits)):
                c = weighted_centre(img, p, r, lim)
                if c is not None:
                    pts[i] = c
        refined = None
        if ellipse:
            refined = pts.copy()
            for i, (p, r, lim) in enumerate(zip(pts, radii, limits)):
                c = ellipse_centre(img, p, r, lim)
                if c is not None:
                    refined[i] = c
            refined = refined.astype(np.float32)
        return PatternFound(pts.astype(np.float32), dark, radii, refined)
    return None


def find_pattern(
    grey: np.ndarray, pattern: PatternSpec, ellipse: bool = False, prefer_dark: bool = True
) -> PatternFound | None:
    """The pattern's points in a preprocessed grey view, or None when it is not there.

    `prefer_dark`: circle grids, which polarity to try first (the other one follows).
    """
    if pattern.kind == "chessboard":
        pts = find_chessboard(grey, pattern)
        return None if pts is None else PatternFound(pts)
    return find_circle_grid(grey, pattern, ellipse, prefer_dark)
