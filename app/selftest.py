"""`rollerpath --self-test`: a headless check that an installation works end to end.

It loads the shipped calibration, renders a few seconds of the demo scene, tracks them, writes
and reads a video, records into a temporary archive, sends a message through the embedded site
broker and draws the start window offscreen. Each check prints one line; the exit status is
non-zero if any failed. Used by CI on the frozen build.
"""

from __future__ import annotations

import math
import os
import tempfile
import traceback
from collections.abc import Callable
from pathlib import Path

import numpy as np


def _check_files() -> str:
    from app.core.paths import resources_dir

    needed = [
        resources_dir() / "help" / "index.md",
        resources_dir() / "icons" / "rollerpath-256.png",
    ]
    missing = [str(p) for p in needed if not p.is_file()]
    if missing:
        raise RuntimeError("missing resources: " + ", ".join(missing))
    return f"resources in {resources_dir()}"


def _check_calibration() -> str:
    from app.core.camera import load_camera
    from app.core.paths import default_calibration_file

    cam = load_camera(default_calibration_file())
    hfov, vfov = cam.fov_deg()
    if cam.image_size != (320, 240) or abs(hfov - 36) > 0.5 or abs(vfov - 27) > 0.5:
        raise RuntimeError(
            f"unexpected default calibration {cam.image_size}, {hfov:.1f}x{vfov:.1f} deg"
        )
    return f"default calibration {cam.camera_name}: {cam.image_width}x{cam.image_height}, fx {cam.fx:.1f}"


def _check_tracking(results: list, seconds: float = 8.0) -> str:
    """A few seconds of the demo scene through the one job set-up, as the app tracks."""
    from app.core.frames.base import ImageIteratorSource
    from app.core.ground import ground_from_picks
    from app.core.jobs.setup import JobPlan, open_job
    from app.core.simulate import make_scenario

    scenario = make_scenario("demo-night", seconds=seconds)
    setup = scenario.setup
    ground = ground_from_picks(
        scenario.camera,
        setup["points_px"],
        setup["lane_width_m"],
        setup["d1_m"],
        setup["d2_m"],
        setup["d3_m"],
    )
    source = ImageIteratorSource(scenario.iter_frames(), scenario.fps, "self-test scene")
    job = open_job(
        JobPlan(
            source=source, camera=scenario.camera, ground=ground, scene=setup, keep_results=True
        )
    )
    summary = job.run()
    results.extend(job.results)
    frames = summary.frames
    result = results[-1] if results else None
    truth = scenario.truth
    n = frames
    true_len = float(np.sum(np.hypot(np.diff(truth.x_m[:n]), np.diff(truth.y_m[:n]))))
    if result is None or not math.isfinite(result.distance_m):
        raise RuntimeError("the tracker produced no result")
    if true_len > 0.5 and abs(result.distance_m - true_len) > 0.15 * true_len + 0.1:
        raise RuntimeError(
            f"tracked distance {result.distance_m:.2f} m against {true_len:.2f} m of truth"
        )
    return (
        f"tracked {frames} demo frames at {summary.frames_per_second:.0f} frames/s: "
        f"{result.distance_m:.2f} m against {true_len:.2f} m"
    )


def _check_video(folder: Path) -> str:
    import cv2

    path = folder / "check.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 15, (64, 48), False)
    if not writer.isOpened():
        raise RuntimeError("OpenCV cannot write MJPG video")
    for i in range(10):
        writer.write(np.full((48, 64), i * 20, np.uint8))
    writer.release()
    cap = cv2.VideoCapture(str(path))
    count = 0
    while cap.read()[0]:
        count += 1
    cap.release()
    if count != 10:
        raise RuntimeError(f"read back {count} of 10 video frames")
    return "video write/read (MJPG)"


def _check_archive(folder: Path, results: list) -> str:
    from app.core.archive.store import Archive

    if not results:
        raise RuntimeError("no tracked frames to record (the tracking check failed)")
    path = folder / f"selftest{_suffix()}"
    with Archive.open(path) as archive:
        recorder = archive.start_job("self-test", source="demo", preset="auto")
        recorder.on_event("start")
        for result in results:
            recorder.on_frame(result)
        recorder.on_event("stop")
        recorder.close("complete")
    with Archive.open(path) as archive:
        job = archive.get_job("self-test")
        kept = len(archive.load_samples(job))
        if archive.integrity_check() != "ok" or job.status != "complete" or kept != len(results):
            raise RuntimeError(
                f"archive round trip: status {job.status}, {kept} of {len(results)} frames"
            )
    return f"archive records and reads back a job ({kept} frames)"


def _check_site() -> str:
    """The embedded site broker (amqtt) on a free 127.0.0.1 port: one message there and back."""
    import socket
    import threading
    import time

    import paho.mqtt.client as mqtt

    from app.core.site.embedded import EmbeddedBroker

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    broker = EmbeddedBroker(port, bind="127.0.0.1").start()
    got = threading.Event()
    client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="rollerpath-selftest")
    try:
        client.on_message = lambda c, u, m: got.set() if m.payload == b"pass" else None
        started = time.monotonic()
        client.connect("127.0.0.1", port, keepalive=10)
        client.subscribe("rollerpath/selftest", qos=1)
        client.loop_start()
        time.sleep(0.2)
        client.publish("rollerpath/selftest", b"pass", qos=1)
        if not got.wait(10.0):
            raise RuntimeError("a message published to the embedded broker never came back")
        took = time.monotonic() - started
    finally:
        client.loop_stop()
        client.disconnect()
        broker.stop()
    return f"embedded site broker on 127.0.0.1:{port}, one message back in {took:.2f} s"


def _suffix() -> str:
    from app.core.settings import ARCHIVE_SUFFIX

    return ARCHIVE_SUFFIX


def _check_gui(folder: Path) -> str:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("QT_LOGGING_RULES", "qt.qpa.*=false")
    from app.gui.screenshot import render_form

    out = render_form("startup", folder / "startup.png")
    import cv2

    img = cv2.imread(str(out))
    if img is None or img.std() < 5:
        raise RuntimeError("the start window rendered blank")
    return f"start window drawn offscreen ({img.shape[1]}x{img.shape[0]})"


def run_self_test(print_fn: Callable[[str], None] = print) -> int:
    from app import __version__

    print_fn(f"RollerPath {__version__} self-test")
    failures = 0
    with tempfile.TemporaryDirectory(prefix="rollerpath-selftest-") as tmp:
        folder = Path(tmp)
        os.environ.setdefault("ROLLERPATH_HOME", str(folder / "home"))
        tracked: list = []
        checks: list[tuple[str, Callable[[], str]]] = [
            ("files", _check_files),
            ("calibration", _check_calibration),
            ("video", lambda: _check_video(folder)),
            ("tracking", lambda: _check_tracking(tracked)),
            ("archive", lambda: _check_archive(folder, tracked)),
            ("site", _check_site),
            ("gui", lambda: _check_gui(folder)),
        ]
        for name, check in checks:
            try:
                detail = check()
                print_fn(f"  ok    {name:12s} {detail}")
            except Exception as exc:  # report every failure, then exit non-zero
                failures += 1
                print_fn(f"  FAIL  {name:12s} {type(exc).__name__}: {exc}")
                if os.environ.get("ROLLERPATH_DEBUG"):
                    print_fn(traceback.format_exc())
    print_fn("self-test passed" if failures == 0 else f"self-test FAILED ({failures} checks)")
    return 0 if failures == 0 else 1
