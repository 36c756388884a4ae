"""Job details (issue 18): stored with the job, checked, searchable, editable with `archive set`;
recording time distinct from processing time; copying a job out and merging archives in."""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import sqlite3
import time

import pytest

from app.cli import main
from app.core.archive.details import EARLIEST_RECORDING, check_details, parse_recorded_at
from app.core.archive.store import Archive, ArchiveError
from app.core.archive.trajectories import record_trajectory, synthetic_pattern


def _job(archive, name, **details):
    p = synthetic_pattern(pass_length_m=5.0, lanes=1, passes_per_lane=2)
    return record_trajectory(
        archive, name, p["time_s"], p["x_m"], p["y_m"], p["heading_deg"], **details
    )


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_details_from_the_recorder_are_stored_as_fields(tmp_path):
    with Archive.open(tmp_path / "a.sqlite") as archive:
        job = _job(
            archive,
            "I-90 lot 12",
            project="I-90 EB resurfacing",
            lot="12",
            lift="2",
            lane="EB 1",
            mix="SP-12.5",
            roller="CB-54 #3",
            operator="M. Rossi",
            time_zone="America/Chicago",
            recorded_at="2026-06-03T09:30:02",  # no offset: the site's zone (CDT, -05:00)
            recorded_at_guessed=True,
        )
        assert (job.project, job.lot, job.lift, job.lane, job.mix) == (
            "I-90 EB resurfacing",
            "12",
            2,
            "EB 1",
            "SP-12.5",
        )
        assert (job.roller, job.operator, job.time_zone) == (
            "CB-54 #3",
            "M. Rossi",
            "America/Chicago",
        )
        assert job.recorded_at == dt.datetime(2026, 6, 3, 14, 30, 2, tzinfo=dt.UTC).timestamp()
        assert job.recorded_iso == "2026-06-03T14:30:02Z" and job.recorded_at_guessed
        assert job.started_at > job.recorded_at  # processing time is kept apart
        assert job.extra == {}  # none of them fell into the free-form extras
        with pytest.raises(ArchiveError, match="lift is a whole number"):
            _job(archive, "bad lift", lift="second")
        assert archive.find_job("bad lift") is None  # nothing was created


def test_detail_checks_name_the_problem():
    now = dt.datetime(2026, 6, 3, 12, 0, tzinfo=dt.UTC).timestamp()
    assert parse_recorded_at("2026-06-03T09:30:00Z", now=now) == now - 2.5 * 3600
    assert parse_recorded_at("2026-06-03T11:00:00+02:00", now=now) == now - 3 * 3600
    with pytest.raises(ArchiveError, match="in the future"):
        parse_recorded_at("2026-06-03T13:00:00Z", now=now)
    with pytest.raises(ArchiveError, match="before 2000"):
        parse_recorded_at("1999-12-31T23:59:59Z", now=now)
    assert parse_recorded_at(EARLIEST_RECORDING, now=now) == EARLIEST_RECORDING
    with pytest.raises(ArchiveError, match="not an ISO 8601 time"):
        parse_recorded_at("yesterday", now=now)
    with pytest.raises(ArchiveError, match="no UTC offset and the job has no site time zone"):
        parse_recorded_at("2026-06-03T09:30:00", now=now)
    with pytest.raises(ArchiveError, match="Unknown time zone 'Mars/Olympus'"):
        check_details({"time_zone": "Mars/Olympus"})
    with pytest.raises(ArchiveError, match="from 0 to 999"):
        check_details({"lift": 1000})
    with pytest.raises(ArchiveError, match="line breaks"):
        check_details({"lot": "12\n13"})
    with pytest.raises(ArchiveError, match="Cannot set colour"):
        check_details({"colour": "red"})
    assert check_details({"lift": "", "lot": "  7 "}) == {"lift": None, "lot": "7"}


def test_search_by_detail_fields(tmp_path):
    with Archive.open(tmp_path / "a.sqlite") as archive:
        _job(archive, "a", project="I-90 east", lot="12", lift=1, mix="SP-12.5")
        _job(archive, "b", project="I-90 east", lot="13", lift=2, operator="A. Chen")
        _job(archive, "c", project="County 17", lot="12", lift=2)

        def names(search):
            return sorted(j.name for j in archive.list_jobs(search=search))

        assert names("i-90") == ["a", "b"]
        assert names("lot:12") == ["a", "c"]
        assert names('project:"I-90 east" lift:2') == ["b"]
        assert names("lift:2 chen") == ["b"]
        assert names("SP-12") == ["a"]
        assert names("lot:99") == []
        assert [j.name for j in archive.list_jobs(sort="lot", descending=False)][:2] in (
            ["a", "c"],
            ["c", "a"],
        )


def test_archive_set_edits_details_and_refuses_bad_ones(tmp_path, capsys):
    db = tmp_path / "a.sqlite"
    with Archive.open(db) as archive:
        _job(archive, "night", time_zone="America/New_York")
    base = ["archive", "set", "night", "--archive", str(db)]
    code = main(
        base
        + ["--project", "P-7", "--lot", "L3", "--lift", "2", "--roller", "CB-54"]
        + ["--operator", "J. Doe", "--recorded-at", "2026-06-01T21:15:00", "--json"]
    )
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["project"] == "P-7" and out["lift"] == 2
    assert out["recorded"] == "2026-06-02T01:15:00Z"  # EDT is UTC-4
    before = _digest(db)
    future = (dt.datetime.now(dt.UTC) + dt.timedelta(days=2)).isoformat()
    for bad, message in (
        (["--recorded-at", future], "in the future"),
        (["--recorded-at", "1998-05-01T10:00:00Z"], "before 2000"),
        (["--lift", "two", "--lot", "changed"], "lift is a whole number"),
        (["--time-zone", "Nowhere/Land"], "Unknown time zone"),
    ):
        assert main(base + bad) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err, err
        assert _digest(db) == before  # nothing written
    with Archive.open(db) as archive:
        job = archive.get_job("night")
        assert (job.lot, job.roller, job.operator, job.recorded_at_guessed) == (
            "L3",
            "CB-54",
            "J. Doe",
            False,
        )
    assert main(base + ["--lot", ""]) == 0  # '' clears
    assert "lot           -" in capsys.readouterr().out


def test_export_job_copies_one_job_and_refuses_to_overwrite(tmp_path, capsys):
    db = tmp_path / "jobs.rollerpath"
    with Archive.open(db) as archive:
        job = _job(archive, "keep me", project="P", lot="4")
        _job(archive, "other")
        archive.set_job_meta(job, "georeference", {"crs": "EPSG:32616"})
        samples = archive.load_samples(job)
        grids = archive.load_grids(job)
    out = tmp_path / "handover.rollerpath"
    assert main(["archive", "export-job", "keep me", "--archive", str(db), "--out", str(out)]) == 0
    capsys.readouterr()
    with Archive.open(out) as copy:
        assert [j.name for j in copy.list_jobs()] == ["keep me"]
        again = copy.get_job("keep me")
        assert (again.project, again.lot, again.frames) == ("P", "4", job.frames)
        assert copy.job_meta(again) == {"georeference": {"crs": "EPSG:32616"}}
        assert (copy.load_samples(again).x_m == samples.x_m).all()
        assert (copy.load_grids(again)[1].counts == grids[1].counts).all()
        assert copy.integrity_check() == "ok"
    assert sorted(p.name for p in tmp_path.iterdir() if "handover" in p.name) == [out.name]
    before = (_digest(db), _digest(out))
    for target, message in ((out, "already exists"), (db, "one of this command's inputs")):
        code = main(
            ["archive", "export-job", "keep me", "--archive", str(db), "--out", str(target)]
        )
        err = capsys.readouterr().err
        assert code == 2 and err.startswith("error: ") and message in err, err
    assert (_digest(db), _digest(out)) == before


def test_merge_keeps_both_jobs_of_one_name(tmp_path, capsys):
    here, there = tmp_path / "here.rollerpath", tmp_path / "there.rollerpath"
    with Archive.open(here) as archive:
        _job(archive, "lot 12", operator="A")
    with Archive.open(there) as archive:
        _job(archive, "lot 12", operator="B")
        _job(archive, "lot 13", operator="B")
        archive.set_job_meta("lot 13", "stationing", {"start_station_m": 100.0})
        rolling = archive.start_job("still rolling")  # being recorded: not merged
    there_before = _digest(there)
    assert main(["archive", "merge", str(there), "--archive", str(here), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["added"] == [
        {"from": "lot 12", "as": "lot 12 (2)"},
        {"from": "lot 13", "as": "lot 13"},
    ]
    assert out["skipped"] == ["still rolling"]
    assert _digest(there) == there_before  # the other archive is only read
    rolling.close("stopped")
    with Archive.open(here) as archive:
        ops = {j.name: j.operator for j in archive.list_jobs()}
        assert ops == {"lot 12": "A", "lot 12 (2)": "B", "lot 13": "B"}
        assert archive.job_meta("lot 13") == {"stationing": {"start_station_m": 100.0}}
        assert len(archive.load_samples("lot 12 (2)")) == archive.get_job("lot 12 (2)").frames
    code = main(["archive", "merge", str(here), "--archive", str(here)])
    assert code == 2 and "error: " in capsys.readouterr().err


def test_merge_reads_an_older_archive(tmp_path):
    from app.core.archive.db import APPLICATION_ID
    from app.core.archive.schema import MIGRATIONS

    old = tmp_path / "v1.sqlite"
    conn = sqlite3.connect(old)
    MIGRATIONS[0](conn)
    conn.execute(
        "INSERT INTO jobs (name, site, created_at, status, frames) VALUES ('old', 'I-94', ?, "
        "'complete', 1)",
        (time.time(),),
    )
    conn.execute(
        "INSERT INTO samples (job_id, frame, zone, time_s, x_m, y_m, heading_deg) "
        "VALUES (1, 0, 1, 0.0, 0.0, 0.0, 0.0)"
    )
    conn.execute("PRAGMA user_version = 1")
    conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
    conn.commit()
    conn.close()
    with Archive.open(tmp_path / "new.sqlite") as archive:
        from app.core.archive.transfer import merge_archive

        result = merge_archive(archive, old)
        assert result.added == [("old", "old")]
        job = archive.get_job("old")
        assert job.site == "I-94" and job.project == "" and len(archive.load_samples(job)) == 1


def test_a_file_held_open_by_another_program_is_named(tmp_path, monkeypatch):
    from app.core.archive import db as db_module

    path = tmp_path / "jobs.rollerpath"
    Archive.open(path).close()

    def locked(*_a, **_k):
        raise PermissionError(13, "The process cannot access the file because it is being used")

    monkeypatch.setattr(db_module, "open", locked, raising=False)
    with pytest.raises(ArchiveError, match="open in another program"):
        Archive.open(path)


def test_merge_of_an_archive_with_a_damaged_job_adds_nothing(tmp_path, capsys):
    here, there = tmp_path / "here.rollerpath", tmp_path / "there.rollerpath"
    with Archive.open(here) as archive:
        _job(archive, "mine")
    with Archive.open(there) as archive:
        _job(archive, "good")
        _job(archive, "bad")
    conn = sqlite3.connect(there)
    conn.execute(
        "UPDATE samples SET x_m = 'garbage' WHERE rowid = (SELECT min(rowid) FROM samples "
        "WHERE job_id = (SELECT id FROM jobs WHERE name = 'bad'))"
    )
    conn.commit()
    conn.close()
    assert main(["archive", "merge", str(there), "--archive", str(here)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "damaged job" in err and "'bad'" in err, err
    with Archive.open(here) as archive:
        assert [j.name for j in archive.list_jobs()] == ["mine"]


def test_recording_time_text_round_trips_in_any_zone():
    """What the details editor shows (local_time_input) reads back to the same instant, for
    seeded random times and zones (DST gaps and folds included: the shown text is unambiguous
    for every instant but those of a fold's second hour, which read back one hour apart)."""
    import random
    import zoneinfo

    from app.core.archive.details import local_time_input

    rng = random.Random(5)
    zones = sorted(zoneinfo.available_timezones())
    zones = [z for z in zones if "/" in z and not z.startswith(("Etc/", "posix/", "right/"))]
    now = time.time()
    checked = 0
    for _ in range(300):
        zone = rng.choice(zones)
        epoch = float(int(rng.uniform(EARLIEST_RECORDING, now)))
        text = local_time_input(epoch, zone)
        back = parse_recorded_at(text, zone)
        assert back in (epoch, epoch - 3600, epoch + 3600), (zone, epoch, text, back)
        checked += back == epoch
        utc = local_time_input(epoch)  # no zone: UTC text with a Z
        assert parse_recorded_at(utc) == epoch
    assert checked >= 295


def test_a_guessed_recording_time_stays_a_guess_until_changed(tmp_path):
    with Archive.open(tmp_path / "a.sqlite") as archive:
        guess = time.time() - 3600
        _job(archive, "video", recorded_at=guess, recorded_at_guessed=True)
        # the tracking form saves all details after a run, the time unchanged
        assert archive.update_job("video", lot="3", recorded_at=guess).recorded_at_guessed
        # a time someone typed is not a guess any more
        job = archive.update_job("video", recorded_at=guess - 60)
        assert not job.recorded_at_guessed and job.recorded_at == pytest.approx(guess - 60)
