"""`python -m app simulate SCENARIO --out DIR`: render a synthetic roller scene with its truth."""

from __future__ import annotations

import argparse
import json
import time

from app.commands.options import number as in_range

NAME = "simulate"
HELP = "render a synthetic IR roller scene (video, calibration, setup, truth, true pass map)"
DESCRIPTION = (
    "Render a synthetic roof-camera (LWIR) scene of a roller compacting a lane, or a street "
    "scene seen by a car-like camera (city-*), with exact ground truth in the homography's "
    "frame (y along the picked mat/lane edges; the first frame's heading is the start yaw). "
    "Writes video.avi, calibration.yaml, setup.json (rectangle picks and region rows), "
    "truth.csv and truth_passmap.csv/.png into the output folder. Use --benchmark to "
    "measure rendering speed on one core without writing anything."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from app.core.simulate import SCENARIOS

    parser.add_argument("scenario", nargs="?", help="one of: " + ", ".join(SCENARIOS))
    parser.add_argument("--list", action="store_true", help="list the scenarios and exit")
    parser.add_argument("--out", help="output folder (created if needed)")
    parser.add_argument(
        "--vibration",
        type=float,
        default=0.0,
        metavar="DEG",
        help="camera pitch/roll jitter, degrees RMS (default 0)",
    )
    parser.add_argument(
        "--moving-objects",
        action="store_true",
        help="add a paver ahead and a worker walking on the shoulder",
    )
    parser.add_argument(
        "--seed", type=in_range("seed", "--seed"), default=0, help="random seed (default 0)"
    )
    parser.add_argument(
        "--seconds",
        type=float,
        default=None,
        metavar="S",
        help="cut the scene short after S seconds",
    )
    _add_overrides(parser)
    parser.add_argument(
        "--benchmark",
        action="store_true",
        help="only measure rendering speed (frames/s, one core); writes nothing",
    )
    parser.add_argument(
        "--frames",
        type=in_range("frames", "--frames"),
        default=300,
        help="frames to render with --benchmark (default 300)",
    )
    parser.add_argument(
        "--radiometric",
        action="store_true",
        help="also write frames16/ (16-bit PNG counts), radiometric.yaml (counts -> C) and "
        "truth_temperature.csv (each cell's true temperature at each pass): a cooling mat",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object as result")


def _add_overrides(parser: argparse.ArgumentParser) -> None:
    """The options that override the scenario's own figures (sizes, passes, yaws)."""
    parser.add_argument(
        "--pass-length",
        type=float,
        default=None,
        metavar="M",
        help="override the pass length (metres)",
    )
    parser.add_argument("--passes", type=int, default=None, help="override the number of passes")
    parser.add_argument(
        "--lane-width",
        type=float,
        default=None,
        metavar="M",
        help="override the lane (mat) width (metres)",
    )
    parser.add_argument(
        "--roller-width",
        type=float,
        default=None,
        metavar="M",
        help="override the roller drum width (metres)",
    )
    parser.add_argument(
        "--strips",
        type=int,
        default=None,
        metavar="N",
        help="override the number of strips the lane is rolled in",
    )
    parser.add_argument(
        "--start-yaw",
        type=float,
        default=None,
        metavar="DEG",
        help="the roller's (vehicle's) heading against the mat (lane) at the first frame, "
        "degrees, CCW positive (default: a seeded value of 0.4-2 degrees either way)",
    )
    parser.add_argument(
        "--mount-yaw",
        type=float,
        default=None,
        metavar="DEG",
        help="the camera's yaw against the roller's axis, degrees, CCW positive (default 0)",
    )
    parser.add_argument(
        "--camera-lever",
        type=float,
        default=None,
        metavar="M",
        help="how far the camera rides ahead of the axle (drum) its frame turns about, "
        "metres (default 0; a real roller's cab or car roof is 1-2 m); the drum line is that far "
        "behind the camera",
    )


def run(args: argparse.Namespace) -> int:
    from app.core.errors import RollerPathError
    from app.core.simulate import SCENARIOS, make_scenario

    if args.list:
        for name, spec in SCENARIOS.items():
            print(f"{name:18s} {spec.description}")
        return 0
    if not args.scenario:
        raise RollerPathError(
            "Name a scenario (" + ", ".join(SCENARIOS) + "), or use --list to see them."
        )

    overrides = {
        "pass_length_m": args.pass_length,
        "passes": args.passes,
        "lane_width_m": args.lane_width,
        "roller_width_m": args.roller_width,
        "strips": args.strips,
        "start_yaw_deg": args.start_yaw,
        "mount_yaw_deg": args.mount_yaw,
        "camera_lever_m": args.camera_lever,
    }
    overrides = {k: v for k, v in overrides.items() if v is not None}
    if not args.benchmark and not args.out:
        raise RollerPathError("Give an output folder with --out DIR (or use --benchmark).")
    seconds = args.seconds
    if args.benchmark and seconds is None:
        chosen = SCENARIOS.get(args.scenario)
        seconds = (max(2, args.frames) + 1) / float(getattr(chosen, "fps", 15.0))
    t0 = time.perf_counter()
    scenario = make_scenario(
        args.scenario,
        vibration_deg=args.vibration,
        moving_objects=args.moving_objects,
        seed=args.seed,
        seconds=seconds,
        **overrides,
    )
    setup_s = time.perf_counter() - t0
    if args.benchmark:
        return _benchmark(args, scenario, setup_s)
    return _write(args, scenario)


def _benchmark(args: argparse.Namespace, scenario, setup_s: float) -> int:
    """--benchmark: render frames on one core and report the speed; writes nothing."""
    import cv2

    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        n = min(scenario.frame_count, max(2, args.frames))
        scenario.render_frame(0)  # warm the texture caches
        t1 = time.perf_counter()
        c1 = time.process_time()
        for i in range(n):
            scenario.render_frame(i)
        dt = time.perf_counter() - t1
        cpu = time.process_time() - c1
    finally:
        cv2.setNumThreads(threads)
    result = {
        "scenario": scenario.name,
        "frames": n,
        "width": scenario.camera.image_width,
        "height": scenario.camera.image_height,
        # frames per second of CPU time on one core (what the renderer costs), and per
        # second of wall time (lower on a busy machine)
        "render_fps": round(n / max(cpu, 1e-9), 1),
        "ms_per_frame": round(1000 * cpu / n, 3),
        "wall_fps": round(n / dt, 1),
        "setup_s": round(setup_s, 3),
        "threads": 1,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"{scenario.name}: {result['render_fps']} frames/s on one core "
            f"({result['ms_per_frame']} ms CPU per {result['width']}x{result['height']} "
            f"frame, {n} frames; {result['wall_fps']} frames/s wall clock; scene set up in "
            f"{result['setup_s']} s)"
        )
    return 0


def _write(args: argparse.Namespace, scenario) -> int:
    """Write the scene folder (and with --radiometric its 16-bit frames) and report it."""
    from app.commands.progress import CliProgress
    from app.core.simulate import write_scenario

    stats: dict = {}
    with CliProgress(scenario.name, total=scenario.frame_count, unit="frames") as bar:
        out = write_scenario(scenario, args.out, progress=bar.callback, stats=stats)
    thermal = None
    if getattr(args, "radiometric", False):
        from app.core.simulate.thermal import write_radiometric

        with CliProgress(f"{scenario.name} radiometric", unit="") as bar:
            thermal = write_radiometric(scenario, out, progress=bar.callback)
    fps = stats["frames"] / stats["render_s"] if stats.get("render_s") else float("nan")
    result = {
        "scenario": scenario.name,
        "out": str(out),
        "frames": scenario.frame_count,
        "duration_s": scenario.setup["duration_s"],
        "coverage_length_m": scenario.setup["coverage_length_m"],
        "start_yaw_deg": scenario.setup["start_yaw_deg"],
        "mount_yaw_deg": scenario.setup["mount_yaw_deg"],
        "camera_lever_m": scenario.setup["camera_lever_m"],
        "render_fps": round(fps, 1),
    }
    if thermal is not None:
        result["radiometric"] = {"passes": thermal["passes"], "tau_s": round(thermal["tau_s"], 1)}
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"wrote {out}: {scenario.frame_count} frames ({scenario.setup['duration_s']:.1f} s), "
            f"{scenario.setup['coverage_length_m']:.1f} m of rolling, start yaw "
            f"{scenario.setup['start_yaw_deg']:+.2f} deg; rendered at {fps:.0f} frames/s"
        )
    return 0
