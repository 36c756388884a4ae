"""`python -m app homography`: set up the ground plane from four picks or from height and tilt."""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

import numpy as np

from app.commands.options import number, refuse_overwrite

NAME = "homography"
HELP = "set up the ground plane (homography file) from four picks or from camera height + tilt"
DESCRIPTION = (
    "Compute the ground-plane homography (undistorted pixel -> ground metres) and save it. "
    "Either four raw image points as clicked, in the order near-left, near-right, far-right, "
    "far-left, on the two mat edges, with the lane width W and the distances d1 (camera to the "
    "left edge, sideways), d2 (camera foot point to the rectangle's near side) and d3 (the "
    "rectangle's length); or the camera height with its tilt (degrees down) or the distance D "
    "ahead where the optical axis meets the road."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--calibration",
        default=None,
        help="camera calibration YAML (default: the shipped FLIR PathFindIR nominal file)",
    )
    parser.add_argument(
        "--points", help='four raw pixels "u1,v1 u2,v2 u3,v3 u4,v4" in the order NL NR FR FL'
    )
    parser.add_argument(
        "--lane-width", type=number("lane_width_m"), help="lane (mat) width W, metres"
    )
    parser.add_argument(
        "--d1", type=number("d1_m"), help="camera to the left mat edge, sideways, metres"
    )
    parser.add_argument(
        "--d2", type=number("d2_m"), help="camera foot point to the near side, metres"
    )
    parser.add_argument(
        "--d3", type=number("d3_m"), help="length of the rectangle along the road, metres"
    )
    parser.add_argument(
        "--height", type=number("height_m"), help="camera height above the road, metres"
    )
    parser.add_argument(
        "--tilt", type=number("tilt_deg"), help="camera tilt, degrees down from horizontal"
    )
    parser.add_argument(
        "--distance",
        type=number("distance_m"),
        help="distance ahead where the optical axis meets the road, m",
    )
    parser.add_argument(
        "--image-size", help="size WxH of the frames the points were picked on (checked)"
    )
    parser.add_argument(
        "--frame", help="the image the points were picked on (its size is checked; see --snap)"
    )
    parser.add_argument(
        "--snap",
        action="store_true",
        help="move the points sideways onto the mat edges found in --frame (sub-pixel)",
    )
    parser.add_argument("--out", required=True, help="homography YAML file to write")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def parse_points(text: str) -> np.ndarray:
    from app.core.ground import GroundPlaneError

    pairs = [p for p in re.split(r"[\s;]+", text.strip()) if p]
    pts: list[tuple[float, float]] = []
    readable = True
    for pair in pairs:
        parts = pair.split(",")
        try:
            if len(parts) != 2:
                raise ValueError
            pts.append((float(parts[0]), float(parts[1])))
        except ValueError:
            readable = False
            break
    if not readable or len(pts) != 4:
        raise GroundPlaneError(
            f'--points must be four pixel pairs "u1,v1 u2,v2 u3,v3 u4,v4" (NL NR FR FL); got '
            f'"{text}".'
        )
    return np.array(pts, dtype=np.float64)


def _parse_size(text: str | None) -> tuple[int, int] | None:
    from app.core.ground import GroundPlaneError

    if not text:
        return None
    m = re.fullmatch(r"\s*(\d+)\s*[xX*,]\s*(\d+)\s*", text)
    if not m:
        raise GroundPlaneError(f"--image-size must look like 320x240; got {text!r}.")
    return int(m.group(1)), int(m.group(2))


def _read_frame(path_text: str) -> np.ndarray:
    import cv2

    from app.core.frames.sources import to_grey_u8
    from app.core.ground import GroundPlaneError

    path = Path(path_text)
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED) if path.is_file() else None
    if image is None:
        raise GroundPlaneError(f"--frame {path} is missing or not an image file.")
    return to_grey_u8(image)


def _check_frame_fits(camera, size: tuple[int, int]) -> None:
    from app.core.errors import CameraError
    from app.core.ground import GroundPlaneError

    try:
        camera.check_image_size(size[0], size[1], what="The frames")
    except CameraError as exc:
        raise GroundPlaneError(str(exc)) from exc


def run(args: argparse.Namespace) -> int:
    from app.core.camera import load_camera
    from app.core.ground import (
        GeometricInputs,
        GroundPlaneError,
        PickInputs,
        ground_file_path,
        ground_from_height_tilt,
        ground_from_picks,
        ground_points,
        plane_warnings,
        save_ground,
        snap_picks_to_edges,
    )
    from app.core.paths import default_calibration_file

    calib_path = Path(args.calibration) if args.calibration else default_calibration_file()
    # the output must not replace what this command reads (e.g. --out cal.yaml)
    if Path(args.out).is_dir():
        raise GroundPlaneError(
            f"--out {args.out} is a folder; give a file name such as "
            f"{Path(args.out) / 'homography.yaml'}."
        )
    refuse_overwrite(ground_file_path(args.out), calib_path, args.frame)
    camera = load_camera(calib_path)
    size = _parse_size(args.image_size)
    picks_mode = args.points is not None
    geo_mode = args.height is not None
    if picks_mode == geo_mode:
        raise GroundPlaneError(
            "Give either --points with --lane-width --d1 --d2 --d3, or --height with --tilt "
            "(or --distance)."
        )
    if picks_mode:
        missing = [
            name
            for name, value in (
                ("--lane-width", args.lane_width),
                ("--d1", args.d1),
                ("--d2", args.d2),
                ("--d3", args.d3),
            )
            if value is None
        ]
        if missing:
            raise GroundPlaneError(f"With --points also give {', '.join(missing)} (metres).")
        points = parse_points(args.points)
        if args.frame:
            frame = _read_frame(args.frame)
            size = (frame.shape[1], frame.shape[0])
            if args.snap:
                _check_frame_fits(camera, size)
                snapped = snap_picks_to_edges(camera, frame, points)
                moved = np.hypot(*(snapped - points).T)
                print(
                    "snapped the points onto the mat edges (moved "
                    + ", ".join(f"{m:.2f}" for m in moved)
                    + " px)",
                    file=sys.stderr,
                )
                points = snapped
        elif args.snap:
            raise GroundPlaneError("--snap needs --frame IMAGE (the frame the points are on).")
        plane = ground_from_picks(
            camera,
            points,
            args.lane_width,
            args.d1,
            args.d2,
            args.d3,
            image_size=size,
            calibration_file=calib_path.name,
        )
    else:
        if args.tilt is None and args.distance is None:
            raise GroundPlaneError("With --height also give --tilt DEG or --distance D.")
        plane = ground_from_height_tilt(
            camera,
            args.height,
            args.tilt,
            distance_m=args.distance,
            image_size=size,
            calibration_file=calib_path.name,
        )
    out = save_ground(plane, args.out)
    print(f"wrote {out}", file=sys.stderr)

    hz = plane.horizon_row
    result: dict = {
        "file": str(out),
        "mode": plane.inputs.mode,
        "calibration": str(calib_path),
        "image_width": plane.image_width,
        "image_height": plane.image_height,
        "homography": plane.homography.tolist(),
        "horizon_row": hz if math.isfinite(hz) else None,
        "sky_row": plane.sky_row,
        "ground_row": plane.ground_row,
        "metres_per_pixel_at_ground_row": plane.metres_per_pixel(plane.ground_row),
    }
    if picks_mode:
        inp = plane.inputs
        assert isinstance(inp, PickInputs)
        undist = camera.undistort_points(inp.points_px)
        mapped = plane.to_ground(undist)
        truth = ground_points(args.lane_width, args.d1, args.d2, args.d3)
        result["points_px"] = inp.points_px.tolist()
        result["picks_m"] = mapped.tolist()
        result["ground_points_m"] = truth.tolist()
        result["pick_error_m"] = float(np.hypot(*(mapped - truth).T).max())
        for key in ("implied_height_m", "implied_tilt_deg", "implied_pan_deg"):
            if getattr(inp, key) is not None:
                result[key] = getattr(inp, key)
    else:
        geo = plane.inputs
        assert isinstance(geo, GeometricInputs)
        result["height_m"] = geo.height_m
        result["tilt_deg"] = geo.tilt_deg
        result["distance_m"] = geo.distance_m

    result["warnings"] = plane_warnings(plane)
    for warning in result["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"ground plane ({result['mode']}) saved to {out}")
        print(f"  {plane.describe()}")
        if picks_mode:
            for name, (x, y) in zip(("NL", "NR", "FR", "FL"), result["picks_m"]):
                print(f"  {name}: x = {x:+.3f} m, y = {y:.3f} m")
            if "implied_height_m" in result:
                print(
                    f"  implied camera height {result['implied_height_m']:.2f} m, "
                    f"tilt {result['implied_tilt_deg']:.1f} deg"
                )
    return 0
