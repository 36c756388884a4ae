"""Faults around a live archive (issue 17): racing creators, a crashed writer whose process id
was reused, another program holding the write lock, a file from a newer version. (Ctrl-C:
tests/test_archive_session.py for the run, tests/test_jobs_faults.py for the track command.)"""

from __future__ import annotations

import hashlib
import sqlite3
import subprocess
import sys
import textwrap
import time
import types
from pathlib import Path

import numpy as np
import pytest

from app.core.archive import recorder as recorder_module
from app.core.archive.schema import SCHEMA_VERSION
from app.core.archive.store import Archive, ArchiveError

REPO = Path(__file__).resolve().parents[1]


def frame(i, fps=15.0):
    return types.SimpleNamespace(
        index=i,
        time_s=i / fps,
        x_m=0.0,
        y_m=0.1 * i,
        heading_deg=0.0,
        speed_m_s=1.5,
        distance_m=0.1 * i,
        n_features=60,
        confidence=0.9,
        low_confidence=False,
        status="ok",
    )


CREATOR = textwrap.dedent(
    """
    import sys, time
    from app.core.archive.store import Archive
    db, start = sys.argv[1], float(sys.argv[2])
    while time.time() < start:
        time.sleep(0.0005)
    with Archive.open(db) as archive:
        print(archive.schema_version, len(archive.list_jobs()))
    """
)


def test_processes_creating_one_new_archive_at_once_all_succeed(tmp_path):
    script = tmp_path / "create.py"
    script.write_text(CREATOR)
    failures = []
    for round_no in range(3):
        db = tmp_path / f"race{round_no}.sqlite"
        start = time.time() + 2.0  # all imports done, then all open at the same instant
        procs = [
            subprocess.Popen(
                [sys.executable, str(script), str(db), repr(start)],
                cwd=REPO,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            for _ in range(6)
        ]
        for p in procs:
            out, err = p.communicate(timeout=60)
            if p.returncode != 0 or out.split() != [str(SCHEMA_VERSION), "0"]:
                failures.append(err.strip().splitlines()[-1:] or out)
        with Archive.open(db) as archive:
            assert archive.integrity_check() == "ok"
            assert archive.schema_version == SCHEMA_VERSION
    assert not failures, failures


def test_the_switch_to_wal_waits_for_a_writer_instead_of_failing(tmp_path):
    """SQLite skips the busy handler when it changes the journal mode, so a creator that met
    another creator's write transaction failed at once with "database is locked" (CI)."""
    import threading

    from app.core.archive.db import connect, ensure_wal

    db = tmp_path / "rollback.sqlite"
    with sqlite3.connect(db) as setup:
        setup.execute("CREATE TABLE t (x)")
    setup.close()
    writer = sqlite3.connect(db, isolation_level=None, check_same_thread=False)
    writer.execute("BEGIN IMMEDIATE")  # holds the reserved lock until it ends
    writer.execute("INSERT INTO t VALUES (1)")
    timer = threading.Timer(0.3, lambda: writer.execute("COMMIT"))
    timer.start()
    conn = connect(db, timeout_s=5.0)
    t0 = time.monotonic()
    ensure_wal(conn, db)
    waited = time.monotonic() - t0
    timer.join()
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert waited >= 0.2  # it waited for the writer to finish
    assert conn.execute("SELECT x FROM t").fetchall() == [(1,)]
    conn.close()
    writer.close()


def test_the_switch_to_wal_gives_up_after_the_busy_timeout(tmp_path):
    from app.core.archive.db import connect, ensure_wal

    db = tmp_path / "rollback.sqlite"
    with sqlite3.connect(db) as setup:
        setup.execute("CREATE TABLE t (x)")
    setup.close()
    writer = sqlite3.connect(db, isolation_level=None)
    writer.execute("BEGIN IMMEDIATE")
    conn = connect(db, timeout_s=0.2)
    t0 = time.monotonic()
    with pytest.raises(sqlite3.OperationalError, match="locked"):
        ensure_wal(conn, db)
    assert time.monotonic() - t0 >= 0.15
    writer.execute("COMMIT")
    ensure_wal(conn, db)
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    conn.close()
    writer.close()


def _crashed_jobs(db: Path, *names: str) -> None:
    """Jobs left `recording` by a writer that died without closing them."""
    from app.core.archive.db import LiveJobs

    with Archive.open(db) as archive:
        for name in names:
            rec = archive.start_job(name)
            for i in range(5):
                rec.on_frame(frame(i))
            rec.flush()
            rec._stop_beat.set()  # the process dies: no more heartbeats ...
            rec._beat.join()
            LiveJobs.discard(rec._key)  # ... and it no longer runs


def test_a_crashed_job_whose_pid_was_reused_is_interrupted_and_deletable(tmp_path):
    db = tmp_path / "a.sqlite"
    _crashed_jobs(db, "crashed", "alive elsewhere")
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        old = time.time() - 10 * recorder_module.STALE_HEARTBEAT_S
        conn = sqlite3.connect(db)
        # "crashed": the old writer's pid now belongs to another live program, heartbeat old
        conn.execute(
            "UPDATE jobs SET writer_pid = ?, heartbeat_at = ? WHERE name = 'crashed'",
            (other.pid, old),
        )
        # "alive elsewhere": the same live pid with a fresh heartbeat is a live writer
        conn.execute(
            "UPDATE jobs SET writer_pid = ?, heartbeat_at = ? WHERE name = 'alive elsewhere'",
            (other.pid, time.time()),
        )
        conn.commit()
        conn.close()
        with Archive.open(db) as archive:
            assert archive.interrupted_on_open == ["crashed"]
            assert archive.get_job("crashed").status == "interrupted"
            assert archive.get_job("crashed").frames == 5
            assert archive.get_job("alive elsewhere").status == "recording"
            archive.delete("crashed")
            assert archive.find_job("crashed") is None
            with pytest.raises(ArchiveError, match="still being recorded"):
                archive.delete("alive elsewhere")
    finally:
        other.kill()
        other.wait()


def test_heartbeat_is_written_while_no_frames_arrive(tmp_path, monkeypatch):
    monkeypatch.setattr(recorder_module, "HEARTBEAT_S", 0.2)
    db = tmp_path / "a.sqlite"
    with Archive.open(db) as archive:
        rec = archive.start_job("paused")
        first = archive.get_job("paused").heartbeat_at
        reader = sqlite3.connect(db)
        deadline = time.monotonic() + 20
        beat = first
        while beat == first and time.monotonic() < deadline:
            time.sleep(0.05)
            beat = reader.execute("SELECT heartbeat_at FROM jobs").fetchone()[0]
        reader.close()
        rec.close("stopped")
    assert beat > first  # a paused run still says it is alive


def test_another_program_holding_the_write_lock_does_not_abort_the_recording(tmp_path):
    db = tmp_path / "a.sqlite"
    archive = Archive.open(db)
    rec = archive.start_job("live", commit_interval_s=0.1)
    for i in range(10):
        rec.on_frame(frame(i))
        time.sleep(0.02)
    rec.on_event("camera_lost", "cable")
    committed_before = rec.committed_frames
    blocker = sqlite3.connect(db, isolation_level=None, timeout=0.1)
    blocker.execute("BEGIN IMMEDIATE")  # e.g. a backup tool or a second RollerPath writing
    slowest = 0.0
    try:
        for i in range(10, 60):  # ~3 s of frames while the lock is held
            t0 = time.perf_counter()
            rec.on_frame(frame(i))
            slowest = max(slowest, time.perf_counter() - t0)
            time.sleep(0.05)
        rec.on_event("camera_back", "ok")  # an event wants to commit at once: it waits too
        assert rec.committed_frames == committed_before  # nothing could be written ...
        assert rec.waiting_for_lock and rec.buffered_frames == 50  # ... and nothing is lost
        assert rec.deferred_commits > 0
    finally:
        blocker.execute("COMMIT")
        blocker.close()
    for i in range(60, 70):
        rec.on_frame(frame(i))
        time.sleep(0.02)
    assert not rec.waiting_for_lock and rec.committed_frames >= 60  # caught up
    rec.close("complete")
    job = archive.get_job("live")
    assert job.status == "complete" and job.frames == 70
    np.testing.assert_array_equal(archive.load_samples(job).frame, np.arange(70))
    kinds = [e.kind for e in archive.load_events(job)]
    assert kinds == ["camera_lost", "camera_back"]
    archive.close()
    print(f"slowest frame while the lock was held: {slowest * 1000:.0f} ms")


def test_a_file_from_a_newer_version_is_refused_and_left_untouched(tmp_path):
    db = tmp_path / "future.sqlite"
    with Archive.open(db) as archive:
        archive.start_job("kept").close("complete")
    conn = sqlite3.connect(db)
    conn.execute("PRAGMA journal_mode = DELETE")  # a file as another program would leave it
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    conn.commit()
    conn.close()
    before = hashlib.sha256(db.read_bytes()).hexdigest()
    listing = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(ArchiveError, match="newer RollerPath") as info:
        Archive.open(db)
    assert "left untouched" in str(info.value)
    assert hashlib.sha256(db.read_bytes()).hexdigest() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == listing  # no journal left either
    out = subprocess.run(
        [sys.executable, "-m", "app", "archive", "list", "--archive", str(db)],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2 and out.stderr.startswith("error: ") and "newer" in out.stderr
    assert hashlib.sha256(db.read_bytes()).hexdigest() == before


def test_a_run_ending_while_the_lock_is_still_held_spools_its_end(tmp_path, monkeypatch):
    monkeypatch.setattr(recorder_module, "CLOSE_LOCK_WAIT_S", 0.3)
    db = tmp_path / "a.sqlite"
    archive = Archive.open(db)
    rec = archive.start_job("ends locked", commit_interval_s=0.05)
    for i in range(5):
        rec.on_frame(frame(i))
    rec.flush()
    blocker = sqlite3.connect(db, isolation_level=None, timeout=0.1)
    blocker.execute("BEGIN IMMEDIATE")
    try:
        for i in range(5, 40):
            rec.on_frame(frame(i))
        pm_counts = np.ones((3, 4), np.int32)
        grid = types.SimpleNamespace(counts=pm_counts, x0_m=0.0, y0_m=0.0, cell_size_m=0.1)
        rec.on_passmap(1, grid, {"cells_rolled": 12, "histogram": {1: 12}})
        rec.on_event("stop", "complete")
        with pytest.raises(ArchiveError, match="is kept in") as info:
            rec.close("complete")
        assert "35 frames" in str(info.value)
    finally:
        blocker.execute("COMMIT")
        blocker.close()
    archive.close()
    spools = list(tmp_path.glob("a.sqlite.spool-*.json"))
    assert len(spools) == 1
    with Archive.open(db) as again:  # the next open adds the spool
        job = again.get_job("ends locked")
        assert job.status == "complete" and job.frames == 40
        np.testing.assert_array_equal(again.load_samples(job).frame, np.arange(40))
        assert [e.kind for e in again.load_events(job)] == ["stop"]
        np.testing.assert_array_equal(again.load_grids(job)[1].counts, pm_counts)
        assert again.load_stats(job)[1]["histogram"] == {1: 12}
        assert again.interrupted_on_open == []
    assert not list(tmp_path.glob("a.sqlite.spool-*.json"))
