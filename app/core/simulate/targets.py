"""Synthetic calibration views with known intrinsics, for tests and the calibration benchmark.

A heated calibration board seen by a thermal camera: warm dots (or squares) on a cooler board in
front of a cool background, with the blur of heat spreading on the board, the lens blur, the
camera's vignetting, uneven heating across the board, sensor noise and radial lens distortion.
Everything is rendered from the exact projective model, so the true image position of every
pattern point and the true camera matrix are known.

Rendering: the board is drawn as a texture in board millimetres, warped with the pinhole
homography K [r1 r2 t] into an ideal (undistorted) image at twice the resolution, then resampled
into the distorted raw image (each raw pixel looks up its undistorted position) and averaged down.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import cv2
import numpy as np

from app.core.calibration.patterns import PatternSpec


@dataclass(frozen=True)
class TargetScene:
    """How the synthetic camera and board look."""

    image_width: int = 640
    image_height: int = 480
    fx: float = 560.0
    fy: float = 556.0
    cx: float = 326.0
    cy: float = 236.0
    distortion: tuple[float, ...] = (-0.28, 0.11, 0.0006, -0.0004, 0.0)
    dot_radius_frac: float = 0.32  # dot radius / spacing_mm
    heat_blur_mm_frac: float = 0.10  # heat spread on the board, as a fraction of the spacing
    optical_blur_px: float = 1.2
    noise_sigma: float = 3.0  # grey levels
    vignetting: float = 0.35  # brightness lost at the image corners
    gradient: float = 0.35  # uneven heating: relative contrast change across the board
    board_level: float = 95.0
    dot_level: float = 205.0
    background_level: float = 40.0
    dark_dots: bool = False  # True: the dots are colder (darker) than the board
    hot_pixels: int = 0  # stuck pixels: half of them white (hot), half black (dead)
    jpeg_quality: int = 0  # 0: lossless; otherwise the views go through JPEG at this quality
    seed: int = 0

    @property
    def camera_matrix(self) -> np.ndarray:
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64
        )

    @property
    def distortion_coefficients(self) -> np.ndarray:
        return np.asarray(self.distortion, dtype=np.float64).reshape(1, -1)


@dataclass
class SyntheticViews:
    images: list[np.ndarray]
    names: list[str]
    true_points: list[np.ndarray]  # (N,2) raw pixels of the pattern points
    rvecs: list[np.ndarray]
    tvecs: list[np.ndarray]
    scene: TargetScene
    pattern: PatternSpec
    extra: dict = field(default_factory=dict)

    @property
    def camera_matrix(self) -> np.ndarray:
        return self.scene.camera_matrix

    @property
    def distortion_coefficients(self) -> np.ndarray:
        return self.scene.distortion_coefficients


def dot_radius_mm(pattern: PatternSpec, scene: TargetScene) -> float:
    """The radius of the rendered dots on the board."""
    return float(scene.dot_radius_frac * pattern.spacing_mm)


def _board_extent(pattern: PatternSpec) -> tuple[float, float, float, float]:
    obj = pattern.object_points()
    margin = pattern.spacing_mm * 1.2
    return (
        float(obj[:, 0].min() - margin),
        float(obj[:, 1].min() - margin),
        float(obj[:, 0].max() + margin),
        float(obj[:, 1].max() + margin),
    )


def _board_texture(
    pattern: PatternSpec, scene: TargetScene, px_per_mm: float
) -> tuple[np.ndarray, np.ndarray]:
    """Board texture (float32) in board mm, and the matrix texture px -> board mm."""
    x0, y0, x1, y1 = _board_extent(pattern)
    w = int(np.ceil((x1 - x0) * px_per_mm))
    h = int(np.ceil((y1 - y0) * px_per_mm))
    tex = np.full((h, w), scene.board_level, np.float32)
    # uneven heating: the dots' contrast falls off from one corner of the board to the other
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    ramp = 1.0 - scene.gradient * (0.6 * xx / max(w - 1, 1) + 0.4 * yy / max(h - 1, 1))
    if pattern.kind == "chessboard":
        s = pattern.spacing_mm
        bx = np.floor(((xx + 0.5) / px_per_mm + x0) / s).astype(int)
        by = np.floor(((yy + 0.5) / px_per_mm + y0) / s).astype(int)
        inside = (bx >= -1) & (bx <= pattern.cols - 1) & (by >= -1) & (by <= pattern.rows - 1)
        hot = ((bx + by) % 2 == 0) & inside
        tex = np.where(hot, scene.board_level + (scene.dot_level - scene.board_level) * ramp, tex)
    else:
        r = dot_radius_mm(pattern, scene) * px_per_mm
        dots = np.zeros((h, w), np.uint8)
        shift = 4
        for x, y in pattern.object_points()[:, :2]:
            c = ((x - x0) * px_per_mm - 0.5, (y - y0) * px_per_mm - 0.5)
            cv2.circle(
                dots,
                (int(round(c[0] * (1 << shift))), int(round(c[1] * (1 << shift)))),
                int(round(r * (1 << shift))),
                255,
                -1,
                cv2.LINE_AA,
                shift,
            )
        alpha = dots.astype(np.float32) / 255.0
        contrast = scene.dot_level - scene.board_level
        tex = tex + alpha * (-contrast if scene.dark_dots else contrast) * ramp
    blur_px = scene.heat_blur_mm_frac * pattern.spacing_mm * px_per_mm
    if blur_px > 0.3:
        tex = np.asarray(cv2.GaussianBlur(tex, (0, 0), blur_px), np.float32)
    # texture pixel (i, j) centre -> board mm
    tex_to_mm = np.array(
        [
            [1.0 / px_per_mm, 0.0, x0 + 0.5 / px_per_mm],
            [0.0, 1.0 / px_per_mm, y0 + 0.5 / px_per_mm],
            [0, 0, 1],
        ]
    )
    return tex, tex_to_mm


def _raw_to_ideal_map(scene: TargetScene, scale: int) -> tuple[np.ndarray, np.ndarray]:
    """For each raw pixel at `scale` times the resolution, its ideal pinhole position."""
    key = (scene.image_width, scene.image_height, scene.fx, scene.fy, scene.cx, scene.cy)
    return _ideal_map(*key, tuple(scene.distortion), scale)


@functools.lru_cache(maxsize=4)
def _ideal_map(
    width: int,
    height: int,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    distortion: tuple[float, ...],
    scale: int,
) -> tuple[np.ndarray, np.ndarray]:
    # cached: one camera renders many views (the arrays are only read)
    w, h = width * scale, height * scale
    k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    k[:2, :] *= scale
    k[0, 2] += (scale - 1) / 2.0  # pixel centres: (u + 0.5) * s - 0.5
    k[1, 2] += (scale - 1) / 2.0
    grid = np.stack(np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)), -1)
    xd = (grid[..., 0] - k[0, 2]) / k[0, 0]
    yd = (grid[..., 1] - k[1, 2]) / k[1, 1]
    x, y = _undistort_normalised(xd, yd, distortion)
    ideal = np.stack([x * k[0, 0] + k[0, 2], y * k[1, 1] + k[1, 2]], -1).astype(np.float32)
    return ideal[..., 0], ideal[..., 1]


def _undistort_normalised(
    xd: np.ndarray, yd: np.ndarray, distortion: tuple[float, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Ideal normalised coordinates of distorted ones, by Newton's method on OpenCV's model.

    (OpenCV's own fixed-point undistortion does not converge near the corners of a strongly
    distorted lens, k1 = -0.45, and would render those corners wrongly.)
    """
    d = list(distortion) + [0.0] * 5
    k1, k2, p1, p2, k3 = d[:5]
    x, y = xd.copy(), yd.copy()
    for _ in range(30):
        r2 = x * x + y * y
        rad = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        g = 2 * k1 + r2 * (4 * k2 + 6 * k3 * r2)
        fx = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) - xd
        fy = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y - yd
        a = rad + g * x * x + 2 * p1 * y + 6 * p2 * x
        b = g * x * y + 2 * p1 * x + 2 * p2 * y
        c = g * x * y + 2 * p1 * x + 2 * p2 * y
        e = rad + g * y * y + 6 * p1 * y + 2 * p2 * x
        det = a * e - b * c
        det = np.where(np.abs(det) < 1e-9, 1e-9, det)
        dx = (e * fx - b * fy) / det
        dy = (a * fy - c * fx) / det
        x -= dx
        y -= dy
        if float(np.max(np.abs(dx)) + np.max(np.abs(dy))) < 1e-12:
            break
    return x, y


def random_poses(
    pattern: PatternSpec,
    scene: TargetScene,
    count: int,
    seed: int = 0,
    width_frac: tuple[float, float] = (0.45, 0.8),
    max_tilt_deg: float = 42.0,
    cut_board: bool = False,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Varied board poses (tilts up to `max_tilt_deg`, spread over the image) that keep the whole
    pattern inside the image with a margin.

    `width_frac`: the range of the board's apparent width as a fraction of the image width.
    `cut_board`: only every dot (not the board's edge) has to be inside the image, so close-up
    views may cut the board off at the image border."""
    rng = np.random.default_rng(seed)
    obj = pattern.object_points().astype(np.float64)
    centre = obj.mean(axis=0)
    size_mm = float(np.ptp(obj[:, 0]) + 2 * pattern.spacing_mm)
    k = scene.camera_matrix
    dist = scene.distortion_coefficients
    w, h = scene.image_width, scene.image_height
    poses: list[tuple[np.ndarray, np.ndarray]] = []
    attempts = 0
    while len(poses) < count and attempts < count * 400:
        attempts += 1
        i = len(poses)
        # the board's apparent width: 45-80 % of the image width
        frac = rng.uniform(*width_frac)
        z = scene.fx * size_mm / (frac * w)
        tilt = (
            np.radians(rng.uniform(10, max_tilt_deg)) if i % 5 else np.radians(rng.uniform(0, 12))
        )
        axis_angle = rng.uniform(0, 2 * np.pi)
        roll = np.radians(rng.uniform(-25, 25))
        r_tilt = cv2.Rodrigues(np.array([np.cos(axis_angle), np.sin(axis_angle), 0.0]) * tilt)[0]
        r_roll = cv2.Rodrigues(np.array([0.0, 0.0, roll]))[0]
        rot = r_tilt @ r_roll
        # aim the board centre at a spread of image positions
        u = rng.uniform(0.3, 0.7) * w if i % 3 == 0 else rng.uniform(0.2, 0.8) * w
        v = rng.uniform(0.25, 0.75) * h
        ray = np.linalg.inv(k) @ np.array([u, v, 1.0])
        t_centre = ray / ray[2] * z
        tvec = t_centre - rot @ centre
        rvec = cv2.Rodrigues(rot)[0].ravel()
        cam = (rot @ obj.T).T + tvec
        if np.any(cam[:, 2] <= 0):
            continue
        corners = np.array(
            [
                [obj[:, 0].min() - pattern.spacing_mm, obj[:, 1].min() - pattern.spacing_mm, 0],
                [obj[:, 0].max() + pattern.spacing_mm, obj[:, 1].min() - pattern.spacing_mm, 0],
                [obj[:, 0].max() + pattern.spacing_mm, obj[:, 1].max() + pattern.spacing_mm, 0],
                [obj[:, 0].min() - pattern.spacing_mm, obj[:, 1].max() + pattern.spacing_mm, 0],
            ]
        )
        if cut_board:
            ring = np.linspace(0, 2 * np.pi, 24, endpoint=False)
            r = dot_radius_mm(pattern, scene) * 1.15
            corners = np.vstack(
                [
                    np.column_stack([x + r * np.cos(ring), y + r * np.sin(ring), np.zeros(24)])
                    for x, y in obj[:, :2]
                ]
            )
        img, _ = cv2.projectPoints(np.vstack([obj, corners]), rvec, tvec, k, dist)
        img = img.reshape(-1, 2)
        if not _inside_valid_distortion(img, scene):
            continue
        margin = 2.0 if cut_board else 0.03 * w
        if (
            img[:, 0].min() < margin
            or img[:, 1].min() < margin
            or img[:, 0].max() > w - margin
            or img[:, 1].max() > h - margin
        ):
            continue
        poses.append((rvec, tvec))
    if len(poses) < count:
        raise ValueError("could not place the board in the image; use a smaller pattern")
    return poses


def _inside_valid_distortion(points: np.ndarray, scene: TargetScene) -> bool:
    """False when a point lies beyond the radius where the radial distortion folds back (there
    the model maps two board positions to one pixel and the render is meaningless)."""
    k = scene.camera_matrix
    d = list(scene.distortion) + [0.0] * 5
    k1, k2, k3 = d[0], d[1], d[4]
    rs = np.linspace(0.0, 3.0, 3001)
    slope = 1 + 3 * k1 * rs**2 + 5 * k2 * rs**4 + 7 * k3 * rs**6
    bad = rs[slope <= 0.05]
    if not len(bad):
        return True
    r_max = float(bad[0]) * (1 + k1 * bad[0] ** 2 + k2 * bad[0] ** 4 + k3 * bad[0] ** 6)
    xn = (points[:, 0] - k[0, 2]) / k[0, 0]
    yn = (points[:, 1] - k[1, 2]) / k[1, 1]
    return bool(np.all(np.hypot(xn, yn) < 0.95 * r_max))


def render_views(
    pattern: PatternSpec,
    count: int = 15,
    scene: TargetScene | None = None,
    poses: list[tuple[np.ndarray, np.ndarray]] | None = None,
    seed: int = 0,
) -> SyntheticViews:
    """Render `count` views of a heated board (grey uint8 images) with their true points."""
    scene = scene or TargetScene(seed=seed)
    poses = poses if poses is not None else random_poses(pattern, scene, count, seed)
    rng = np.random.default_rng(seed + 1000)
    scale = 2
    mapx, mapy = _raw_to_ideal_map(scene, scale)
    k2 = scene.camera_matrix.copy()
    k2[:2, :] *= scale
    k2[0, 2] += (scale - 1) / 2.0
    k2[1, 2] += (scale - 1) / 2.0
    # texture resolution: about the finest the view will show it
    px_per_mm = max(2.0, 2.0 * scale * scene.fx / 400.0)
    px_per_mm = min(px_per_mm, 60.0 / pattern.spacing_mm * 2)
    tex, tex_to_mm = _board_texture(pattern, scene, px_per_mm)
    w, h = scene.image_width, scene.image_height
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    rr = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
    vignette = 1.0 - scene.vignetting * np.clip(rr / 2.0, 0, 1)
    background = scene.background_level + 12.0 * (xx / w) - 6.0 * (yy / h)
    obj = pattern.object_points().astype(np.float64)
    # barrel distortion pulls ideal positions from beyond the image frame into it: the ideal
    # canvas covers every position the raw pixels look up
    ox = min(0, int(np.floor(float(np.nanmin(mapx)))) - 2)
    oy = min(0, int(np.floor(float(np.nanmin(mapy)))) - 2)
    cw = max(w * scale, int(np.ceil(float(np.nanmax(mapx)))) + 3) - ox
    ch = max(h * scale, int(np.ceil(float(np.nanmax(mapy)))) + 3) - oy
    shift = np.array([[1.0, 0.0, -ox], [0.0, 1.0, -oy], [0.0, 0.0, 1.0]])
    mapx, mapy = mapx - np.float32(ox), mapy - np.float32(oy)
    images, names, truths = [], [], []
    for i, (rvec, tvec) in enumerate(poses):
        rot = cv2.Rodrigues(np.asarray(rvec, np.float64))[0]
        hom = k2 @ np.column_stack([rot[:, 0], rot[:, 1], np.asarray(tvec, np.float64).ravel()])
        hom = shift @ hom @ tex_to_mm
        ideal = cv2.warpPerspective(
            tex,
            hom,
            (cw, ch),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=-1.0,
        )
        mask = cv2.warpPerspective(
            np.ones_like(tex),
            hom,
            (cw, ch),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0.0,
        )
        raw2 = cv2.remap(ideal, mapx, mapy, cv2.INTER_LINEAR, borderValue=-1.0)
        m2 = cv2.remap(mask, mapx, mapy, cv2.INTER_LINEAR, borderValue=0.0)
        raw = cv2.resize(raw2 * m2, (w, h), interpolation=cv2.INTER_AREA)
        m = cv2.resize(m2, (w, h), interpolation=cv2.INTER_AREA)
        img = raw + (1.0 - m) * background
        if scene.optical_blur_px > 0.2:
            img = cv2.GaussianBlur(img, (0, 0), scene.optical_blur_px)
        img = img * vignette + rng.normal(0.0, scene.noise_sigma, img.shape).astype(np.float32)
        out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        if scene.hot_pixels > 0:
            ys = rng.integers(0, h, scene.hot_pixels)
            xs = rng.integers(0, w, scene.hot_pixels)
            out[ys, xs] = np.where(np.arange(scene.hot_pixels) % 2 == 0, 255, 0).astype(np.uint8)
        if scene.jpeg_quality > 0:
            ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(scene.jpeg_quality)])
            out = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
        images.append(out)
        names.append(f"synthetic_{i:02d}.png")
        pts, _ = cv2.projectPoints(
            obj, rvec, tvec, scene.camera_matrix, scene.distortion_coefficients
        )
        truths.append(pts.reshape(-1, 2))
    return SyntheticViews(
        images=images,
        names=names,
        true_points=truths,
        rvecs=[np.asarray(p[0]) for p in poses],
        tvecs=[np.asarray(p[1]) for p in poses],
        scene=scene,
        pattern=pattern,
    )
