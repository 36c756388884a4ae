"""Calibrating a camera from detected views.

`calibration_job(views, pattern, options)` is the whole task as a generator: it yields a
`CalibrationProgress` per detected view and per refinement round and returns a
`CalibrationResult`. `calibrate_detections(...)` recalibrates from stored detections (for example
after the user removed a bad view) without searching the images again.

The steps after detection: one board orientation in every view and views that do not fit left
out (consistency.py), then unbiased circle centres (`options.centres`): `conic` predicts the
centroid of each circle's distorted image (conic.py); `rectify` re-measures the dots in
fronto-parallel views (refine.py); `none` uses the measured centroids.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Callable, Generator, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from app.core.calibration.conic import centroid_bias, estimate_radius
from app.core.calibration.consistency import (
    diagnose_view,
    fit_views,
    resolve_orientation,
)
from app.core.calibration.detect import GridNotFound, find_chessboard, find_circle_grid, preprocess
from app.core.calibration.fit import coverage, solve_points
from app.core.calibration.patterns import (
    MIN_VIEWS,
    RECOMMENDED_VIEWS,
    CalibrationError,
    CalibrationOptions,
    PatternSpec,
)
from app.core.calibration.quality import (
    STD_NAMES,
    CalibrationResult,
    Detection,
    uncovered_regions,
)
from app.core.calibration.refine import refine_view_points
from app.core.camera import save_camera


@dataclass
class View:
    """One calibration image: where it came from and its grey pixels."""

    name: str
    image: np.ndarray  # grey (or BGR) uint8, as read


@dataclass(frozen=True)
class CalibrationProgress:
    stage: str  # "detect" | "calibrate" | "refine"
    done: int
    total: int
    message: str
    detection: Detection | None = None
    index: int = -1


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
    if pattern.kind == "chessboard":
        pts = find_chessboard(grey, pattern)
        if pts is None:
            return Detection(
                view.name, False, message=f"no {pattern.describe()} found; the view is skipped"
            )
        return Detection(view.name, True, pts, pts.copy())
    try:
        found = find_circle_grid(grey, pattern, False, prefer_dark)
    except GridNotFound as exc:
        return Detection(view.name, False, message=f"no full {pattern.describe()}: {exc}")
    assert found is not None
    return Detection(
        view.name,
        True,
        found.points,
        found.points.copy(),
        found.dark,
        found.note,
        found.areas_px,
        list(found.alternatives),
        found.ambiguous,
        found.blur_px,
    )


# --------------------------------------------------------------------- calibration
# --------------------------------------------------------------------- calibration
def _too_few(detections: Sequence[Detection], used: list, pattern: PatternSpec, extra: dict):
    found_names = [d.name for d in detections if d.found]
    missing = [d.name for d in detections if not d.found]
    detail = f" (found in {', '.join(found_names[:6])})" if found_names else ""
    hint = (
        " Check the pattern type and size: --cols/--rows count inner corners for a "
        "chessboard and circles for a circle grid."
        if len(found_names) < MIN_VIEWS
        else ""
    )
    why = ""
    if extra:
        why = " Left out: " + "; ".join(f"{n}: {r}" for n, r in list(extra.items())[:3]) + "."
    reasons = [d.message for d in detections if not d.found and d.message]
    seen = f" ({reasons[0]})" if reasons else ""
    raise CalibrationError(
        f"Only {len(used)} usable view(s) of the {pattern.describe()}{detail}, "
        f"{len(missing)} without it{seen}; at least {MIN_VIEWS} are needed and "
        f"{RECOMMENDED_VIEWS} or more are recommended.{hint}{why}"
    )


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
    """Calibrate from detections (with the views, the rectify method can re-measure)."""
    gen = calibration_steps(detections, pattern, options, image_size, exclude, views, should_stop)
    while True:
        try:
            msg = next(gen)
        except StopIteration as stop:
            return stop.value
        if progress:
            progress(msg)


def _conic_rounds(used, pattern, size, options, sol, should_stop):
    """Discocal-style correction: fit each circle's distorted-image centroid (conic.py)."""
    obj = pattern.object_points().astype(np.float64)
    meas = [np.asarray(d.points, np.float64) for d in used]
    areas = [
        np.asarray(d.areas_px, np.float64) if d.areas_px is not None else np.full(len(obj), np.nan)
        for d in used
    ]
    points = [m.astype(np.float32) for m in meas]
    history = [sol.rms]
    prev = None
    rounds = max(1, options.max_refine_iterations)
    for round_no in range(1, rounds + 1):
        if should_stop and should_stop():
            break
        radius = estimate_radius(obj, areas, sol.rvecs, sol.tvecs, sol.camera_matrix, sol.dist)
        if radius is None or not np.isfinite(radius) or radius <= 0:
            break
        bias = [
            centroid_bias(obj, radius, r, t, sol.camera_matrix, sol.dist)
            for r, t in zip(sol.rvecs, sol.tvecs)
        ]
        new_points = [(m - b).astype(np.float32) for m, b in zip(meas, bias)]
        try:
            new = solve_points(new_points, pattern, size, options)
        except CalibrationError:
            break
        history.append(new.rms)
        change = (
            float("inf")
            if prev is None
            else max(float(np.abs(b - p).max()) for b, p in zip(bias, prev))
        )
        prev = bias
        sol, points = new, new_points
        yield CalibrationProgress(
            "refine",
            round_no,
            rounds,
            f"centre correction round {round_no}: RMS {new.rms:.3f} px "
            f"(board circle radius {radius:.2f} mm)",
        )
        if change < 2e-3:
            break
    return sol, points, history


def _rectify_rounds(used, pattern, size, options, sol, views, should_stop):
    """Iterative refinement: re-measure the dots in fronto-parallel views (refine.py)."""
    points = [np.asarray(d.points, np.float32) for d in used]
    history = [sol.rms]
    by_name = {v.name: v for v in views}
    greys = {}
    for d in used:
        # measure on the camera's own intensities: equalization (CLAHE) helps finding
        # the dots but its tile-wise contrast changes would pull the centroids
        img = preprocess(by_name[d.name].image, replace(options, equalize=False))
        greys[d.name] = img if d.dark else 255 - img
    rounds = max(0, options.max_refine_iterations)
    for round_no in range(1, rounds + 1):
        if should_stop and should_stop():
            break
        new_points = [
            refine_view_points(greys[d.name], pattern, sol.camera_matrix, sol.dist, r, t, p)
            for d, r, t, p in zip(used, sol.rvecs, sol.tvecs, points)
        ]
        try:
            new_sol = solve_points(new_points, pattern, size, options)
        except CalibrationError:
            break
        history.append(new_sol.rms)
        yield CalibrationProgress(
            "refine",
            round_no,
            rounds,
            f"centre correction round {round_no}: RMS {new_sol.rms:.3f} px",
        )
        if new_sol.rms >= sol.rms * 0.995:
            if new_sol.rms < sol.rms:
                sol, points = new_sol, new_points
            break
        sol, points = new_sol, new_points
    return sol, points, history


def calibration_steps(
    detections: Sequence[Detection],
    pattern: PatternSpec,
    options: CalibrationOptions,
    image_size: tuple[int, int],
    exclude: Sequence[str] = (),
    views: Sequence[View] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> Generator[CalibrationProgress, None, CalibrationResult]:
    """`calibrate_detections` as a generator: yields one message per refinement round."""
    if isinstance(exclude, str):
        exclude = [exclude]
    excluded = set(exclude)
    used = [d for d in detections if d.found and d.name not in excluded]
    found_names = [d.name for d in detections if d.found]
    if len(used) < MIN_VIEWS:
        _too_few(detections, used, pattern, {})
    method = options.centres if pattern.is_circles else "none"
    used, left_out = resolve_orientation(used, pattern, image_size, options)
    if len(used) < MIN_VIEWS:
        _too_few(detections, used, pattern, left_out)
    used, sol, misfits = fit_views(used, pattern, image_size, options)
    left_out.update(misfits)
    rms_plain = sol.rms if method != "none" else None
    points = [np.asarray(d.points, np.float32) for d in used]
    history: list[float] = []
    if method == "conic":
        sol, points, history = yield from _conic_rounds(
            used, pattern, image_size, options, sol, should_stop
        )
    elif method == "rectify" and views is not None:
        sol, points, history = yield from _rectify_rounds(
            used, pattern, image_size, options, sol, views, should_stop
        )
    settled = {d.name: d for d in used}
    std = {n: float(v) for n, v in zip(STD_NAMES, sol.std_intrinsics[: len(STD_NAMES)])}
    heat, pct = coverage(points, image_size)
    tilts = [
        float(np.degrees(np.arccos(min(1.0, abs(cv2.Rodrigues(r)[0][2, 2]))))) for r in sol.rvecs
    ]
    result = CalibrationResult(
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
        # the used views in the order the calibration settled on (orientation)
        detections=[settled.get(d.name, d) for d in detections],
        excluded=[n for n in exclude if n in found_names],
        rms_before_correction_px=rms_plain,
        refine_rms_history_px=history,
        coverage_map=heat,
        coverage_pct=pct,
        date=_dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        centre_method=method,
        left_out=left_out,
        uncovered_regions=uncovered_regions(heat),
        max_tilt_deg=max(tilts) if tilts else 0.0,
    )
    blur = np.array([d.blur_px for d in used], np.float64)
    blur_med = float(np.nanmedian(blur)) if np.isfinite(blur).any() else float("nan")
    for name in result.bad_views():
        i = result.view_names.index(name)
        result.view_reasons[name] = diagnose_view(used[i], points[i], pattern, sol, blur_med)
    return result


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
) -> Generator[CalibrationProgress, None, CalibrationResult | None]:
    """The whole calibration as a generator (for the GUI worker); returns the result."""
    size = check_same_size(views)
    detections: list[Detection] = []
    for prog in detect_views(views, pattern, options):
        assert prog.detection is not None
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
