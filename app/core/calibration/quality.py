"""A calibration's result: the figures, the per-view verdicts, the coverage and the advice.

Per-view verdicts: a view whose RMS is far above the others (`bad_view_threshold_px`) is
flagged with the likely reason, judged from what the detection measured in that view:
- *ordering*: another order of its points (a turn or mirror of the board) fits much better;
- *blur*: its dots' edges are much softer than in the other views;
- *detection*: otherwise (some dots measured badly, a reflection, a dot partly hidden).
Views the calibration left out (orientation that cannot be told, views that do not fit the
others) are listed with their reason in `left_out`.

Coverage: the share of the image the boards covered, and which ninths of the image (corners,
edges, centre) the boards hardly reached (under 30 % of it); the advice names them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.core.calibration.patterns import (
    GOOD_RMS_PX,
    PATTERN_LABELS,
    RECALIBRATE_RMS_PX,
    RECOMMENDED_VIEWS,
    CalibrationOptions,
    PatternSpec,
)
from app.core.camera import CameraModel

STD_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
REGION_NAMES = (
    ("top-left corner", "top edge", "top-right corner"),
    ("left edge", "centre", "right edge"),
    ("bottom-left corner", "bottom edge", "bottom-right corner"),
)


@dataclass
class Detection:
    name: str
    found: bool
    points: np.ndarray | None = None  # (N,2) float32 raw px, board order (measured centroids)
    plain_points: np.ndarray | None = None  # the points as first measured (before correction)
    dark: bool = True
    message: str = ""
    areas_px: np.ndarray | None = None  # circle grids: area of each dot's region
    alternatives: list[np.ndarray] = field(default_factory=list)  # other orders (symmetries)
    ambiguous: bool = False  # the orientation cannot be told from this view alone
    blur_px: float = float("nan")  # circle grids: typical edge blur (Gaussian sigma, px)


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
    rms_before_correction_px: float | None = None  # centre correction: plain blob centroids
    rms_ellipse_fit_px: float | None = None  # kept for old files and callers
    refine_rms_history_px: list[float] = field(default_factory=list)
    coverage_map: np.ndarray | None = None  # float32, views covering each 4x4 px block
    coverage_pct: float = 0.0
    date: str = ""
    centre_method: str = "none"
    left_out: dict[str, str] = field(default_factory=dict)  # view -> why the solver left it out
    view_reasons: dict[str, str] = field(default_factory=dict)  # flagged view -> likely reason
    uncovered_regions: list[str] = field(default_factory=list)
    max_tilt_deg: float = 0.0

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
        return max(2.5 * med, med + 0.25, 0.3)

    def bad_views(self) -> list[str]:
        limit = self.bad_view_threshold_px()
        return [n for n, e in zip(self.view_names, self.per_view_rms_px) if e > limit]

    def worst_views(self, count: int = 3) -> list[str]:
        """The views with the largest RMS, worst first."""
        order = np.argsort(-np.asarray(self.per_view_rms_px))
        return [self.view_names[int(i)] for i in order[:count]]

    def skip_reasons(self) -> dict[str, str]:
        """Every view not used and why (no pattern, left out by the solver, removed)."""
        out = {d.name: d.message or "no pattern found" for d in self.detections if not d.found}
        out.update(self.left_out)
        out.update({n: "removed by you" for n in self.excluded})
        return out

    def advice(self) -> list[str]:
        out = []
        rms = self.rms_px
        if self.recommend_recalibration:
            worst = ", ".join(self.worst_views())
            out.append(
                f"Recalibrate: the RMS error {rms:.3f} px is above {RECALIBRATE_RMS_PX:.1f} px "
                f"(worst views: {worst}). Remove those or take a new set of views (sharp, "
                "evenly heated pattern, held still)."
            )
        elif rms < GOOD_RMS_PX:
            out.append(f"Good: the RMS error {rms:.3f} px is below {GOOD_RMS_PX:.1f} px.")
        else:
            out.append(
                f"Acceptable: the RMS error {rms:.3f} px is below {RECALIBRATE_RMS_PX:.1f} px "
                f"({GOOD_RMS_PX:.1f} px or less is good)."
            )
        if self.views_used < RECOMMENDED_VIEWS:
            out.append(
                f"Add views: use at least {RECOMMENDED_VIEWS} (this calibration has "
                f"{self.views_used}), with the pattern at different angles and in every part of "
                "the image."
            )
        if self.uncovered_regions:
            out.append(
                f"The pattern covered {self.coverage_pct:.0f} % of the image and never reached "
                f"the {', '.join(self.uncovered_regions)}: add views with the pattern there, "
                "where lens distortion is largest."
            )
        elif self.coverage_pct < 50.0:
            out.append(
                f"The pattern covered only {self.coverage_pct:.0f} % of the image: add views "
                "with the pattern near the edges and corners."
            )
        if self.views_used and self.max_tilt_deg < 20.0:
            out.append(
                f"Add tilted views: the board was never tilted more than {self.max_tilt_deg:.0f}° "
                "to the camera; 30-50° tilts pin down the focal length."
            )
        bad = self.bad_views()
        if bad:
            why = "; ".join(f"{n}: {self.view_reasons.get(n, 'detection')}" for n in bad[:4])
            out.append(
                f"{len(bad)} view(s) fit much worse than the others ({why}"
                f"{'; ...' if len(bad) > 4 else ''}); remove them and the calibration updates."
            )
        if self.left_out:
            names = ", ".join(list(self.left_out)[:4])
            out.append(
                f"{len(self.left_out)} view(s) were left out ({names}{'...' if len(self.left_out) > 4 else ''}): "
                "see the table for why."
            )
        if self.skipped_views:
            out.append(f"{len(self.skipped_views)} view(s) without the whole pattern were skipped.")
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
            "ellipse_correction": bool(self.centre_method != "none"),
            "centre_method": self.centre_method,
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
        bad = set(self.bad_views())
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
            "views_left_out": dict(self.left_out),
            "skip_reasons": self.skip_reasons(),
            "rms_px": float(self.rms_px),
            "per_view_rms_px": [float(e) for e in self.per_view_rms_px],
            "per_view": [
                {
                    "name": n,
                    "rms_px": float(e),
                    "flagged": n in bad,
                    "reason": self.view_reasons.get(n, "") if n in bad else "",
                }
                for n, e in zip(self.view_names, self.per_view_rms_px)
            ],
            "worst_views": self.worst_views(),
            "camera_matrix": self.camera_matrix.tolist(),
            "distortion_coefficients": self.distortion_coefficients.ravel().tolist(),
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "std_intrinsics": dict(self.std_intrinsics),
            "coverage_pct": float(self.coverage_pct),
            "uncovered_regions": list(self.uncovered_regions),
            "centre_method": self.centre_method,
            "quality": self.quality,
            "recommend_recalibration": bool(self.recommend_recalibration),
            "advice": self.advice(),
            "date": self.date,
        }
        if self.centre_method != "none" and self.rms_before_correction_px is not None:
            out["rms_before_ellipse_correction_px"] = float(self.rms_before_correction_px)
            out["rms_after_ellipse_correction_px"] = float(self.rms_px)
            out["refine_rms_history_px"] = [float(v) for v in self.refine_rms_history_px]
        return out


def uncovered_regions(heat: np.ndarray) -> list[str]:
    """Names of the ninths of the image (corners, edges, centre) that no pattern reached."""
    h, w = heat.shape
    out = []
    for i in range(3):
        for j in range(3):
            cell = heat[i * h // 3 : (i + 1) * h // 3, j * w // 3 : (j + 1) * w // 3]
            if cell.size and np.count_nonzero(cell) < 0.3 * cell.size:
                out.append(REGION_NAMES[i][j])
    return out
