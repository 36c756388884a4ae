"""`python -m app track SOURCE ...`: track a video, image folder or camera; write the results."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

NAME = "track"
HELP = "track a video file, image folder/pattern, camera or the demo; write trajectory and pass map"
DESCRIPTION = """\
Track the roller through SOURCE and write DIR/trajectory.csv (one row per frame:
frame,time_s,x_m,y_m,heading_deg, then motion, speed, distance, confidence, feature counts),
DIR/passmap.csv, DIR/passmap.png and DIR/summary.json.

SOURCE is a video file, a folder of images, a quoted glob pattern such as "frames/*.png",
a camera index such as 0, or "demo" (the built-in night scene).

A simulator folder (written by `python -m app simulate`) holds setup.json with the ground
rectangle's picks and distances: for such a source --homography may be left out (the
homography is built from setup.json), --calibration defaults to the folder's calibration.yaml,
and roller width, required passes, cell size and reference offset default to the setup's.
Otherwise --calibration defaults to the last calibration in the settings, or the shipped
default camera, and the roller figures to the settings'.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("source", help="video file, image folder, glob pattern, camera index, demo")
    parser.add_argument("--calibration", metavar="C.yaml", help="camera calibration file")
    parser.add_argument(
        "--homography",
        metavar="H.yaml",
        help="ground-plane (homography) file; optional for a simulator folder with setup.json",
    )
    parser.add_argument("--preset", choices=("auto", "low", "medium", "high"), default=None)
    parser.add_argument(
        "--sky-row",
        type=int,
        default=None,
        metavar="R",
        help="sky = the rows above R (default: the homography's suggestion)",
    )
    parser.add_argument(
        "--ground-row",
        type=int,
        default=None,
        metavar="R",
        help="ground = row R and below (default: the homography's suggestion)",
    )
    parser.add_argument(
        "--roller-width",
        type=float,
        default=None,
        metavar="M",
        help="roller width (default: setup.json or the settings)",
    )
    parser.add_argument(
        "--required-passes",
        type=int,
        default=None,
        metavar="N",
        help="target pass count (default: setup.json or the settings)",
    )
    parser.add_argument(
        "--cell-size",
        type=float,
        default=None,
        metavar="M",
        help="pass-map cell size (default: setup.json or the settings)",
    )
    parser.add_argument(
        "--reference-offset",
        type=float,
        default=None,
        metavar="M",
        help="roller reference line's distance ahead (+) of the camera foot point",
    )
    parser.add_argument(
        "--fps",
        type=float,
        default=None,
        help="frame rate of an image folder (default 15) or to override a video's",
    )
    parser.add_argument(
        "--backend",
        choices=("auto", "dshow", "msmf", "v4l2", "any"),
        default=None,
        help="camera capture backend (default: the settings')",
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="folder for the results")
    parser.add_argument("--archive", metavar="DB", help="record the run in this archive file")
    parser.add_argument("--job", metavar="NAME", help="job name in the archive")
    parser.add_argument("--site", default="", help="site name recorded in the archive")
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="pace a file source at its frame rate (demos, tests)",
    )
    parser.add_argument(
        "--max-frames", type=int, default=None, metavar="N", help="stop after N frames"
    )
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")


class _Progress:
    """One updating line on stderr: frames, rate, distance."""

    def __init__(self, stream=None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.interval = 0.2 if self.tty else 2.0
        self.last = 0.0
        self.width = 0

    def show(
        self,
        done: int,
        total: int | None,
        fps: float,
        distance_m: float,
        note: str = "",
        force: bool = False,
    ) -> None:
        now = time.monotonic()
        if not force and now - self.last < self.interval:
            return
        self.last = now
        if total:
            frac = min(1.0, done / total)
            bar = "#" * int(frac * 24)
            head = f"[{bar:<24}] {100 * frac:5.1f}% {done}/{total} frames"
        else:
            head = f"{done} frames"
        line = f"{head}  {fps:6.1f} frames/s  {distance_m:8.2f} m{('  ' + note) if note else ''}"
        if self.tty:
            pad = max(0, self.width - len(line))
            self.stream.write("\r" + line + " " * pad)
            self.width = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def message(self, text: str) -> None:
        if self.tty and self.width:
            self.stream.write("\n")
            self.width = 0
        self.stream.write(text + "\n")
        self.stream.flush()

    def end(self) -> None:
        if self.tty and self.width:
            self.stream.write("\n")
            self.stream.flush()


def _other_calibration(ground: Any, camera: Any, cal_path: Path) -> str | None:
    """The calibration file the homography was made with, when it is not the one in use.

    Compared by content when that file can still be read (the recorded path may be relative
    to another folder), else by file name.
    """
    import numpy as np

    from app.core.camera import load_camera
    from app.core.errors import RollerPathError

    recorded = str(ground.inputs.get("calibration_file") or "")
    if not recorded:
        return None
    try:
        other = load_camera(recorded)
    except RollerPathError:
        return None if Path(recorded).name == Path(cal_path).name else recorded
    same = np.allclose(other.camera_matrix, camera.camera_matrix) and np.allclose(
        np.ravel(other.distortion_coefficients)[:5],
        np.ravel(camera.distortion_coefficients)[:5],
    )
    return None if same else recorded


def _resolve_inputs(args: argparse.Namespace, settings: Any):
    from app.core import paths
    from app.core.camera import load_camera
    from app.core.errors import RollerPathError
    from app.core.ground import load_ground
    from app.core.jobs.output import find_setup, ground_from_setup, load_setup

    setup_path = find_setup(args.source)
    setup = load_setup(setup_path) if setup_path else None

    if args.calibration:
        cal_path = Path(args.calibration)
    elif setup_path and (setup_path.parent / "calibration.yaml").is_file():
        cal_path = setup_path.parent / "calibration.yaml"
    elif settings.last_calibration and Path(settings.last_calibration).is_file():
        cal_path = Path(settings.last_calibration)
    else:
        cal_path = paths.default_calibration_file()
    camera = load_camera(cal_path)

    if args.homography:
        hom_path: Path | None = Path(args.homography)
        ground = load_ground(hom_path)
        ground_source = str(hom_path)
    elif setup is not None:
        hom_path = None
        ground = ground_from_setup(camera, setup, str(setup_path))
        ground_source = f"built from {setup_path}"
    else:
        raise RollerPathError(
            "--homography is required: give the ground-plane file made with the homography "
            "form or `python -m app homography` (only a simulator folder with setup.json can "
            "do without)."
        )
    return camera, cal_path, ground, hom_path, ground_source, setup, setup_path


def run(args: argparse.Namespace) -> int:
    from app.core.errors import RollerPathError
    from app.core.fileio import atomic_write_text
    from app.core.frames.sources import open_source
    from app.core.ground import save_ground
    from app.core.jobs.output import MultiRecorder, TrajectoryCsvWriter, stats_dict
    from app.core.jobs.session import JobRun, check_sizes
    from app.core.passmap import PassMapConfig, save_passmap_csv, save_passmap_png
    from app.core.settings import load_settings_or_defaults

    settings, warning = load_settings_or_defaults()
    progress = _Progress()
    if warning:
        progress.message(f"warning: {warning}")
    if bool(args.archive) != bool(args.job):
        raise RollerPathError("--archive and --job go together: give both or neither.")
    if args.max_frames is not None and args.max_frames < 1:
        raise RollerPathError("--max-frames must be at least 1.")

    backend = args.backend or settings.camera_backend
    kw = {"fps": args.fps} if args.fps else {}
    source = open_source(args.source, backend=backend, **kw)  # a bad source is named first
    archive_recorder = None
    try:
        camera, cal_path, ground, hom_path, ground_source, setup, setup_path = _resolve_inputs(
            args, settings
        )
        made_with = _other_calibration(ground, camera, cal_path)
        if made_with:
            progress.message(
                f"warning: the homography was set up with the calibration {made_with}, "
                f"not {cal_path}; distances are only right with the calibration it was made with."
            )
        setup = setup or {}

        def pick(value, setup_key, default):
            if value is not None:
                return value
            if setup_key in setup:
                return type(default)(setup[setup_key])
            return default

        passmap_config = PassMapConfig(
            cell_size_m=pick(args.cell_size, "cell_size_m", float(settings.cell_size_m)),
            roller_width_m=pick(
                args.roller_width, "roller_width_m", float(settings.roller_width_m)
            ),
            required_passes=pick(
                args.required_passes, "required_passes", int(settings.required_passes)
            ),
            reference_offset_m=pick(args.reference_offset, "reference_offset_m", 0.0),
        )
        try:
            passmap_config.validate()
        except RollerPathError:
            raise
        except ValueError as exc:
            raise RollerPathError(str(exc)) from exc

        try:
            from app.core.vo.tracker import TrackerConfig
        except ImportError as exc:
            raise RollerPathError(
                "The tracking engine (app.core.vo.tracker) is not available."
            ) from exc

        preset = args.preset or settings.preset
        sky_row = args.sky_row if args.sky_row is not None else int(ground.sky_row)
        ground_row = args.ground_row if args.ground_row is not None else int(ground.ground_row)
        height = camera.image_height
        if not (0 < sky_row <= ground_row < height):
            raise RollerPathError(
                f"Sky row {sky_row} and ground row {ground_row} must satisfy 0 < sky row <= ground "
                f"row < {height} (the image height)."
            )
        tracker_config = TrackerConfig(preset=preset, sky_row=sky_row, ground_row=ground_row)

        out = Path(args.out)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RollerPathError(
                f"Cannot create the output folder {out}: {exc.strerror}."
            ) from exc

        check_sizes(camera, ground, source.size)
        if hom_path is None:  # keep the homography that was used, beside the results
            hom_path = save_ground(ground, out / "homography.yaml")
        if args.archive:
            archive_recorder = _start_archive_job(
                args, camera, cal_path, ground, hom_path, passmap_config, preset, source, setup
            )
        trajectory = TrajectoryCsvWriter(out / "trajectory.csv")
        recorder = MultiRecorder(trajectory, archive_recorder)
        job = JobRun(
            source,
            camera,
            ground,
            tracker_config,
            passmap_config,
            recorder=recorder,
            realtime=args.realtime,
        )

    except BaseException:
        source.close()
        if archive_recorder is not None:
            archive_recorder.close("failed")
        raise

    progress.message(
        f"tracking {source.description} ({source.size[0] if source.size else '?'}x"
        f"{source.size[1] if source.size else '?'}, {source.fps:g} frames/s), preset {preset}, "
        f"sky row {sky_row}, ground row {ground_row}"
    )
    last_update = None
    last_result = None
    interrupted = False
    gen = job.updates()
    try:
        for update in gen:
            last_update = update
            if update.result is not None:
                last_result = update.result
            if update.event is not None:
                progress.message(f"{update.event.kind}: {update.event.message}")
            progress.show(
                update.frames_done,
                update.frames_total,
                update.fps,
                job.summary.distance_m,
                force=update.final,
            )
            if args.max_frames and update.frames_done >= args.max_frames:
                job.stop()
    except KeyboardInterrupt:
        interrupted = True
        gen.close()  # records the run as stopped and closes the source and files
    finally:
        progress.end()

    summary = job.summary
    grid = job.passmap.grid()
    stats = job.passmap.statistics()
    save_passmap_csv(grid, out / "passmap.csv")
    longest = max(grid.counts.shape) if grid.counts.size else 1
    save_passmap_png(
        grid,
        out / "passmap.png",
        passmap_config.required_passes,
        passmap_config.over_margin,
        scale=max(1, min(8, 800 // max(1, longest))),
    )
    effective = getattr(last_result, "preset", preset) if last_result is not None else preset
    media_s = float(last_result.time_s) if last_result is not None else 0.0
    result = {
        "status": "stopped" if interrupted else summary.status,
        "source": source.description,
        "frames": summary.frames,
        "frames_per_second": round(summary.frames_per_second, 1),
        "tracking_frames_per_second": round(
            summary.frames / summary.processing_s if summary.processing_s > 0 else 0.0, 1
        ),
        "duration_s": round(media_s, 3),
        "distance_m": round(summary.distance_m, 3),
        "low_confidence_frames": summary.low_confidence_frames,
        "preset": preset,
        "effective_preset": str(effective),
        "sky_row": sky_row,
        "ground_row": ground_row,
        "zones": summary.zones,
        "coverage": stats_dict(stats),
        "roller_width_m": passmap_config.roller_width_m,
        "cell_size_m": passmap_config.cell_size_m,
        "reference_offset_m": passmap_config.reference_offset_m,
        "calibration": str(cal_path),
        "homography": str(hom_path) if hom_path else "",
        "homography_source": ground_source,
        "events": [{"kind": k, "message": m} for k, m in summary.events],
        "files": {
            name: str(out / name)
            for name in ("trajectory.csv", "passmap.csv", "passmap.png", "summary.json")
        },
    }
    if args.archive:
        result["archive"] = str(args.archive)
        result["job"] = args.job
    atomic_write_text(out / "summary.json", json.dumps(result, indent=2) + "\n")
    del last_update

    if args.json:
        print(json.dumps(result))
    else:
        cov = result["coverage"]
        print(f"frames            {result['frames']}  ({result['frames_per_second']} frames/s)")
        print(f"distance          {result['distance_m']:.2f} m")
        print(
            f"area rolled       {cov['area_rolled_m2']:.1f} m2  (below {cov['pct_below']:.1f} %,"
            f" at {cov['pct_at']:.1f} %, above {cov['pct_above']:.1f} % of "
            f"{cov['required_passes']} passes)"
        )
        print(f"low confidence    {result['low_confidence_frames']} frames")
        print(f"results in        {out}")
    return 130 if interrupted else 0


def _start_archive_job(
    args, camera, cal_path, ground, hom_path, passmap_config, preset, source, setup
):
    from app.core.errors import RollerPathError

    try:
        from app.core.archive.store import Archive
    except ImportError as exc:
        raise RollerPathError(
            "Recording to an archive is not available in this build (app.core.archive.store is "
            "missing); run without --archive/--job."
        ) from exc
    try:
        cal_text = Path(cal_path).read_text(encoding="utf-8")
    except OSError:
        cal_text = str(cal_path)
    try:
        hom_text = Path(hom_path).read_text(encoding="utf-8") if hom_path else ""
    except OSError:
        hom_text = str(hom_path)
    lane = ground.inputs.get("lane_width_m") if isinstance(ground.inputs, dict) else None
    metadata = {
        "site": args.site or setup.get("scenario", ""),
        "roller_width_m": passmap_config.roller_width_m,
        "required_passes": passmap_config.required_passes,
        "cell_size_m": passmap_config.cell_size_m,
        "reference_offset_m": passmap_config.reference_offset_m,
        "preset": preset,
        "calibration": cal_text,
        "homography": hom_text,
        "source": source.description,
    }
    if lane is not None:
        metadata["lane_width_m"] = float(lane)
    with Archive.open(args.archive) as archive:
        return archive.start_job(args.job, **metadata)
