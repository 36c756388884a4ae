"""`python -m app bench`: accuracy and speed of every preset on the simulated site scenarios."""

from __future__ import annotations

import argparse
import json
import time

NAME = "bench"
HELP = "benchmark every preset on the simulated site scenarios (accuracy, speed, memory)"
DESCRIPTION = """\
Render (once; cached in the user data folder under bench/) the simulator's four site
scenarios freeway-day-a, freeway-day-b, county-day and freeway-night (each roller starting a
little off the mat direction, a seeded start yaw of 0.4-2 degrees) and the car-like street
scenes city-car (up to 10 m/s, two 90-degree turns at 30 deg/s, 1226x370) and city-roller (the
same street at 3-12 km/h), each also with 0.3 deg RMS camera vibration and with moving
objects (and, with --variants mount, the camera yawed 1.5 degrees on its mount), run every
preset through the tracking pipeline on the video file (decoding included, one core) and
print one table: per-pass distance error (mean, max), cumulative
error, max lateral error, pass-map agreement, heading error at the first frame and at the
last (after the turns), held frames and frames per second. Everything is scored in the
homography's frame; "target" is issue 15's figures.
Frames per second are counted per CPU-second of the one thread that decodes, tracks and
maps (OpenCV single-threaded), so they measure one core even on a busy machine; the speed
section also gives the wall-clock rate.
Then a speed section (high preset at 320x240 and 1280x720) and, with --memory, a two-hour
memory check (108,000 frames; takes several minutes).

--quick runs a short subset (freeway-day-a, freeway-night and city-car, 30 s each, base and
vibration, auto and high).

--thermal runs only the thermal speed check instead (app.core.evaluation.bench.thermal): a
radiometric scene (freeway-day-a, 20 s, or --seconds N, or the scene folder given with
--thermal-scene DIR) tracked from its 8-bit video, from its 16-bit frames without and with
temperatures, and the 16-bit PNG / TIFF decode alone; CPU and wall ms per frame, best of
--repeats runs, and the overheads. It writes, once, beside the scene's frames16/ the same
frames as TIFF (frames16-tiff/) and as uncompressed PNG (frames16-stored/), and the
camera's 8-bit view of them as a video (thermal_view8.avi), to compare the formats.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from app.core.evaluation.bench import DEFAULT_SCENARIOS, PRESET_NAMES, VARIANTS

    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--quick", action="store_true", help="a short subset (a few minutes)")
    parser.add_argument("--presets", nargs="+", choices=PRESET_NAMES, default=None)
    parser.add_argument(
        "--scenarios",
        nargs="+",
        default=None,
        help=f"scenarios (default: {' '.join(DEFAULT_SCENARIOS)})",
    )
    parser.add_argument("--variants", nargs="+", choices=tuple(VARIANTS), default=None)
    parser.add_argument(
        "--seconds",
        type=float,
        default=None,
        help="render only the first N seconds of each scenario",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="the simulator's seed for the renders (default 0; others give the same sites with "
        "other textures, start yaws and speeds)",
    )
    parser.add_argument("--no-speed", action="store_true", help="skip the speed section")
    parser.add_argument(
        "--memory", action="store_true", help="also run the two-hour memory check (several minutes)"
    )
    parser.add_argument(
        "--memory-frames",
        type=int,
        default=108_000,
        metavar="N",
        help="frames of the memory check (default 108000 = 2 h at 15 frames/s)",
    )
    parser.add_argument("--json", action="store_true", help="print the results as one JSON object")
    parser.add_argument(
        "--thermal",
        action="store_true",
        help="only the thermal speed check (8-bit vs 16-bit, without and with temperatures)",
    )
    parser.add_argument(
        "--thermal-scene",
        metavar="DIR",
        default=None,
        help="with --thermal: a scene folder of `simulate SCENARIO --radiometric` to use",
    )
    parser.add_argument(
        "--repeats", type=int, default=3, metavar="N", help="with --thermal: runs per case (best)"
    )


def run(args: argparse.Namespace) -> int:
    from app.commands.progress import CliProgress
    from app.core.errors import RollerPathError
    from app.core.evaluation import bench

    if args.thermal:
        return _run_thermal(args)

    if args.quick:
        scenarios = args.scenarios or list(bench.QUICK_SCENARIOS)
        variants = args.variants or list(bench.QUICK_VARIANTS)
        presets = args.presets or list(bench.QUICK_PRESETS)
        seconds = args.seconds or bench.QUICK_SECONDS
        speed_seconds = 10.0
    else:
        scenarios = args.scenarios or list(bench.DEFAULT_SCENARIOS)
        variants = args.variants or list(bench.DEFAULT_VARIANTS)
        presets = args.presets or list(bench.PRESET_NAMES)
        seconds = args.seconds
        speed_seconds = 20.0
    from app.core.simulate import SCENARIOS

    unknown = [name for name in scenarios if name not in SCENARIOS]
    if unknown:
        raise RollerPathError(
            f"Unknown scenario(s) {', '.join(unknown)}; known: {', '.join(SCENARIOS)}."
        )
    if seconds is not None and seconds <= 0:
        raise RollerPathError("--seconds must be positive.")
    if args.seed < 0:
        raise RollerPathError("--seed must be 0 or more.")
    if args.memory_frames < 2000:
        raise RollerPathError("--memory-frames must be at least 2000.")

    started = time.perf_counter()
    n_cases = len(scenarios) * len(variants) * len(presets)
    with CliProgress("bench", total=n_cases, unit="cases") as bar:
        progress = bar.callback
        cases = bench.run_accuracy(
            scenarios, variants, presets, seconds=seconds, progress=progress, seed=args.seed
        )
        speed = [] if args.no_speed else bench.run_speed(seconds=speed_seconds, progress=progress)
        memory = bench.run_memory(args.memory_frames, progress=progress) if args.memory else None
    elapsed = time.perf_counter() - started

    if args.json:
        print(
            json.dumps(
                {
                    "cases": [c.as_dict() for c in cases],
                    "speed": speed,
                    "memory": memory,
                    "seconds": seconds,
                    "seed": args.seed,
                    "elapsed_s": round(elapsed, 1),
                }
            )
        )
        return 0
    print(bench.format_table(cases))
    if speed:
        print()
        print(bench.format_speed(speed))
    if memory:
        print()
        print(bench.format_memory(memory))
    print()
    print(
        f"({len(cases)} cases{', ' + str(int(seconds)) + ' s each' if seconds else ''}"
        f"{', seed ' + str(args.seed) if args.seed else ''}; "
        f"bench took {elapsed:.0f} s)"
    )
    return 0 if all(not c.error for c in cases) else 1


def _run_thermal(args: argparse.Namespace) -> int:
    from pathlib import Path

    from app.commands.progress import CliProgress
    from app.core.errors import RollerPathError
    from app.core.evaluation.bench import thermal

    if args.seconds is not None and args.seconds <= 0:
        raise RollerPathError("--seconds must be positive.")
    if args.repeats < 1:
        raise RollerPathError("--repeats must be at least 1.")
    folder = Path(args.thermal_scene) if args.thermal_scene else None
    if folder is not None and not folder.is_dir():
        raise RollerPathError(f"--thermal-scene {folder} is not a folder.")
    scenario = (args.scenarios or [thermal.THERMAL_SCENARIO])[0]
    with CliProgress("bench --thermal", unit="") as bar:
        res = thermal.run_thermal_speed(
            folder,
            scenario=scenario,
            seconds=args.seconds or thermal.THERMAL_SECONDS,
            repeats=args.repeats,
            preset=(args.presets or ["auto"])[0],
            progress=bar.callback,
        )
    print(json.dumps(res) if args.json else thermal.format_thermal_speed(res))
    return 0
