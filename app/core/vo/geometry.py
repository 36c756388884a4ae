"""Camera geometry for the odometry: pixels -> ground metres and pixels -> level-frame rays.

The ground plane's homography H maps undistorted pixels to ground metres in the camera-relative
ground frame of the set-up (x right, y forward of the camera foot point). Its inverse is
K [r1 r2 t] up to scale (Hartley & Zisserman, plane-induced homography), so with the camera
matrix K known it also gives the camera's rotation relative to the road. That rotation turns a
pixel into a ray in the level ground frame, whose azimuth (atan2(x, y), positive to the right)
and elevation are what the sky features are measured in: on a tilted camera the plain
atan((u - cx) / fx) of the dissertation mixes in the tilt, the level-frame azimuth does not.

Vibration (pitch / roll jitter of the camera on its mount) is a small rotation J of the camera.
A pixel seen with jitter J is brought back to the set-up's view by the rotation homography
K J^-1 K^-1 before the ground homography is applied.
"""

from __future__ import annotations

import math

import numpy as np

from app.core.camera import CameraModel


def camera_rotation(camera: CameraModel, homography: np.ndarray) -> tuple[np.ndarray, float]:
    """(R, height_m): R maps level ground-frame vectors to camera vectors (OpenCV axes)."""
    g = np.linalg.inv(np.asarray(homography, np.float64))
    m = np.linalg.inv(camera.camera_matrix) @ g
    n1, n2 = float(np.linalg.norm(m[:, 0])), float(np.linalg.norm(m[:, 1]))
    m = m / math.sqrt(max(n1 * n2, 1e-300))
    r1, r2, t = m[:, 0], m[:, 1], m[:, 2]
    rot = np.column_stack([r1, r2, np.cross(r1, r2)])
    centre = -rot.T @ t
    if centre[2] < 0:
        r1, r2, t = -r1, -r2, -t
        rot = np.column_stack([r1, r2, np.cross(r1, r2)])
        centre = -rot.T @ t
    u, _, vt = np.linalg.svd(rot)
    rot = u @ vt
    return rot, float(abs(centre[2]))


def small_rotation(pitch_rad: float, roll_rad: float) -> np.ndarray:
    """Camera-frame rotation for a pitch (about camera x) and roll (about the optical axis)."""
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    return rz @ rx


class ViewGeometry:
    """Fixed geometry of one set-up: homography, camera rotation, height."""

    def __init__(self, camera: CameraModel, homography: np.ndarray):
        self.camera = camera
        self.K = camera.camera_matrix.astype(np.float64)
        self.Kinv = np.linalg.inv(self.K)
        self.H = np.asarray(homography, np.float64)
        if self.H[2, 1] < 0:  # positive weight below the horizon (as GroundPlane keeps it)
            self.H = -self.H
        self.R, self.height_m = camera_rotation(camera, self.H)
        # pixel -> level-frame ray (x right, y forward, z up)
        self._ray = self.R.T @ self.Kinv
        axis = self.R.T @ np.array([0.0, 0.0, 1.0])  # optical axis in the level frame
        self.cos_tilt = float(np.hypot(axis[0], axis[1]))
        # the camera's pan: its optical axis on the ground, counter-clockwise from the
        # ground frame's +y (the picked rectangle's long sides)
        self.pan_rad = float(math.atan2(-axis[0], axis[1]))
        self.fx, self.fy = camera.fx, camera.fy
        self.cx, self.cy = camera.cx, camera.cy

    def undistort(self, raw_px: np.ndarray) -> np.ndarray:
        if not len(raw_px):
            return np.zeros((0, 2))
        return self.camera.undistort_points(raw_px)

    def jitter_homography(self, pitch_rad: float, roll_rad: float) -> np.ndarray:
        """H composed with the de-jitter rotation: jittered undistorted px -> ground m."""
        if pitch_rad == 0.0 and roll_rad == 0.0:
            return self.H
        j = small_rotation(pitch_rad, roll_rad)
        return self.H @ self.K @ j.T @ self.Kinv

    @staticmethod
    def apply(h: np.ndarray, undist_px: np.ndarray) -> np.ndarray:
        """Apply a 3x3 projective map to (N,2) points; NaN where the weight is not positive."""
        pts = np.asarray(undist_px, np.float64).reshape(-1, 2)
        w = pts @ h[2, :2] + h[2, 2]
        ok = w > 1e-12
        out = np.full((len(pts), 2), np.nan)
        # (divisions only where the weight is positive: no warnings to silence)
        np.divide(pts @ h[0, :2] + h[0, 2], w, out=out[:, 0], where=ok)
        np.divide(pts @ h[1, :2] + h[1, 2], w, out=out[:, 1], where=ok)
        return out

    def to_ground(self, undist_px: np.ndarray, h: np.ndarray | None = None) -> np.ndarray:
        return self.apply(self.H if h is None else h, undist_px)

    def to_image(self, ground_m: np.ndarray, h: np.ndarray | None = None) -> np.ndarray:
        hinv = np.linalg.inv(self.H if h is None else h)
        return self.apply(hinv, ground_m)

    def rays(self, undist_px: np.ndarray) -> np.ndarray:
        pts = np.asarray(undist_px, np.float64).reshape(-1, 2)
        return pts @ self._ray[:, :2].T + self._ray[:, 2]

    def azimuth_elevation(self, undist_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Level-frame azimuth (positive right) and elevation (positive up), radians."""
        r = self.rays(undist_px)
        az = np.arctan2(r[:, 0], r[:, 1])
        el = np.arctan2(r[:, 2], np.hypot(r[:, 0], r[:, 1]))
        return az, el

    def ground_depth_weight(self, ground_m: np.ndarray) -> np.ndarray:
        """Relative inverse variance of a ground point's position from a 1-px tracking error.

        Along the road one pixel covers about (y^2 + h^2) / (f h) metres, so the weight is
        the square of its inverse (normalised to 1 at the foot of the camera)."""
        y = ground_m[:, 1]
        h2 = self.height_m**2
        return (h2 / (y * y + h2)) ** 2
