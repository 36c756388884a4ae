"""The site map against a real Mosquitto: two rollers publishing their true trajectories.

Each test starts its own broker on a free 127.0.0.1 port (tests/site_helpers.py) and runs the
rollers as `site-replay` processes and the site map as a `site-map` process, like on a site.
The combined count must equal the sum of the rollers' true maps exactly, also after a broker
restart, a killed roller and a duplicated message.
"""

from __future__ import annotations

import json
import os
import signal
import time
from collections import Counter

import pytest
from site_helpers import (
    GEO_A,
    GEO_B,
    Mosquitto,
    combined,
    finish,
    grid_counter,
    spawn_replay,
    spawn_site_map,
    true_counts,
    write_trajectory,
)

pytestmark = pytest.mark.timeout(180)
# the outage is 10 s; the suite uses 3 s (RP_SITE_OUTAGE_S=10 for the full one)
OUTAGE_S = float(os.environ.get("RP_SITE_OUTAGE_S", "3"))


@pytest.fixture
def broker(tmp_path):
    b = Mosquitto(tmp_path / "broker").start()
    yield b
    b.stop()


@pytest.fixture
def trajectories(tmp_path):
    return write_trajectory(tmp_path / "a.csv", seed=1), write_trajectory(
        tmp_path / "b.csv", seed=2
    )


def site_map(broker, out, *extra):
    proc = spawn_site_map(broker.url, out, 60, "--json", "--rollers", "A,B", *extra)
    time.sleep(1.0)  # subscribed before the rollers start (a real site map runs all day)
    return proc


def replay(broker, traj, roller, geo, *extra):
    return spawn_replay(broker.url, traj, roller, *geo, *extra)


def spooled(path) -> int:
    import sqlite3

    if not path.exists():
        return 0
    try:
        with sqlite3.connect(path, timeout=1) as db:
            return db.execute("SELECT COUNT(*) FROM site_spool").fetchone()[0]
    except sqlite3.Error:
        return 0


def check_truth(out, trajectories):
    a, b = trajectories
    truth = true_counts(a, GEO_A) + true_counts(b, GEO_B)
    got = combined(out)
    assert got == truth
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True
    assert summary["coverage"]["cells_rolled"] == len(truth)
    assert summary["coverage"]["histogram"] == {
        str(k): v for k, v in sorted(Counter(truth.values()).items())
    }
    return summary


def test_two_rollers_give_the_sum_of_their_true_maps(broker, trajectories, tmp_path):
    from app.core.archive.exports import GEOREF_KEY, export_job
    from app.core.archive.store import Archive

    out, db = tmp_path / "site", tmp_path / "site.rollerpath"
    sm = site_map(broker, out, "--archive", str(db), "--job", "mat1 combined")
    ra = replay(broker, trajectories[0], "A", GEO_A, "--speed", "0")
    rb = replay(broker, trajectories[1], "B", GEO_B, "--speed", "0")
    for p in (ra, rb):
        rc, _o, err = finish(p)
        assert rc == 0, err
    rc, stdout, err = finish(sm)
    assert rc == 0, err
    summary = check_truth(out, trajectories)
    assert summary["ended"] == "every roller finished"
    a = true_counts(trajectories[0], GEO_A)
    assert any(v >= 2 for k, v in combined(out).items() if k in a and a[k] == 1)  # B added
    rollers = {r["roller"]: r for r in summary["rollers"]}
    assert set(rollers) == {"A", "B"} and all(r["in_count"] for r in rollers.values())
    assert rollers["A"]["colour"] != rollers["B"]["colour"]
    assert all(r["state"] == "finished" and r["duplicates"] == 0 for r in rollers.values())
    # the combined job: in the archive, georeferenced, exported like any job
    with Archive.open(db) as arch:
        geo = arch.job_meta("mat1 combined")[GEOREF_KEY]
        assert geo["crs"] == "EPSG:32615"
        from app.core.archive.jobdata import load_job_data

        data = load_job_data(arch, "mat1 combined")
    # the archived map, put back into the site frame by its georeference, is the combined one
    g = data.georeference
    shift = (round(g.easting0 / 0.1), round(g.northing0 / 0.1))
    archived = Counter(
        {(i + shift[0], j + shift[1]): v for (i, j), v in grid_counter(data.grid()).items()}
    )
    assert archived == combined(out)
    with Archive.open(db):
        png = export_job(data, "png", tmp_path / "site.png", georef=data.georeference)
        gj = export_job(data, "geojson", tmp_path / "site.geojson", georef=data.georeference)
    veta = export_job(data, "veta", tmp_path / "site_veta.csv", georef=data.georeference)
    assert png.stat().st_size > 0
    rows = veta.read_text().splitlines()
    assert rows[0].startswith("Time,CellN_m,CellE_m") and len(rows) - 1 == len(combined(out))
    north, east = (float(v.rstrip("m")) for v in rows[1].split(",")[1:3])
    assert 4_000_000 < north < 4_000_020 and 499_990 < east < 500_010  # real coordinates
    lon = json.loads(gj.read_text())["features"][0]["geometry"]["coordinates"][0][0][0]
    assert -94 < lon[0] < -92  # UTM 15N near its central meridian (-93)


def test_broker_restart_mid_run_loses_and_doubles_nothing(broker, trajectories, tmp_path):
    out = tmp_path / "site"
    sm = site_map(broker, out)
    ra = replay(broker, trajectories[0], "A", GEO_A, "--speed", "12")
    rb = replay(broker, trajectories[1], "B", GEO_B, "--speed", "12")
    time.sleep(1.2)
    broker.stop()
    time.sleep(OUTAGE_S)  # the rollers go on and spool
    broker.start()
    for p in (ra, rb):
        rc, _o, err = finish(p)
        assert rc == 0, err
    rc, _o, err = finish(sm)
    assert rc == 0, err
    check_truth(out, trajectories)


def test_killed_roller_resumes_from_its_spool(broker, trajectories, tmp_path):
    out = tmp_path / "site"
    sm = site_map(broker, out)
    spool = tmp_path / "a.spool"
    args = ("--speed", "12", "--spool", str(spool), "--session", "A-job-1")
    ra = replay(broker, trajectories[0], "A", GEO_A, *args)
    rb = replay(broker, trajectories[1], "B", GEO_B, "--speed", "12")
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and spooled(spool) < 50:  # well into its run
        time.sleep(0.05)
    ra.send_signal(signal.SIGKILL)
    ra.wait(10)
    time.sleep(0.5)
    ra = replay(broker, trajectories[0], "A", GEO_A, *args, "--json")
    rc, stdout, err = finish(ra)
    assert rc == 0, err
    assert json.loads(stdout)["resumed_from_seq"] > 0
    assert finish(rb)[0] == 0
    rc, _o, err = finish(sm)
    assert rc == 0, err
    check_truth(out, trajectories)


def test_duplicates_and_bad_messages_change_nothing(broker, trajectories, tmp_path):
    import paho.mqtt.client as mqtt

    out = tmp_path / "site"
    sm = site_map(broker, out)
    seen: list = []
    spy = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="spy")
    spy.on_message = lambda c, u, m: seen.append((m.topic, bytes(m.payload)))
    spy.connect("127.0.0.1", broker.port)
    spy.subscribe("rollerpath/mat1/A/passes", qos=1)
    spy.loop_start()
    ra = replay(broker, trajectories[0], "A", GEO_A, "--speed", "12")
    rb = replay(broker, trajectories[1], "B", GEO_B, "--speed", "12")
    deadline = time.monotonic() + 10
    while len(seen) < 5 and time.monotonic() < deadline:
        time.sleep(0.05)
    topic, payload = seen[2]
    for _ in range(3):  # the same pass message again
        spy.publish(topic, payload, qos=1).wait_for_publish(5)
    newer = json.loads(payload)
    newer.update(v=99, seq=10_000)
    spy.publish(topic, json.dumps(newer), qos=1).wait_for_publish(5)
    spy.publish("rollerpath/mat1/X/passes", b"{not json", qos=1).wait_for_publish(5)
    spy.publish("rollerpath/mat1/X/passes", b'{"v":1,"kind":"passes"}', qos=1).wait_for_publish(5)
    spy.loop_stop()
    spy.disconnect()
    for p in (ra, rb):
        assert finish(p)[0] == 0
    rc, _o, err = finish(sm)
    assert rc == 0, err
    summary = check_truth(out, trajectories)
    rollers = {r["roller"]: r for r in summary["rollers"]}
    assert rollers["A"]["duplicates"] == 3
    assert any("format version 99 is newer" in n for n in rollers["A"]["notes"])
    assert any("not JSON" in n for n in rollers["X"]["notes"])
    assert summary["rejected_messages"] == 3


def test_a_site_map_started_late_gets_the_earlier_passes_again(broker, trajectories, tmp_path):
    out = tmp_path / "site"
    spool = tmp_path / "a.spool"
    ra = replay(broker, trajectories[0], "A", GEO_A, "--speed", "4", "--spool", str(spool))
    rb = replay(broker, trajectories[1], "B", GEO_B, "--speed", "4")
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and spooled(spool) < 60:  # A is well under way
        time.sleep(0.05)
    sm = site_map(broker, out)  # it missed those: it asks the rollers for them again
    for p in (ra, rb):
        rc, _o, err = finish(p)
        assert rc == 0, err
    rc, stdout, err = finish(sm)
    assert rc == 0, err
    check_truth(out, trajectories)
    assert json.loads(stdout)["resend_requests"] >= 1
