"""The job archive: round trips, crash safety (SIGKILL), interrupted jobs, refusals."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
import types
from pathlib import Path

import numpy as np
import pytest

from app.core.archive.store import (
    APPLICATION_ID,
    SCHEMA_VERSION,
    Archive,
    ArchiveError,
    record_trajectory,
    synthetic_pattern,
)
from app.core.passmap import PassMapConfig, passmap_from_trajectory

REPO = Path(__file__).resolve().parents[1]


def frame(i, fps=15.0, **kw):
    values = dict(
        index=i,
        time_s=i / fps,
        x_m=0.01 * i,
        y_m=0.1 * i,
        heading_deg=0.5 * i,
        speed_m_s=1.5,
        distance_m=0.1 * i,
        n_features=40 + i % 7,
        confidence=0.5 + (i % 5) / 10,
        low_confidence=i % 4 == 0,
        status="ok",
    )
    values.update(kw)
    return types.SimpleNamespace(**values)


def test_recorded_job_round_trips(tmp_path):
    db = tmp_path / "jobs.sqlite"
    cal = tmp_path / "cal.yaml"
    cal.write_text("%YAML:1.0\nimage_width: 320\n")
    with Archive.open(db) as archive:
        rec = archive.start_job(
            "I-90 eastbound",
            site="I-90 km 12",
            roller="CB-54",
            operator="J. Doe",
            lane_width_m=3.7,
            roller_width_m=2.1,
            required_passes=5,
            cell_size_m=0.2,
            preset="high",
            calibration=cal,
            homography={"homography": np.eye(3), "inputs": {"mode": "picks"}},
            source="video.avi",
            weather="dry",
        )
        rec.on_event("start", "video.avi")
        for i in range(30):
            rec.on_frame(frame(i))
        rec.on_event("pause")
        rec.on_event("resume")
        pm = passmap_from_trajectory(
            [0, 0, 0], [0, 1, 2], [0, 0, 0], PassMapConfig(cell_size_m=0.2, roller_width_m=2.1)
        )
        rec.on_passmap(1, pm.grid(), pm.statistics())
        rec.on_event("new_zone", "zone 2")
        for i in range(30, 50):
            rec.on_frame(frame(i))
        rec.close("complete")
        assert rec.committed_frames == 50

        job = archive.get_job("I-90 eastbound")
        assert job.status == "complete" and job.frames == 50
        assert job.distance_m == pytest.approx(4.9)
        assert job.duration_s == pytest.approx(49 / 15)
        assert (job.site, job.roller, job.operator, job.preset) == (
            "I-90 km 12",
            "CB-54",
            "J. Doe",
            "high",
        )
        assert (job.roller_width_m, job.required_passes, job.cell_size_m) == (2.1, 5, 0.2)
        assert "image_width: 320" in job.calibration  # the file's text, not its path
        assert job.settings()["homography"]["inputs"] == {"mode": "picks"}
        assert job.extra == {"weather": "dry"}
        assert job.software_version.startswith("RollerPath")

        s = archive.load_samples(job)
        assert len(s) == 50
        np.testing.assert_array_equal(s.frame, np.arange(50))
        np.testing.assert_allclose(s.y_m, 0.1 * np.arange(50))
        np.testing.assert_allclose(s.heading_deg, 0.5 * np.arange(50))
        np.testing.assert_array_equal(s.n_features, 40 + np.arange(50) % 7)
        np.testing.assert_array_equal(s.low_confidence, np.arange(50) % 4 == 0)
        np.testing.assert_array_equal(s.zone, [1] * 30 + [2] * 20)  # zones count from 1

        kinds = [e.kind for e in archive.load_events(job)]
        assert kinds == ["start", "pause", "resume", "new_zone"]
        assert archive.load_events(job)[1].frame == 29

        grids = archive.load_grids(job)
        np.testing.assert_array_equal(grids[1].counts, pm.grid().counts)
        assert grids[1].x0_m == pm.grid().x0_m and grids[1].cell_size_m == 0.2
        assert archive.load_stats(job)[1]["histogram"] == pm.statistics().histogram
        # zone 2 has samples but no stored grid: it is rebuilt from the trajectory
        grids = archive.job_grids(job)
        assert set(grids) == {1, 2}
        config = archive.passmap_config(job)
        assert (config.cell_size_m, config.roller_width_m, config.required_passes) == (0.2, 2.1, 5)
        zone2 = passmap_from_trajectory(s.x_m[30:], s.y_m[30:], s.heading_deg[30:], config)
        np.testing.assert_array_equal(grids[2].counts, zone2.grid().counts)
        assert archive.integrity_check() == "ok"


def test_file_is_wal_with_app_id_and_schema(tmp_path):
    db = tmp_path / "a.sqlite"
    Archive.open(db).close()
    conn = sqlite3.connect(db)
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert conn.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    conn.close()


def test_commits_are_time_based(tmp_path):
    db = tmp_path / "a.sqlite"
    archive = Archive.open(db)
    rec = archive.start_job("cadence", commit_interval_s=0.3)
    reader = sqlite3.connect(db)

    def in_file():
        return reader.execute("SELECT count(*) FROM samples").fetchone()[0]

    rec.on_frame(frame(0))
    rec.on_frame(frame(1))
    assert in_file() == 0 and rec.committed_frames == 0  # buffered, interval not over
    time.sleep(0.35)
    rec.on_frame(frame(2))  # the interval has passed: this frame commits all three
    assert in_file() == 3 and rec.committed_frames == 3
    rec.on_frame(frame(3))
    rec.on_event("camera_lost", "cable")  # events commit at once
    assert in_file() == 4
    rec.close("stopped")
    assert archive.get_job("cadence").status == "stopped"
    reader.close()
    archive.close()


DRIVER = textwrap.dedent(
    """
    import sys, time, types
    from app.core.archive.store import Archive
    db, name, fps = sys.argv[1], sys.argv[2], float(sys.argv[3])
    rec = Archive.open(db).start_job(name, site="kill test")
    i = 0
    while True:
        rec.on_frame(types.SimpleNamespace(index=i, time_s=i / fps, x_m=0.0, y_m=0.1 * i,
            heading_deg=0.0, speed_m_s=1.5, distance_m=0.1 * i, n_features=80, confidence=0.9,
            low_confidence=False, status="ok"))
        i += 1
        print(f"sent {i} committed {rec.committed_frames}", flush=True)
        time.sleep(1.0 / fps)  # no catch-up bursts after a stall: at most fps frames a second
    """
)


@pytest.mark.skipif(os.name == "nt", reason="SIGKILL is POSIX")
def test_sigkill_mid_run_loses_at_most_the_last_second(tmp_path):
    db = tmp_path / "jobs.sqlite"
    script = tmp_path / "driver.py"
    script.write_text(DRIVER)
    fps = 15.0
    proc = subprocess.Popen(
        [sys.executable, str(script), str(db), "killed run", str(fps)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    sent = committed = 0
    try:
        deadline = time.monotonic() + 60
        while sent < 40 and time.monotonic() < deadline:  # ~2.7 s of recording
            line = proc.stdout.readline()
            if not line:
                break
            _, sent_s, _, committed_s = line.split()
            sent, committed = int(sent_s), int(committed_s)
    finally:
        proc.send_signal(signal.SIGKILL)
        rest, err = proc.communicate(timeout=30)
    for line in rest.splitlines():  # what it printed before it died
        if line.startswith("sent "):
            _, sent_s, _, committed_s = line.split()
            sent, committed = int(sent_s), int(committed_s)
    assert proc.returncode == -signal.SIGKILL
    assert sent >= 40, err

    with Archive.open(db) as archive:
        assert archive.integrity_check() == "ok"
        assert archive.interrupted_on_open == ["killed run"]
        job = archive.get_job("killed run")
        assert job.status == "interrupted"
        samples = archive.load_samples(job)
        kept = len(samples)
        # everything the recorder said was committed is there, as one unbroken prefix
        assert kept >= committed
        np.testing.assert_array_equal(samples.frame, np.arange(kept))
        assert job.frames == kept
        # and what was lost is at most the last second
        assert sent - kept <= fps, f"sent {sent}, kept {kept}"
        print(f"driver killed: sent {sent}, kept {kept}, reported committed {committed}")
        assert [e.kind for e in archive.load_events(job)][-1] == "interrupted"
        # still viewable: the pass map is rebuilt from the kept trajectory
        grids = archive.job_grids(job)
        assert grids[1].counts.max() >= 1
    with Archive.open(db) as again:  # marked once, not twice
        assert again.interrupted_on_open == []


def test_live_recorder_in_this_process_is_not_interrupted(tmp_path):
    db = tmp_path / "a.sqlite"
    archive = Archive.open(db)
    rec = archive.start_job("live")
    rec.on_frame(frame(0))
    with Archive.open(db) as second:
        assert second.get_job("live").status == "recording"
        assert second.interrupted_on_open == []
    rec.close("complete")
    archive.close()


def test_recording_job_of_a_dead_process_is_interrupted(tmp_path):
    db = tmp_path / "a.sqlite"
    with Archive.open(db) as archive:
        rec = archive.start_job("orphan")
        for i in range(5):
            rec.on_frame(frame(i))
        rec.flush()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    conn = sqlite3.connect(db)
    conn.execute("UPDATE jobs SET writer_pid = ?", (dead.pid,))
    conn.commit()
    conn.close()
    with Archive.open(db) as archive:
        assert archive.interrupted_on_open == ["orphan"]
        job = archive.get_job("orphan")
        assert job.status == "interrupted" and job.frames == 5
    rec.close("complete")  # the old recorder may still close; its data stays


def test_list_search_sort_rename_delete(tmp_path):
    with Archive.open(tmp_path / "a.sqlite") as archive:
        for name, site, n in (
            ("alpha", "I-90", 10),
            ("beta", "county road", 30),
            ("gamma", "I-94", 20),
        ):
            rec = archive.start_job(name, site=site)
            for i in range(n):
                rec.on_frame(frame(i))
            rec.close("complete")
        assert [j.name for j in archive.list_jobs(search="i-9", sort="name", descending=False)] == [
            "alpha",
            "gamma",
        ]
        assert [j.name for j in archive.list_jobs(sort="frames")] == ["beta", "gamma", "alpha"]
        assert [j.name for j in archive.list_jobs(search="100%")] == []  # LIKE wildcards escaped
        with pytest.raises(ArchiveError, match="another job already has that name"):
            archive.rename("alpha", "BETA")  # names are unique regardless of case
        with pytest.raises(ArchiveError, match="already exists"):
            archive.start_job("Gamma")
        with pytest.raises(ArchiveError, match="needs a name"):
            archive.rename("alpha", "   ")
        assert archive.rename("alpha", "alpha 2").name == "alpha 2"
        assert archive.unique_name("beta") == "beta (2)"
        with pytest.raises(ArchiveError, match="no job 'alpha'"):
            archive.get_job("alpha")
        beta = archive.get_job("beta")
        archive.delete("beta")
        assert [j.name for j in archive.list_jobs(sort="name", descending=False)] == [
            "alpha 2",
            "gamma",
        ]
        left = archive._query("SELECT count(*) FROM samples WHERE job_id = ?", (beta.id,))
        assert left[0][0] == 0


def test_record_trajectory_rebuilds_the_pass_map(tmp_path):
    p = synthetic_pattern(pass_length_m=10, lanes=1, passes_per_lane=4)
    with Archive.open(tmp_path / "a.sqlite") as archive:
        job = record_trajectory(
            archive, "sim", p["time_s"], p["x_m"], p["y_m"], p["heading_deg"], required_passes=4
        )
        grid = archive.load_grids(job)[1]
        expected = passmap_from_trajectory(p["x_m"], p["y_m"], p["heading_deg"], PassMapConfig())
        np.testing.assert_array_equal(grid.counts, expected.grid().counts)
        # four legs over the middle of the strip: four passes there
        assert grid.count_at(0.0, 5.0) == 4


# ------------------------------------------------------------------------------ refusals
def test_not_sqlite_file_is_refused_and_left_alone(tmp_path):
    bad = tmp_path / "notes.sqlite"
    bad.write_text("these are my notes, not a database\n")
    with pytest.raises(ArchiveError, match="not an SQLite database") as info:
        Archive.open(bad)
    assert str(bad) in str(info.value)
    assert bad.read_text() == "these are my notes, not a database\n"


def test_foreign_sqlite_file_is_refused(tmp_path):
    other = tmp_path / "other.sqlite"
    conn = sqlite3.connect(other)
    conn.execute("CREATE TABLE photos (id INTEGER)")
    conn.commit()
    conn.close()
    with pytest.raises(ArchiveError, match="another program"):
        Archive.open(other)
    conn = sqlite3.connect(other)
    assert conn.execute("SELECT name FROM sqlite_master").fetchall() == [("photos",)]
    conn.close()


def test_newer_schema_is_refused(tmp_path):
    db = tmp_path / "future.sqlite"
    Archive.open(db).close()
    conn = sqlite3.connect(db)
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    conn.commit()
    conn.close()
    with pytest.raises(ArchiveError, match="newer RollerPath") as info:
        Archive.open(db)
    assert f"schema {SCHEMA_VERSION + 1}" in str(info.value)
    assert "Update RollerPath" in str(info.value)


def test_empty_file_becomes_an_archive_and_missing_file_needs_create(tmp_path):
    empty = tmp_path / "empty.sqlite"
    empty.write_bytes(b"")
    with Archive.open(empty) as archive:
        assert archive.schema_version == SCHEMA_VERSION
    with pytest.raises(ArchiveError, match="no archive at"):
        Archive.open(tmp_path / "missing.sqlite", create=False)
    assert not (tmp_path / "missing.sqlite").exists()
    with pytest.raises(ArchiveError, match="is a folder"):
        Archive.open(tmp_path)


def _make_read_only(paths: list[Path]) -> list[Path]:
    """chmod for a normal user; as root permissions do not bind, so use the immutable flag."""
    if os.name != "nt" and os.getuid() == 0:
        out = subprocess.run(["chattr", "+i", *map(str, paths)], capture_output=True)
        if out.returncode != 0:
            pytest.skip("running as root without chattr: cannot make a folder read-only")
        return paths
    for p in paths:
        os.chmod(p, 0o555 if p.is_dir() else 0o444)
    if os.access(paths[0], os.W_OK):
        pytest.skip("cannot make a folder read-only here")
    return paths


def _make_writable(paths: list[Path]) -> None:
    if os.name != "nt" and os.getuid() == 0:
        subprocess.run(["chattr", "-i", *map(str, paths)], capture_output=True)
    for p in paths:
        os.chmod(p, 0o755 if p.is_dir() else 0o644)


@pytest.mark.skipif(os.name == "nt", reason="POSIX permissions")
def test_read_only_folder_and_file_are_refused(tmp_path):
    ro_dir = tmp_path / "ro"
    ro_dir.mkdir()
    existing_dir = tmp_path / "existing"
    existing_dir.mkdir()
    db = existing_dir / "jobs.sqlite"
    with Archive.open(db) as archive:
        archive.start_job("kept").close("complete")
    for extra in existing_dir.glob("jobs.sqlite-*"):
        extra.unlink()  # -wal / -shm left by WAL mode: the case of a file copied from a CD
    locked = _make_read_only([ro_dir, db, existing_dir])
    try:
        with pytest.raises(ArchiveError, match="read-only") as info:
            Archive.open(ro_dir / "jobs.sqlite")
        assert "Choose a writable folder" in str(info.value)
        assert not (ro_dir / "jobs.sqlite").exists()
        with pytest.raises(ArchiveError, match="cannot be written") as info:
            Archive.open(db)
        assert "copy the archive to a writable folder" in str(info.value)
    finally:
        _make_writable(locked)
    with Archive.open(db) as archive:  # nothing was harmed
        assert [j.name for j in archive.list_jobs()] == ["kept"]


@pytest.mark.skipif(os.name == "nt", reason="SIGKILL is POSIX")
def test_sigkill_of_the_track_command(tmp_path):
    """The real pipeline: `python -m app track <sim clip> --archive DB --job NAME --realtime`."""
    simulate = pytest.importorskip("app.core.simulate")
    pytest.importorskip("app.core.vo.tracker")
    if not hasattr(simulate, "make_scenario"):
        pytest.skip("simulator not ready")
    clip = simulate.write_scenario(
        simulate.make_scenario("demo-night", seconds=8), tmp_path / "clip"
    )
    db = tmp_path / "jobs.sqlite"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "app",
            "track",
            str(clip / "video.avi"),
            "--out",
            str(tmp_path / "o"),
        ]
        + ["--archive", str(db), "--job", "night run", "--realtime"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    seen = 0
    try:
        deadline = time.monotonic() + 90
        while seen < 30 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
            if db.exists():
                try:
                    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1)
                    seen = conn.execute("SELECT count(*) FROM samples").fetchone()[0]
                    conn.close()
                except sqlite3.Error:
                    pass  # the file is being created
    finally:
        proc.send_signal(signal.SIGKILL)
        kill_wall = time.time()
        _out, err = proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL, err  # killed mid-run, not finished
    assert seen >= 30, err

    with Archive.open(db) as archive:
        assert archive.integrity_check() == "ok"
        job = archive.get_job("night run")
        assert job.status == "interrupted"
        samples = archive.load_samples(job)
        kept = len(samples)
        assert kept >= seen
        np.testing.assert_array_equal(samples.frame, np.arange(kept))
        kinds = [e.kind for e in archive.load_events(job)]
        assert kinds[0] == "start" and kinds[-1] == "interrupted"
        print(
            f"track killed: {kept} frames kept, last commit {kill_wall - job.heartbeat_at:.2f} s before the kill"
        )
