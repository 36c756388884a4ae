"""One ground frame (issue 15): the simulator's truth is in the homography's frame.

The picked rectangle lies on the mat edges, so the homography's y runs along the mat; the
roller starts a little off that direction (the start yaw), so the truth's first heading is the
start yaw, not zero; a camera mounted with a yaw adds its pan to the camera only.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from app import cli
from app.core.evaluation.metrics import Trajectory, evaluate, load_trajectory
from app.core.jobs.output import ground_from_setup
from app.core.simulate import SCENARIOS, make_scenario, write_scenario
from app.core.simulate.common import START_YAW_RANGE_DEG, seeded_start_yaw


def _ground(sc):
    return ground_from_setup(sc.camera, sc.setup)


def test_rollers_start_off_the_mat_direction_by_a_seeded_yaw():
    lo, hi = START_YAW_RANGE_DEG
    yaws = []
    for name in ("freeway-day-a", "freeway-day-b", "county-day", "freeway-night"):
        sc = make_scenario(name, seconds=1)
        yaw = sc.start_yaw_deg
        assert lo <= abs(yaw) <= hi, (name, yaw)
        # the truth's first heading is the start yaw, recorded in the setup
        assert sc.truth.heading_deg[0] == pytest.approx(yaw, abs=1e-9)
        assert sc.setup["start_yaw_deg"] == pytest.approx(yaw, abs=1e-6)
        assert sc.truth.x_m[0] == 0.0 and sc.truth.y_m[0] == 0.0
        yaws.append(yaw)
        # fixed by the scene and its seed; another seed, another yaw
        world_seed = SCENARIOS[name].world_seed
        assert seeded_start_yaw(world_seed, 0) == yaw
        assert seeded_start_yaw(world_seed, 5) != yaw
    assert len(set(yaws)) == 4


def test_start_yaw_is_steered_out_along_the_first_pass():
    sc = make_scenario("demo-night", start_yaw_deg=1.5, seconds=12)
    tr = sc.truth
    assert tr.heading_deg[0] == 1.5
    moving = np.flatnonzero(tr.extra["speed_m_s"] > 0.05)
    first = moving[0]
    # leaving the start the roller moves in its start heading: towards -x for a left yaw
    step = np.array([tr.x_m[first + 5] - tr.x_m[first - 1], tr.y_m[first + 5] - tr.y_m[first - 1]])
    direction = math.degrees(math.atan2(-step[0], step[1]))
    assert direction == pytest.approx(1.5, abs=0.2)
    # the heading is the path's tangent in the mat frame throughout
    dx, dy = np.diff(tr.x_m), np.diff(tr.y_m)
    go = np.hypot(dx, dy) > 0.02
    tangent = np.degrees(np.arctan2(-dx[go], dy[go]))
    mid = 0.5 * (tr.heading_deg[:-1] + tr.heading_deg[1:])[go]
    assert np.max(np.abs(tangent - mid)) < 0.1


def test_setup_picks_make_the_homography_the_mat_frame_even_when_panned():
    for mount in (0.0, 3.0):
        sc = make_scenario("demo-night", start_yaw_deg=-1.8, mount_yaw_deg=mount, seconds=1)
        assert sc.setup["mount_yaw_deg"] == mount
        assert sc.setup["camera_pan_deg"] == pytest.approx(-1.8 + mount)
        assert sc.pose(0).heading_deg == pytest.approx(-1.8 + mount)
        assert sc.truth.heading_deg[0] == pytest.approx(-1.8)  # the roller's, not the camera's
        ground = _ground(sc)
        # points on both mat edges, 8-30 m ahead, seen in frame 0, map back onto the edges
        xl, xr = sc.mat_edges_x()
        ys = np.linspace(8.0, 30.0, 6)
        pts = np.array([[x, y, 0.0] for x in (xl, xr) for y in ys])
        raw = sc.project(0, pts)
        back = ground.to_ground(sc.camera.undistort_points(raw))
        assert np.max(np.abs(back - pts[:, :2])) < 0.02, mount


def test_truth_against_itself_and_a_heading_started_at_zero(tmp_path):
    sc = make_scenario("demo-night", start_yaw_deg=1.2, seconds=14)
    folder = write_scenario(sc, tmp_path / "scene")
    truth = load_trajectory(folder / "truth.csv")
    m = evaluate(truth, truth, sc.passmap_config())
    assert m.first_heading_error_deg == 0.0 and m.final_heading_error_deg == 0.0
    assert m.max_lateral_error_m == 0.0 and m.passmap_exact_pct == 100.0
    # a tracker whose heading starts at zero (the old convention) is 1.2 degrees off
    est = Trajectory(truth.frame, truth.time_s, truth.x_m, truth.y_m, truth.heading_deg - 1.2)
    m = evaluate(est, truth, sc.passmap_config())
    assert m.first_heading_error_deg == pytest.approx(-1.2, abs=1e-6)
    assert m.max_heading_error_deg == pytest.approx(1.2, abs=1e-6)
    # the drum footprint follows the heading: the true pass map no longer matches everywhere
    assert m.passmap_exact_pct < 100.0


def test_evaluate_command_reports_the_heading_errors(tmp_path, capsys):
    out = tmp_path / "scene"
    rc = cli.main(
        ["simulate", "demo-night", "--out", str(out), "--seconds", "3", "--start-yaw", "0.8"]
    )
    assert rc == 0
    truth = load_trajectory(out / "truth.csv")
    assert truth.heading_deg[0] == pytest.approx(0.8)
    est = out / "estimate.csv"
    lines = (out / "truth.csv").read_text().splitlines()
    header = lines[0].split(",")
    col = header.index("heading_deg")
    rows = [header[:5]]
    for line in lines[1:]:
        cells = line.split(",")
        cells[col] = str(float(cells[col]) - 0.8 + 0.3)  # a tracker 0.5 deg short
        rows.append(cells[:5])
    est.write_text("\n".join(",".join(r) for r in rows) + "\n")
    capsys.readouterr()
    assert cli.main(["evaluate", str(est), "--truth", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["first_heading_error_deg"] == pytest.approx(-0.5, abs=1e-4)
    assert result["final_heading_error_deg"] == pytest.approx(-0.5, abs=1e-4)
    assert cli.main(["evaluate", str(est), "--truth", str(out)]) == 0
    text = capsys.readouterr().out
    assert "first frame -0.500 deg" in text


def test_bad_yaws_are_refused(capsys):
    rc = cli.main(["simulate", "demo-night", "--out", "/tmp/never", "--mount-yaw", "45"])
    assert rc == 2
    assert "mount yaw" in capsys.readouterr().err
    assert "city-car" in SCENARIOS and "city-roller" in SCENARIOS


def test_a_camera_lever_beyond_a_vehicle_is_refused_and_one_within_is_recorded(tmp_path, capsys):
    rc = cli.main(
        ["simulate", "demo-night", "--out", str(tmp_path / "never"), "--camera-lever", "7"]
    )
    assert rc == 2
    assert "ahead of the axle" in capsys.readouterr().err
    assert not (tmp_path / "never").exists()
    out = tmp_path / "lever"
    rc = cli.main(
        [
            "simulate",
            "demo-night",
            "--seconds",
            "0.5",
            "--camera-lever",
            "1.2",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert rc == 0
    setup = json.loads((out / "setup.json").read_text())
    assert setup["camera_lever_m"] == 1.2 and setup["reference_offset_m"] == -1.2
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["camera_lever_m"] == 1.2


def test_a_roller_camera_ahead_of_its_drum_keeps_the_drum_on_its_strip():
    roller = make_scenario("freeway-day-a", seconds=20, camera_lever_m=1.7)
    plain = make_scenario("freeway-day-a", seconds=20)
    yaw = math.radians(roller.start_yaw_deg)
    # the drum starts on strip 0's line; the camera, 1.7 m ahead, is off it by the start yaw
    assert roller.d1_m == pytest.approx(plain.d1_m - 1.7 * math.sin(yaw))
    assert roller.setup["reference_offset_m"] == -1.7 and plain.setup["reference_offset_m"] == 0.0
    h = np.radians(roller.truth.heading_deg)
    drum_x = roller.truth.x_m + 1.7 * np.sin(h)  # back from the camera to its drum
    assert np.allclose(drum_x - drum_x[0], plain.truth.x_m, atol=1e-9)
    assert np.array_equal(plain.truth.heading_deg, roller.truth.heading_deg)
