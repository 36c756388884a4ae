"""Consistency of a set of views: one board orientation in every view, and views that do not fit.

1. **Orientation.** A turn of a symmetric board onto itself (180 degrees, or 90 for a square
   grid) changes no intrinsics, so one solve with the orders as detected gives the camera; each
   view's pose is then computed for every symmetric order, and the orders are chosen so that all
   the poses agree. A view whose best two orders agree about equally well is left out.
2. **Views that do not fit.** A view whose RMS is far above the others (`MISFIT_FACTOR` times
   the median, and above 1 px) is left out and the solve repeated, with its likely reason
   (ordering, blur, detection). When more than a third of the views do not fit, the set is
   refused: its views disagree (two cameras, two lenses or two boards).
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from app.core.calibration.fit import Solution, solve_points
from app.core.calibration.order import board_relabelings
from app.core.calibration.patterns import (
    MIN_VIEWS,
    RECALIBRATE_RMS_PX,
    CalibrationError,
    CalibrationOptions,
    PatternSpec,
)
from app.core.calibration.quality import Detection

ORIENTATION_MARGIN_DEG = 30.0
MISFIT_FACTOR = 4.0  # a view fits "far worse" at this many times the median view RMS ...
MISFIT_FLOOR_PX = RECALIBRATE_RMS_PX  # ... and above this


def points_of(det: Detection) -> np.ndarray:
    """A found view's points (N,2)."""
    assert det.points is not None, det.name
    return np.asarray(det.points)


def _rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    r = a @ b.T
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))


def _pose(points: np.ndarray, pattern: PatternSpec, sol: Solution) -> tuple[np.ndarray, float]:
    """(rotation matrix, reprojection RMS px) of one view's points with the solution's camera."""
    obj = pattern.object_points().astype(np.float64)
    pts = np.asarray(points, np.float64).reshape(-1, 1, 2)
    ok, rvec, tvec = cv2.solvePnP(obj, pts, sol.camera_matrix, sol.dist)
    if not ok:
        return np.eye(3), float("inf")
    proj, _ = cv2.projectPoints(obj, rvec, tvec, sol.camera_matrix, sol.dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - pts.reshape(-1, 2)) ** 2, axis=1))))
    return cv2.Rodrigues(rvec)[0], rms


def _reorder(det: Detection, points: np.ndarray) -> Detection:
    """The detection with its points in another (symmetric) order."""
    old = np.asarray(det.points, np.float64)
    perm = np.argmin(np.linalg.norm(points[:, None, :] - old[None, :, :], axis=2), axis=1)
    areas = None if det.areas_px is None else np.asarray(det.areas_px)[perm]
    p = np.asarray(points, np.float32)
    return replace(det, points=p, plain_points=p.copy(), areas_px=areas, ambiguous=False)


def _mean_rotation(rots: list[np.ndarray]) -> np.ndarray:
    u, _s, vt = np.linalg.svd(np.sum(rots, axis=0))
    r = u @ vt
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = u @ vt
    return r


def resolve_orientation(
    used: list[Detection],
    pattern: PatternSpec,
    size: tuple[int, int],
    options: CalibrationOptions,
) -> tuple[list[Detection], dict[str, str]]:
    """One orientation of a symmetric board in every view, from the poses of all the views.

    A turn of a symmetric board onto itself changes no intrinsics, so one solve with the orders
    as detected gives the camera; each view's board pose is then computed for every symmetric
    order, and the orders are chosen so that all the poses agree (closest to their mean, a few
    rounds). A view whose two best orders are about equally close to the others is left out.
    """
    if not any(d.alternatives for d in used):
        return used, {}
    sol = solve_points([points_of(d) for d in used], pattern, size, options)
    cands = [
        [np.asarray(points_of(d), np.float64)] + [np.asarray(a, np.float64) for a in d.alternatives]
        for d in used
    ]
    rots = [[_pose(c, pattern, sol)[0] for c in cs] for cs in cands]
    choice = [0] * len(used)
    for _ in range(6):
        ref = _mean_rotation([r[c] for r, c in zip(rots, choice)])
        new = [int(np.argmin([_rotation_angle_deg(x, ref) for x in r])) for r in rots]
        if new == choice:
            break
        choice = new
    ref = _mean_rotation([r[c] for r, c in zip(rots, choice)])
    left: dict[str, str] = {}
    out = []
    for d, r, cs, c in zip(used, rots, cands, choice):
        angles = sorted(_rotation_angle_deg(x, ref) for x in r)
        if len(angles) > 1 and angles[1] - angles[0] < ORIENTATION_MARGIN_DEG:
            left[d.name] = (
                "orientation: the board is turned so far from the other views that its "
                "orientation cannot be told (its symmetric orders fit about equally well)"
            )
            continue
        out.append(_reorder(d, cs[c]) if c else replace(d, ambiguous=False))
    return out, left


def diagnose_view(det: Detection, points: np.ndarray, pattern: PatternSpec, sol, blur_med) -> str:
    """Why one view fits worse than the others: ordering, blur or detection."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    _rot, now = _pose(pts, pattern, sol)
    best = now
    for perm in board_relabelings(pattern)[1:]:
        _r, rms = _pose(pts[np.argsort(perm)], pattern, sol)
        best = min(best, rms)
    if best < 0.5 * now:
        return "ordering: its points fit the board far better in another order"
    if np.isfinite(det.blur_px) and np.isfinite(blur_med) and det.blur_px > 1.8 * blur_med:
        return (
            f"blur: its dot edges are {det.blur_px / max(blur_med, 1e-6):.1f}x softer than in "
            "the other views (motion or focus)"
        )
    return "detection: some of its points were measured badly (a reflection, a hidden dot)"


def _single_view_focal(
    points: np.ndarray, pattern: PatternSpec, size: tuple[int, int], sol: Solution
) -> tuple[float, float] | None:
    """(focal length px, tilt deg) from one view alone, with the set's principal point, aspect
    ratio and distortion held fixed, or None."""
    flags = (
        cv2.CALIB_USE_INTRINSIC_GUESS
        | cv2.CALIB_FIX_PRINCIPAL_POINT
        | cv2.CALIB_FIX_ASPECT_RATIO
        | cv2.CALIB_FIX_TANGENT_DIST
        | cv2.CALIB_FIX_K1
        | cv2.CALIB_FIX_K2
        | cv2.CALIB_FIX_K3
    )
    try:
        _rms, k, _d, rvecs, _t = cv2.calibrateCamera(
            [pattern.object_points()],
            [np.asarray(points, np.float32).reshape(-1, 1, 2)],
            size,
            sol.camera_matrix.copy(),
            sol.dist.copy(),
            flags=flags,
        )
    except cv2.error:
        return None
    tilt = float(np.degrees(np.arccos(min(1.0, abs(cv2.Rodrigues(rvecs[0])[0][2, 2])))))
    return float(k[0, 0]), tilt


FOCAL_SPREAD = 1.25  # single-view focal lengths this far apart: the views disagree


def _check_one_camera(used: list[Detection], pattern: PatternSpec, size, sol: Solution) -> None:
    """Views whose focal lengths, each view on its own (tilted views only, where the focal
    length is well determined), are far apart come from two cameras or lenses: refused."""
    focals = []
    for d in used:
        got = _single_view_focal(points_of(d), pattern, size, sol)
        if got is not None and got[1] > 15.0:
            focals.append((got[0], d.name))
    if len(focals) < 4:
        return
    values = np.array([f for f, _ in focals])
    lo, hi = np.percentile(values, (15, 85))
    if hi > FOCAL_SPREAD * lo:
        short = [n for f, n in focals if f <= lo][:3]
        long = [n for f, n in focals if f >= hi][:3]
        raise CalibrationError(
            f"The views disagree: taken one by one they give focal lengths from {lo:.0f} to "
            f"{hi:.0f} px (short: {', '.join(short)}; long: {', '.join(long)}), and together "
            f"they fit at RMS {sol.rms:.2f} px. They may come from two cameras or lenses, or "
            "show two different boards; calibrate each set on its own."
        )


def _seen_from_behind(sol: Solution) -> list[int]:
    """Views whose pose puts the board's back to the camera (points in mirror order)."""
    return [i for i, r in enumerate(sol.rvecs) if cv2.Rodrigues(r)[0][2, 2] < 0]


def fit_views(
    used: list[Detection],
    pattern: PatternSpec,
    size: tuple[int, int],
    options: CalibrationOptions,
) -> tuple[list[Detection], Solution, dict[str, str]]:
    """Solve; leave out views that fit far worse than the others (and, for circle grids, views
    in mirror order); refuse a disagreeing set."""
    left: dict[str, str] = {}
    blur = np.array([d.blur_px for d in used], np.float64)
    blur_med = float(np.nanmedian(blur)) if np.isfinite(blur).any() else float("nan")
    total = len(used)
    sol = None
    for _ in range(4):
        sol = solve_points([points_of(d) for d in used], pattern, size, options)
        med = float(np.median(sol.per_view))
        limit = max(MISFIT_FACTOR * med, MISFIT_FLOOR_PX)
        bad = [i for i, e in enumerate(sol.per_view) if e > limit]
        # our circle-grid orders always face the camera: a mirror order is a wrong order
        mirrored = _seen_from_behind(sol) if pattern.is_circles else []
        if not bad and not mirrored:
            break
        if len(bad) + len(left) > total / 3.0:
            worst = sorted(zip(sol.per_view, (d.name for d in used)), key=lambda t: -t[0])[
                : max(len(bad), 3)
            ]
            names = ", ".join(f"{n} ({e:.1f} px)" for e, n in worst[:6])
            raise CalibrationError(
                f"The views disagree: {len(bad) + len(left)} of {total} do not fit one camera "
                f"({names}). They may come from two cameras or lenses, or show two different "
                "boards; calibrate each set on its own."
            )
        for i in mirrored:
            left[used[i].name] = (
                "ordering: its points are in mirror order (the board would face away from the "
                "camera)"
            )
        for i in bad:
            if i in mirrored:
                continue
            d = used[i]
            why = diagnose_view(d, points_of(d), pattern, sol, blur_med)
            left[d.name] = f"does not fit the others (RMS {sol.per_view[i]:.2f} px); {why}"
        drop = set(bad) | set(mirrored)
        used = [d for i, d in enumerate(used) if i not in drop]
        if len(used) < MIN_VIEWS:
            raise CalibrationError(
                f"Only {len(used)} views fit together ({', '.join(left)} do not); at least "
                f"{MIN_VIEWS} are needed."
            )
        sol = None
    if sol is None:
        sol = solve_points([points_of(d) for d in used], pattern, size, options)
    _check_one_camera(used, pattern, size, sol)
    return used, sol, left
