"""`python -m app track SOURCE ...`: track a video, image folder or camera; write the results."""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.commands._site_options import add_publish_arguments, attach_publisher, report_publisher
from app.commands.options import add_backend_argument
from app.commands.options import number as in_range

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
        type=in_range("image_row", "--sky-row"),
        default=None,
        metavar="R",
        help="sky = the rows above R (default: the homography's suggestion)",
    )
    parser.add_argument(
        "--ground-row",
        type=in_range("image_row", "--ground-row"),
        default=None,
        metavar="R",
        help="ground = row R and below (default: the homography's suggestion)",
    )
    parser.add_argument(
        "--roller-width",
        type=in_range("roller_width_m", "--roller-width"),
        default=None,
        metavar="M",
        help="roller width (default: setup.json or the settings)",
    )
    parser.add_argument(
        "--required-passes",
        type=in_range("required_passes", "--required-passes"),
        default=None,
        metavar="N",
        help="target pass count (default: setup.json or the settings)",
    )
    parser.add_argument(
        "--cell-size",
        type=in_range("cell_size_m", "--cell-size"),
        default=None,
        metavar="M",
        help="pass-map cell size (default: setup.json or the settings)",
    )
    parser.add_argument(
        "--reference-offset",
        type=in_range("reference_offset_m", "--reference-offset"),
        default=None,
        metavar="M",
        help="roller reference line's distance ahead (+) of the camera foot point",
    )
    parser.add_argument(
        "--camera-lever",
        type=in_range("roller_camera_lever_m", "--camera-lever"),
        default=None,
        metavar="M",
        help="how far the camera sits ahead (+) of the drum axle its frame turns about; it "
        "swings sideways in turns (default: setup.json or the settings' roller profile)",
    )
    parser.add_argument(
        "--fps",
        type=in_range("fps", "--fps"),
        default=None,
        help="frame rate of an image folder (default 15) or to override a video's",
    )
    add_backend_argument(parser)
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
        "--max-frames",
        type=in_range("max_frames", "--max-frames"),
        default=None,
        metavar="N",
        help="stop after N frames",
    )
    parser.add_argument(
        "--progress-every",
        type=in_range("progress_every_s", "--progress-every"),
        default=30.0,
        metavar="S",
        help="when stderr is a file or pipe: a progress line every S seconds (default 30)",
    )
    for name, what in (
        ("project", "project name"),
        ("lot", "lot"),
        ("lift", "lift (layer)"),
        ("lane", "lane"),
        ("mix", "asphalt mix"),
        ("roller", "roller ID"),
        ("operator", "operator"),
    ):
        parser.add_argument(f"--{name}", default="", help=f"{what}, recorded with the job")
    parser.add_argument(
        "--recorded-at",
        default="",
        metavar="TIME",
        help="when the video was recorded (ISO 8601, e.g. 2026-06-03T09:30:00-05:00); "
        "default for a video file: its modification time minus its length, marked as a guess",
    )
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    from app.commands._thermal_options import add_radiometric_argument

    add_radiometric_argument(parser)  # --radiometric R.yaml (app.core.thermal)
    add_publish_arguments(parser)  # --publish mqtt://HOST:PORT, --crs, --point (app.core.site)


def _other_calibration(ground: Any, camera: Any, cal_path: Path) -> str | None:
    """The calibration file the homography was made with, when it is not the one in use.

    Compared by content when that file can still be read (the recorded path may be relative
    to another folder), else by file name.
    """
    import numpy as np

    from app.core.camera import load_camera
    from app.core.errors import RollerPathError

    recorded = str(ground.inputs.calibration_file or "")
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


# ---------------------------------------------------------------------- stopping
class _GracefulStop:
    """While frames are tracked, Ctrl-C and SIGTERM (SIGHUP, Ctrl-Break) end the run after the
    current frame instead of interrupting it wherever it is: the trajectory, the pass map and
    the archive then get every frame tracked, and the run is recorded as "stopped". A second
    request interrupts at once. Outside the loop `app.cli`'s handlers apply (they also turn
    the Windows console close and logoff events into a stop)."""

    NAMES = ("SIGINT", "SIGTERM", "SIGHUP", "SIGBREAK")

    def __init__(self, stop: Callable[[], None]) -> None:
        self.stop = stop
        self.received: str | None = None
        self._previous: list[tuple[int, Any]] = []

    def _on_signal(self, signum: int, _frame: object) -> None:
        if self.received is not None:
            raise KeyboardInterrupt
        self.received = signal.Signals(signum).name
        self.stop()

    def __enter__(self) -> _GracefulStop:
        if threading.current_thread() is threading.main_thread():
            for name in self.NAMES:
                number = getattr(signal, name, None)
                if number is None:
                    continue
                try:
                    self._previous.append((number, signal.signal(number, self._on_signal)))
                except (OSError, ValueError):
                    pass
        return self

    def __exit__(self, *exc: object) -> None:
        for number, handler in self._previous:
            with contextlib.suppress(OSError, ValueError, TypeError):
                signal.signal(number, handler)
        self._previous.clear()

    @property
    def exit_code(self) -> int:
        number = getattr(signal, self.received or "", None)
        return 130 if number is None or self.received == "SIGINT" else 128 + int(number)


# ---------------------------------------------------------------------- the command
def _plan(args: argparse.Namespace, settings: Any) -> Any:
    from app.core.jobs.setup import JobPlan

    details = {
        k: getattr(args, k)
        for k in ("project", "lot", "lift", "lane", "mix", "roller", "operator")
        if getattr(args, k, "")
    }
    if args.site:
        details["site"] = args.site
    if args.recorded_at:
        details["recorded_at"] = args.recorded_at
        details["recorded_at_guessed"] = False
    return JobPlan(
        source=args.source,
        settings=settings,
        calibration=args.calibration,
        homography=args.homography,
        no_homography_hint=(
            "--homography is required: give the ground-plane file made with the homography "
            "form or `python -m app homography` (only a simulator folder with setup.json can "
            "do without)."
        ),
        preset=args.preset,
        sky_row=args.sky_row,
        ground_row=args.ground_row,
        roller_width_m=args.roller_width,
        required_passes=args.required_passes,
        cell_size_m=args.cell_size,
        reference_offset_m=args.reference_offset,
        camera_lever_m=args.camera_lever,
        fps=args.fps,
        backend=args.backend,
        realtime=args.realtime,
        archive=args.archive,
        job_name=args.job,
        details=details,
        radiometric=getattr(args, "radiometric", None),
    )


def run(args: argparse.Namespace) -> int:
    from app.core.errors import RollerPathError
    from app.core.settings import load_settings_or_defaults

    settings, warning = load_settings_or_defaults()
    if warning:
        sys.stderr.write(f"warning: {warning}\n")
    if bool(args.archive) != bool(args.job):
        raise RollerPathError("--archive and --job go together: give both or neither.")
    if args.max_frames is not None and args.max_frames < 1:
        raise RollerPathError("--max-frames must be at least 1.")
    if not (args.progress_every >= 0):
        raise RollerPathError("--progress-every must be 0 seconds or more.")
    return _track(args, settings)


def _track(args: argparse.Namespace, settings: Any) -> int:
    from app.core.ground import save_ground
    from app.core.jobs.output import RunFolder, TrajectoryCsvWriter
    from app.core.jobs.setup import open_job, resolve_job

    plan = _plan(args, settings)
    inputs = resolve_job(plan)  # the source first, then the inputs; closes what it opened
    folder = None
    try:
        made_with = (
            _other_calibration(inputs.ground, inputs.camera, inputs.calibration_file)
            if inputs.calibration_file is not None
            else None
        )
        if made_with:
            inputs.warnings.append(
                f"the homography was set up with the calibration {made_with}, "
                f"not {inputs.calibration_file}; distances are only right with the calibration "
                "it was made with."
            )
        folder = RunFolder(args.out)
        if inputs.homography_file is None:  # keep the homography that was used, beside the results
            save_ground(inputs.ground, folder.path("homography.yaml"))
            inputs.homography_file = folder.path("homography.yaml")
        plan.recorders = (TrajectoryCsvWriter(folder.path("trajectory.csv")),)
        args.site_publisher = attach_publisher(args, plan, inputs.passmap_config)
    except BaseException:
        inputs.source.close()
        if folder is not None:
            folder.discard()
        raise
    try:
        job = open_job(plan, inputs)  # closes the source and the archive's recorder if it fails
    except BaseException:
        for recorder in plan.recorders:
            recorder.close("failed")
        folder.discard()
        raise
    try:
        return _run_job(args, job, inputs, folder)
    except BaseException:
        job.discard("stopped")  # only when it never started: it then closes what it opened
        raise


def _run_job(args: argparse.Namespace, job: Any, inputs: Any, folder: Any) -> int:
    from app.commands.progress import CliProgress

    source = inputs.source
    total = source.frame_count
    if args.max_frames:
        total = min(total, args.max_frames) if total else None
    bar = CliProgress("track", total=total, unit="frames", log_every_s=args.progress_every)
    for text in inputs.warnings:
        bar.message(f"warning: {text}")
    size = source.size
    bar.message(
        f"tracking {source.description} ({size[0] if size else '?'}x{size[1] if size else '?'}, "
        f"{source.fps:g} frames/s), preset {inputs.preset}, sky row {inputs.sky_row}, "
        f"ground row {inputs.ground_row}"
    )
    last_result = None
    last_event = None
    interrupted = False
    failure: BaseException | None = None
    gen = job.updates()
    with _GracefulStop(job.stop) as graceful:  # also while the outputs are written
        try:
            for update in gen:
                if update.result is not None:
                    last_result = update.result
                if update.event is not None:
                    last_event = update.event
                    bar.message(f"{update.event.kind}: {update.event.message}")
                bar.update_to(update.frames_done, postfix=f"{job.summary.distance_m:.2f} m")
                if args.max_frames and update.frames_done >= args.max_frames:
                    job.stop()
        except KeyboardInterrupt:
            interrupted = True
            gen.close()  # records the run as stopped and closes the source and files
        except Exception as exc:  # the run failed: keep and label what was tracked, then report
            failure = exc
            gen.close()
        finally:
            bar.close()
        signalled = graceful.received
        if signalled is not None:
            interrupted = True
        if interrupted or failure is not None:
            job.summary.status = "failed" if failure is not None else "stopped"
        as_asked = failure is None and not interrupted
        result = _write_outputs(
            args, job, inputs, folder, last_result, last_event, as_asked, failure
        )
    if failure is not None:
        sys.stderr.write(
            f"The run failed at frame {result['stopped_at']['frame']}; what was tracked "
            f"until then is in {result['folder']}.\n"
        )
        raise failure
    _report(args, result, bar)
    report_publisher(getattr(args, "site_publisher", None))
    if signalled is not None:
        sys.stderr.write(f"stopped: {signalled}; the outputs are complete.\n")
        return graceful.exit_code
    return 130 if interrupted else 0


def _write_outputs(args, job, inputs, folder, last_result, last_event, as_asked, failure) -> dict:
    from app.core.fileio import atomic_write_text
    from app.core.jobs.output import stats_dict
    from app.core.passmap import save_passmap_csv, save_passmap_png

    summary = job.summary
    pm = inputs.passmap_config
    grid = job.passmap.grid()
    save_passmap_csv(grid, folder.path("passmap.csv"))
    longest = max(grid.counts.shape) if grid.counts.size else 1
    save_passmap_png(
        grid,
        folder.path("passmap.png"),
        pm.required_passes,
        pm.over_margin,
        scale=max(1, min(8, 800 // max(1, longest))),
    )
    folder.label(summary.status)
    dest = folder.destination(replace=as_asked)
    effective = getattr(last_result, "preset", inputs.preset) if last_result else inputs.preset
    media_s = float(last_result.time_s) if last_result is not None else 0.0
    hom = inputs.homography_file
    if hom is not None and Path(hom).parent == folder.staging:
        hom = dest / Path(hom).name
    tracker_stats = job.tracker.stats() if job.tracker is not None else {}
    result: dict[str, Any] = {
        "status": summary.status,
        "source": inputs.source.description,
        "frames": summary.frames,
        "frames_per_second": round(summary.frames_per_second, 1),
        "tracking_frames_per_second": round(
            summary.frames / summary.processing_s if summary.processing_s > 0 else 0.0, 1
        ),
        "duration_s": round(media_s, 3),
        "distance_m": round(summary.distance_m, 3),
        "low_confidence_frames": summary.low_confidence_frames,
        "preset": inputs.preset,
        "effective_preset": str(effective),
        "sky_row": inputs.sky_row,
        "ground_row": inputs.ground_row,
        "zones": summary.zones,
        "coverage": stats_dict(job.passmap.statistics()),
        "tracking": _jsonable(tracker_stats),
        "roller_width_m": pm.roller_width_m,
        "cell_size_m": pm.cell_size_m,
        "reference_offset_m": pm.reference_offset_m,
        "calibration": str(inputs.calibration_file or ""),
        "homography": str(hom) if hom else "",
        "homography_source": inputs.ground_source,
        "events": [{"kind": k, "message": m} for k, m in summary.events],
        "folder": str(dest),
        "files": {
            name: str(dest / name)
            for name in ("trajectory.csv", "passmap.csv", "passmap.png", "summary.json")
        },
    }
    stopped_at = _stopped_at(summary.status, last_result, last_event, as_asked, failure)
    if stopped_at is not None:
        result["stopped_at"] = stopped_at
    if dest != folder.out:
        result["earlier_run_kept_in"] = str(folder.out)
    if args.archive:
        result["archive"] = str(args.archive)
        result["job"] = args.job
    from app.commands._thermal_options import write_thermal

    write_thermal(job, folder, result)  # temperatures, when the run had them
    atomic_write_text(folder.path("summary.json"), json.dumps(result, indent=2) + "\n")
    folder.commit(replace=as_asked)
    return result


def _stopped_at(status, last_result, last_event, as_asked, failure) -> dict | None:
    """Where and why a run ended before its source did (None: it tracked it all)."""
    ended_early = last_event is not None and last_event.kind == "ended"
    if status == "complete" and not ended_early:
        return None
    if failure is not None:
        reason = str(failure)
    elif ended_early:
        reason = last_event.message
    elif as_asked:
        reason = "stopped as asked (--max-frames)"
    else:
        reason = "stopped (Ctrl-C or a termination signal)"
    return {
        "frame": int(last_result.index) if last_result is not None else -1,
        "time_s": round(float(last_result.time_s), 3) if last_result is not None else 0.0,
        "reason": reason,
    }


def _jsonable(value: Any) -> Any:
    """Tracker statistics as JSON values (numpy numbers as plain ones)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item"):
        return value.item()
    return value


def _report(args: argparse.Namespace, result: dict, bar: Any) -> None:
    for text in result.get("tracking", {}).get("warnings", []) or []:
        bar.message(f"warning: {text}")
    if "earlier_run_kept_in" in result:
        bar.message(
            f"note: {result['folder']} holds this {result['status']} run; the earlier run in "
            f"{result['earlier_run_kept_in']} is unchanged."
        )
    if args.json:
        print(json.dumps(result))
        return
    cov = result["coverage"]
    print(f"status            {result['status']}")
    print(f"frames            {result['frames']}  ({result['frames_per_second']} frames/s)")
    print(f"distance          {result['distance_m']:.2f} m")
    print(
        f"area rolled       {cov['area_rolled_m2']:.1f} m2  (below {cov['pct_below']:.1f} %,"
        f" at {cov['pct_at']:.1f} %, above {cov['pct_above']:.1f} % of "
        f"{cov['required_passes']} passes)"
    )
    print(f"low confidence    {result['low_confidence_frames']} frames")
    revisits = result["tracking"].get("revisits") if isinstance(result["tracking"], dict) else None
    if revisits:
        print(
            f"revisits          {revisits['matches']} matches against {revisits['places']} places"
            f" of earlier passes, {revisits['fed_m']:.2f} m fed back along the lane"
        )
    if "stopped_at" in result:
        at = result["stopped_at"]
        print(f"stopped at        frame {at['frame']} ({at['time_s']:.1f} s): {at['reason']}")
    print(f"results in        {result['folder']}")
