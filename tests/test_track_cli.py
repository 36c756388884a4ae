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

REPO = __import__("pathlib").Path(__file__).resolve().parents[1]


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
    assert summary["tracking"]["held_frames"] >= 0 and "stopped_at" not in summary
    # places of the road laid for later passes (a short clip of one pass revisits none)
    revisits = summary["tracking"]["revisits"]
    assert revisits["places"] >= 1 and revisits["matches"] >= 0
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


def test_track_records_the_job_details_and_refuses_wrong_ones(demo_clip, tmp_path, capsys):
    from app.core.archive.store import Archive

    db = tmp_path / "jobs.rollerpath"
    base = ["track", str(demo_clip), "--archive", str(db), "--max-frames", "5"]
    details = ["--operator", "Ann", "--roller", "CB-2", "--lift", "2", "--project", "A14"]
    assert main([*base, "--job", "a", "--out", str(tmp_path / "a"), *details]) == 0
    with Archive.open(db) as arc:
        job = arc.get_job("a")
        assert (job.operator, job.roller, job.lift, job.project) == ("Ann", "CB-2", 2, "A14")
        assert job.recorded_at is not None and job.recorded_at_guessed  # the file's time
    capsys.readouterr()
    out = tmp_path / "b"
    assert main([*base, "--job", "b", "--out", str(out), "--lift", "top"]) == 2
    assert "lift" in capsys.readouterr().err
    with Archive.open(db) as arc:
        assert arc.find_job("b") is None
    assert not out.exists() or not list(out.iterdir())  # nothing half-written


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
    assert load_ground(hom).inputs.calibration_file
    args = ["track", str(demo_clip / "video.avi"), "--homography", str(hom), "--max-frames", "5"]
    assert main([*args, "--calibration", str(sim_cal), "--out", str(tmp_path / "a")]) == 0
    assert "set up with the calibration" not in capsys.readouterr().err
    other = str(default_calibration_file())
    assert main([*args, "--calibration", other, "--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    assert "set up with the calibration" in err and str(sim_cal) in err


# ---------------------------------------------------------------- issue 17: lose nothing
def _noise_frames(folder, n=12, seed=0):
    folder.mkdir()
    rng = np.random.default_rng(seed)
    for i in range(n):
        img = cv2.GaussianBlur((rng.random((240, 320)) * 255).astype(np.uint8), (0, 0), 2)
        cv2.imwrite(str(folder / f"f{i:03d}.png"), img)
    return folder


def test_a_failed_run_never_half_replaces_an_earlier_good_run(tmp_path, capsys, homography_320):
    """Regression: a failed track replaced trajectory.csv while summary.json and passmap.* still
    described the earlier run."""
    frames = _noise_frames(tmp_path / "frames")
    out = tmp_path / "out"
    args = ["track", str(frames), "--homography", str(homography_320), "--out", str(out)]
    assert main(args) == 0, capsys.readouterr().err
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert {"trajectory.csv", "passmap.csv", "passmap.png", "summary.json"} <= set(before)

    (frames / "f007.png").write_bytes(b"not an image")  # the run fails at frame 7
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "error:" in err and "f007.png" in err
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert after == before  # the earlier run is untouched
    (kept,) = [p for p in out.iterdir() if p.is_dir() and p.name.startswith("failed-")]
    summary = json.loads((kept / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert summary["frames"] == 7 and summary["stopped_at"]["frame"] == 6
    assert "f007.png" in summary["stopped_at"]["reason"]
    assert summary["earlier_run_kept_in"] == str(out)
    with open(kept / "trajectory.csv", newline="") as fh:
        assert len(list(csv.reader(fh))) == 1 + 7
    assert (kept / "passmap.csv").is_file() and (kept / "passmap.png").is_file()
    assert not [p for p in out.iterdir() if p.name.endswith(".partial")]  # no staging left


def test_a_complete_run_replaces_the_earlier_one_as_a_whole(tmp_path, capsys, homography_320):
    frames = _noise_frames(tmp_path / "frames", n=6)
    out = tmp_path / "out"
    args = ["track", str(frames), "--homography", str(homography_320), "--out", str(out)]
    assert main(args) == 0
    assert main([*args, "--max-frames", "4"]) == 0  # stopped as asked: replaces
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 4 and summary["status"] == "stopped"
    assert "--max-frames" in summary["stopped_at"]["reason"]
    with open(out / "trajectory.csv", newline="") as fh:
        assert len(list(csv.reader(fh))) == 1 + 4
    assert not [p for p in out.iterdir() if p.is_dir()]
    capsys.readouterr()


def test_a_truncated_video_keeps_its_good_frames_and_says_where_it_stopped(
    demo_clip, tmp_path, capsys
):
    """Regression: a cut-off video either failed without outputs or said nothing."""
    from app.core.passmap import load_passmap_csv

    clip = tmp_path / "clip"
    clip.mkdir()
    for name in ("setup.json", "calibration.yaml"):
        (clip / name).write_bytes((demo_clip / name).read_bytes())
    data = (demo_clip / "video.avi").read_bytes()
    (clip / "video.avi").write_bytes(data[: int(len(data) * 0.55)])
    out = tmp_path / "out"
    rc = main(["track", str(clip / "video.avi"), "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    summary = json.loads(captured.out)
    at = summary["stopped_at"]
    assert 10 < summary["frames"] < 90 and at["frame"] == summary["frames"] - 1
    assert "truncated" in at["reason"]
    grid = load_passmap_csv(out / "passmap.csv")
    assert summary["coverage"]["cells_rolled"] == int(np.count_nonzero(grid.counts)) > 0


def test_progress_into_a_log_file_has_no_carriage_returns(demo_clip, tmp_path):
    """`python -m app track ... > log.txt 2>&1` leaves no '\\r' in log.txt (issue 19)."""
    import subprocess
    import sys

    log = tmp_path / "log.txt"
    with open(log, "wb") as fh:
        rc = subprocess.call(
            [
                sys.executable,
                "-m",
                "app",
                "track",
                str(demo_clip),
                "--out",
                str(tmp_path / "o"),
                "--max-frames",
                "40",
                "--progress-every",
                "0.05",
            ],
            stdout=fh,
            stderr=subprocess.STDOUT,
            cwd=str(REPO),
        )
    text = log.read_bytes()
    assert rc == 0, text.decode(errors="replace")
    assert b"\r" not in text
    lines = text.decode().splitlines()
    progress = [ln for ln in lines if ln.startswith("track: ")]
    assert progress and progress[-1].startswith("track: 40/40 frames (100.0 %)")
    assert "frames/s" in progress[-1] and "left" in progress[-1]
    assert any(ln.startswith("results in") for ln in lines)


def test_the_camera_lever_is_taken_from_the_option_over_the_scene(demo_clip, tmp_path, capsys):
    """--camera-lever wins over setup.json's (0 here), and the summary records what was used."""
    used = []
    for extra in ([], ["--camera-lever", "1.3"]):
        out = tmp_path / f"run{len(used)}"
        argv = ["track", str(demo_clip / "video.avi"), "--out", str(out), "--max-frames", "20"]
        rc = main([*argv, "--json", *extra])
        captured = capsys.readouterr()
        assert rc == 0, captured.err
        used.append(json.loads(captured.out)["tracking"]["profile"]["camera_lever_m"])
    assert used == [0.0, 1.3]
