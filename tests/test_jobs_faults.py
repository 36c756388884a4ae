"""Faults during `track --realtime --archive`: Ctrl-C, SIGTERM and SIGKILL at random moments.

Each time the archive must pass `PRAGMA integrity_check`, the job must end "stopped" (a signal
it could answer) or "interrupted" (killed), at least all but the last second of the frames
tracked must be kept, and no output file may be half-written.
"""

from __future__ import annotations

import csv
import json
import os
import random
import re
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from app.core.archive.store import Archive

REPO = Path(__file__).resolve().parents[1]
POSIX = os.name == "posix"
pytestmark = pytest.mark.skipif(not POSIX, reason="sends POSIX signals to a child process")
PROGRESS = re.compile(r"^track: (\d+)/")


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    from app.core import simulate

    folder = tmp_path_factory.mktemp("faults") / "clip"
    return simulate.write_scenario(simulate.make_scenario("demo-night", seconds=3), folder)


class Run:
    """`python -m app track CLIP --realtime --archive DB --job NAME` with a progress line per
    frame on stderr (read by a thread, so the newest count is known when the child dies)."""

    def __init__(self, clip: Path, out: Path, db: Path, job: str) -> None:
        env = dict(os.environ, ROLLERPATH_HOME=str(db.parent / "home"))
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "app",
                "track",
                str(clip),
                "--realtime",
                "--out",
                str(out),
                "--archive",
                str(db),
                "--job",
                job,
                "--progress-every",
                "0",
            ],
            cwd=str(REPO),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            env=env,
        )
        self.tracking = threading.Event()
        self.frames_seen = 0
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for raw in self.proc.stderr:
            line = raw.decode(errors="replace").rstrip("\n")
            self.lines.append(line)
            if line.startswith("tracking "):
                self.tracking.set()
            m = PROGRESS.match(line)
            if m:
                self.frames_seen = int(m.group(1))

    def finish(self, timeout: float = 60) -> int:
        rc = self.proc.wait(timeout)  # reaps the child: its process id is free again
        self._reader.join(10)
        return rc


def check_outputs(out: Path, killed: bool) -> dict | None:
    """No half-written output file: either a complete, consistent set or none at all."""
    if not out.exists():
        return None
    visible = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    if killed:
        assert visible == [], visible  # only the hidden staging folder may remain
        return None
    assert {"trajectory.csv", "passmap.csv", "passmap.png", "summary.json"} <= set(visible)
    summary = json.loads((out / "summary.json").read_text())
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert len(rows) - 1 == summary["frames"]
    assert all(len(r) == len(rows[0]) for r in rows)
    assert not [p for p in out.iterdir() if p.name.endswith(".partial")]
    return summary


def check_archive(db: Path, job: str, frames_seen: int, fps: float, status: set[str]) -> None:
    con = sqlite3.connect(db)
    try:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    finally:
        con.close()
    with Archive.open(db) as arc:  # marks a job whose writer is gone "interrupted"
        info = arc.find_job(job)
        if info is None:  # killed before the job was created: nothing to lose
            assert frames_seen == 0
            return
        assert info.status in status, (info.status, status)
        kept = len(arc.load_samples(info))
    assert kept >= frames_seen - fps, (kept, frames_seen)  # all but the last second


def signal_after(run: Run, frames: int, sig: int) -> int:
    """Send `sig` once the run has tracked `frames` frames; its exit status."""
    assert run.tracking.wait(60), run.lines
    while run.frames_seen < frames and run.proc.poll() is None:
        time.sleep(0.02)
    run.proc.send_signal(sig)
    return run.finish()


def test_ctrl_c_during_track_archive_records_stopped(clip, tmp_path):
    """Regression: Ctrl-C during `track --archive` recorded the job as "failed"."""
    db, out = tmp_path / "jobs.rollerpath", tmp_path / "out"
    run = Run(clip, out, db, "ctrl-c")
    rc = signal_after(run, 5, signal.SIGINT)
    assert rc == 130, run.lines
    summary = check_outputs(out, killed=False)
    assert summary["status"] == "stopped"
    with Archive.open(db) as arc:
        info = arc.get_job("ctrl-c")
        assert info.status == "stopped"
        assert len(arc.load_samples(info)) == summary["frames"] >= 5


def test_sigterm_during_track_stops_like_ctrl_c(clip, tmp_path):
    """Regression: SIGTERM left no outputs at all, only a 0-byte temporary file."""
    db, out = tmp_path / "jobs.rollerpath", tmp_path / "out"
    run = Run(clip, out, db, "term")
    rc = signal_after(run, 5, signal.SIGTERM)
    assert rc == 128 + signal.SIGTERM, run.lines
    summary = check_outputs(out, killed=False)
    assert summary["status"] == "stopped" and summary["frames"] >= 5
    assert "stopped" in summary["stopped_at"]["reason"]
    with Archive.open(db) as arc:
        info = arc.get_job("term")
        assert info.status == "stopped" and len(arc.load_samples(info)) == summary["frames"]


@pytest.mark.slow
def test_kills_at_random_moments_lose_at_most_the_last_second(clip, tmp_path):
    rng = random.Random(17)
    db = tmp_path / "jobs.rollerpath"
    fps = 15.0
    for i in range(20):
        kill = signal.SIGKILL if i % 2 == 0 else signal.SIGTERM
        out = tmp_path / f"out{i}"
        name = f"run {i}"
        run = Run(clip, out, db, name)
        if i in (4, 11):  # a few while the program is still starting
            time.sleep(rng.uniform(0.1, 1.0))
        else:
            assert run.tracking.wait(60), run.lines
            time.sleep(rng.uniform(0.0, 2.2))
        run.proc.send_signal(kill)
        rc = run.finish()
        killed = kill == signal.SIGKILL or not run.tracking.is_set()
        if kill == signal.SIGKILL:
            assert rc == -signal.SIGKILL
            check_archive(db, name, run.frames_seen, fps, {"interrupted"})
            check_outputs(out, killed=True)
        elif rc == 0:  # the clip ended before the signal came
            summary = check_outputs(out, killed=False)
            assert summary["status"] == "complete"
            check_archive(db, name, run.frames_seen, fps, {"complete"})
        else:
            assert rc in (128 + signal.SIGTERM, -signal.SIGTERM), (rc, run.lines[-5:])
            if killed:  # before tracking began: Python's default handler may end it
                check_archive(db, name, run.frames_seen, fps, {"interrupted", "stopped"})
                continue
            summary = check_outputs(out, killed=False)
            assert summary["status"] == "stopped"
            check_archive(db, name, run.frames_seen, fps, {"stopped"})


def test_a_stopped_run_keeps_the_earlier_run_and_a_killed_one_leaves_no_trace(clip, tmp_path):
    db, out = tmp_path / "jobs.rollerpath", tmp_path / "out"
    first = Run(clip, out, db, "first")
    assert first.finish(120) == 0, first.lines
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    second = Run(clip, out, db, "second")
    assert signal_after(second, 5, signal.SIGINT) == 130
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    (kept,) = [p for p in out.iterdir() if p.name.startswith("stopped-")]
    summary = check_outputs(kept, killed=False)
    assert summary["status"] == "stopped" and summary["earlier_run_kept_in"] == str(out)
    third = Run(clip, out, db, "third")
    assert signal_after(third, 3, signal.SIGKILL) == -signal.SIGKILL
    assert [p.name for p in out.iterdir() if p.name.endswith(".partial")]  # left by the kill
    fourth = Run(clip, out, db, "fourth")
    assert fourth.finish(120) == 0, fourth.lines
    assert not [p.name for p in out.iterdir() if p.name.endswith(".partial")]  # cleaned
