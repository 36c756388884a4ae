"""The mat edges: located in the ground region and turned into absolute heading fixes.

* **Search band**: where the known mat edges should appear, given the pose (`edge_band_mask`).
* **Canny + probabilistic Hough** (dissertation eq. 28-30) give line segments
  (`detect_edge_segments`), which `measure_edges` maps to the top-down view: there a mat edge
  is a straight line along the set-up's forward axis, so one edge gives the absolute heading
  and the lateral position against the mat (`EdgeFix`).
* **Sub-pixel traces** (`trace_edges`): the edge located row by row near its prediction, fitted
  to a line on the ground; where both edges are traced, their vanishing point measures the
  camera's pitch (`vanishing_pitch`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from app.core.vo.features import Preset
from app.core.vo.geometry import ViewGeometry
from app.core.vo.robust import median


# ============================================================================ edges
def edge_band_mask(
    geometry: ViewGeometry,
    ground_h: np.ndarray,
    ground_row: int,
    reference_edges_x: list[float],
    heading_rad: float,
    x_m: float,
    band_m: float,
) -> np.ndarray | None:
    """Mask (ground rows only) of where the known mat edges should appear, +-band_m.

    Searching only there keeps the Hough transform cheap and keeps pavement joints and
    texture from posing as mat edges. None when no edge can be in view."""
    cam = geometry.camera
    w, h = cam.image_width, cam.image_height
    if h - ground_row < 8 or not reference_edges_x:
        return None
    probe = geometry.to_ground(
        geometry.undistort(np.array([[w / 2.0, h - 1.0], [w / 2.0, float(ground_row)]])), ground_h
    )
    if not np.all(np.isfinite(probe)):
        return None
    y_near = max(0.3, float(probe[0, 1]) - 2.0)
    y_far = min(60.0, float(probe[1, 1]) + 2.0)
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    if c < 0.5:
        return None
    hinv = np.linalg.inv(ground_h)
    ys = np.linspace(y_near, y_far, 4)
    mask = np.zeros((h - ground_row, w), np.uint8)
    drawn = False
    for ref in reference_edges_x:
        off = ref - x_m
        left = np.column_stack([(off - band_m + ys * s) / c, ys])
        right = np.column_stack([(off + band_m + ys * s) / c, ys])
        poly = np.concatenate([left, right[::-1]])
        img = geometry.apply(hinv, poly)
        if not np.all(np.isfinite(img)):
            continue
        if cam.has_distortion:
            img = cam.distort_points(img)
        img[:, 1] -= ground_row
        if img[:, 0].max() < 0 or img[:, 0].min() > w:
            continue
        pts = np.clip(img, -4 * w, 4 * w).round().astype(np.int32)
        cv2.fillPoly(mask, [pts], 255)
        drawn = True
    return mask if drawn else None


def detect_edge_segments(
    grey: np.ndarray, ground_row: int, preset: Preset, band_mask: np.ndarray | None = None
) -> np.ndarray:
    """Probabilistic-Hough line segments (M,4 raw px x1,y1,x2,y2) in the ground region.

    Nearly horizontal segments (roller marks, joints across the lane) are dropped; of the rest
    the longest `hough_max_lines` are kept (OpenCV returns them in no useful order). With a
    band mask only edge pixels inside it count."""
    h = grey.shape[0]
    if h - ground_row < 8:
        return np.zeros((0, 4), np.float32)
    roi = grey[ground_row:, :]
    edges = cv2.Canny(roi, preset.canny_low, preset.canny_high, L2gradient=False)
    if band_mask is not None:
        edges = cv2.bitwise_and(edges, band_mask)
    lines = cv2.HoughLinesP(
        edges,
        1.0,
        math.pi / 180.0,
        preset.hough_threshold,
        minLineLength=preset.hough_min_length,
        maxLineGap=preset.hough_max_gap,
    )
    if lines is None:
        return np.zeros((0, 4), np.float32)
    seg = lines.reshape(-1, 4).astype(np.float32)
    seg[:, 1] += ground_row
    seg[:, 3] += ground_row
    dx = seg[:, 2] - seg[:, 0]
    dy = seg[:, 3] - seg[:, 1]
    steep = np.abs(dy) > 0.25 * np.abs(dx)
    seg = seg[steep]
    length = np.hypot(dx[steep], dy[steep])
    order = np.argsort(-length)[: preset.hough_max_lines]
    return seg[order]


@dataclass
class EdgeFix:
    """Absolute measurement from one mat edge."""

    edge_x_m: float  # the reference edge's x in the set-up frame
    heading_rad: float  # measured heading
    camera_x_m: float  # measured lateral position of the camera foot point
    length_m: float  # ground length the measurement spans
    n_segments: int
    residual_m: float


def measure_edges(
    segments_raw: np.ndarray,
    geometry: ViewGeometry,
    ground_h: np.ndarray,
    heading_pred_rad: float,
    x_pred_m: float,
    reference_edges_x: list[float],
    max_range_m: float = 25.0,
    gate_m: float = 0.35,
    gate_rad: float = math.radians(4.0),
) -> list[EdgeFix]:
    """Match segments to the known mat edges in the top-down view; one fix per seen edge."""
    if not len(segments_raw) or not reference_edges_x:
        return []
    ends = geometry.undistort(segments_raw.reshape(-1, 2))
    g = geometry.to_ground(ends, ground_h).reshape(-1, 2, 2)
    ok = np.all(np.isfinite(g), axis=(1, 2)) & np.all(
        (g[:, :, 1] > 0.5) & (g[:, :, 1] < max_range_m), axis=1
    )
    g = g[ok]
    if not len(g):
        return []
    p, q = g[:, 0], g[:, 1]
    d = q - p
    length = np.hypot(d[:, 0], d[:, 1])
    # orient along +y, angle from the forward axis (= heading for an edge along world y)
    d = np.where((d[:, 1] < 0)[:, None], -d, d)
    ang = np.arctan2(d[:, 0], d[:, 1])
    mid = 0.5 * (p + q)
    # signed perpendicular offset of each segment's line from the camera foot point; for a
    # line along world y this is its world x minus the camera's x
    offset = mid[:, 0] * np.cos(ang) - mid[:, 1] * np.sin(ang)
    seg_world_x = x_pred_m + offset
    fixes = []
    for ref in reference_edges_x:
        sel = (np.abs(seg_world_x - ref) < gate_m) & (np.abs(ang - heading_pred_rad) < gate_rad)
        sel &= length > 0.3
        if np.count_nonzero(sel) == 0:
            continue
        pts = np.concatenate([p[sel], q[sel], mid[sel]])
        w = np.concatenate([length[sel]] * 3)
        # weighted least squares x = a + b y (the edge is near the forward axis)
        ys, xs = pts[:, 1], pts[:, 0]
        wy = w * (1.0 / (1.0 + (ys / 10.0) ** 2))  # far points are less precise
        sw = wy.sum()
        my, mx = (wy * ys).sum() / sw, (wy * xs).sum() / sw
        syy = (wy * (ys - my) ** 2).sum()
        if syy < 0.25 * sw:  # spans less than ~0.5 m along the road: angle too uncertain
            continue
        b = (wy * (ys - my) * (xs - mx)).sum() / syy
        a = mx - b * my
        res = float(np.sqrt((wy * (xs - (a + b * ys)) ** 2).sum() / sw))
        heading = math.atan(b)
        offset_m = a * math.cos(heading)
        span = float(np.ptp(ys))
        fixes.append(EdgeFix(ref, heading, ref - offset_m, span, int(np.count_nonzero(sel)), res))
    return fixes


# ============================================================================ sub-pixel edges
@dataclass
class EdgeTrace:
    """One mat edge located row by row near where it was predicted."""

    fix: EdgeFix | None
    line_raw: np.ndarray  # (4,) raw px x1,y1,x2,y2 of the fitted edge (for display), or empty
    points_und: np.ndarray | None = None  # (N,2) undistorted px of the points kept in the fit


def trace_edges(
    grey: np.ndarray,
    geometry: ViewGeometry,
    ground_h: np.ndarray,
    edges_x_m: list[float],
    heading_rad: float,
    x_m: float,
    y_range_m: tuple[float, float],
    search_m: float = 0.3,
    samples: int = 28,
    min_step: float = 6.0,
) -> list[EdgeTrace]:
    """Find mat edges to sub-pixel precision along their predicted image lines.

    The hot mat against the cold road is the strongest brightness step across the image rows
    near the predicted edge. Along ~30 rows it is located by the peak of the horizontal
    gradient (parabola through the three samples around the peak), the points go to the
    top-down view, and a robust straight-line fit x = a + b y gives the heading (atan b) and
    the camera's lateral offset from the edge, as in `measure_edges` but ~10x more precisely
    than Hough segments' end points. All edges are sampled in one pass (one projection, one
    image lookup), then fitted one by one; returns one trace per edge, in order."""
    n_edges = len(edges_x_m)
    empty = [EdgeTrace(None, np.zeros(0, np.float32)) for _ in range(n_edges)]
    cam = geometry.camera
    h, w = grey.shape
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    if c < 0.5 or not n_edges:
        return empty
    ys1 = np.linspace(y_range_m[0], y_range_m[1], samples)
    ys = np.tile(ys1, n_edges)
    which = np.repeat(np.arange(n_edges), samples)
    xs = (np.asarray(edges_x_m, np.float64)[which] - x_m + ys * s) / c
    und = geometry.apply(np.linalg.inv(ground_h), np.column_stack([xs, ys]))
    ok = np.isfinite(und).all(axis=1)
    und, ys, xs, which = und[ok], ys[ok], xs[ok], which[ok]
    if not len(und):
        return empty
    raw = cam.distort_points(und) if cam.has_distortion else und
    dist = np.hypot(np.hypot(xs, ys), geometry.height_m)
    half = np.clip(np.round(search_m * geometry.fx / dist), 3, 40).astype(int)
    # each edge's window is as wide as its own widest row needs
    hw_edge = np.zeros(n_edges, int)
    np.maximum.at(hw_edge, which, half)
    hw_row = hw_edge[which]
    hw = int(hw_edge.max())
    v = np.round(raw[:, 1]).astype(int)
    u0 = np.round(raw[:, 0]).astype(int)
    inside = (v >= 0) & (v < h) & (u0 - hw_row - 1 >= 0) & (u0 + hw_row + 1 < w)
    v, u0, half, hw_row, which = v[inside], u0[inside], half[inside], hw_row[inside], which[inside]
    raw = raw[inside]
    if len(v) < 8:
        return empty
    pts_raw, good = _gradient_peaks(grey, u0, v, half, hw_row, hw, min_step)
    which = which[good]
    if len(pts_raw) < 8:
        return empty
    pts_und = geometry.undistort(pts_raw)
    g = geometry.to_ground(pts_und, ground_h)
    fin = np.isfinite(g).all(axis=1)
    g, pts_raw, pts_und, which = g[fin], pts_raw[fin], pts_und[fin], which[fin]
    out = []
    for e in range(n_edges):
        sel = which == e
        out.append(
            _fit_edge(float(edges_x_m[e]), g[sel], pts_raw[sel], pts_und[sel], geometry.height_m)
            if np.count_nonzero(sel) >= 8
            else empty[e]
        )
    return out


def _gradient_peaks(
    grey: np.ndarray,
    u0: np.ndarray,
    v: np.ndarray,
    half: np.ndarray,
    hw_row: np.ndarray,
    hw: int,
    min_step: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel peaks of the horizontal gradient within each row's window around u0.

    Returns the peaks (raw px, only the good rows) and the mask of the good rows: a peak of
    at least `min_step` grey levels, not on the rim of the row's own window."""
    w = grey.shape[1]
    offs = np.arange(-hw - 1, hw + 2)
    cols = np.clip(u0[:, None] + offs[None, :], 0, w - 1)  # (outside a row's window: masked)
    prof = grey[v[:, None], cols].astype(np.float32)
    grad = np.abs(prof[:, 2:] - prof[:, :-2]) * 0.5  # central difference at offs[1:-1]
    centre = offs[1:-1]
    grad[np.abs(centre)[None, :] > half[:, None]] = 0.0
    rows = np.arange(len(v))
    k = np.argmax(grad, axis=1)
    peak = grad[rows, k]
    kk = np.clip(k, 1, grad.shape[1] - 2)
    g0 = grad[rows, kk - 1]
    g1 = grad[rows, kk]
    g2 = grad[rows, kk + 1]
    den = g0 - 2 * g1 + g2
    frac = np.where(np.abs(den) > 1e-6, 0.5 * (g0 - g2) / np.where(den == 0, 1, den), 0.0)
    frac = np.clip(frac, -0.5, 0.5)
    # a peak on the rim of the row's own window is no peak
    good = (peak >= min_step) & (np.abs(centre[k]) < hw_row)
    pts_raw = np.column_stack([u0 + centre[kk] + frac, v]).astype(np.float64)[good]
    return pts_raw, good


def _fit_edge(
    edge_x_m: float, g: np.ndarray, pts_raw: np.ndarray, pts_und: np.ndarray, height_m: float
) -> EdgeTrace:
    """Robust straight-line fit x = a + b y of one edge's ground points (see `trace_edges`)."""
    empty = EdgeTrace(None, np.zeros(0, np.float32))
    yy, xx = g[:, 1], g[:, 0]
    wgt = 1.0 / (yy * yy + height_m**2)  # lateral precision falls with distance
    keep = np.ones(len(g), bool)
    a = b = 0.0
    res = np.zeros(len(g))
    for _ in range(3):
        wk, yk, xk = wgt[keep], yy[keep], xx[keep]
        sw = wk.sum()
        my = (wk @ yk) / sw
        mx = (wk @ xk) / sw
        dy = yk - my
        wdy = wk * dy
        syy = wdy @ dy
        if syy <= 0:
            return empty
        b = (wdy @ (xk - mx)) / syy
        a = mx - b * my
        res = xx - (a + b * yy)
        sd = 1.4826 * float(median(np.abs(res[keep]))) + 0.003
        keep = np.abs(res) < 3.0 * sd
        if np.count_nonzero(keep) < 8:
            return empty
    yk = yy[keep]
    span = float(yk.max() - yk.min())
    if span < 2.0:
        return empty
    heading = math.atan(b)
    offset = a * math.cos(heading)
    rk = res[keep]
    rms = math.sqrt(float(rk @ rk) / len(rk))
    fix = EdgeFix(edge_x_m, heading, edge_x_m - offset, span, len(rk), rms)
    kp = pts_raw[keep]
    i0, i1 = int(np.argmax(kp[:, 1])), int(np.argmin(kp[:, 1]))
    line = np.array([kp[i0, 0], kp[i0, 1], kp[i1, 0], kp[i1, 1]], np.float32)
    return EdgeTrace(fix, line, pts_und[keep])


def vanishing_pitch(
    traces: list[EdgeTrace], geometry: ViewGeometry, point_sigma_px: float = 0.3
) -> tuple[float, float] | None:
    """The camera's pitch relative to the set-up from where the mat edges meet.

    Parallel lines on the road meet at a vanishing point on the horizon, whatever the
    camera's position; its elevation in the set-up's level frame is the camera's pitch away
    from the set-up (as the homography was made on these edges, it is 0 there). Unlike the
    frame-to-frame changes it does not add up errors. Each edge's traced points are fitted as
    u = a + b v (undistorted pixels); returns (pitch, standard error) in radians, or None
    without two usable edges."""
    fits = []
    for t in traces:
        p = t.points_und
        if p is None or len(p) < 8:
            continue
        v, u = p[:, 1], p[:, 0]
        vm = float(v.mean())
        dv = v - vm
        svv = float((dv * dv).sum())
        if svv < 100.0:  # the points must span rows
            continue
        b = float((dv * (u - u.mean())).sum()) / svv
        a = float(u.mean()) - b * vm
        fits.append((a, b, vm, svv, len(p)))
    if len(fits) < 2:
        return None
    (a1, b1, m1, s1, n1), (a2, b2, m2, s2, n2) = fits[0], fits[-1]
    if abs(b1 - b2) < 0.05:  # (nearly) parallel in the image: no usable meeting point
        return None
    v_vp = (a2 - a1) / (b1 - b2)
    u_vp = a1 + b1 * v_vp
    # error of the meeting row from each line's position error at the meeting row:
    # var(u at v) = s^2 (1/n + (v - vm)^2 / svv), moved along the row by 1 / |b1 - b2|
    var_u = point_sigma_px**2 * (
        1.0 / n1 + (v_vp - m1) ** 2 / s1 + 1.0 / n2 + (v_vp - m2) ** 2 / s2
    )
    sigma_v = math.sqrt(var_u) / abs(b1 - b2)
    az, el = geometry.azimuth_elevation(np.array([[u_vp, v_vp]]))
    if not (np.isfinite(az[0]) and np.isfinite(el[0])):
        return None
    return float(el[0] / math.cos(az[0])), sigma_v / geometry.fy
