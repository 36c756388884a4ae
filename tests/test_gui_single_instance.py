"""One instance: a second launch with a file hands it to the running program (two processes)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _wait_for(predicate, what: str, home: Path, timeout_s: float = 180.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    pytest.fail(f"gave up waiting for {what}; the log ends:\n{_log(home)[-3000:]}")


def _log(home: Path) -> str:
    path = home / "logs" / "rollerpath.log"
    return path.read_text(encoding="utf-8", errors="replace") if path.exists() else ""


def _launch_again(path: Path, env: dict, home: Path) -> None:
    """`rollerpath FILE` while one is running: must hand the file over and end at once."""
    result = subprocess.run(
        [sys.executable, "-m", "app", str(path)],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr + _log(home)[-3000:]


def test_a_second_launch_hands_its_files_to_the_first(private_home, tmp_path):
    from app.core.archive.store import Archive

    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", ROLLERPATH_HOME=str(private_home))
    first = subprocess.Popen(
        [sys.executable, "-m", "app"],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        _wait_for(
            lambda: "single instance: listening" in _log(private_home),
            "the first window",
            private_home,
        )
        archive = tmp_path / "usb stick" / "colleague.rollerpath"
        archive.parent.mkdir()
        Archive.open(archive, create=True).close()

        _launch_again(archive, env, private_home)
        assert first.poll() is None  # the first one is still running ...
        # ... and opened the archive in its archive viewer
        _wait_for(
            lambda: (
                f"opened [{str(archive.resolve())!r}] from another launch in ['archive']"
                in _log(private_home)
            ),
            "the archive to open in the first instance",
            private_home,
        )
        assert "handed" in _log(private_home)

        # a video goes to the tracking form of the same running program
        video = tmp_path / "run.mp4"
        video.write_bytes(b"\0" * 64)
        _launch_again(video, env, private_home)
        _wait_for(
            lambda: (
                f"opened [{str(video.resolve())!r}] from another launch in ['tracking']"
                in _log(private_home)
            ),
            "the video to reach the tracking form",
            private_home,
        )
        # no second program stayed up: one process listens, all launches wrote one log
        assert _log(private_home).count("single instance: listening") == 1
    finally:
        first.terminate()
        first.wait(timeout=30)


def test_without_a_running_instance_nothing_answers(private_home, qapp):
    from app.gui.single_instance import InstanceServer, hand_over, server_name

    assert not hand_over(["/nowhere/x.mp4"])  # nobody listening: this launch is the first
    got = []
    server = InstanceServer(got.append)
    assert server.listen() and server.name == server_name()
    try:
        # a client in this process cannot be answered while it blocks the event loop, so only
        # the name is checked here; the two-process test above checks the hand-over
        assert server.server.isListening()
    finally:
        server.close()
