"""`python -m app calibrate`: calibrate a camera from views of a chessboard or circle grid.

    python -m app calibrate --pattern chessboard --cols 11 --rows 8 --spacing 20 images/ --out cam.yaml
    python -m app calibrate --pattern circles --cols 7 --rows 6 --spacing 30 --invert \\
        --ellipse-correction board.avi --out flir.yaml --json
    python -m app calibrate --benchmark --json      # synthetic heated boards, known intrinsics

Progress goes to stderr, the result to stdout (`--json`: one JSON object).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
import time
from pathlib import Path

import numpy as np

NAME = "calibrate"
HELP = (
    "calibrate a camera from images, a video or a live camera showing a chessboard or circle grid"
)
DESCRIPTION = (
    "Calibrate a camera from views of a chessboard (--cols/--rows = inner corners per row, rows) "
    "or a symmetric / asymmetric circle grid (circles per row, rows). INPUTs are image files, "
    "folders, globs, video files or a camera index. Views without the pattern are listed and "
    "skipped; at least 3 usable views are needed, 10 or more recommended."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "inputs",
        nargs="*",
        metavar="INPUT",
        help="images, folders, globs, videos or a camera index",
    )
    parser.add_argument(
        "--pattern", choices=("chessboard", "circles", "acircles"), default="chessboard"
    )
    parser.add_argument(
        "--cols", type=int, default=None, help="points per row (inner corners for a chessboard)"
    )
    parser.add_argument("--rows", type=int, default=None, help="rows of points")
    parser.add_argument(
        "--spacing",
        type=float,
        default=None,
        metavar="MM",
        help="square size / circle spacing in mm",
    )
    parser.add_argument(
        "--ellipse-correction",
        action="store_true",
        help="circle grids: ellipse-fitted centres refined in fronto-parallel views",
    )
    parser.add_argument(
        "--invert",
        action="store_true",
        help="Infra-Red camera: swap dark and bright before detection",
    )
    parser.add_argument(
        "--equalize", action="store_true", help="histogram equalization (CLAHE) before detection"
    )
    parser.add_argument(
        "--equalize-level", type=float, default=2.0, help="CLAHE clip limit (default 2)"
    )
    parser.add_argument("--fix-aspect-ratio", action="store_true", help="keep fx/fy = 1")
    parser.add_argument(
        "--no-tangential", action="store_true", help="assume zero tangential distortion"
    )
    parser.add_argument(
        "--save-features",
        action="store_true",
        help="also write the detected points (FILE.features.csv and in the YAML)",
    )
    parser.add_argument("--camera-name", default="", help="name stored in the calibration file")
    parser.add_argument(
        "--max-views", type=int, default=20, help="video/camera: views to keep (default 20)"
    )
    parser.add_argument(
        "--every",
        type=int,
        default=0,
        help="video: try every Nth frame (default: spread over the video)",
    )
    parser.add_argument(
        "--backend",
        default=None,
        choices=("auto", "any", "dshow", "msmf", "v4l2"),
        help="camera capture backend (default: the one in the settings)",
    )
    parser.add_argument(
        "--out",
        default=None,
        metavar="FILE.yaml",
        help="calibration file to write (default: calibration_files/<date>.yaml)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--benchmark",
        action="store_true",
        help="calibrate synthetic heated circle grids with known intrinsics (no INPUT)",
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="benchmark: random seed of the board poses"
    )


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    from app.core.calibration import (
        CalibrationError,
        CalibrationOptions,
        PatternSpec,
        calibrate_views,
        load_views,
        save_calibration,
        save_features_csv,
    )
    from app.core.paths import calibration_dir

    options = CalibrationOptions(
        equalize=args.equalize,
        equalize_level=args.equalize_level,
        invert=args.invert,
        fix_aspect_ratio=args.fix_aspect_ratio,
        tangential=not args.no_tangential,
        ellipse_correction=args.ellipse_correction,
        save_features=args.save_features,
    )
    if args.benchmark:
        return _benchmark(args)
    missing = [n for n in ("cols", "rows", "spacing") if getattr(args, n) is None]
    if missing:
        raise CalibrationError(
            f"Give the pattern size: {', '.join('--' + m for m in missing)} (for example "
            "--cols 9 --rows 6 --spacing 25)."
        )
    if not args.inputs:
        raise CalibrationError(
            "Give the calibration images: files, folders, globs, a video or a camera index."
        )
    pattern = PatternSpec(args.pattern, args.cols, args.rows, args.spacing)
    out = (
        Path(args.out)
        if args.out
        else calibration_dir() / (f"calibration_{_dt.datetime.now():%Y%m%d_%H%M%S}.yaml")
    )
    views = load_views(
        args.inputs,
        pattern,
        options,
        max_views=args.max_views,
        every=args.every,
        backend=args.backend or _settings_backend(),
        progress=None if args.json else _say,
    )
    _say(f"{len(views)} view(s); searching for the {pattern.describe()}")

    def progress(p) -> None:
        _say(f"[{p.done}/{p.total}] {p.message}" if p.stage != "calibrate" else p.message)

    result = calibrate_views(views, pattern, options, progress)
    path = save_calibration(result, out, camera_name=args.camera_name)
    features = (
        save_features_csv(result, path.with_suffix(".features.csv")) if args.save_features else None
    )
    if args.json:
        data = result.as_dict()
        data["out"] = str(path)
        if features:
            data["features_csv"] = str(features)
        print(json.dumps(data))
    else:
        _print_summary(result, path)
    return 0


def _settings_backend() -> str:
    from app.core.settings import load_settings_or_defaults

    settings, _warning = load_settings_or_defaults()
    return settings.camera_backend


def _print_summary(result, path: Path) -> None:
    print(f"views used: {result.views_used} of {result.views_total}")
    for name in result.skipped_views:
        print(f"  skipped (no pattern): {name}")
    print(f"RMS reprojection error: {result.rms_px:.3f} px ({result.quality})")
    if result.rms_before_correction_px is not None:
        print(f"  before ellipse correction: {result.rms_before_correction_px:.3f} px")
    s = result.std_intrinsics
    print(
        f"fx {result.fx:.2f} ± {s.get('fx', 0):.2f} px, fy {result.fy:.2f} ± {s.get('fy', 0):.2f} px"
    )
    print(
        f"cx {result.cx:.2f} ± {s.get('cx', 0):.2f} px, cy {result.cy:.2f} ± {s.get('cy', 0):.2f} px"
    )
    d = result.distortion_coefficients.ravel()
    print("distortion (k1 k2 p1 p2 k3): " + " ".join(f"{v:.5f}" for v in d))
    print(f"pattern coverage: {result.coverage_pct:.0f} % of the image")
    for name, err in zip(result.view_names, result.per_view_rms_px):
        print(f"  {name}: {err:.3f} px")
    for line in result.advice():
        print(f"advice: {line}")
    print(f"wrote {path}")


def _benchmark(args: argparse.Namespace) -> int:
    """Synthetic heated circle grids (soft blobs, noise, vignetting, uneven heating, distortion)."""
    from app.core.calibration import CalibrationOptions, PatternSpec, View, calibrate_views
    from app.core.simulate.targets import TargetScene, render_views

    pattern = PatternSpec("circles", args.cols or 7, args.rows or 6, args.spacing or 30.0)
    scene = TargetScene(seed=args.seed)
    t0 = time.perf_counter()
    synth = render_views(pattern, 15, scene, seed=args.seed)
    views = [View(n, img) for n, img in zip(synth.names, synth.images)]
    truth = {"fx": scene.fx, "fy": scene.fy, "cx": scene.cx, "cy": scene.cy}
    report: dict = {
        "truth": truth,
        "views": len(views),
        "render_s": round(time.perf_counter() - t0, 2),
    }
    # the floor: OpenCV's own circle-grid detector with default settings, on the inverted
    # images (it looks for dark dots; heated dots are bright)
    import cv2

    found = [
        cv2.findCirclesGrid(255 - img, pattern.size, flags=cv2.CALIB_CB_SYMMETRIC_GRID)
        for img in synth.images
    ]
    ok_points = [c.reshape(-1, 2) for ok, c in found if ok]
    floor: dict = {"views_found": len(ok_points)}
    if len(ok_points) >= 3:
        obj = [pattern.object_points()] * len(ok_points)
        size = (scene.image_width, scene.image_height)
        rms, k, *_ = cv2.calibrateCamera(obj, ok_points, size, None, None)
        est = {"fx": k[0, 0], "fy": k[1, 1], "cx": k[0, 2], "cy": k[1, 2]}
        floor["rms_px"] = float(rms)
        floor["error_pct"] = {
            key: 100.0 * (float(est[key]) - truth[key]) / truth[key] for key in truth
        }
    report["opencv_default_inverted"] = floor
    for label, ellipse in (("plain", False), ("ellipse_correction", True)):
        t = time.perf_counter()
        res = calibrate_views(views, pattern, CalibrationOptions(ellipse_correction=ellipse))
        est = {"fx": res.fx, "fy": res.fy, "cx": res.cx, "cy": res.cy}
        err_pct = {k: 100.0 * (est[k] - truth[k]) / truth[k] for k in truth}
        point_err = []
        for pts, true in zip(res.image_points, synth.true_points):
            d = np.linalg.norm(np.asarray(pts)[:, None, :] - true[None, :, :], axis=2)
            point_err.append(d.min(axis=1))
        report[label] = {
            "views_used": res.views_used,
            "rms_px": res.rms_px,
            "intrinsics": est,
            "error_pct": err_pct,
            "max_abs_error_pct": max(abs(v) for v in err_pct.values()),
            "point_error_vs_truth_px": float(np.mean(np.concatenate(point_err))),
            "seconds": round(time.perf_counter() - t, 2),
        }
        if ellipse:
            report[label]["rms_history_px"] = res.refine_rms_history_px
    if args.json:
        print(json.dumps(report))
    else:
        floor = report["opencv_default_inverted"]
        line = f"{'OpenCV default':>18}: {floor['views_found']} of {len(views)} views"
        if "rms_px" in floor:
            e = floor["error_pct"]
            line += (
                f", RMS {floor['rms_px']:.3f} px, fx {e['fx']:+.3f} % fy {e['fy']:+.3f} % "
                f"cx {e['cx']:+.3f} % cy {e['cy']:+.3f} %"
            )
        print(line)
        for label in ("plain", "ellipse_correction"):
            r = report[label]
            e = r["error_pct"]
            print(
                f"{label:>18}: {r['views_used']} of {len(views)} views, RMS {r['rms_px']:.3f} px, "
                f"point error {r['point_error_vs_truth_px']:.3f} px, fx {e['fx']:+.3f} % "
                f"fy {e['fy']:+.3f} % cx {e['cx']:+.3f} % cy {e['cy']:+.3f} %"
            )
    return 0
