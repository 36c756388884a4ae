"""The calibration benchmark: rendered thermal boards with known intrinsics, every centre method.

Each set is a camera (intrinsics and a strong barrel distortion), a board and a spread of poses,
rendered by `app.core.simulate.targets` with blur, vignetting, uneven heating, hot and dead
pixels and JPEG noise. Every set is calibrated with each centre method (`CENTRE_METHODS`) from the
same detections, and the report gives, per set and method: views found, views ordered wrongly
(compared with the true point order), fx/fy/cx/cy errors against the truth, the RMS, the mean
error of the control points against their true positions, and the time taken.

`python -m app calibrate --bench [--json]` prints it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from app.core.calibration.patterns import CENTRE_METHODS, CalibrationOptions, PatternSpec


@dataclass(frozen=True)
class BenchSet:
    name: str
    pattern: PatternSpec
    views: int
    scene_kwargs: dict = field(default_factory=dict)
    pose_kwargs: dict = field(default_factory=dict)
    about: str = ""


# the 640x512 camera (k1 -0.45) two sets share, and the image degradations all three share
_CAMERA_640x512: dict = dict(
    image_width=640,
    image_height=512,
    fx=520.0,
    fy=518.0,
    cx=322.0,
    cy=258.0,
    distortion=(-0.45, 0.12, 0.0005, -0.0003, 0.0),
)
_BOARD_NOISE: dict = dict(
    noise_sigma=2.5, vignetting=0.4, gradient=0.35, hot_pixels=8, jpeg_quality=80
)

BENCH_SETS: tuple[BenchSet, ...] = (
    BenchSet(
        "4x3 large circles, k1 -0.45",
        PatternSpec("circles", 4, 3, 40.0),
        24,
        dict(
            **_CAMERA_640x512,
            dot_radius_frac=0.40,
            heat_blur_mm_frac=0.06,
            optical_blur_px=1.5,
            **_BOARD_NOISE,
            seed=1,
        ),
        dict(width_frac=(0.6, 1.25), max_tilt_deg=50.0, cut_board=True),
        "640x512, circles 50-150 px, close-ups cut off at the border, bright dots",
    ),
    BenchSet(
        "5x7 asymmetric small dark dots, k1 -0.30",
        PatternSpec("acircles", 5, 7, 20.0),
        15,
        dict(
            image_width=640,
            image_height=480,
            fx=560.0,
            fy=556.0,
            cx=326.0,
            cy=236.0,
            distortion=(-0.30, 0.08, 0.0006, -0.0004, 0.0),
            dot_radius_frac=0.2,
            dark_dots=True,
            **_BOARD_NOISE,
            seed=2,
        ),
        dict(width_frac=(0.45, 0.8)),
        "640x480, circles ~12 px, dark on a lighter board",
    ),
    BenchSet(
        "7x6 medium circles, k1 -0.45",
        PatternSpec("circles", 7, 6, 30.0),
        15,
        dict(
            **_CAMERA_640x512,
            dot_radius_frac=0.32,
            optical_blur_px=1.3,
            **_BOARD_NOISE,
            seed=3,
        ),
        dict(width_frac=(0.5, 0.95), max_tilt_deg=45.0, cut_board=True),
        "640x512, circles 20-50 px",
    ),
)


def render_set(bench: BenchSet, views: int | None = None, seed: int = 0):
    """The rendered views (`SyntheticViews`) of one set (`seed`: another draw of its poses
    and noise)."""
    from app.core.simulate.targets import TargetScene, random_poses, render_views

    kwargs = dict(bench.scene_kwargs)
    kwargs["seed"] = int(kwargs.get("seed", 0)) + int(seed)
    scene = TargetScene(**kwargs)
    count = views or bench.views
    poses = random_poses(bench.pattern, scene, count, seed=scene.seed, **bench.pose_kwargs)
    return render_views(bench.pattern, count, scene, poses=poses, seed=scene.seed)


def wrongly_ordered(points: np.ndarray, truth: np.ndarray, pattern: PatternSpec) -> bool:
    """True when the detected order is not the true order up to a symmetry of the board.

    A board symmetry (a 180 or 90 degree turn of a symmetric grid) relabels the points as
    another rigid pose of the same board, which the solver fits as well as the true one; any
    other order (a mirror, a shifted row) is a wrong order.
    """
    from app.core.calibration.order import board_symmetries

    pts = np.asarray(points, np.float64).reshape(-1, 2)
    d = np.linalg.norm(pts[:, None, :] - truth[None, :, :], axis=2)
    nearest = np.argmin(d, axis=1)
    for perm in board_symmetries(pattern):
        if np.array_equal(nearest, perm):
            return False
    return True


def turned(points: np.ndarray, truth: np.ndarray, pattern: PatternSpec) -> bool:
    """True when the order is right up to a board symmetry other than the identity (the view's
    orientation differs from the true one)."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    nearest = np.argmin(np.linalg.norm(pts[:, None, :] - truth[None, :, :], axis=2), axis=1)
    return not np.array_equal(nearest, np.arange(len(truth))) and not wrongly_ordered(
        pts, truth, pattern
    )


def _errors_pct(result, scene) -> dict[str, float]:
    truth = {"fx": scene.fx, "fy": scene.fy, "cx": scene.cx, "cy": scene.cy}
    est = {"fx": result.fx, "fy": result.fy, "cx": result.cx, "cy": result.cy}
    return {k: 100.0 * (est[k] - truth[k]) / truth[k] for k in truth}


def run_bench(
    sets: tuple[BenchSet, ...] = BENCH_SETS,
    views: int | None = None,
    progress: Callable[[str], None] | None = None,
    seed: int = 0,
) -> dict:
    """Render, detect and calibrate every set with every centre method; the report as a dict."""
    from app.core.calibration.solve import View, calibrate_detections, detect_views

    report: dict = {"sets": [], "seed": int(seed)}
    for bench in sets:
        t0 = time.process_time()
        synth = render_set(bench, views, seed)
        render_s = time.process_time() - t0
        scene = synth.scene
        pattern = bench.pattern
        views_ = [View(n, img) for n, img in zip(synth.names, synth.images)]
        size = (scene.image_width, scene.image_height)
        t1 = time.process_time()
        dets = []
        for prog in detect_views(views_, pattern, CalibrationOptions()):
            assert prog.detection is not None
            dets.append(prog.detection)
        detect_s = time.process_time() - t1
        found = [d for d in dets if d.found]
        truths = dict(zip(synth.names, synth.true_points))
        wrong = [
            d.name for d in found if wrongly_ordered(np.asarray(d.points), truths[d.name], pattern)
        ]
        entry: dict = {
            "name": bench.name,
            "about": bench.about,
            "pattern": pattern.describe(),
            "views": len(views_),
            "views_found": len(found),
            "views_wrongly_ordered_by_detection": wrong,
            "render_s": round(render_s, 2),
            "detect_s": round(detect_s, 2),
            "methods": {},
        }
        for method in CENTRE_METHODS:
            t2 = time.process_time()
            options = replace(CalibrationOptions(), centre_method=method)
            res = calibrate_detections(dets, pattern, options, size, views=views_)
            err = _errors_pct(res, scene)
            point_err = []
            used_wrong = []
            used_turned = []
            for name, pts in zip(res.view_names, res.image_points):
                true = truths[name]
                p = np.asarray(pts, np.float64).reshape(-1, 2)
                if wrongly_ordered(p, true, pattern):
                    used_wrong.append(name)
                if turned(p, true, pattern):
                    used_turned.append(name)
                dd = np.linalg.norm(p[:, None, :] - true[None, :, :], axis=2)
                point_err.append(dd.min(axis=1))
            entry["methods"][method] = {
                "views_used": res.views_used,
                "views_wrongly_ordered": used_wrong,
                "views_turned": used_turned,
                "views_left_out": dict(res.left_out),
                "rms_px": round(res.rms_px, 4),
                "error_pct": {k: round(v, 4) for k, v in err.items()},
                "max_abs_error_pct": round(max(abs(v) for v in err.values()), 4),
                "point_error_vs_truth_px": round(float(np.mean(np.concatenate(point_err))), 4),
                "seconds": round(time.process_time() - t2, 2),
                "quality": res.quality,
            }
            if progress:
                progress(
                    f"{bench.name}: {method}: RMS {res.rms_px:.3f} px, "
                    f"max error {entry['methods'][method]['max_abs_error_pct']:.3f} %"
                )
        report["sets"].append(entry)
    return report


def format_report(report: dict) -> list[str]:
    """The report as text lines."""
    lines = []
    for s in report["sets"]:
        lines.append(
            f"{s['name']} ({s['about']}): {s['views_found']} of {s['views']} views found, "
            f"{len(s['views_wrongly_ordered_by_detection'])} ordered wrongly; detection "
            f"{s['detect_s']:.2f} s"
        )
        for method, r in s["methods"].items():
            e = r["error_pct"]
            lines.append(
                f"  {method:>8}: {r['views_used']} views ({len(r['views_wrongly_ordered'])} "
                f"ordered wrongly, {len(r['views_turned'])} turned), RMS {r['rms_px']:.3f} px, point error "
                f"{r['point_error_vs_truth_px']:.3f} px, fx {e['fx']:+.3f} % fy {e['fy']:+.3f} % "
                f"cx {e['cx']:+.3f} % cy {e['cy']:+.3f} % (max {r['max_abs_error_pct']:.3f} %), "
                f"{r['seconds']:.2f} s"
            )
    return lines
