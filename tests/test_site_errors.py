"""Bad site input: each gives a clear message, the local job is kept and the passes wait."""

from __future__ import annotations

import json
import shutil
import subprocess
import time

import pytest
from site_helpers import (
    GEO_A,
    Mosquitto,
    combined,
    finish,
    spawn,
    spawn_replay,
    spawn_site_map,
    true_counts,
    write_trajectory,
)

from app.cli import main

pytestmark = pytest.mark.timeout(120)


def _spool_rows(path):
    import sqlite3

    with sqlite3.connect(path) as db:
        return db.execute("SELECT COUNT(*), SUM(sent = 0) FROM site_spool").fetchone()


def test_refused_login_keeps_every_pass_in_the_spool_until_the_login_works(tmp_path):
    if shutil.which("mosquitto_passwd") is None:
        pytest.skip("mosquitto_passwd is not installed")
    pw = tmp_path / "passwords"
    subprocess.run(["mosquitto_passwd", "-b", "-c", str(pw), "roller", "right"], check=True)
    broker = Mosquitto(tmp_path / "broker", extra=f"password_file {pw}\n", anonymous=False)
    broker.start()
    try:
        traj = write_trajectory(tmp_path / "a.csv", seed=1)
        spool = tmp_path / "a.spool"
        base = ("site-replay", str(traj), "--broker", broker.url, "--site", "mat1")
        base += ("--roller", "A", *GEO_A, "--speed", "0", "--spool", str(spool), "--json")
        rc, out, err = finish(spawn(*base, "--mqtt-user", "roller", "--mqtt-password", "wrong"))
        assert rc == 0, err
        assert "the broker refused the login" in err and "user name and password" in err
        rows, unsent = _spool_rows(spool)
        assert rows > 100 and unsent == rows  # nothing lost, all waiting
        assert json.loads(out)["left_in_spool"] == rows
        # the right password: the site map gets exactly the true map from the spool
        sm = spawn_site_map(
            broker.url,
            tmp_path / "site",
            30,
            "--mqtt-user",
            "roller",
            "--mqtt-password",
            "right",
        )
        time.sleep(1.0)
        rc, out, err = finish(spawn(*base, "--mqtt-user", "roller", "--mqtt-password", "right"))
        assert rc == 0, err
        assert json.loads(out)["left_in_spool"] == 0
        assert finish(sm)[0] == 0
        assert combined(tmp_path / "site") == true_counts(traj, GEO_A)
    finally:
        broker.stop()


def test_tls_certificate_error_is_named(tmp_path):
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        [
            "openssl",
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-days",
            "1",
            "-subj",
            "/CN=localhost",
            "-keyout",
            str(key),
            "-out",
            str(cert),
        ],
        check=True,
        capture_output=True,
    )
    broker = Mosquitto(tmp_path / "broker", extra=f"certfile {cert}\nkeyfile {key}\n")
    broker.start()
    try:
        traj = write_trajectory(tmp_path / "a.csv", seed=1)
        url = f"mqtts://127.0.0.1:{broker.port}"
        rc, out, err = finish(
            spawn_replay(
                url, traj, "A", "--speed", "0", "--spool", str(tmp_path / "a.spool"), "--json"
            )
        )
        assert rc == 0, err
        assert "TLS certificate error" in err and "self-signed" in err
        assert json.loads(out)["left_in_spool"] > 100
    finally:
        broker.stop()


@pytest.mark.parametrize("site", ["mat+1", "mat#", "north/mat"])
def test_site_names_with_mqtt_wildcards_are_refused(site, tmp_path, capsys):
    rc = main(
        ["site-map", "--broker", "mqtt://127.0.0.1:1", "--site", site, "--out", str(tmp_path)]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "error:" in err and "wildcards" in err and site in err


def test_track_with_a_wildcard_site_tracks_locally(tmp_path, capsys):
    from app.core import simulate

    clip = simulate.write_scenario(simulate.make_scenario("demo-night", seconds=1), tmp_path / "c")
    out = tmp_path / "out"
    rc = main(
        [
            "track",
            str(clip),
            "--out",
            str(out),
            "--publish",
            "mqtt://127.0.0.1:1",
            "--site",
            "a/b",
            "--roller",
            "R1",
        ]
    )
    err = capsys.readouterr().err
    assert rc == 0
    assert "not publishing to the site" in err and "'/'" in err
    assert (out / "passmap.csv").is_file() and (out / "summary.json").is_file()


def test_track_publishes_to_an_unreachable_broker_and_keeps_the_job(tmp_path, capsys):
    from site_helpers import free_port

    from app.core import simulate
    from app.core.archive.exports import GEOREF_KEY
    from app.core.archive.store import Archive

    clip = simulate.write_scenario(simulate.make_scenario("demo-night", seconds=1), tmp_path / "c")
    out, db, spool = tmp_path / "out", tmp_path / "a.rollerpath", tmp_path / "t.spool"
    rc = main(
        [
            "track",
            str(clip),
            "--out",
            str(out),
            "--archive",
            str(db),
            "--job",
            "j1",
            "--publish",
            f"mqtt://127.0.0.1:{free_port()}",
            "--site",
            "mat1",
            "--roller",
            "R1",
            *GEO_A,
            "--spool",
            str(spool),
            "--publish-linger",
            "0.5",
        ]
    )
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "unreachable" in err and "wait in" in err
    assert (out / "passmap.csv").is_file()
    with Archive.open(db) as arch:
        assert arch.job_meta("j1")[GEOREF_KEY]["crs"] == "EPSG:32615"
    rows, unsent = _spool_rows(spool)
    assert unsent == rows >= 1  # at least the final status waits for the broker


def test_the_embedded_broker_carries_a_site(tmp_path):
    """`python -m app broker` (amqtt): a roller and the site map, exact."""
    from site_helpers import free_port

    port = free_port()
    broker = spawn("broker", "--port", str(port), "--bind", "127.0.0.1")
    try:
        url = f"mqtt://127.0.0.1:{port}"
        deadline = time.monotonic() + 20
        import socket

        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                time.sleep(0.1)
        traj = write_trajectory(tmp_path / "a.csv", seed=1)
        sm = spawn_site_map(url, tmp_path / "site", 30, "--rollers", "A")
        time.sleep(1.0)
        rc, _o, err = finish(spawn_replay(url, traj, "A", *GEO_A, "--speed", "0"))
        assert rc == 0, err
        assert finish(sm)[0] == 0
        assert combined(tmp_path / "site") == true_counts(traj, GEO_A)
    finally:
        broker.terminate()
        broker.wait(10)


def test_the_embedded_broker_names_a_port_in_use():
    import socket

    from app.core.site.embedded import EmbeddedBroker
    from app.core.site.messages import SiteError

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(SiteError, match=f"cannot listen on 127.0.0.1:{port}"):
            EmbeddedBroker(port, "127.0.0.1").start()
