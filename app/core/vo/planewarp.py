"""One view of the road warped onto another by the plane's motion, and matched there.

Two views of the same road patch from different places differ by more than a shift: the patch
grows or shrinks and shears with the perspective, and it passes through the lens's vignetting
and the gain's drift. Lucas-Kanade, which models a shift only, reads such pairs short (about
1 % on the simulator's roads over 0.6 m). Warped first by the ground plane's homography for the
motion already known, the patch is left only the error of that motion (tenths of a pixel) away
and keeps its shape; without its local mean (`high_pass`) the brightness changes fall out too.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from app.core.vo.geometry import ViewGeometry

HIGH_PASS_SIGMA_PX = 4.0  # the local mean taken off both images of a match
WARP_GRID_PX = 8  # the warp is computed every this many pixels, interpolated between
LK_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.002)


def high_pass(img: np.ndarray) -> np.ndarray:
    """The image less its local mean, re-centred on grey 128 (8-bit for Lucas-Kanade)."""
    f = img.astype(np.float32)
    hp = f - cv2.GaussianBlur(f, (0, 0), HIGH_PASS_SIGMA_PX) + 128.0
    return np.clip(hp, 0, 255).astype(np.uint8)


def rigid(g: np.ndarray, dh: float, d: np.ndarray) -> np.ndarray:
    """Ground points of one camera frame in another, g' = R(dh) g + d (N x 2)."""
    c, s = math.cos(dh), math.sin(dh)
    return np.column_stack([c * g[:, 0] - s * g[:, 1] + d[0], s * g[:, 0] + c * g[:, 1] + d[1]])


def inverse(dh: float, d: np.ndarray) -> tuple[float, np.ndarray]:
    """The motion (dh', d') that undoes g' = R(dh) g + d: g = R(dh') g' + d'."""
    c, s = math.cos(dh), math.sin(dh)
    return -dh, -np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def warp_box(
    geo: ViewGeometry,
    src_img: np.ndarray,
    h_src: np.ndarray,
    h_dst: np.ndarray,
    dh: float,
    d: np.ndarray,
    box: tuple[int, int, int, int],
    src_row0: int = 0,
) -> np.ndarray | None:
    """`src_img` as the destination view would see it over `box` (x0, y0, x1, y1 of the
    destination image), for ground points related by g_src = R(dh) g_dst + d (each view's
    camera ground frame, through its homography). `src_img` may be the rows from `src_row0`
    down of its view. None when the box reaches past the horizon of either view."""
    x0, y0, x1, y1 = box
    bw, bh = x1 - x0, y1 - y0
    if bw < 2 or bh < 2:
        return None
    # the warp is smooth (a plane's homography through the lens): computed on a coarse grid
    # and interpolated (cv2.resize samples node k at (k + 0.5) * size / n - 0.5)
    nx = max(2, -(-bw // WARP_GRID_PX) + 1)
    ny = max(2, -(-bh // WARP_GRID_PX) + 1)
    gx = x0 + (np.arange(nx) + 0.5) * (bw / nx) - 0.5
    gy = y0 + (np.arange(ny) + 0.5) * (bh / ny) - 0.5
    nodes = np.column_stack([np.tile(gx, ny), np.repeat(gy, nx)])
    g_dst = geo.to_ground(geo.undistort(nodes), h_dst)
    if not np.all(np.isfinite(g_dst)):
        return None
    src = geo.camera.distort_points(geo.to_image(rigid(g_dst, dh, d), h_src))
    if not np.all(np.isfinite(src)):
        return None
    src[:, 1] -= src_row0
    coarse = src.astype(np.float32).reshape(ny, nx, 2)
    maps = cv2.resize(coarse, (bw, bh), interpolation=cv2.INTER_LINEAR)
    return cv2.remap(src_img, maps, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def feature_box(
    px: np.ndarray, width: int, height: int, window: int
) -> tuple[int, int, int, int] | None:
    """The box around `px` with room for their windows and the high-pass's reach."""
    margin = window + 2 + int(math.ceil(3.0 * HIGH_PASS_SIGMA_PX))
    x0 = max(0, int(math.floor(float(px[:, 0].min()))) - margin)
    y0 = max(0, int(math.floor(float(px[:, 1].min()))) - margin)
    x1 = min(width, int(math.ceil(float(px[:, 0].max()))) + margin + 1)
    y1 = min(height, int(math.ceil(float(px[:, 1].max()))) + margin + 1)
    if x1 - x0 < window or y1 - y0 < window:
        return None
    return x0, y0, x1, y1


def match(
    template_img: np.ndarray,
    target_img: np.ndarray,
    template_px: np.ndarray,
    start_px: np.ndarray,
    window: int,
    levels: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Lucas-Kanade of the features at `template_px` of `template_img` into `target_img` (the
    same size), starting at `start_px`, both images high-passed, over `levels` pyramid
    levels: (found px, status)."""
    found, st, _ = cv2.calcOpticalFlowPyrLK(
        high_pass(template_img),
        high_pass(target_img),
        np.asarray(template_px, np.float32).reshape(-1, 1, 2),
        np.asarray(start_px, np.float32).reshape(-1, 1, 2).copy(),
        winSize=(window, window),
        maxLevel=levels,
        criteria=LK_CRITERIA,
        flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
    )
    return found.reshape(-1, 2).astype(np.float64), st.ravel()


def match_in_box(
    template_img: np.ndarray,
    target_box_img: np.ndarray,
    box: tuple[int, int, int, int],
    px: np.ndarray,
    window: int,
    levels: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """`match` of the features at `px` (full-image coordinates) of `template_img` into
    `target_box_img` (the box's contents of the other view, warped), starting where they
    are: (found px in full-image coordinates, status)."""
    x0, y0, x1, y1 = box
    origin = np.array([x0, y0], np.float64)
    start = px - origin
    found, st = match(template_img[y0:y1, x0:x1], target_box_img, start, start, window, levels)
    return found + origin, st
