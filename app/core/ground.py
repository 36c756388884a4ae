"""The ground plane: a homography from undistorted image pixels to metres on the road.

Ground frame (DESIGN.md): metres, x to the right, y forward, origin at the camera's foot point
(the point on the road straight under the camera).

Two ways to build it:

* **From four picks** (the dissertation's homography form). The user clicks four raw pixels on
  the two mat edges, near-left, near-right, far-right, far-left (NL, NR, FR, FL), and enters the
  lane width W, d1 (camera to the left edge, sideways), d2 (camera foot point to the near side of
  the rectangle, forward) and d3 (the rectangle's length). The picks are undistorted with the
  camera model and their ground points are (-d1, d2), (W-d1, d2), (W-d1, d2+d3), (-d1, d2+d3).
  Four correspondences fix the 8 degrees of freedom of the homography exactly
  (`cv2.getPerspectiveTransform`).
* **From camera height and tilt** (or height H and the distance D ahead where the optical axis
  meets the road, tilt = atan(H/D)). A pinhole camera with the calibration's camera matrix K at
  height H, pitched down by the tilt, no roll, no pan: a ground point (x, y, 0) has camera
  coordinates X = x, Y = H cos(t) - y sin(t), Z = H sin(t) + y cos(t) (OpenCV axes: X right,
  Y down, Z along the optical axis), so ground -> image is K [r1 r2 t] and its inverse is the
  homography. Along the centre column this is the dissertation's y = H / tan(tilt + angle).

The horizon is where the homography's third row vanishes: the image line
h31 u + h32 v + h33 = 0; `horizon_row` evaluates it at the centre column. Pixels on the horizon
map to infinity and pixels above it to points behind the camera, so `to_ground` returns NaN for
them.

Suggested regions (rows of the image, row 0 at the top):

* ``sky_row`` = the highest point of the horizon (slanted by roll, curved in the raw frame by
  lens distortion) minus a margin (3 % of the image height, at least 4 rows), so that
  sky features are clearly above the road's vanishing line; at least `MIN_SKY_ROWS` rows.
* ``ground_row`` = the first row whose pixel covers at most `MAX_GROUND_METRES_PER_PIXEL` of road
  (further away a one-pixel tracking error is a large ground error, and the road there is seen
  too obliquely to track well), and at least the horizon's lowest point plus the same margin. At least
  `min_ground_rows` rows are left below it.

Both are clamped into the image. The rows between them are the dead zone.
"""

from __future__ import annotations

import datetime as _dt
import math
import re
from dataclasses import InitVar, dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.core.camera import CameraModel, open_storage, read_node, storage_check, write_extra
from app.core.errors import CameraError, RollerPathError
from app.core.fileio import WriteError, atomic_path

PICK_NAMES = ("near-left (NL)", "near-right (NR)", "far-right (FR)", "far-left (FL)")
PICK_SHORT = ("NL", "NR", "FR", "FL")

#: ground rows start where one pixel covers at most this much road (metres, along the road)
MAX_GROUND_METRES_PER_PIXEL = 0.15
#: picks closer than this (pixels) count as the same point
MIN_PICK_SEPARATION_PX = 3.0
#: the smallest sky region suggested, rows
MIN_SKY_ROWS = 8
#: largest condition number of a usable homography, normalised (pixels scaled to [-1, 1] by the
#: image size, ground rows balanced against the third row). Real planes measure 4-40 (odd
#: but valid picks up to ~300); a near-singular one (squashing the road onto a line) 1e6 and up.
MAX_HOMOGRAPHY_CONDITION = 1e4


class GroundPlaneError(RollerPathError):
    """The ground-plane inputs or file are unusable; the message says what to fix."""


def normalised_condition(h: np.ndarray, image_width: int, image_height: int) -> float:
    """Condition number of a pixel -> ground homography, independent of units and image size.

    The pixels are scaled to [-1, 1] across the image and the two ground rows are balanced
    against the third, so that the number measures how close the map is to squashing the road
    onto a line, not the choice of pixels and metres (a bare determinant is ~1e-6 for a good
    320x240 plane and smaller still for larger images).
    """
    h = np.asarray(h, dtype=np.float64).reshape(3, 3)
    if not np.all(np.isfinite(h)):
        return math.inf
    biggest = float(np.max(np.abs(h)))
    if biggest == 0.0:
        return math.inf
    h = h / biggest  # (entries of 1e300 would overflow below)
    to_unit = np.array(
        [[2.0 / image_width, 0.0, -1.0], [0.0, 2.0 / image_height, -1.0], [0.0, 0.0, 1.0]]
    )
    m = h @ np.linalg.inv(to_unit)
    top, bottom = np.linalg.norm(m[:2]), np.linalg.norm(m[2])
    if top == 0 or bottom == 0:
        return math.inf
    m = np.diag([bottom / top, bottom / top, 1.0]) @ m
    if not np.all(np.isfinite(m)):
        return math.inf
    try:
        s = np.linalg.svd(m, compute_uv=False)
    except np.linalg.LinAlgError:
        return math.inf
    return float(s[0] / s[2]) if s[2] > 0 else math.inf


def _dead_zone_margin(image_height: int) -> int:
    return max(4, int(round(0.03 * image_height)))


def _min_sky_rows(image_height: int) -> int:
    return max(MIN_SKY_ROWS, int(round(0.05 * image_height)))


def _min_ground_rows(image_height: int) -> int:
    return max(16, int(round(0.2 * image_height)))


# ============================================================================ the model
@dataclass
class GroundPlane:
    """Maps undistorted pixels to ground metres (x right, y forward) and back."""

    homography: np.ndarray
    image_width: int
    image_height: int
    inputs: dict[str, Any] = field(default_factory=dict)
    #: check that the plane is usable (builders that first give a more specific reason pass
    #: False and call `check_usable` themselves)
    check: InitVar[bool] = True

    def __post_init__(self, check: bool = True) -> None:
        try:
            h = np.asarray(self.homography, dtype=np.float64).reshape(3, 3)
        except (TypeError, ValueError) as exc:
            raise GroundPlaneError("The homography is not a 3x3 matrix of numbers.") from exc
        if not np.all(np.isfinite(h)) or not np.any(h):
            raise GroundPlaneError(
                "The homography is singular or not finite; compute the ground plane again."
            )
        if int(self.image_width) <= 0 or int(self.image_height) <= 0:
            raise GroundPlaneError(
                f"The ground plane's image size {self.image_width}x{self.image_height} is invalid."
            )
        condition = normalised_condition(h, int(self.image_width), int(self.image_height))
        if not condition <= MAX_HOMOGRAPHY_CONDITION:
            raise GroundPlaneError(
                f"The homography is (nearly) singular: its normalised condition number is "
                f"{condition:.3g} (usable planes stay below {MAX_HOMOGRAPHY_CONDITION:g}). It "
                "would squash the road onto a line. Set up the ground plane again."
            )
        # Scale so that the third coordinate is positive below the horizon (the road side,
        # where image rows grow) and the matrix has unit Frobenius norm. The sign matters:
        # it is how `to_ground` tells road pixels from sky pixels.
        h = h / np.max(np.abs(h))  # first to about 1: a norm of entries near 1e308 overflows
        h = h / np.linalg.norm(h)
        if h[2, 1] < 0 or (h[2, 1] == 0 and h[2, 2] < 0):
            h = -h
        self.homography = h
        self.image_width = int(self.image_width)
        self.image_height = int(self.image_height)
        try:
            self._inverse = np.linalg.inv(h)
        except np.linalg.LinAlgError as exc:
            raise GroundPlaneError(
                "The homography is singular; compute the ground plane again."
            ) from exc
        if check:
            self.check_usable()

    def check_usable(self) -> None:
        """Refuse a plane that shows no road in front of the camera, or a mirrored one.

        At the bottom centre of the image (the nearest road the camera sees) the pixel must be
        below the horizon, moving right in the image must go right on the road (x) and moving
        up the image must go forward (y): otherwise the road would lie behind the camera, or
        the pass map would come out mirrored or back to front.
        """
        u, v = self.centre_column, self.image_height - 1.0
        pts = np.array([[u, v], [u + 1.0, v], [u, v - 1.0]])
        g = self.to_ground(pts)
        if not np.all(np.isfinite(g)):
            raise GroundPlaneError(
                "The homography puts the whole image above the horizon: the camera would see no "
                "road (the ground lies behind it). Set up the ground plane again."
            )
        right = g[1] - g[0]
        up = g[2] - g[0]
        if up[1] <= 0:
            raise GroundPlaneError(
                "The homography puts the road behind the camera: going up the image goes "
                "backwards on the ground. Set up the ground plane again (near picks low in the "
                "image, far picks higher)."
            )
        if right[0] * up[1] - right[1] * up[0] <= 0:
            raise GroundPlaneError(
                "The homography maps the road mirrored (left and right swapped). Set up the "
                "ground plane again, picking near-left, near-right, far-right, far-left."
            )

    # ------------------------------------------------------------------ mapping
    def _w_scale(self) -> float:
        a, b, c = self.homography[2]
        return abs(a) * self.image_width + abs(b) * self.image_height + abs(c)

    def to_ground(self, undist_px: np.ndarray) -> np.ndarray:
        """Undistorted pixels (N,2) -> ground metres (N,2); NaN at or above the horizon."""
        pts = np.asarray(undist_px, dtype=np.float64).reshape(-1, 2)
        homog = np.hstack([pts, np.ones((len(pts), 1))]) @ self.homography.T
        w = homog[:, 2]
        out = np.full((len(pts), 2), np.nan)
        ok = w > 1e-9 * self._w_scale()
        out[ok] = homog[ok, :2] / w[ok, None]
        return out

    def to_image(self, ground_m: np.ndarray) -> np.ndarray:
        """Ground metres (N,2) -> undistorted pixels (N,2); NaN for points behind the camera."""
        pts = np.asarray(ground_m, dtype=np.float64).reshape(-1, 2)
        homog = np.hstack([pts, np.ones((len(pts), 1))]) @ self._inverse.T
        w = homog[:, 2]
        # inverse of a positive-below-horizon homography: the image point's weight has the
        # sign of 1/w_ground, so the road in front of the camera has w > 0 here as well.
        out = np.full((len(pts), 2), np.nan)
        scale = np.abs(self._inverse[2]).sum()
        ok = w > 1e-12 * max(scale, 1e-300)
        out[ok] = homog[ok, :2] / w[ok, None]
        return out

    # ------------------------------------------------------------------ horizon & regions
    @property
    def centre_column(self) -> float:
        return (self.image_width - 1) / 2.0

    def horizon_row_at(self, column: float) -> float:
        """Image row of the horizon at `column` (undistorted px); -inf when it is at infinity."""
        a, b, c = self.homography[2]
        if abs(b) < 1e-12 * self._w_scale():
            return -math.inf
        return float(-(a * column + c) / b)

    @property
    def horizon_row(self) -> float:
        """Image row of the horizon at the centre column (undistorted pixels)."""
        return self.horizon_row_at(self.centre_column)

    def metres_per_pixel(self, row: float) -> float:
        """Ground size (m) of one pixel at `row`, centre column: the longer side of its
        footprint (for a forward-looking camera the along-road side). inf at or above the
        horizon."""
        u = self.centre_column
        pts = np.array(
            [[u, row - 0.5], [u, row + 0.5], [u - 0.5, row], [u + 0.5, row]], dtype=np.float64
        )
        g = self.to_ground(pts)
        if not np.all(np.isfinite(g)):
            return math.inf
        along = float(np.hypot(*(g[1] - g[0])))
        across = float(np.hypot(*(g[3] - g[2])))
        return max(along, across)

    def horizon_band(self) -> tuple[float, float]:
        """Highest and lowest image row of the horizon across the image width.

        With roll the horizon is slanted, and through lens distortion it is curved in the raw
        frame; the builders store the raw rows it spans (`horizon_raw_rows`) so that the
        suggested regions hold for the raw frames the tracker splits.
        """
        rows = [self.horizon_row_at(u) for u in (0.0, self.centre_column, self.image_width - 1.0)]
        raw = self.inputs.get("horizon_raw_rows")
        if raw is not None:
            rows.extend(float(r) for r in np.asarray(raw, dtype=np.float64).ravel())
        finite = [r for r in rows if math.isfinite(r)]
        if not finite:
            return -math.inf, -math.inf
        return min(finite), max(finite)

    def _suggested_rows(self) -> tuple[int, int]:
        raw = self.inputs.get("horizon_raw_rows")
        key = (self.homography.tobytes(), None if raw is None else np.asarray(raw).tobytes())
        cached = getattr(self, "_rows_cache", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        h = self.image_height
        margin = _dead_zone_margin(h)
        min_sky = _min_sky_rows(h)
        min_ground = _min_ground_rows(h)
        top, bottom = self.horizon_band()
        far_above = not math.isfinite(bottom) or bottom < -1e6
        sky = min_sky if far_above else int(math.floor(top - margin))
        sky = min(max(sky, min_sky), h - min_ground - 1)
        # the first row whose pixel covers little enough road (the footprint shrinks
        # monotonically downwards, so the first hit is the boundary)
        start = 0 if far_above else max(0, int(math.ceil(bottom + margin)))
        ground = h - min_ground
        for row in range(start, h):
            if self.metres_per_pixel(row) <= MAX_GROUND_METRES_PER_PIXEL:
                ground = row
                break
        ground = min(max(ground, sky + 1), h - min_ground)
        self._rows_cache = (key, (sky, ground))
        return sky, ground

    @property
    def sky_row(self) -> int:
        """Suggested first row that is NOT sky (sky = rows < sky_row)."""
        return self._suggested_rows()[0]

    @property
    def ground_row(self) -> int:
        """Suggested first ground row (ground = rows >= ground_row)."""
        return self._suggested_rows()[1]

    # ------------------------------------------------------------------ checks
    def check_image_size(self, width: int, height: int, what: str = "The images") -> None:
        if (int(width), int(height)) != (self.image_width, self.image_height):
            raise GroundPlaneError(
                f"{what} are {width}x{height} pixels but the ground plane was set up on "
                f"{self.image_width}x{self.image_height} images. Set up the ground plane again "
                "with frames from this camera."
            )

    def check_camera(self, camera: CameraModel) -> None:
        """Raise when the calibration is for another image size than this plane."""
        if camera.image_size != (self.image_width, self.image_height):
            raise GroundPlaneError(
                f"The ground plane was set up on {self.image_width}x{self.image_height} images "
                f"but the calibration is for {camera.image_width}x{camera.image_height}. Use the "
                "calibration the ground plane was made with, or set it up again."
            )

    def describe(self) -> str:
        hz = self.horizon_row
        hz_text = f"{hz:.1f} px" if math.isfinite(hz) else "above the image (at infinity)"
        return f"horizon row {hz_text}, sky rows < {self.sky_row}, ground rows >= {self.ground_row}"


# ============================================================================ validation
def _as_points(points_px: Any) -> np.ndarray:
    try:
        pts = np.asarray(points_px, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise GroundPlaneError(
            "The four picks must be pixel coordinates (u, v); some are not numbers."
        ) from exc
    if pts.size != 8:
        raise GroundPlaneError(
            f"Pick exactly four points (NL, NR, FR, FL); got {pts.size // 2 if pts.size % 2 == 0 else pts.size}."
        )
    pts = pts.reshape(4, 2)
    if not np.all(np.isfinite(pts)):
        raise GroundPlaneError("Some picks are not finite numbers; pick the four points again.")
    return pts


def _check_positive(value: Any, name: str, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise GroundPlaneError(f"{name} must be a number of metres; got {value!r}.") from exc
    if not math.isfinite(v):
        raise GroundPlaneError(f"{name} must be a finite number of metres; got {value!r}.")
    if v < 0 or (v == 0 and not allow_zero):
        need = "zero or more" if allow_zero else "more than zero"
        raise GroundPlaneError(
            f"{name} must be {need} metres; got {v:g} m. Enter the measured value."
        )
    return v


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _segments_cross(p1, p2, p3, p4) -> bool:
    d1 = _cross(p3, p4, p1)
    d2 = _cross(p3, p4, p2)
    d3 = _cross(p1, p2, p3)
    d4 = _cross(p1, p2, p4)
    return d1 * d2 < 0 and d3 * d4 < 0


def validate_picks(points_undist: np.ndarray) -> None:
    """Refuse repeated, collinear, crossing or mis-ordered picks (undistorted pixels)."""
    pts = np.asarray(points_undist, dtype=np.float64).reshape(4, 2)
    for i in range(4):
        for j in range(i + 1, 4):
            if np.hypot(*(pts[i] - pts[j])) < MIN_PICK_SEPARATION_PX:
                raise GroundPlaneError(
                    f"The {PICK_NAMES[i]} and {PICK_NAMES[j]} picks are the same point. "
                    "Pick four distinct corners of the rectangle on the mat edges."
                )
    span = max(float(np.ptp(pts[:, 0])), float(np.ptp(pts[:, 1])), 1.0)
    for skip in range(4):
        tri = [k for k in range(4) if k != skip]
        a, b, c = pts[tri[0]], pts[tri[1]], pts[tri[2]]
        # distance of the middle-most point from the line through the other two, relative
        # to the quadrilateral's size
        area2 = abs(_cross(a, b, c))
        longest = max(np.hypot(*(b - a)), np.hypot(*(c - b)), np.hypot(*(a - c)))
        if area2 / longest < max(1.0, 0.01 * span):
            names = ", ".join(PICK_SHORT[k] for k in tri)
            raise GroundPlaneError(
                f"The picks {names} lie on one line. The four picks must be the corners of a "
                "rectangle on the road: two on the left mat edge, two on the right."
            )
    if _segments_cross(pts[0], pts[1], pts[2], pts[3]) or _segments_cross(
        pts[1], pts[2], pts[3], pts[0]
    ):
        raise GroundPlaneError(
            "The picks cross each other (a bow-tie, not a rectangle). Pick them in the order "
            "near-left, near-right, far-right, far-left, going round the rectangle."
        )
    crosses = [_cross(pts[i], pts[(i + 1) % 4], pts[(i + 2) % 4]) for i in range(4)]
    if not (all(c < 0 for c in crosses) or all(c > 0 for c in crosses)):
        raise GroundPlaneError(
            "The picks do not form a convex four-sided shape; a rectangle on the road always "
            "looks convex. Move the handles onto the mat edges."
        )
    near_v = (pts[0, 1] + pts[1, 1]) / 2.0
    far_v = (pts[2, 1] + pts[3, 1]) / 2.0
    if near_v <= far_v:
        raise GroundPlaneError(
            "The near picks (NL, NR) are higher in the image than the far picks (FR, FL). "
            "Pick the near side of the rectangle first (lower in the image), then the far side."
        )
    if crosses[0] > 0:
        # in image coordinates (rows down) NL -> NR -> FR -> FL turns anticlockwise on screen
        raise GroundPlaneError(
            "Left and right are swapped: pick near-left, near-right, far-right, far-left "
            "(left = the left mat edge as seen in the image)."
        )


def _check_picks_in_image(pts: np.ndarray, camera: CameraModel) -> None:
    w, h = camera.image_size
    outside = [
        PICK_SHORT[i]
        for i in range(4)
        if not (-0.5 <= pts[i, 0] <= w - 0.5 and -0.5 <= pts[i, 1] <= h - 0.5)
    ]
    if outside:
        raise GroundPlaneError(
            f"The picks {', '.join(outside)} lie outside the {w}x{h} image of the calibration. "
            "Is the calibration for another image size? Load the calibration of this camera, or "
            "pick points inside the image."
        )


def _check_frame_size(camera: CameraModel, image_size: tuple[int, int] | None) -> None:
    if image_size is None:
        return
    try:
        camera.check_image_size(int(image_size[0]), int(image_size[1]), what="The frames")
    except CameraError as exc:
        raise GroundPlaneError(str(exc)) from exc


def _implied_pose(camera: CameraModel, homography: np.ndarray) -> dict[str, float]:
    """Camera height, tilt, and foot-point offset implied by a homography and K.

    Ground -> image is K [r1 r2 t] up to scale; with K known, the columns give the camera's
    rotation and position. Inconsistent picks (or a wrong calibration) show up as r1, r2 that
    are not orthonormal: `consistency` is |r1|/|r2| (1 for a perfect rectangle).
    """
    g = np.linalg.inv(homography)
    m = np.linalg.inv(camera.camera_matrix) @ g
    n1, n2 = np.linalg.norm(m[:, 0]), np.linalg.norm(m[:, 1])
    if n1 < 1e-300 or n2 < 1e-300:
        return {}
    m = m / math.sqrt(n1 * n2)
    r1, r2, t = m[:, 0], m[:, 1], m[:, 2]
    # the overall sign is free: choose the one that puts the camera above the road
    r3 = np.cross(r1, r2)
    rot = np.column_stack([r1, r2, r3])
    centre = -rot.T @ t
    if centre[2] < 0:
        r1, r2, t = -r1, -r2, -t
        r3 = np.cross(r1, r2)
        rot = np.column_stack([r1, r2, r3])
        centre = -rot.T @ t
    # the nearest true rotation: a noisy 4-point fit is only roughly orthonormal
    u_, _, vt_ = np.linalg.svd(rot)
    axis = (u_ @ vt_)[2]  # optical axis in ground coordinates
    tilt = math.degrees(math.asin(max(-1.0, min(1.0, -axis[2] / np.linalg.norm(axis)))))
    pan = math.degrees(math.atan2(axis[0], axis[1]))
    return {
        "implied_height_m": float(centre[2]),
        "implied_tilt_deg": float(tilt),
        "implied_pan_deg": float(pan),
        "implied_foot_x_m": float(centre[0]),
        "implied_foot_y_m": float(centre[1]),
        "consistency": float(n1 / n2),
    }


def _store_raw_horizon(plane: GroundPlane, camera: CameraModel) -> None:
    """Record the raw-frame rows the horizon spans (differs from the undistorted rows only
    with lens distortion)."""
    if not camera.has_distortion:
        return
    # the raw frame's corners see beyond the undistorted width with barrel distortion
    w = camera.image_width
    us = np.linspace(-0.25 * w, 1.25 * w, 31)
    vs = np.array([plane.horizon_row_at(u) for u in us])
    if not np.all(np.isfinite(vs)) or vs.min() < -camera.image_height:
        return
    raw = camera.distort_points(np.column_stack([us, vs]))
    inside = (raw[:, 0] >= 0) & (raw[:, 0] <= w - 1)
    if inside.any():
        rows = raw[inside, 1]
        plane.inputs["horizon_raw_rows"] = np.array([[rows.min(), rows.max()]])


def plane_warnings(plane: GroundPlane) -> list[str]:
    """Advice when a picks-made plane disagrees with the calibration (not errors: the plane is
    usable, but a distance or the calibration is probably wrong)."""
    inp = plane.inputs
    out: list[str] = []
    if inp.get("mode") != "picks" or "consistency" not in inp:
        return out
    ratio = float(inp["consistency"])
    if abs(ratio - 1.0) > 0.1:
        out.append(
            f"The picked rectangle does not look like a {inp.get('lane_width_m', 0):g} m x "
            f"{inp.get('d3_m', 0):g} m rectangle to this camera (shape off by "
            f"{abs(ratio - 1) * 100:.0f} %). Check W and d3, the picks, and that the calibration "
            "is this camera's."
        )
    fx, fy = float(inp.get("implied_foot_x_m", 0.0)), float(inp.get("implied_foot_y_m", 0.0))
    if math.hypot(fx, fy) > 0.5:
        out.append(
            f"The picks put the camera {fx:+.2f} m sideways and {fy:+.2f} m forward of where d1 "
            "and d2 say. Check d1 and d2: both are measured from the point on the road under "
            "the camera."
        )
    height = inp.get("implied_height_m")
    if isinstance(height, float) and not 0.5 <= height <= 8.0:
        out.append(
            f"The picks imply a camera {height:.2f} m above the road, which is unusual for a "
            "roller. Check the distances and the picks."
        )
    return out


# ============================================================================ builders
def ground_points(lane_width_m: float, d1_m: float, d2_m: float, d3_m: float) -> np.ndarray:
    """Ground points (m) of the picks NL, NR, FR, FL."""
    w, d1, d2, d3 = float(lane_width_m), float(d1_m), float(d2_m), float(d3_m)
    return np.array([[-d1, d2], [w - d1, d2], [w - d1, d2 + d3], [-d1, d2 + d3]], dtype=np.float64)


def ground_from_picks(
    camera: CameraModel,
    points_px: Any,
    lane_width_m: float,
    d1_m: float,
    d2_m: float,
    d3_m: float,
    *,
    image_size: tuple[int, int] | None = None,
    calibration_file: str | Path | None = None,
) -> GroundPlane:
    """The ground plane from four RAW pixel picks NL, NR, FR, FL and the measured distances.

    `image_size` (width, height) of the frame the picks were made on, if known, is checked
    against the calibration.
    """
    _check_frame_size(camera, image_size)
    raw = _as_points(points_px)
    lane_width = _check_positive(lane_width_m, "The lane width W")
    try:
        d1 = float(d1_m)
    except (TypeError, ValueError) as exc:
        raise GroundPlaneError(f"d1 must be a number of metres; got {d1_m!r}.") from exc
    if not math.isfinite(d1):
        raise GroundPlaneError(f"d1 must be a finite number of metres; got {d1_m!r}.")
    d2 = _check_positive(d2_m, "d2 (distance ahead to the rectangle's near side)", allow_zero=True)
    d3 = _check_positive(d3_m, "d3 (the rectangle's length along the road)")
    _check_picks_in_image(raw, camera)
    undist = camera.undistort_points(raw)
    validate_picks(undist)
    ground = ground_points(lane_width, d1, d2, d3)
    # float32 inputs (OpenCV's requirement) round by ~1e-5 px: negligible on the road
    h = cv2.getPerspectiveTransform(undist.astype(np.float32), ground.astype(np.float32))
    plane = GroundPlane(h, camera.image_width, camera.image_height, check=False)
    # every pick must be on the road side of the horizon (its ray hits the ground in front)
    for i, (u, v) in enumerate(undist):
        hz = plane.horizon_row_at(u)
        if not v > hz + 0.5:
            raise GroundPlaneError(
                f"The {PICK_NAMES[i]} pick is at or above the horizon these picks imply "
                f"(row {hz:.0f}): its ray never reaches the road. The far picks are probably too "
                "far apart or the near picks too close together; move them onto the mat edges."
            )
    plane.check_usable()
    plane.inputs = {
        "mode": "picks",
        "points_px": raw.copy(),
        "points_undistorted_px": undist.copy(),
        "lane_width_m": lane_width,
        "d1_m": d1,
        "d2_m": d2,
        "d3_m": d3,
        "calibration_file": str(calibration_file) if calibration_file else "",
        "camera_name": camera.camera_name,
    }
    plane.inputs.update(_implied_pose(camera, plane.homography))
    _store_raw_horizon(plane, camera)
    return plane


def ground_from_height_tilt(
    camera: CameraModel,
    height_m: float,
    tilt_deg: float | None = None,
    *,
    distance_m: float | None = None,
    image_size: tuple[int, int] | None = None,
    calibration_file: str | Path | None = None,
) -> GroundPlane:
    """The ground plane of a camera at `height_m` above the road pitched down by `tilt_deg`
    (no roll, no pan), or pitched so that its optical axis meets the road `distance_m` ahead."""
    _check_frame_size(camera, image_size)
    height = _check_positive(height_m, "The camera height H")
    if distance_m is not None:
        distance = _check_positive(
            distance_m, "The distance D (where the optical axis meets the road)"
        )
        tilt = math.degrees(math.atan2(height, distance))
        if tilt_deg is not None and abs(float(tilt_deg) - tilt) > 0.05:
            raise GroundPlaneError(
                f"Give either the tilt or the distance D, not both: tilt {float(tilt_deg):g} deg "
                f"disagrees with atan(H/D) = {tilt:.2f} deg."
            )
    elif tilt_deg is None:
        raise GroundPlaneError("Give the camera tilt (degrees down) or the distance D.")
    else:
        try:
            tilt = float(tilt_deg)
        except (TypeError, ValueError) as exc:
            raise GroundPlaneError(
                f"The tilt must be a number of degrees; got {tilt_deg!r}."
            ) from exc
        distance = None
    if not math.isfinite(tilt) or not 0.0 <= tilt <= 89.0:
        raise GroundPlaneError(
            f"The tilt must be between 0 and 89 degrees down from horizontal; got {tilt_deg}. "
            "Measure how far the camera looks down."
        )
    t = math.radians(tilt)
    s, c = math.sin(t), math.cos(t)
    # ground (x, y, 1) -> camera (X, Y, Z): columns r1, r2 and the translation
    ground_to_camera = np.array([[1.0, 0.0, 0.0], [0.0, -s, height * c], [0.0, c, height * s]])
    g = camera.camera_matrix @ ground_to_camera
    plane = GroundPlane(np.linalg.inv(g), camera.image_width, camera.image_height, check=False)
    bottom = camera.image_height - 1
    if not plane.horizon_row < bottom - 1:
        raise GroundPlaneError(
            f"With a tilt of {tilt:g} deg the camera sees no road; increase the tilt."
        )
    plane.check_usable()
    plane.inputs = {
        "mode": "geometric",
        "height_m": height,
        "tilt_deg": tilt,
        "distance_m": distance if distance is not None else height / math.tan(t) if t > 0 else -1.0,
        "calibration_file": str(calibration_file) if calibration_file else "",
        "camera_name": camera.camera_name,
    }
    _store_raw_horizon(plane, camera)
    return plane


# ============================================================================ files
_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_RESERVED = {"homography", "image_width", "image_height", "horizon_row", "sky_row", "ground_row"}


def ground_file_path(path: str | Path) -> Path:
    """The file `save_ground` writes for `path` (.yaml added unless it is YAML or XML)."""
    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml", ".xml"):
        path = path.with_suffix(".yaml")
    return path


def save_ground(plane: GroundPlane, path: str | Path) -> Path:
    """Write the ground plane as OpenCV FileStorage YAML, atomically.

    Keys: `homography` (3x3, undistorted px -> ground m), `image_width`, `image_height`,
    `horizon_row`, `sky_row`, `ground_row` and the inputs (mode, points_px, lane_width_m, d1_m,
    d2_m, d3_m or height_m, tilt_deg, calibration_file, ...).
    """
    path = ground_file_path(path)
    extra: dict[str, Any] = {}
    for key, value in plane.inputs.items():
        if key in _RESERVED or not _KEY_RE.match(str(key)) or value is None:
            continue
        if isinstance(value, float) and not math.isfinite(value):
            continue
        extra[key] = value
    extra.setdefault("created", _dt.datetime.now().isoformat(timespec="seconds"))
    hz = plane.horizon_row
    check = storage_check([*_RESERVED, *extra], "homography", plane.homography)
    try:
        with atomic_path(path, verify=check) as tmp:
            fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
            if not fs.isOpened():
                raise WriteError(f"Could not open {path} for writing.")
            try:
                fs.write("homography", plane.homography)
                fs.write("image_width", int(plane.image_width))
                fs.write("image_height", int(plane.image_height))
                fs.write("horizon_row", float(hz) if math.isfinite(hz) else -1e9)
                fs.write("sky_row", int(plane.sky_row))
                fs.write("ground_row", int(plane.ground_row))
                write_extra(fs, extra)
            finally:
                fs.release()
    except cv2.error as exc:
        raise WriteError(f"Could not write the ground-plane file {path}: {exc}") from exc
    return path


def load_ground(path: str | Path) -> GroundPlane:
    """Read a ground-plane (homography) file; GroundPlaneError names what is wrong."""
    path = Path(path)
    try:
        fs = open_storage(path, "ground-plane (homography)")
    except CameraError as exc:
        raise GroundPlaneError(str(exc)) from exc
    try:
        root = fs.root()
        values = {key: read_node(fs.getNode(key)) for key in root.keys()}
    except (cv2.error, SystemError, ValueError) as exc:
        raise GroundPlaneError(f"The ground-plane file {path} is corrupt: {exc}") from exc
    finally:
        fs.release()
    hom = values.get("homography")
    if hom is None:
        raise GroundPlaneError(
            f"The file {path} has no `homography`; it is not a ground-plane file. Load a file "
            "saved by the homography form or `python -m app homography`."
        )
    try:
        hom = np.asarray(hom, dtype=np.float64)
    except (TypeError, ValueError):
        hom = np.zeros(0)
    if hom.shape != (3, 3) or not np.all(np.isfinite(hom)):
        raise GroundPlaneError(
            f"The `homography` in {path} is not a valid 3x3 matrix of finite numbers."
        )
    width, height = values.get("image_width"), values.get("image_height")
    if (
        not isinstance(width, int)
        or not isinstance(height, int)
        or not 0 < width <= 100_000
        or not 0 < height <= 100_000
    ):
        raise GroundPlaneError(
            f"The ground-plane file {path} lacks a valid image_width/image_height."
        )
    inputs = {k: v for k, v in values.items() if k not in _RESERVED}
    # optional extras: keep only those of the right form (a damaged one is dropped, not fatal)
    for key, size in (("points_px", 8), ("points_undistorted_px", 8), ("horizon_raw_rows", 0)):
        value = inputs.get(key)
        if value is None:
            continue
        ok = isinstance(value, np.ndarray) and value.size > 0 and np.all(np.isfinite(value))
        if ok and size and value.size != size:
            ok = False
        if not ok:
            del inputs[key]
        elif key != "horizon_raw_rows":
            inputs[key] = value.reshape(-1, 2)
    for key in [k for k in inputs if k.endswith(("_m", "_deg")) or k == "consistency"]:
        value = inputs[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            del inputs[key]
        elif not math.isfinite(value) or abs(value) > 1e6:
            del inputs[key]
    if not isinstance(inputs.get("mode"), str):
        inputs["mode"] = "file"
    try:
        return GroundPlane(hom, width, height, inputs)
    except GroundPlaneError as exc:
        raise GroundPlaneError(f"The ground-plane file {path} is unusable: {exc}") from exc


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
    if inp.get("mode") == "picks" and all(k in inp for k in ("lane_width_m", "d1_m", "d2_m")):
        lane, d1 = float(inp["lane_width_m"]), float(inp["d1_m"])
        d2, d3 = float(inp["d2_m"]), float(inp.get("d3_m", 0.0))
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
