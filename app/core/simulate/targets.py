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
    dot_radius_frac: float = 0.32  # dot radius / centre spacing
    heat_blur_mm_frac: float = 0.10  # heat spread on the board, as a fraction of the spacing
    optical_blur_px: float = 1.2
    noise_sigma: float = 3.0  # grey levels
    vignetting: float = 0.35  # brightness lost at the image corners
    gradient: float = 0.35  # uneven heating: relative contrast change across the board
    board_level: float = 95.0
    dot_level: float = 205.0
    background_level: float = 40.0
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
        r = scene.dot_radius_frac * pattern.spacing_mm * px_per_mm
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
        tex = tex + alpha * (scene.dot_level - scene.board_level) * ramp
    blur_px = scene.heat_blur_mm_frac * pattern.spacing_mm * px_per_mm
    if blur_px > 0.3:
        tex = cv2.GaussianBlur(tex, (0, 0), blur_px)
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
    pts = grid.reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-9)
    dist = np.asarray(distortion, dtype=np.float64).reshape(1, -1)
    ideal = cv2.undistortPoints(pts, k, dist, None, None, k, crit)
    ideal = ideal.reshape(h, w, 2).astype(np.float32)
    return ideal[..., 0], ideal[..., 1]


def random_poses(
    pattern: PatternSpec, scene: TargetScene, count: int, seed: int = 0
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Varied board poses (tilts up to ~40 deg, spread over the image) that keep the whole
    pattern inside the image with a margin."""
    rng = np.random.default_rng(seed)
    obj = pattern.object_points().astype(np.float64)
    centre = obj.mean(axis=0)
    size_mm = float(np.ptp(obj[:, 0]) + 2 * pattern.spacing_mm)
    k = scene.camera_matrix
    dist = scene.distortion_coefficients
    w, h = scene.image_width, scene.image_height
    poses = []
    attempts = 0
    while len(poses) < count and attempts < count * 400:
        attempts += 1
        i = len(poses)
        # the board's apparent width: 45-80 % of the image width
        frac = rng.uniform(0.45, 0.8)
        z = scene.fx * size_mm / (frac * w)
        tilt = np.radians(rng.uniform(10, 42)) if i % 5 else np.radians(rng.uniform(0, 12))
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
        img, _ = cv2.projectPoints(np.vstack([obj, corners]), rvec, tvec, k, dist)
        img = img.reshape(-1, 2)
        margin = 0.03 * w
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
    images, names, truths = [], [], []
    for i, (rvec, tvec) in enumerate(poses):
        rot = cv2.Rodrigues(np.asarray(rvec, np.float64))[0]
        hom = k2 @ np.column_stack([rot[:, 0], rot[:, 1], np.asarray(tvec, np.float64).ravel()])
        hom = hom @ tex_to_mm
        ideal = cv2.warpPerspective(
            tex,
            hom,
            (w * scale, h * scale),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=-1.0,
        )
        mask = cv2.warpPerspective(
            np.ones_like(tex),
            hom,
            (w * scale, h * scale),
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
        images.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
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
