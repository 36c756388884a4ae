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

import math
from dataclasses import InitVar, dataclass, field

import numpy as np

from app.core.camera import CameraModel
from app.core.errors import RollerPathError
from app.core.ground.inputs import AnyInputs, FileInputs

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
    #: what the plane was made from (`mode` follows from the type)
    inputs: AnyInputs = field(default_factory=FileInputs)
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
        raw = self.inputs.horizon_raw_rows
        if raw is not None:
            rows.extend(float(r) for r in np.asarray(raw, dtype=np.float64).ravel())
        finite = [r for r in rows if math.isfinite(r)]
        if not finite:
            return -math.inf, -math.inf
        return min(finite), max(finite)

    def _suggested_rows(self) -> tuple[int, int]:
        raw = self.inputs.horizon_raw_rows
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
