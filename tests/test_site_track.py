"""Two `track --publish` runs from video at once: the site map combines what they tracked."""

from __future__ import annotations

import json
import time

import pytest
from site_helpers import GEO_A, GEO_B, Mosquitto, combined, finish, spawn, spawn_site_map

from app.core.passmap import load_passmap_csv

pytestmark = pytest.mark.timeout(180)


def test_two_tracked_rollers_are_combined_within_the_tracking_figures(tmp_path):
    from app.core import simulate

    clip = simulate.write_scenario(simulate.make_scenario("demo-night", seconds=6), tmp_path / "c")
    broker = Mosquitto(tmp_path / "broker").start()
    try:
        out = tmp_path / "site"
        sm = spawn_site_map(broker.url, out, 90, "--rollers", "A,B", "--json")
        time.sleep(1.0)
        runs = {}
        for name, geo in (("A", GEO_A), ("B", GEO_B)):
            runs[name] = spawn(
                "track",
                str(clip / "video.avi"),
                "--out",
                str(tmp_path / name),
                "--publish",
                broker.url,
                "--site",
                "mat1",
                "--roller",
                name,
                *geo,
                "--spool",
                str(tmp_path / f"{name}.spool"),
                "--realtime",
            )
        for proc in runs.values():
            rc, _o, err = finish(proc)
            assert rc == 0, err
        rc, stdout, err = finish(sm)
        assert rc == 0, err
        summary = json.loads(stdout)
        assert summary["complete"]
        local = sum(int(load_passmap_csv(tmp_path / n / "passmap.csv").counts.sum()) for n in "AB")
        truth = int(load_passmap_csv(clip / "truth_passmap.csv").counts.sum())
        site = sum(combined(out).values())
        print(f"site map {site} passes-cells, local maps {local}, twice the truth {2 * truth}")
        assert local > 0
        # the same poses swept in the site frame: the local maps' total, up to cell rounding
        assert abs(site - local) <= 0.03 * local
        # and as close to twice the truth as one tracked run is to the truth
        assert abs(site - 2 * truth) <= max(abs(local - 2 * truth), 0) + 0.05 * truth
    finally:
        broker.stop()
