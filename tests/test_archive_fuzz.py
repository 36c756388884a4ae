"""Fuzz the archive loaders through the command line (issue 17): random bytes, truncations,
flipped bytes, and rows with wrong types, infinity, NULLs and huge values. Every case ends with
exit 0 or with one clean `error: ...` line and exit 2 (never a traceback, never exit 1), and
the archive file is never changed. A seeded loop, so a failure is reproducible."""

from __future__ import annotations

import hashlib
import shutil
import sqlite3

import numpy as np
import pytest

from app.cli import main
from app.core.archive.store import Archive
from app.core.archive.trajectories import record_trajectory, synthetic_pattern

NAME = "fuzzed job"


@pytest.fixture(scope="module")
def base_db(tmp_path_factory):
    db = tmp_path_factory.mktemp("fuzz") / "base.sqlite"
    p = synthetic_pattern(pass_length_m=6.0, lanes=1, passes_per_lane=2)
    with Archive.open(db) as archive:
        record_trajectory(
            archive, NAME, p["time_s"], p["x_m"], p["y_m"], p["heading_deg"], site="fuzz"
        )
        rec = archive.start_job("cut short")  # interrupted: its pass map is rebuilt on load
        for i in range(20):
            rec.on_frame(_Frame(i))
        rec.close("interrupted")
    conn = sqlite3.connect(db)
    conn.execute("PRAGMA journal_mode = DELETE")  # one self-contained file to mutate
    conn.close()
    return db


class _Frame:
    def __init__(self, i: int) -> None:
        self.index, self.time_s, self.x_m, self.y_m, self.heading_deg = i, i / 15, 0.0, i / 10, 0.0


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.exists() else None


def _run_all(db, tmp_path, capsys, name=NAME) -> dict[str, int]:
    """Every reading command on `db`; returns their exit codes, asserting the rules."""
    before = _digest(db)
    out = tmp_path / "out.csv"
    commands = {
        "list": ["archive", "list", "--archive", str(db)],
        "show": ["archive", "show", name, "--archive", str(db)],
        "show-json": ["archive", "show", "cut short", "--archive", str(db), "--json"],
        "check": ["archive", "check", "--archive", str(db)],
        "trajectory": ["archive", "export", name, "--archive", str(db)]
        + ["--format", "trajectory", "--out", str(out)],
        "csv": ["archive", "export", "cut short", "--archive", str(db), "--format", "csv"]
        + ["--out", str(out)],
    }
    codes = {}
    for label, argv in commands.items():
        out.unlink(missing_ok=True)
        code = main(argv)
        captured = capsys.readouterr()
        assert "Traceback" not in captured.err, (label, captured.err)
        assert code in (0, 2), (label, code, captured.err[-500:])
        if code == 2:
            lines = [line for line in captured.err.splitlines() if line.strip()]
            assert lines and lines[-1].startswith("error: "), (label, captured.err[-500:])
            if label in ("trajectory", "csv"):
                assert not out.exists(), label  # nothing half-written
        codes[label] = code
        assert _digest(db) == before, f"{label} changed the archive"
    return codes


def test_random_bytes_are_refused(tmp_path, capsys):
    rng = np.random.default_rng(17)
    for i in range(8):
        db = tmp_path / f"random{i}.sqlite"
        data = rng.integers(0, 256, int(rng.integers(1, 6000)), dtype=np.uint8).tobytes()
        if i % 2:
            data = b"SQLite format 3\x00" + data  # looks like SQLite, is not
        db.write_bytes(data)
        codes = _run_all(db, tmp_path, capsys)
        assert set(codes.values()) == {2}, codes


def test_truncated_and_flipped_archives_never_crash(base_db, tmp_path, capsys):
    rng = np.random.default_rng(18)
    data = base_db.read_bytes()
    for i in range(6):
        db = tmp_path / f"cut{i}.sqlite"
        db.write_bytes(data[: int(rng.integers(1, len(data)))])
        _run_all(db, tmp_path, capsys)
    for i in range(8):
        db = tmp_path / f"flip{i}.sqlite"
        damaged = bytearray(data)
        for pos in rng.integers(100, len(data), 12):  # past the header: pages and cells
            damaged[int(pos)] ^= int(rng.integers(1, 256))
        db.write_bytes(bytes(damaged))
        _run_all(db, tmp_path, capsys)


# (table, column, SQL value, the job it hits, True when it must be refused)
MUTATIONS = [
    ("samples", "x_m", "'abc'", NAME, True),
    ("samples", "y_m", "1e999", NAME, True),  # infinity
    ("samples", "x_m", "1e300", NAME, True),
    ("samples", "heading_deg", "x'00ff'", NAME, True),
    ("samples", "frame", "'first'", NAME, True),
    ("samples", "zone", "1000000000", NAME, True),
    ("samples", "time_s", "-1e999", NAME, True),
    ("samples", "speed_m_s", "1e999", NAME, True),
    ("samples", "confidence", "NULL", NAME, False),  # unknown is allowed
    ("samples", "x_m", "900000.0", "cut short", True),  # a rebuilt map 900 km wide
    ("jobs", "frames", "'many'", NAME, True),
    ("jobs", "cell_size_m", "0", NAME, False),  # 0 means "not recorded": the default
    ("jobs", "cell_size_m", "1e-9", NAME, True),
    ("jobs", "cell_size_m", "'big'", NAME, True),
    ("jobs", "roller_width_m", "1e9", NAME, True),
    ("jobs", "required_passes", "1000000000000", NAME, True),
    ("jobs", "started_at", "1e999", NAME, True),
    ("jobs", "distance_m", "-1e999", NAME, True),
    ("jobs", "extra", "'not json'", NAME, False),
    ("jobs", "extra", '\'{"over_margin": "lots"}\'', NAME, True),
    ("jobs", "site", "x'0001'", NAME, False),  # a blob where text belongs: shown as empty
    ("passmaps", "rows", "1000000", NAME, True),
    ("passmaps", "cols", "-4", NAME, True),
    ("passmaps", "counts", "x'deadbeef'", NAME, True),
    ("passmaps", "dtype", "'<f8'", NAME, True),
    ("passmaps", "dtype", "'not a type'", NAME, True),
    ("passmaps", "cell_size_m", "1e999", NAME, True),
    ("stats", "data", '\'{"histogram": {"a": 1}}\'', NAME, False),  # shown stats are recomputed
    ("stats", "data", "'[1, 2]'", NAME, False),
    ("events", "time_s", "'soon'", NAME, True),
    ("events", "frame", "1e999", NAME, True),
]


@pytest.mark.parametrize("table,column,value,job,refused", MUTATIONS)
def test_wrong_typed_and_huge_values_give_a_clean_error(
    base_db, tmp_path, capsys, table, column, value, job, refused
):
    db = tmp_path / "mutated.sqlite"
    shutil.copy(base_db, db)
    conn = sqlite3.connect(db)
    job_id = conn.execute("SELECT id FROM jobs WHERE name = ?", (job,)).fetchone()[0]
    key = "id" if table == "jobs" else "job_id"
    first = conn.execute(f"SELECT min(rowid) FROM {table} WHERE {key} = ?", (job_id,)).fetchone()
    conn.execute(f"UPDATE {table} SET {column} = {value} WHERE rowid = ?", first)  # one row
    conn.commit()
    conn.close()
    codes = _run_all(db, tmp_path, capsys, name=job)
    label = "show" if job == NAME else "show-json"
    if refused:
        assert codes[label] == 2, codes
        if table == "jobs":
            assert codes["list"] == 0, codes  # the other jobs are still listed
    else:
        assert codes[label] == 0, codes
