"""The top-down (bird's-eye) view of the road and snapping picks onto the mat edges."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from app.core.camera import CameraModel
from app.core.ground.build import _as_points
from app.core.ground.inputs import PickInputs
from app.core.ground.plane import GroundPlane, GroundPlaneError


# ============================================================================ top-down view
@dataclass(frozen=True)
class TopDownView:
    """A bird's-eye image of the road: column = x, row 0 = the farthest y (forward is up)."""

    image: np.ndarray  # HxW (or HxWx3) like the source image
    x_min_m: float
    y_max_m: float
    px_per_m: float

    def to_view(self, ground_m: np.ndarray) -> np.ndarray:
        """Ground metres (N,2) -> view pixel coordinates (N,2)."""
        g = np.asarray(ground_m, dtype=np.float64).reshape(-1, 2)
        return np.column_stack(
            [(g[:, 0] - self.x_min_m) * self.px_per_m, (self.y_max_m - g[:, 1]) * self.px_per_m]
        )


def view_extent(plane: GroundPlane, margin_m: float = 1.5) -> tuple[float, float, float, float]:
    """A sensible area for the top-down view: (x_min, x_max, y_min, y_max) metres.

    Lateral: the picked lane plus a margin (or +-4 m); forward: from the road at the bottom of
    the image to a bit past the far picks, at most to where the ground region starts.
    """
    h = plane.image_height
    inp = plane.inputs
    bottom = plane.to_ground(np.array([[plane.centre_column, h - 1.0]]))[0]
    top = plane.to_ground(np.array([[plane.centre_column, float(plane.ground_row)]]))[0]
    y_min = float(bottom[1]) if np.isfinite(bottom[1]) else 0.0
    y_top = float(top[1]) if np.isfinite(top[1]) else y_min + 20.0
    if isinstance(inp, PickInputs):
        lane, d1 = float(inp.lane_width_m), float(inp.d1_m)
        d2, d3 = float(inp.d2_m), float(inp.d3_m)
        x_min, x_max = -d1 - margin_m, lane - d1 + margin_m
        y_max = max(d2 + d3 + margin_m, y_top)
        y_min = min(y_min, d2 - margin_m)
    else:
        x_min, x_max = -4.0, 4.0
        y_max = y_top
    y_max = min(y_max, y_min + 60.0)
    return x_min, x_max, max(0.0, y_min), max(y_max, y_min + 1.0)


def top_down_view(
    plane: GroundPlane,
    undistorted_image: np.ndarray,
    extent: tuple[float, float, float, float] | None = None,
    px_per_m: float | None = None,
    max_size_px: int = 480,
) -> TopDownView:
    """Warp an (undistorted) frame onto the ground: the result has square metres."""
    x_min, x_max, y_min, y_max = extent or view_extent(plane)
    if px_per_m is None:
        px_per_m = max_size_px / max(x_max - x_min, y_max - y_min)
    width = max(1, int(round((x_max - x_min) * px_per_m)))
    height = max(1, int(round((y_max - y_min) * px_per_m)))
    ground_to_view = np.array(
        [[px_per_m, 0.0, -x_min * px_per_m], [0.0, -px_per_m, y_max * px_per_m], [0.0, 0.0, 1.0]]
    )
    m = ground_to_view @ plane.homography
    img = np.ascontiguousarray(undistorted_image)
    # every view pixel is a road point ahead of the foot point (y >= 0), so its source pixel
    # is below the horizon: nothing wraps round from behind the camera
    warped = cv2.warpPerspective(
        img, m, (width, height), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
    )
    return TopDownView(warped, float(x_min), float(y_max), float(px_per_m))


# ============================================================================ edge snapping
def _sample_bilinear(image: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Image values at sub-pixel points (N,2) (u, v); NaN outside."""
    img = image.astype(np.float32)
    mx = pts[:, 0].astype(np.float32).reshape(-1, 1)
    my = pts[:, 1].astype(np.float32).reshape(-1, 1)
    out = cv2.remap(
        img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan
    )
    return out.ravel().astype(np.float64)


def _edge_offsets(
    image: np.ndarray, a: np.ndarray, b: np.ndarray, radius_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Perpendicular offsets of the strongest brightness step along the segment a-b.

    Returns (t along the segment 0..1, offset px along the normal, step strength).
    """
    length = float(np.hypot(*(b - a)))
    d = (b - a) / length
    n = np.array([-d[1], d[0]])
    ts = np.linspace(0.0, 1.0, max(8, int(length / 1.5)))
    offsets = np.arange(-radius_px, radius_px + 1e-9, 0.25)
    centres = a[None, :] + ts[:, None] * (b - a)[None, :]
    pts = centres[:, None, :] + offsets[None, :, None] * n[None, None, :]
    prof = _sample_bilinear(image, pts.reshape(-1, 2)).reshape(len(ts), len(offsets))
    inside = np.all(np.isfinite(prof), axis=1)  # the whole profile lies in the image
    prof = np.where(np.isfinite(prof), prof, 0.0)
    prof = cv2.GaussianBlur(prof, (0, 0), sigmaX=1.5, sigmaY=0.01)
    grad = np.gradient(prof, axis=1)
    # an edge has one polarity (the mat brighter or darker than the shoulder) all along
    if inside.any():
        mean_grad = grad[inside].mean(axis=0)
        if mean_grad[np.argmax(np.abs(mean_grad))] < 0:
            grad = -grad
    best = np.argmax(grad, axis=1)
    strength = grad[np.arange(len(ts)), best]
    # sub-sample peak by a parabola through the neighbours
    off = offsets[best].astype(np.float64)
    inner = (best > 0) & (best < len(offsets) - 1)
    idx = np.arange(len(ts))[inner]
    g0, g1, g2 = grad[idx, best[inner] - 1], grad[idx, best[inner]], grad[idx, best[inner] + 1]
    denom = g0 - 2 * g1 + g2
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(np.abs(denom) > 1e-9, 0.5 * (g0 - g2) / denom, 0.0)
    off[inner] += np.clip(shift, -0.5, 0.5) * 0.25
    off[~inner | ~inside] = np.nan  # at the window's border, or outside the image: not found
    return ts, off, strength


def snap_picks_to_edges(
    camera: CameraModel, image: np.ndarray, points_px: Any, radius_px: float = 4.0
) -> np.ndarray:
    """Move the picks sideways onto the two mat edges, keeping their positions along them.

    The left edge runs through NL and FL, the right edge through NR and FR. In the undistorted
    frame each edge is a straight line: the strongest brightness step across it is found at
    points all along the picked segment (sub-pixel), a line is fitted robustly, and each pick
    moves perpendicular onto it. Returns the new RAW picks; GroundPlaneError when an edge is
    not clear enough near the picks (then keep placing them by hand).
    """
    raw = _as_points(points_px)
    grey = np.asarray(image)
    if grey.ndim == 3:
        grey = cv2.cvtColor(grey, cv2.COLOR_BGR2GRAY)
    h, w = grey.shape[:2]
    if (w, h) != camera.image_size:
        raise GroundPlaneError(
            f"The frame is {w}x{h} pixels but the calibration is for "
            f"{camera.image_width}x{camera.image_height}."
        )
    und_img = camera.undistort_image(grey) if camera.has_distortion else grey
    und = camera.undistort_points(raw)
    new = und.copy()
    for near, far, name in ((0, 3, "left (NL-FL)"), (1, 2, "right (NR-FR)")):
        a, b = und[near], und[far]
        if np.hypot(*(b - a)) < 8:
            raise GroundPlaneError(f"The {name} picks are too close together to find the edge.")
        ts, off, strength = _edge_offsets(und_img, a, b, radius_px)
        ok = np.isfinite(off) & np.isfinite(strength)
        if ok.sum() >= 3:
            noise = np.nanmedian(strength[ok])
            ok &= strength > 0.3 * noise
        if ok.sum() < max(5, len(ts) // 3):
            raise GroundPlaneError(
                f"No clear mat edge found along the {name} picks. Place those picks on the edge "
                "by hand (use the magnifier)."
            )
        # robust line offset(t) = c0 + c1 t: least squares, then drop outliers and refit
        tt, oo = ts[ok], off[ok]
        for _ in range(3):
            coef = np.polyfit(tt, oo, 1)
            res = oo - np.polyval(coef, tt)
            mad = np.median(np.abs(res)) * 1.4826 + 0.05
            keep = np.abs(res) < 3 * mad
            if keep.all() or keep.sum() < 5:
                break
            tt, oo = tt[keep], oo[keep]
        scatter = float(np.median(np.abs(oo - np.polyval(coef, tt))) * 1.4826)
        if scatter > 0.75 or float(np.median(strength[ok])) < 0.25:
            raise GroundPlaneError(
                f"The mat edge along the {name} picks is not clear enough to snap to (the "
                "brightness step is weak or scattered). Place those picks by hand."
            )
        length = float(np.hypot(*(b - a)))
        d = (b - a) / length
        n = np.array([-d[1], d[0]])
        new[near] = a + n * np.polyval(coef, 0.0)
        new[far] = b + n * np.polyval(coef, 1.0)
    return camera.distort_points(new) if camera.has_distortion else new
