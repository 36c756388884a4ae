"""Building a ground plane: from four picks and measured distances, or from camera height and
tilt; the checks on the picks, the camera pose a plane implies, and warnings when they disagree.
See `app.core.ground.plane` for the ground frame and the two methods."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.core.camera import CameraModel
from app.core.errors import CameraError
from app.core.ground.inputs import GeometricInputs, PickInputs
from app.core.ground.plane import (
    MIN_PICK_SEPARATION_PX,
    PICK_NAMES,
    PICK_SHORT,
    GroundPlane,
    GroundPlaneError,
)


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
        plane.inputs = replace(plane.inputs, horizon_raw_rows=np.array([[rows.min(), rows.max()]]))


def plane_warnings(plane: GroundPlane) -> list[str]:
    """Advice when a picks-made plane disagrees with the calibration (not errors: the plane is
    usable, but a distance or the calibration is probably wrong)."""
    inp = plane.inputs
    out: list[str] = []
    if not isinstance(inp, PickInputs) or inp.consistency is None:
        return out
    ratio = float(inp.consistency)
    if abs(ratio - 1.0) > 0.1:
        out.append(
            f"The picked rectangle does not look like a {inp.lane_width_m:g} m x "
            f"{inp.d3_m:g} m rectangle to this camera (shape off by "
            f"{abs(ratio - 1) * 100:.0f} %). Check W and d3, the picks, and that the calibration "
            "is this camera's."
        )
    fx, fy = float(inp.implied_foot_x_m or 0.0), float(inp.implied_foot_y_m or 0.0)
    if math.hypot(fx, fy) > 0.5:
        out.append(
            f"The picks put the camera {fx:+.2f} m sideways and {fy:+.2f} m forward of where d1 "
            "and d2 say. Check d1 and d2: both are measured from the point on the road under "
            "the camera."
        )
    height = inp.implied_height_m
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
    pose = _implied_pose(camera, plane.homography)
    plane.inputs = PickInputs(
        points_px=raw.copy(),
        points_undistorted_px=undist.copy(),
        lane_width_m=lane_width,
        d1_m=d1,
        d2_m=d2,
        d3_m=d3,
        calibration_file=str(calibration_file) if calibration_file else "",
        camera_name=camera.camera_name,
        implied_height_m=pose.get("implied_height_m"),
        implied_tilt_deg=pose.get("implied_tilt_deg"),
        implied_pan_deg=pose.get("implied_pan_deg"),
        implied_foot_x_m=pose.get("implied_foot_x_m"),
        implied_foot_y_m=pose.get("implied_foot_y_m"),
        consistency=pose.get("consistency"),
    )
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
    plane.inputs = GeometricInputs(
        height_m=height,
        tilt_deg=tilt,
        distance_m=distance if distance is not None else height / math.tan(t) if t > 0 else -1.0,
        calibration_file=str(calibration_file) if calibration_file else "",
        camera_name=camera.camera_name,
    )
    _store_raw_horizon(plane, camera)
    return plane
