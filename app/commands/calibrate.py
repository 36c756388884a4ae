"""`python -m app calibrate`: calibrate a camera from views of a chessboard or circle grid.

    python -m app calibrate --pattern chessboard --cols 11 --rows 8 --spacing 20 images/ --out cam.yaml
    python -m app calibrate --pattern circles --cols 7 --rows 6 --spacing 30 --invert \\
        --ellipse-correction board.avi --out flir.yaml --json
    python -m app calibrate --bench [--json]       # rendered thermal boards, known intrinsics

Circle-grid centres are made unbiased under perspective and lens distortion by default
(`--centres conic`; `rectify` re-measures in fronto-parallel views; `none` turns it off).
Progress goes to stderr (a bar, on a terminal only), the result to stdout (`--json`: one JSON
object). Exit 0 for a usable calibration, 1 when its RMS is above 1 px (the file is written, but
the output says "recalibrate" and names the worst views), 2 for bad input.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
from pathlib import Path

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
    from app.commands.options import add_backend_argument, number, ranged
    from app.core.calibration import CENTRE_METHODS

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
        "--cols",
        type=number("pattern_points", "--cols"),
        default=None,
        help="points per row (inner corners for a chessboard), 2-40",
    )
    parser.add_argument(
        "--rows", type=number("pattern_points", "--rows"), default=None, help="rows of points, 2-40"
    )
    parser.add_argument(
        "--spacing",
        type=number("spacing_mm", "--spacing"),
        default=None,
        metavar="MM",
        help="square size / circle spacing in mm",
    )
    parser.add_argument(
        "--centres",
        choices=CENTRE_METHODS,
        default=None,
        help="circle grids: how centres are made unbiased (default conic: fit the centroid of "
        "each circle's distorted image; rectify: re-measure in fronto-parallel views; none)",
    )
    parser.add_argument(
        "--ellipse-correction",
        action="store_true",
        help="circle grids: the default centre correction (kept for old scripts)",
    )
    parser.add_argument(
        "--max-rounds",
        type=ranged(0, 20, "--max-rounds", integer=True),
        default=6,
        help="centre correction: at most this many rounds (0-20, default 6)",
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
        "--equalize-level",
        type=number("equalize_level", "--equalize-level"),
        default=2.0,
        help="CLAHE clip limit (0.5-20, default 2)",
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
        "--max-views",
        type=ranged(1, 500, "--max-views", integer=True),
        default=20,
        help="video/camera: views to keep (1-500, default 20)",
    )
    parser.add_argument(
        "--every",
        type=ranged(0, 1_000_000, "--every", integer=True),
        default=0,
        help="video: try every Nth frame (default 0: spread over the video)",
    )
    add_backend_argument(parser)
    parser.add_argument(
        "--out",
        default=None,
        metavar="FILE.yaml",
        help="calibration file to write (default: calibration_files/<date>.yaml)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--bench",
        "--benchmark",
        dest="bench",
        action="store_true",
        help="calibrate rendered thermal boards with known intrinsics with every centre method "
        "(no INPUT)",
    )
    parser.add_argument(
        "--bench-views",
        type=ranged(3, 60, "--bench-views", integer=True),
        default=None,
        help="bench: views per set (3-60; default: each set's own, 15-24)",
    )
    parser.add_argument(
        "--bench-seed",
        type=ranged(0, 1_000_000, "--bench-seed", integer=True),
        default=0,
        help="bench: another draw of the poses and noise (0-1000000, default 0)",
    )


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    from app.commands.progress import CliProgress, is_terminal
    from app.core.calibration import (
        BEST_CENTRE_METHOD,
        CalibrationError,
        CalibrationOptions,
        PatternSpec,
        calibrate_views,
        load_views,
        save_calibration,
        save_features_csv,
    )
    from app.core.paths import calibration_dir

    if args.bench:
        return _bench(args)
    centres = args.centres or BEST_CENTRE_METHOD
    options = CalibrationOptions(
        equalize=args.equalize,
        equalize_level=args.equalize_level,
        invert=args.invert,
        fix_aspect_ratio=args.fix_aspect_ratio,
        tangential=not args.no_tangential,
        ellipse_correction=centres != "none",
        save_features=args.save_features,
        max_refine_iterations=args.max_rounds,
        centre_method=centres,
    )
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
    terminal = is_terminal(sys.stderr)
    views = load_views(
        args.inputs,
        pattern,
        options,
        max_views=args.max_views,
        every=args.every,
        backend=args.backend or _settings_backend(),
        progress=None,
    )
    with CliProgress("calibrate", total=len(views), unit="views", disable=not terminal) as bar:

        def progress(p) -> None:
            if p.stage == "detect":
                bar.update_to(p.done, postfix=p.message[:60])
                if p.detection is not None and not p.detection.found:
                    _say(f"skipped {p.message}")
            else:
                bar.update_to(len(views), postfix=p.message[:60])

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
    return 1 if result.recommend_recalibration else 0


def _settings_backend() -> str:
    from app.core.settings import load_settings_or_defaults

    settings, _warning = load_settings_or_defaults()
    return settings.camera_backend


def _print_summary(result, path: Path) -> None:
    print(f"views used: {result.views_used} of {result.views_total}")
    for name, why in result.skip_reasons().items():
        print(f"  not used: {name}: {why}")
    print(f"RMS reprojection error: {result.rms_px:.3f} px ({result.quality})")
    if result.rms_before_correction_px is not None:
        print(
            f"  centre correction ({result.centre_method}): "
            f"{result.rms_before_correction_px:.3f} px before"
        )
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
    bad = set(result.bad_views())
    for name, err in zip(result.view_names, result.per_view_rms_px):
        flag = f"  <- {result.view_reasons.get(name, 'detection')}" if name in bad else ""
        print(f"  {name}: {err:.3f} px{flag}")
    for line in result.advice():
        print(f"advice: {line}")
    if result.recommend_recalibration:
        print(f"RECALIBRATE (worst views: {', '.join(result.worst_views())})")
    print(f"wrote {path}")


def _bench(args: argparse.Namespace) -> int:
    """Rendered thermal boards (app.core.calibration.bench), every centre method."""
    from app.commands.progress import CliProgress, is_terminal
    from app.core.calibration.bench import BENCH_SETS, format_report, run_bench

    with CliProgress(
        "bench", total=len(BENCH_SETS) * 3, unit="runs", disable=not is_terminal(sys.stderr)
    ) as bar:
        done = [0]

        def progress(msg: str) -> None:
            done[0] += 1
            bar.update_to(done[0], postfix=msg[:60])

        report = run_bench(BENCH_SETS, args.bench_views, progress, args.bench_seed)
    if args.json:
        print(json.dumps(report))
    else:
        print("\n".join(format_report(report)))
    return 0
