"""Per-job key/value metadata (georeference, stationing ... of other modules) and the
migration of a version-1 archive that has no such table."""

from __future__ import annotations

import math
import sqlite3

import pytest

from app.core.archive.db import APPLICATION_ID
from app.core.archive.schema import MIGRATIONS, SCHEMA_VERSION
from app.core.archive.store import Archive, ArchiveError


def test_job_meta_round_trips_replaces_and_removes(tmp_path):
    db = tmp_path / "a.sqlite"
    with Archive.open(db) as archive:
        archive.start_job("one").close("complete")
        archive.start_job("two").close("complete")
        georef = {"crs": "EPSG:32616", "points": [[0.0, 0.0, 500000.0, 4e6]], "scale": False}
        archive.set_job_meta("one", "georeference", georef)
        archive.set_job_meta("one", "stationing", {"start_station_m": 1200.0, "direction": 1})
        archive.set_job_meta("one", "note", (1, 2))
        assert archive.job_meta("two") == {}
    with Archive.open(db) as archive:  # stored in the file, not in memory
        meta = archive.job_meta("one")
        assert meta["georeference"] == georef
        assert meta["stationing"]["start_station_m"] == 1200.0
        assert meta["note"] == [1, 2]  # JSON: a tuple comes back as a list
        archive.set_job_meta("one", "stationing", {"start_station_m": 0.0})
        assert archive.job_meta("one")["stationing"] == {"start_station_m": 0.0}
        archive.set_job_meta("one", "note", None)
        assert set(archive.job_meta(archive.get_job("one").id)) == {"georeference", "stationing"}


def test_job_meta_refuses_nan_bad_keys_and_unknown_jobs(tmp_path):
    with Archive.open(tmp_path / "a.sqlite") as archive:
        archive.start_job("one").close("complete")
        with pytest.raises(ArchiveError, match="without NaN or infinity"):
            archive.set_job_meta("one", "georeference", {"e": math.nan})
        with pytest.raises(ArchiveError, match="non-empty text"):
            archive.set_job_meta("one", "  ", 1)
        with pytest.raises(ArchiveError, match="no job 'nope'"):
            archive.set_job_meta("nope", "k", 1)
        assert archive.job_meta("one") == {}


def test_deleting_a_job_deletes_its_meta(tmp_path):
    with Archive.open(tmp_path / "a.sqlite") as archive:
        archive.start_job("one").close("complete")
        job = archive.get_job("one")
        archive.set_job_meta("one", "k", [1])
        archive.delete("one")
        left = archive._conn.execute("SELECT count(*) FROM job_meta WHERE job_id = ?", (job.id,))
        assert left.fetchone()[0] == 0


def test_version_1_archive_is_migrated_with_its_jobs_kept(tmp_path):
    db = tmp_path / "old.sqlite"
    conn = sqlite3.connect(db)
    MIGRATIONS[0](conn)
    conn.execute(
        "INSERT INTO jobs (name, site, created_at, status) VALUES ('old job', 'I-90', 1.7e9, "
        "'complete')"
    )
    conn.execute("PRAGMA user_version = 1")
    conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
    conn.commit()
    conn.close()
    with Archive.open(db) as archive:
        assert archive.schema_version == SCHEMA_VERSION
        job = archive.get_job("old job")
        assert (job.site, job.project, job.lift, job.recorded_at) == ("I-90", "", None, None)
        archive.set_job_meta(job, "k", {"a": 1})
        assert archive.job_meta(job) == {"k": {"a": 1}}
