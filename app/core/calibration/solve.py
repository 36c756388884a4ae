"""Calibrating a camera from detected views, the quality figures, and the calibration file.

`calibration_job(views, pattern, options)` is the whole task as a generator: it yields a
`CalibrationProgress` per detected view and per refinement round and returns a
`CalibrationResult`. `calibrate_detections(...)` recalibrates from stored detections (for example
after the user removed a bad view) without searching the images again.

Quality: total RMS reprojection error, per-view RMS, standard deviations of the intrinsics (from
`calibrateCameraExtended`), a coverage map (for each part of the image, how many views' patterns
covered it) and advice: at least 10 views, recalibrate above 1.0 px (the dissertation's rule),
good below 0.5 px.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from app.core.calibration.detect import PatternFound, find_pattern, preprocess
from app.core.calibration.patterns import (
    GOOD_RMS_PX,
    MIN_VIEWS,
    PATTERN_LABELS,
    RECALIBRATE_RMS_PX,
    RECOMMENDED_VIEWS,
    CalibrationError,
    CalibrationOptions,
    PatternSpec,
)
from app.core.calibration.refine import refine_view_points
from app.core.camera import CameraModel, save_camera

STD_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
COVERAGE_STEP_PX = 4  # the coverage map is 1/4 of the image resolution


@dataclass
class View:
    """One calibration image: where it came from and its grey pixels."""

    name: str
    image: np.ndarray  # grey (or BGR) uint8, as read


@dataclass
class Detection:
    name: str
    found: bool
    points: np.ndarray | None = None  # (N,2) float32 raw px; with ellipse correction, refined
    plain_points: np.ndarray | None = None  # circle grids: blob centroids, before correction
    dark: bool = True
    message: str = ""


@dataclass(frozen=True)
class CalibrationProgress:
    stage: str  # "detect" | "calibrate" | "refine"
    done: int
    total: int
    message: str
    detection: Detection | None = None
    index: int = -1


@dataclass
class CalibrationResult:
    pattern: PatternSpec
    options: CalibrationOptions
    image_width: int
    image_height: int
    camera_matrix: np.ndarray
    distortion_coefficients: np.ndarray
    rms_px: float
    view_names: list[str]  # the views used, in order
    per_view_rms_px: np.ndarray
    std_intrinsics: dict[str, float]
    rvecs: list[np.ndarray]
    tvecs: list[np.ndarray]
    image_points: list[np.ndarray]
    detections: list[Detection]  # every view offered, found or not
    excluded: list[str] = field(default_factory=list)  # views removed by the user
    rms_before_correction_px: float | None = None  # ellipse correction: plain blob centroids
    rms_ellipse_fit_px: float | None = None  # after the ellipse fit, before refinement
    refine_rms_history_px: list[float] = field(default_factory=list)
    coverage_map: np.ndarray | None = None  # float32, views covering each 4x4 px block
    coverage_pct: float = 0.0
    date: str = ""

    # ----------------------------------------------------------------- figures
    @property
    def views_total(self) -> int:
        return len(self.detections)

    @property
    def views_used(self) -> int:
        return len(self.view_names)

    @property
    def skipped_views(self) -> list[str]:
        return [d.name for d in self.detections if not d.found]

    @property
    def recommend_recalibration(self) -> bool:
        return not np.isfinite(self.rms_px) or self.rms_px > RECALIBRATE_RMS_PX

    @property
    def quality(self) -> str:
        if self.recommend_recalibration:
            return "recalibrate"
        return "good" if self.rms_px < GOOD_RMS_PX else "acceptable"

    @property
    def fx(self) -> float:
        return float(self.camera_matrix[0, 0])

    @property
    def fy(self) -> float:
        return float(self.camera_matrix[1, 1])

    @property
    def cx(self) -> float:
        return float(self.camera_matrix[0, 2])

    @property
    def cy(self) -> float:
        return float(self.camera_matrix[1, 2])

    def bad_view_threshold_px(self) -> float:
        med = float(np.median(self.per_view_rms_px)) if len(self.per_view_rms_px) else 0.0
        return max(2.0 * med, med + 0.25, 0.3)

    def bad_views(self) -> list[str]:
        limit = self.bad_view_threshold_px()
        return [n for n, e in zip(self.view_names, self.per_view_rms_px) if e > limit]

    def advice(self) -> list[str]:
        out = []
        rms = self.rms_px
        if self.views_used < RECOMMENDED_VIEWS:
            out.append(
                f"Use at least {RECOMMENDED_VIEWS} views (this calibration has "
                f"{self.views_used}): hold the pattern at different angles and in every part of "
                "the image."
            )
        if self.recommend_recalibration:
            out.append(
                f"Recalibrate: the RMS error {rms:.3f} px is above {RECALIBRATE_RMS_PX:.1f} px. "
                "Take a new set of views (sharp, evenly heated pattern, held still)."
            )
        elif rms < GOOD_RMS_PX:
            out.append(f"Good: the RMS error {rms:.3f} px is below {GOOD_RMS_PX:.1f} px.")
        else:
            out.append(
                f"Acceptable: the RMS error {rms:.3f} px is below {RECALIBRATE_RMS_PX:.1f} px "
                f"({GOOD_RMS_PX:.1f} px or less is good)."
            )
        if self.coverage_pct < 50.0:
            out.append(
                f"The pattern covered only {self.coverage_pct:.0f} % of the image: add views "
                "with the pattern near the edges and corners, where lens distortion is largest."
            )
        bad = self.bad_views()
        if bad:
            out.append(
                f"{len(bad)} view(s) fit much worse than the others ({', '.join(bad[:4])}"
                f"{'...' if len(bad) > 4 else ''}); remove them and the calibration updates."
            )
        if self.skipped_views:
            out.append(f"{len(self.skipped_views)} view(s) without the pattern were skipped.")
        return out

    # ----------------------------------------------------------------- output
    def to_camera_model(self, camera_name: str = "") -> CameraModel:
        p = self.pattern
        extra = {
            "calibration_date": self.date,
            "pattern_type": p.kind,
            "pattern_cols": int(p.cols),
            "pattern_rows": int(p.rows),
            "pattern_spacing_mm": float(p.spacing_mm),
            "pattern": f"{PATTERN_LABELS[p.kind]} {p.cols}x{p.rows}, {p.spacing_mm:g} mm",
            "views_used": int(self.views_used),
            "views_total": int(self.views_total),
            "view_names": ";".join(self.view_names),
            "per_view_errors": np.asarray(self.per_view_rms_px, np.float64),
            "std_intrinsics": np.array([self.std_intrinsics.get(k, 0.0) for k in STD_NAMES]),
            "coverage_pct": float(self.coverage_pct),
            "ellipse_correction": bool(self.options.ellipse_correction),
            "fix_aspect_ratio": bool(self.options.fix_aspect_ratio),
            "tangential_distortion": bool(self.options.tangential),
            "infrared_inverted": bool(self.options.invert),
        }
        if self.options.equalize:
            extra["equalization_level"] = float(self.options.equalize_level)
        if self.rms_before_correction_px is not None:
            extra["rms_before_correction"] = float(self.rms_before_correction_px)
        if self.options.save_features:
            extra["image_points"] = np.vstack([p.reshape(-1, 2) for p in self.image_points])
            extra["object_points"] = self.pattern.object_points()
        return CameraModel(
            self.image_width,
            self.image_height,
            self.camera_matrix,
            self.distortion_coefficients,
            avg_reprojection_error=float(self.rms_px),
            camera_name=camera_name,
            extra=extra,
        )

    def as_dict(self) -> dict:
        out = {
            "pattern": {
                "type": self.pattern.kind,
                "cols": int(self.pattern.cols),
                "rows": int(self.pattern.rows),
                "spacing_mm": float(self.pattern.spacing_mm),
            },
            "image_width": self.image_width,
            "image_height": self.image_height,
            "views_total": self.views_total,
            "views_used": self.views_used,
            "views_skipped": self.skipped_views,
            "views_excluded": list(self.excluded),
            "rms_px": float(self.rms_px),
            "per_view_rms_px": [float(e) for e in self.per_view_rms_px],
            "per_view": [
                {"name": n, "rms_px": float(e)}
                for n, e in zip(self.view_names, self.per_view_rms_px)
            ],
            "camera_matrix": self.camera_matrix.tolist(),
            "distortion_coefficients": self.distortion_coefficients.ravel().tolist(),
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "std_intrinsics": dict(self.std_intrinsics),
            "coverage_pct": float(self.coverage_pct),
            "quality": self.quality,
            "recommend_recalibration": bool(self.recommend_recalibration),
            "advice": self.advice(),
            "date": self.date,
        }
        if self.options.ellipse_correction and self.rms_before_correction_px is not None:
            out["rms_before_ellipse_correction_px"] = float(self.rms_before_correction_px)
            out["rms_after_ellipse_correction_px"] = float(self.rms_px)
            if self.rms_ellipse_fit_px is not None:
                out["rms_ellipse_fit_px"] = float(self.rms_ellipse_fit_px)
            out["refine_rms_history_px"] = [float(v) for v in self.refine_rms_history_px]
        return out


# --------------------------------------------------------------------- detection
def check_same_size(views: Sequence[View]) -> tuple[int, int]:
    if not views:
        raise CalibrationError("No calibration views were given.")
    h0, w0 = views[0].image.shape[:2]
    for v in views[1:]:
        h, w = v.image.shape[:2]
        if (w, h) != (w0, h0):
            raise CalibrationError(
                f"{v.name} is {w}x{h} pixels but {views[0].name} is {w0}x{h0}: all views must "
                "come from the same camera at the same resolution. Remove the odd one."
            )
    return w0, h0


def detect_view(
    view: View, pattern: PatternSpec, options: CalibrationOptions, prefer_dark: bool = True
) -> Detection:
    grey = preprocess(view.image, options)
    correct = pattern.is_circles and options.ellipse_correction
    found: PatternFound | None = find_pattern(grey, pattern, correct, prefer_dark)
    if found is None:
        return Detection(
            view.name, False, message=f"no {pattern.describe()} found; the view is skipped"
        )
    points = found.ellipse_points if found.ellipse_points is not None else found.points
    return Detection(view.name, True, points, found.points.copy(), found.dark)


# --------------------------------------------------------------------- calibration
@dataclass
class _Solution:
    rms: float
    camera_matrix: np.ndarray
    dist: np.ndarray
    rvecs: list
    tvecs: list
    std_intrinsics: np.ndarray
    per_view: np.ndarray


def _flags(options: CalibrationOptions, views: int) -> int:
    flags = 0
    if options.fix_aspect_ratio:
        flags |= cv2.CALIB_FIX_ASPECT_RATIO
    if not options.tangential:
        flags |= cv2.CALIB_ZERO_TANGENT_DIST
    if views < 6:
        # a few views cannot pin down the sixth-order radial term; keep it at zero
        flags |= cv2.CALIB_FIX_K3
    return flags


def _solve(
    points: Sequence[np.ndarray],
    pattern: PatternSpec,
    size: tuple[int, int],
    options: CalibrationOptions,
) -> _Solution:
    obj = pattern.object_points()
    objs = [obj] * len(points)
    imgs = [np.asarray(p, np.float32).reshape(-1, 1, 2) for p in points]
    k0 = np.eye(3) if options.fix_aspect_ratio else None
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-9)
    try:
        rms, k, dist, rvecs, tvecs, std_in, _std_ex, per_view = cv2.calibrateCameraExtended(
            objs, imgs, size, k0, None, flags=_flags(options, len(points)), criteria=crit
        )
    except cv2.error as exc:
        raise CalibrationError(
            f"OpenCV could not calibrate from these {len(points)} views ({exc.err}). Use views "
            "that show the pattern at different angles, not all face-on."
        ) from exc
    if not np.isfinite(rms) or not np.all(np.isfinite(k)):
        raise CalibrationError(
            "The calibration did not converge. Use more views, at different angles."
        )
    return _Solution(
        float(rms),
        k,
        dist.reshape(1, -1),
        list(rvecs),
        list(tvecs),
        std_in.ravel(),
        per_view.ravel(),
    )


def coverage(
    points: Sequence[np.ndarray], size: tuple[int, int], step: int = COVERAGE_STEP_PX
) -> tuple[np.ndarray, float]:
    """How many views' patterns cover each step x step block, and the % of the image covered."""
    w, h = size
    cw, ch = max(1, w // step), max(1, h // step)
    heat = np.zeros((ch, cw), np.float32)
    for pts in points:
        hull = cv2.convexHull(
            (np.asarray(pts, np.float32).reshape(-1, 2) / step).astype(np.float32)
        )
        mask = np.zeros((ch, cw), np.uint8)
        cv2.fillConvexPoly(mask, np.round(hull).astype(np.int32), 1)
        heat += mask
    pct = 100.0 * float(np.count_nonzero(heat)) / heat.size
    return heat, pct


def calibrate_detections(
    detections: Sequence[Detection],
    pattern: PatternSpec,
    options: CalibrationOptions,
    image_size: tuple[int, int],
    exclude: Sequence[str] = (),
    views: Sequence[View] | None = None,
    progress: Callable[[CalibrationProgress], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> CalibrationResult:
    """Calibrate from detections; with ellipse correction (and the views) refine iteratively."""
    gen = calibration_steps(detections, pattern, options, image_size, exclude, views, should_stop)
    while True:
        try:
            msg = next(gen)
        except StopIteration as stop:
            return stop.value
        if progress:
            progress(msg)


def calibration_steps(
    detections: Sequence[Detection],
    pattern: PatternSpec,
    options: CalibrationOptions,
    image_size: tuple[int, int],
    exclude: Sequence[str] = (),
    views: Sequence[View] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> Iterator[CalibrationProgress]:
    """`calibrate_detections` as a generator: yields one message per refinement round."""
    if isinstance(exclude, str):
        exclude = [exclude]
    excluded = set(exclude)
    used = [d for d in detections if d.found and d.name not in excluded]
    found_names = [d.name for d in detections if d.found]
    if len(used) < MIN_VIEWS:
        missing = [d.name for d in detections if not d.found]
        detail = f" (found in {', '.join(found_names[:6])})" if found_names else ""
        hint = (
            " Check the pattern type and size: --cols/--rows count inner corners for a "
            "chessboard and circles for a circle grid."
            if len(found_names) < MIN_VIEWS
            else ""
        )
        raise CalibrationError(
            f"Only {len(used)} usable view(s) of the {pattern.describe()}{detail}, "
            f"{len(missing)} without it; at least {MIN_VIEWS} are needed and "
            f"{RECOMMENDED_VIEWS} or more are recommended.{hint}"
        )
    correct = options.ellipse_correction and pattern.is_circles
    rms_plain = None
    rms_fit = None
    history: list[float] = []
    if correct:
        plain = _solve([d.plain_points for d in used], pattern, image_size, options)
        rms_plain = plain.rms
    points = [np.asarray(d.points, np.float32) for d in used]
    sol = _solve(points, pattern, image_size, options)
    if correct:
        rms_fit = sol.rms
        history.append(sol.rms)
    if correct and views is not None:
        by_name = {v.name: v for v in views}
        greys = {}
        for d in used:
            # measure on the camera's own intensities: equalization (CLAHE) helps finding
            # the dots but its tile-wise contrast changes would pull the centroids
            img = preprocess(by_name[d.name].image, replace(options, equalize=False))
            greys[d.name] = img if d.dark else 255 - img
        for round_no in range(1, max(0, options.max_refine_iterations) + 1):
            if should_stop and should_stop():
                break
            new_points = [
                refine_view_points(greys[d.name], pattern, sol.camera_matrix, sol.dist, r, t, p)
                for d, r, t, p in zip(used, sol.rvecs, sol.tvecs, points)
            ]
            try:
                new_sol = _solve(new_points, pattern, image_size, options)
            except CalibrationError:
                break
            history.append(new_sol.rms)
            yield CalibrationProgress(
                "refine",
                round_no,
                options.max_refine_iterations,
                f"ellipse correction round {round_no}: RMS {new_sol.rms:.3f} px",
            )
            if new_sol.rms >= sol.rms * 0.995:
                if new_sol.rms < sol.rms:
                    sol, points = new_sol, new_points
                break
            sol, points = new_sol, new_points
    std = {n: float(v) for n, v in zip(STD_NAMES, sol.std_intrinsics[: len(STD_NAMES)])}
    heat, pct = coverage(points, image_size)
    return CalibrationResult(
        pattern=pattern,
        options=options,
        image_width=int(image_size[0]),
        image_height=int(image_size[1]),
        camera_matrix=sol.camera_matrix,
        distortion_coefficients=sol.dist,
        rms_px=sol.rms,
        view_names=[d.name for d in used],
        per_view_rms_px=np.asarray(sol.per_view, np.float64),
        std_intrinsics=std,
        rvecs=sol.rvecs,
        tvecs=sol.tvecs,
        image_points=points,
        detections=list(detections),
        excluded=[n for n in exclude if n in found_names],
        rms_before_correction_px=rms_plain,
        rms_ellipse_fit_px=rms_fit,
        refine_rms_history_px=history,
        coverage_map=heat,
        coverage_pct=pct,
        date=_dt.datetime.now().astimezone().isoformat(timespec="seconds"),
    )


def detect_views(
    views: Sequence[View], pattern: PatternSpec, options: CalibrationOptions
) -> Iterator[CalibrationProgress]:
    """Search every view for the pattern; yields one progress message per view."""
    check_same_size(views)
    dark = True
    for i, view in enumerate(views):
        # the dots' polarity rarely changes within a set: try last view's first
        det = detect_view(view, pattern, options, prefer_dark=dark)
        if det.found:
            dark = det.dark
        msg = f"{view.name}: {'pattern found' if det.found else det.message}"
        yield CalibrationProgress("detect", i + 1, len(views), msg, det, i)


def calibration_job(
    views: Sequence[View],
    pattern: PatternSpec,
    options: CalibrationOptions,
    exclude: Sequence[str] = (),
    should_stop: Callable[[], bool] | None = None,
) -> Iterator[CalibrationProgress]:
    """The whole calibration as a generator (for the GUI worker); returns the result."""
    size = check_same_size(views)
    detections = []
    for prog in detect_views(views, pattern, options):
        detections.append(prog.detection)
        yield prog
        if should_stop and should_stop():
            return None
    yield CalibrationProgress("calibrate", 0, 1, "calibrating...")
    result = yield from calibration_steps(
        detections, pattern, options, size, exclude, views, should_stop
    )
    return result


def calibrate_views(
    views: Sequence[View],
    pattern: PatternSpec,
    options: CalibrationOptions,
    progress: Callable[[CalibrationProgress], None] | None = None,
) -> CalibrationResult:
    """Run `calibration_job` to the end (CLI, tests)."""
    gen = calibration_job(views, pattern, options)
    while True:
        try:
            msg = next(gen)
        except StopIteration as stop:
            return stop.value
        if progress:
            progress(msg)


# --------------------------------------------------------------------- files
def save_calibration(result: CalibrationResult, path: str | Path, camera_name: str = "") -> Path:
    """Write the calibration file atomically (a failed save leaves the old file intact)."""
    return save_camera(result.to_camera_model(camera_name), path)


def save_features_csv(result: CalibrationResult, path: str | Path) -> Path:
    """The detected pattern points of every used view, as CSV (view, point, u_px, v_px, x_mm, y_mm)."""
    from app.core.fileio import atomic_write_text

    obj = result.pattern.object_points()
    lines = ["view,point,u_px,v_px,x_mm,y_mm"]
    for name, pts in zip(result.view_names, result.image_points):
        for i, (uv, xy) in enumerate(zip(np.asarray(pts).reshape(-1, 2), obj)):
            lines.append(f"{name},{i},{uv[0]:.4f},{uv[1]:.4f},{xy[0]:g},{xy[1]:g}")
    path = Path(path)
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path
