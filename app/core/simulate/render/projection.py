"""Camera poses and boxes, the camera rotation, world-to-image projection, lens distortion and the ground homography."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.core.camera import CameraModel

FAR_M = 5000.0  # rays that meet the ground further than this count as sky


@dataclass(frozen=True)
class Pose:
    x_m: float
    y_m: float
    heading_deg: float
    pitch_jitter_deg: float = 0.0
    roll_jitter_deg: float = 0.0


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the world (a part of a paver, a worker), with its brightness."""

    x0: float
    x1: float
    y0: float
    y1: float
    z0: float
    z1: float
    value: float


def camera_rotation(heading_deg: float, tilt_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """Rotation camera -> world (columns: camera x, y, z axes in world coordinates)."""
    th = math.radians(tilt_deg)
    r0 = np.array(
        [
            [1.0, 0.0, 0.0],
            [0.0, -math.sin(th), math.cos(th)],
            [0.0, -math.cos(th), -math.sin(th)],
        ]
    )
    ro = math.radians(roll_deg)
    ry = np.array(
        [[math.cos(ro), 0.0, math.sin(ro)], [0.0, 1.0, 0.0], [-math.sin(ro), 0.0, math.cos(ro)]]
    )
    h = math.radians(heading_deg)
    rz = np.array([[math.cos(h), -math.sin(h), 0.0], [math.sin(h), math.cos(h), 0.0], [0, 0, 1.0]])
    return rz @ ry @ r0


def project_world(
    camera: CameraModel, pose: Pose, height_m: float, tilt_deg: float, points: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World points (N,3) -> raw pixels (N,2) and their depth along the optical axis (N,)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    rot = camera_rotation(pose.heading_deg, tilt_deg + pose.pitch_jitter_deg, pose.roll_jitter_deg)
    centre = np.array([pose.x_m, pose.y_m, height_m])
    cam = (pts - centre) @ rot  # = rot.T @ (p - c) for each row
    depth = cam[:, 2].copy()
    z = np.where(depth > 1e-6, depth, np.nan)
    und = np.stack([cam[:, 0] / z, cam[:, 1] / z], axis=1)
    und = und * [camera.fx, camera.fy] + [camera.cx, camera.cy]
    return _distort(camera, und), depth


def _distort(camera: CameraModel, und: np.ndarray) -> np.ndarray:
    """Undistorted -> raw pixels (the radial-tangential model, NaN stays NaN)."""
    dist = camera.distortion_coefficients.ravel()
    if dist.size > 5:
        ok = np.isfinite(und).all(axis=1)
        raw = np.full_like(und, np.nan)
        if np.any(ok):
            raw[ok] = camera.distort_points(und[ok])
        return raw
    k = np.zeros(5)
    k[: dist.size] = dist
    x = (und[:, 0] - camera.cx) / camera.fx
    y = (und[:, 1] - camera.cy) / camera.fy
    r2 = x * x + y * y
    radial = 1 + r2 * (k[0] + r2 * (k[1] + r2 * k[4]))
    xd = x * radial + 2 * k[2] * x * y + k[3] * (r2 + 2 * x * x)
    yd = y * radial + k[2] * (r2 + 2 * y * y) + 2 * k[3] * x * y
    return np.stack([xd * camera.fx + camera.cx, yd * camera.fy + camera.cy], axis=1)


def ground_homography(pose: Pose, height_m: float, tilt_deg: float, camera: CameraModel):
    """3x3 map undistorted pixel -> ground metres for a pose (the truth's homography)."""
    rot = camera_rotation(pose.heading_deg, tilt_deg + pose.pitch_jitter_deg, pose.roll_jitter_deg)
    m = rot @ np.linalg.inv(camera.camera_matrix)
    a = np.array([[-height_m, 0.0, pose.x_m], [0.0, -height_m, pose.y_m], [0.0, 0.0, 1.0]])
    hom = a @ np.array([m[0], m[1], m[2]])
    return hom / hom[2, 2]
