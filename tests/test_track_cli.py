"""`python -m app track`: end to end on a short simulated clip, and its error messages."""

from __future__ import annotations

import csv
import json

import cv2
import numpy as np
import pytest

from app.cli import main
from app.core.camera import load_camera
from app.core.ground import ground_from_height_tilt, save_ground
from app.core.paths import default_calibration_file


@pytest.fixture
def homography_320(tmp_path):
    cam = load_camera(default_calibration_file())
    return save_ground(ground_from_height_tilt(cam, 2.5, 10.0), tmp_path / "h320.yaml")


def tiny_video(path, size=(64, 48), n=5):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, size, False)
    for i in range(n):
        writer.write(np.full((size[1], size[0]), 20 * i, np.uint8))
    writer.release()
    return path


def test_bad_source_is_named(tmp_path, capsys):
    rc = main(["track", str(tmp_path / "missing.mp4"), "--out", str(tmp_path / "out")])
    assert rc == 2
    assert "missing.mp4 does not exist" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_homography_required_without_setup(tmp_path, capsys):
    video = tiny_video(tmp_path / "clip.avi")
    rc = main(["track", str(video), "--out", str(tmp_path / "out")])
    assert rc == 2
    assert "--homography is required" in capsys.readouterr().err


def test_size_mismatch_names_both_sizes(tmp_path, capsys, homography_320):
    video = tiny_video(tmp_path / "clip.avi", size=(64, 48))
    out = tmp_path / "out"
    rc = main(["track", str(video), "--homography", str(homography_320), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "64x48" in err and "320x240" in err
    assert not (out / "trajectory.csv").exists() and not (out / "summary.json").exists()


def test_archive_needs_job(tmp_path, capsys, homography_320):
    video = tiny_video(tmp_path / "clip.avi")
    rc = main(
        [
            "track",
            str(video),
            "--homography",
            str(homography_320),
            "--out",
            str(tmp_path / "o"),
            "--archive",
            str(tmp_path / "a.sqlite"),
        ]
    )
    assert rc == 2 and "--archive and --job go together" in capsys.readouterr().err


@pytest.fixture(scope="module")
def demo_clip(tmp_path_factory):
    from app.core import simulate

    folder = tmp_path_factory.mktemp("sim") / "clip"
    scenario = simulate.make_scenario("demo-night", seconds=6)
    return simulate.write_scenario(scenario, folder)


def test_track_simulated_clip_end_to_end(demo_clip, tmp_path, capsys):
    from app.core.evaluation.metrics import evaluate, load_trajectory
    from app.core.passmap import PassMapConfig, load_passmap_csv

    out = tmp_path / "out"
    rc = main(
        ["track", str(demo_clip / "video.avi"), "--out", str(out), "--preset", "high", "--json"]
    )
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    summary = json.loads(captured.out)  # one JSON object on stdout
    assert "frames/s" in captured.err  # progress went to stderr
    for name in ("trajectory.csv", "passmap.csv", "passmap.png", "summary.json", "homography.yaml"):
        assert (out / name).is_file(), name
    assert json.loads((out / "summary.json").read_text()) == summary

    truth = load_trajectory(demo_clip / "truth.csv")
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert header[:5] == ["frame", "time_s", "x_m", "y_m", "heading_deg"]
    assert {"confidence", "n_features", "low_confidence", "status"} <= set(header)
    assert len(rows) - 1 == len(truth) == summary["frames"]

    est = load_trajectory(out / "trajectory.csv")
    assert np.array_equal(est.frame, truth.frame)
    assert np.allclose(est.time_s, truth.time_s, atol=1e-3)
    setup = json.loads((demo_clip / "setup.json").read_text())
    config = PassMapConfig(
        cell_size_m=setup["cell_size_m"],
        roller_width_m=setup["roller_width_m"],
        required_passes=setup["required_passes"],
        reference_offset_m=setup.get("reference_offset_m", 0.0),
    )
    metrics = evaluate(est, truth, config)
    assert metrics.true_length_m > 1.0
    # the engine's own tests hold it to the figures; here: the run through the CLI is sane
    assert metrics.cumulative_error_pct < 25.0
    assert metrics.max_lateral_error_m < 1.0

    assert summary["frames"] == len(truth)
    assert summary["distance_m"] == pytest.approx(metrics.estimated_length_m, rel=0.05)
    assert summary["preset"] == "high" and summary["status"] == "complete"
    grid = load_passmap_csv(out / "passmap.csv")
    assert summary["coverage"]["cells_rolled"] == int(np.count_nonzero(grid.counts))
    assert summary["coverage"]["area_rolled_m2"] == pytest.approx(
        np.count_nonzero(grid.counts) * grid.cell_size_m**2, rel=1e-3
    )
    png = cv2.imread(str(out / "passmap.png"))
    assert png is not None and png.size > 0
    # sky/ground rows default to the homography's suggestions
    from app.core.ground import load_ground

    plane = load_ground(out / "homography.yaml")
    assert summary["sky_row"] == plane.sky_row and summary["ground_row"] == plane.ground_row


def test_track_records_into_archive(demo_clip, tmp_path, capsys):
    from app.core.archive import store as archive

    db = tmp_path / "jobs.sqlite"
    rc = main(
        [
            "track",
            str(demo_clip),
            "--out",
            str(tmp_path / "o"),
            "--archive",
            str(db),
            "--job",
            "night test",
            "--max-frames",
            "20",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    with archive.Archive.open(db) as arc:
        job = arc.get_job("night test")
        assert job.status == "stopped"
        assert len(arc.load_samples(job)) == 20
        kinds = [e.kind for e in arc.load_events(job)]
    assert kinds[0] == "start" and "stop" in kinds


def test_image_folder_tracks_like_the_video(demo_clip, tmp_path, capsys):
    """The same frames as PNG files give the same trajectory as the video they came from."""
    from app.core.evaluation.metrics import load_trajectory
    from app.core.frames.sources import open_source

    frames_dir = tmp_path / "frames"
    frames_dir.mkdir()
    with open_source(demo_clip / "video.avi") as src:
        for frame in src.frames():
            if frame.index >= 30:
                break
            cv2.imwrite(str(frames_dir / f"f{frame.index}.png"), frame.image)
    video_out, folder_out = tmp_path / "v", tmp_path / "f"
    assert main(["track", str(demo_clip), "--out", str(video_out), "--max-frames", "30"]) == 0
    hom = video_out / "homography.yaml"
    cal = demo_clip / "calibration.yaml"
    rc = main(
        [
            "track",
            str(frames_dir),
            "--calibration",
            str(cal),
            "--homography",
            str(hom),
            "--fps",
            "15",
            "--out",
            str(folder_out),
        ]
    )
    assert rc == 0, capsys.readouterr().err
    a = load_trajectory(video_out / "trajectory.csv")
    b = load_trajectory(folder_out / "trajectory.csv")
    assert len(a) == len(b) == 30
    assert np.allclose(a.time_s, b.time_s, atol=1e-3)
    assert np.allclose(a.x_m, b.x_m, atol=1e-4) and np.allclose(a.y_m, b.y_m, atol=1e-4)
    assert np.allclose(a.heading_deg, b.heading_deg, atol=1e-3)


def test_homography_made_with_another_calibration_warns(demo_clip, tmp_path, capsys):
    from app.core.ground import ground_from_picks, load_ground

    setup = json.loads((demo_clip / "setup.json").read_text())
    sim_cal = demo_clip / "calibration.yaml"
    plane = ground_from_picks(
        load_camera(sim_cal),
        setup["points_px"],
        setup["lane_width_m"],
        setup["d1_m"],
        setup["d2_m"],
        setup["d3_m"],
        calibration_file=sim_cal,
    )
    hom = save_ground(plane, tmp_path / "h.yaml")
    assert load_ground(hom).inputs["calibration_file"]
    args = ["track", str(demo_clip / "video.avi"), "--homography", str(hom), "--max-frames", "5"]
    assert main([*args, "--calibration", str(sim_cal), "--out", str(tmp_path / "a")]) == 0
    assert "set up with the calibration" not in capsys.readouterr().err
    other = str(default_calibration_file())
    assert main([*args, "--calibration", other, "--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    assert "set up with the calibration" in err and str(sim_cal) in err
