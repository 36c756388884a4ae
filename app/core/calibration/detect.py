"""Finding the calibration pattern in one view.

Chessboards: OpenCV's sector-based detector (`findChessboardCornersSB`, accurate sub-pixel
corners), falling back to the classic detector plus `cornerSubPix`.

Circle grids, built for blurry, vignetted, unevenly heated thermal boards, with no blob sizes or
thresholds to tune by hand (after the idea of Discocal's detector, in our own code):
1. Impulse pixels (hot, dead) are replaced by their 3x3 median (`centres.despeckle`).
2. Candidate blobs come from local (adaptive) thresholds at many window sizes and offsets: the
   window sizes double from 11 px up to a few of the largest grid cells that fit the image, the
   offsets follow the measured noise and contrast; windows of 80 px and more work on a half-size
   image. A candidate must look like an ellipse (its area close to that of its fitted ellipse,
   nearly convex), must not be cut by the image border, and must be found at two or more
   thresholds. Dots from about 4 px to a quarter of the image across are found.
3. The grid is found and ordered among the candidates from neighbour geometry alone
   (`order.find_grid`: lattice growth, matching to the board, orientation).
4. Each dot's centre is its coverage centroid (`centres.measure_centroids`): the centroid of the
   dot's region, unbiased by blur, vignetting and uneven heating; its area and blur are kept.
Dots may be dark on bright or bright on dark: the requested polarity is tried first, then the
other one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from app.core.calibration.centres import despeckle, measure_centroids
from app.core.calibration.order import GridProblem, find_grid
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
    assert corners is not None
    return np.asarray(corners).reshape(-1, 2).astype(np.float32)


# --------------------------------------------------------------------- circle candidates
def _area_limits(shape: tuple[int, int], pattern: PatternSpec) -> tuple[float, float]:
    h, w = shape
    cells: float = max((pattern.cols - 1) * (pattern.rows - 1), 1)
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
        half = cv2.pyrDown(smooth) if min(h, w) >= 64 else None
        residual = noise / (2.0 * np.sqrt(np.pi) * sigma)
        offsets = sorted(
            {max(1.5, 3.0 * residual), max(2.0, 0.06 * spread), max(3.0, 0.14 * spread)}
        )
        for block in blocks:
            if sigma > 1.0 and block < 21:
                continue
            if block >= 80 and half is not None:
                # windows this large only matter for large dots: search those at half size
                hb = (block // 2) | 1
                local_mean = cv2.boxFilter(half, -1, (hb, hb), borderType=cv2.BORDER_REPLICATE)
                hh, hw = half.shape
                for off in offsets:
                    binary = ((half < local_mean - off) * 255).astype(np.uint8)
                    for blob in _blobs_in(binary, max(min_area / 4, 12.0), max_area / 4, (hw, hh)):
                        found.append(
                            Blob(
                                blob.centre * 2.0 + 0.5,
                                blob.area * 4.0,
                                (blob.axes[0] * 2.0, blob.axes[1] * 2.0),
                                blob.angle_deg,
                            )
                        )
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
        if a2 > a1:  # the angle is that of the first axis: make it the major one's
            ang = ang + 90.0
        # a blob cut by the image border is no full dot; one that only grazes it (its ellipse
        # reaches less than a pixel beyond, few of its rim points on the border) is
        bx, by, bw, bh = cv2.boundingRect(c)
        if bx <= 0 or by <= 0 or bx + bw >= w or by + bh >= h:
            t = np.radians(ang)
            hx = np.hypot(0.5 * major * np.cos(t), 0.5 * minor * np.sin(t))
            hy = np.hypot(0.5 * major * np.sin(t), 0.5 * minor * np.cos(t))
            rim = c.reshape(-1, 2)
            on_border = np.count_nonzero(
                (rim[:, 0] <= 0) | (rim[:, 1] <= 0) | (rim[:, 0] >= w - 1) | (rim[:, 1] >= h - 1)
            )
            if (
                cx - hx < -1.0
                or cy - hy < -1.0
                or cx + hx > w
                or cy + hy > h
                or on_border > 0.1 * len(rim)
            ):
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
    for group in groups:
        if len(group) < 2:
            continue
        cs = np.array([b.centre for b in group])
        areas = np.array([b.area for b in group])
        mid = int(np.argsort(areas)[len(areas) // 2])
        merged.append(
            Blob(
                np.median(cs, axis=0),
                float(np.median(areas)),
                group[mid].axes,
                group[mid].angle_deg,
                len(group),
            )
        )
    return merged


# --------------------------------------------------------------------- one view
@dataclass
class PatternFound:
    points: np.ndarray  # (N,2) float32 raw px in board order
    dark: bool = True  # circle grids: the dots were dark in the searched image
    radii_px: np.ndarray | None = None  # circle grids: semi-major axis per point
    ellipse_points: np.ndarray | None = None  # unused (kept for old callers): None
    areas_px: np.ndarray | None = None  # circle grids: measured area of each dot's region
    alternatives: list[np.ndarray] = field(default_factory=list)  # other board orders (points)
    ambiguous: bool = False  # the board's orientation cannot be told from this view alone
    note: str = ""
    blur_px: float = float("nan")  # circle grids: median edge blur (Gaussian sigma) of the dots


class GridNotFound(Exception):
    """No full grid in a view; the message says what was seen instead."""


MAX_SEARCH_SIDE_PX = 1280  # larger views are searched at this size, measured at full size


def _grid_in(work: np.ndarray, pattern: PatternSpec, dark: bool):
    blobs = find_blobs(work, pattern, dark=dark)
    if len(blobs) < pattern.point_count:
        return blobs, None
    pts = np.array([b.centre for b in blobs], dtype=np.float64)
    sizes = np.array([b.axes[0] for b in blobs], dtype=np.float64)
    return blobs, find_grid(pts, sizes, pattern)


def find_circle_grid(
    grey: np.ndarray, pattern: PatternSpec, ellipse: bool = False, prefer_dark: bool = True
) -> PatternFound | None:
    """The grid's dots in board order with sub-pixel centroids, or None.

    Raises GridNotFound with the reason when the grid is not there (too few dots, a grid of
    another size); `ellipse` is accepted for old callers and ignored (see solve.py's centre
    methods).
    """
    grey = despeckle(grey)
    scale = min(1.0, MAX_SEARCH_SIDE_PX / float(max(grey.shape)))
    work = grey
    if scale < 1.0:
        work = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    most = 0
    problem = ""
    for dark in (prefer_dark, not prefer_dark):
        try:
            blobs, match = _grid_in(work, pattern, dark)
        except GridProblem as exc:
            problem = str(exc)
            continue
        most = max(most, len(blobs))
        if match is None:
            continue
        chosen = [blobs[i] for i in match.order]
        rough = (np.array([b.centre for b in chosen], dtype=np.float64) + 0.5) / scale - 0.5
        axes = np.array([b.axes for b in chosen], dtype=np.float64) / scale
        angles = np.array([b.angle_deg for b in chosen], dtype=np.float64)
        img = grey if dark else 255 - grey
        pts, areas, blur, ok = measure_centroids(img, rough, axes, angles, follow_blur=True)
        # the other orders of the same dots (board symmetries), as point arrays
        pos = {int(j): i for i, j in enumerate(match.order)}
        alternatives = [pts[[pos[int(j)] for j in alt]] for alt in match.alternatives]
        return PatternFound(
            pts.astype(np.float32),
            dark,
            axes[:, 0] / 2.0,
            None,
            areas,
            [a.astype(np.float32) for a in alternatives],
            match.ambiguous,
            match.note,
            float(np.nanmedian(blur)) if np.isfinite(blur).any() else float("nan"),
        )
    if problem:
        raise GridNotFound(problem)
    raise GridNotFound(
        f"at most {most} dot-like blobs were found and no {pattern.cols}x{pattern.rows} grid "
        "among them (is every circle inside the image?)"
    )


def find_pattern(
    grey: np.ndarray, pattern: PatternSpec, ellipse: bool = False, prefer_dark: bool = True
) -> PatternFound | None:
    """The pattern's points in a preprocessed grey view, or None when it is not there.

    `prefer_dark`: circle grids, which polarity to try first (the other one follows).
    """
    if pattern.kind == "chessboard":
        pts = find_chessboard(grey, pattern)
        return None if pts is None else PatternFound(pts)
    try:
        return find_circle_grid(grey, pattern, ellipse, prefer_dark)
    except GridNotFound:
        return None
