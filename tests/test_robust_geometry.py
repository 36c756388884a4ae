"""Camera matrices and homographies that cannot work are refused when they are loaded or made,
with a message naming the problem, never a LinAlgError or a silent 0 m run later."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from app.core.camera import CameraModel, load_camera, save_camera
from app.core.errors import CameraError
from app.core.ground import (
    MAX_HOMOGRAPHY_CONDITION,
    GroundPlane,
    GroundPlaneError,
    ground_from_height_tilt,
    ground_from_picks,
    load_ground,
    normalised_condition,
    save_ground,
)


@pytest.fixture
def camera() -> CameraModel:
    return CameraModel.nominal(320, 240, 36, 27, camera_name="test")


def _write_storage(path, **values):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for key, value in values.items():
        fs.write(key, value)
    fs.release()
    return path


def _frames(folder):
    """A tiny image-folder source (the demo would be rendered first: slow)."""
    folder.mkdir()
    rng = np.random.default_rng(0)
    for i in range(3):
        cv2.imwrite(str(folder / f"f{i:03d}.png"), rng.integers(0, 255, (240, 320), np.uint8))
    return folder


def _calibration(path, k, dist=None, width=320, height=240):
    dist = np.zeros((1, 5)) if dist is None else dist
    return _write_storage(
        path,
        image_width=width,
        image_height=height,
        camera_matrix=np.asarray(k, dtype=np.float64),
        distortion_coefficients=np.asarray(dist, dtype=np.float64),
    )


GOOD_K = np.array([[490.0, 0.0, 160.0], [0.0, 500.0, 120.0], [0.0, 0.0, 1.0]])


# ------------------------------------------------------------------ camera matrices
@pytest.mark.parametrize(
    "k, words",
    [
        (np.array([[490.0, 0, 160], [0, 500, 120], [0, 0, 0]]), "last row 0 0 0"),
        (np.zeros((3, 3)), "focal lengths"),
        (np.array([[np.nan, 0, 160], [0, 500, 120], [0, 0, 1]]), "NaN"),
        (np.array([[-490.0, 0, 160], [0, 500, 120], [0, 0, 1]]), "focal lengths"),
        (np.array([[490.0, 0, 160], [0, -500, 120], [0, 0, 1]]), "focal lengths"),
        (np.array([[490.0, 0, 160, 0], [0, 500, 120, 0]]), "8 numbers"),
        (np.array([[490.0, 0, 160], [0, 500, 120], [0, 0, 2]]), "last row"),
        (np.array([[490.0, 0, 160], [0, 500, 120], [0.1, 0, 1]]), "last row"),
        (np.array([[490.0, 0, 160], [30, 500, 120], [0, 0, 1]]), "upper triangular"),
        (np.array([[1e-9, 0, 160], [0, 1e-9, 120], [0, 0, 1]]), "field of view"),
        (np.array([[1e12, 0, 160], [0, 1e12, 120], [0, 0, 1]]), "field of view"),
        (np.array([[490.0, 0, 1e7], [0, 500, 120], [0, 0, 1]]), "principal point"),
        (np.array([[490.0, 0, 160], [0, 5.0, 120], [0, 0, 1]]), "fx/fy"),
    ],
)
def test_invalid_camera_matrix_refused_at_load(tmp_path, k, words):
    path = _calibration(tmp_path / "cal.yaml", k)
    with pytest.raises(CameraError, match="camera_matrix") as exc:
        load_camera(path)
    assert words in str(exc.value) and str(path) in str(exc.value)


@pytest.mark.parametrize(
    "dist, words",
    [
        (np.array([[np.inf, 0, 0, 0, 0]]), "distortion"),
        (np.array([[0.1, 0.2, 0.0]]), "distortion"),
        (np.array([[1e9, 0, 0, 0, 0]]), "far too large"),
    ],
)
def test_invalid_distortion_refused(tmp_path, dist, words):
    with pytest.raises(CameraError, match=words):
        load_camera(_calibration(tmp_path / "cal.yaml", GOOD_K, dist))


def test_invalid_camera_matrix_refused_in_memory():
    for k in (np.zeros((3, 3)), np.array([[490.0, 0, 160], [0, 500, 120], [0, 0, 0]])):
        with pytest.raises(CameraError, match="camera matrix"):
            CameraModel(320, 240, k, np.zeros(5))
    with pytest.raises(CameraError, match="image size"):
        CameraModel(0, 240, GOOD_K, np.zeros(5))


def test_good_calibration_still_loads(tmp_path):
    cam = load_camera(_calibration(tmp_path / "cal.yaml", GOOD_K, [[-0.2, 0.05, 0, 0, 0]]))
    assert cam.fx == 490.0 and cam.has_distortion


def test_singular_camera_is_refused_by_track_with_exit_2(tmp_path, capsys):
    """The issue's case: `track` ended with a LinAlgError on a last row of 0 0 0."""
    cal = _calibration(tmp_path / "cal.yaml", np.array([[490.0, 0, 160], [0, 500, 120], [0, 0, 0]]))
    good = save_camera(CameraModel(320, 240, GOOD_K, np.zeros(5)), tmp_path / "good.yaml")
    hom = save_ground(ground_from_height_tilt(load_camera(good), 2.8, 10.0), tmp_path / "h.yaml")
    out = tmp_path / "run"
    code = main(["track", str(_frames(tmp_path / "frames")), "--calibration", str(cal),
                 "--homography", str(hom),
                 "--out", str(out), "--max-frames", "5"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2, err
    assert "camera_matrix" in err and "last row" in err and "LinAlg" not in err


# ------------------------------------------------------------------ homographies
def _near_singular(plane: GroundPlane, ratio: float = 1e-12) -> np.ndarray:
    u, s, vt = np.linalg.svd(plane.homography)
    s = s.copy()
    s[2] = s[0] * ratio
    return u @ np.diag(s) @ vt


def test_real_planes_are_well_conditioned(camera):
    for height, tilt in ((0.5, 1.0), (2.8, 9.0), (8.0, 45.0), (1.0, 89.0)):
        plane = ground_from_height_tilt(camera, height, tilt)
        assert normalised_condition(plane.homography, 320, 240) < 100
    big = CameraModel.nominal(1920, 1080, 90, 60)
    plane = ground_from_height_tilt(big, 20.0, 2.0)
    assert normalised_condition(plane.homography, 1920, 1080) < 100


def test_near_singular_homography_refused(camera, tmp_path, capsys):
    """det 7e-18 passed the old `|det| < 1e-300` test; the run then reported 0.00 m."""
    good = ground_from_height_tilt(camera, 2.8, 9.0)
    bad = _near_singular(good, 1e-14)
    det = abs(np.linalg.det(bad))
    assert 1e-300 < det < 1e-16  # what the old test let through
    with pytest.raises(GroundPlaneError, match="nearly\\) singular"):
        GroundPlane(bad, 320, 240)
    # the same matrix in a file: refused at load, naming the file
    path = _write_storage(tmp_path / "h.yaml", homography=bad, image_width=320, image_height=240)
    with pytest.raises(GroundPlaneError, match="condition number") as exc:
        load_ground(path)
    assert str(path) in str(exc.value)
    # and `track` stops with a clean error instead of tracking 0 m
    cal = save_camera(camera, tmp_path / "cal.yaml")
    code = main(["track", str(_frames(tmp_path / "frames")), "--calibration", str(cal),
                 "--homography", str(path),
                 "--out", str(tmp_path / "run"), "--max-frames", "5"])  # fmt: skip
    assert code == 2 and "singular" in capsys.readouterr().err
    assert not (tmp_path / "run" / "trajectory.csv").exists()


def test_condition_threshold_scale_free(camera):
    """Scaling the matrix, or the ground units, does not change the verdict."""
    good = ground_from_height_tilt(camera, 2.8, 9.0).homography
    for scale in (1e-12, 1.0, 1e12):
        GroundPlane(good * scale, 320, 240)
    feet = np.diag([3.28084, 3.28084, 1.0]) @ good
    assert normalised_condition(feet, 320, 240) < 100
    assert normalised_condition(_near_singular(GroundPlane(good, 320, 240), 1e-8), 320, 240) > (
        MAX_HOMOGRAPHY_CONDITION
    )


def test_huge_entries_are_refused_not_a_linalg_error(camera):
    """A homography with entries near the float limit: 'SVD did not converge' escaped before."""
    import warnings

    good = ground_from_height_tilt(camera, 2.8, 9.0).homography
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warning reaches the console either
        scaled = GroundPlane(good * 1e300, 320, 240)
        assert np.allclose(
            scaled.to_ground([[160, 200]]), GroundPlane(good, 320, 240).to_ground([[160, 200]])
        )
        with pytest.raises(GroundPlaneError):
            GroundPlane(np.array([[1e308, 1, 1], [1, -1e308, 1], [1, 1, 1e-308]]), 320, 240)
    huge = good.copy()
    huge[0, 0] = 1e308
    with pytest.raises(GroundPlaneError):
        GroundPlane(huge, 320, 240)


def test_zero_and_rank_one_homographies_refused():
    for h in (np.zeros((3, 3)), np.outer([1.0, 2.0, 3.0], [0.0, 1.0, 1.0])):
        with pytest.raises(GroundPlaneError, match="singular"):
            GroundPlane(h, 320, 240)


def test_ground_behind_the_camera_refused(camera, tmp_path):
    good = ground_from_height_tilt(camera, 2.8, 9.0).homography
    # the ground frame turned round (x and y negated): the road would lie behind the camera
    backwards = np.diag([-1.0, -1.0, 1.0]) @ good
    with pytest.raises(GroundPlaneError, match="behind the camera"):
        GroundPlane(backwards, 320, 240)
    # left and right swapped
    mirrored = np.diag([-1.0, 1.0, 1.0]) @ good
    with pytest.raises(GroundPlaneError, match="mirrored"):
        GroundPlane(mirrored, 320, 240)
    # the horizon below the image: every pixel is sky
    flip_rows = np.array([[1.0, 0, 0], [0, -1.0, 239.0], [0, 0, 1.0]])
    upside_down = good @ flip_rows
    with pytest.raises(GroundPlaneError, match="no road|behind"):
        GroundPlane(upside_down, 320, 240)
    path = _write_storage(
        tmp_path / "h.yaml", homography=backwards, image_width=320, image_height=240
    )
    with pytest.raises(GroundPlaneError, match="behind the camera"):
        load_ground(path)


def _project(camera, ground_xy, height, tilt):
    t = math.radians(tilt)
    rot = np.array([[1, 0, 0], [0, -math.sin(t), -math.cos(t)], [0, math.cos(t), -math.sin(t)]])
    obj = np.column_stack([ground_xy, np.zeros(len(ground_xy))]).astype(np.float64)
    rvec, _ = cv2.Rodrigues(rot)
    img, _ = cv2.projectPoints(obj, rvec, -rot @ np.array([0, 0, height]), camera.camera_matrix,
                               camera.distortion_coefficients)  # fmt: skip
    return img.reshape(-1, 2)


@pytest.mark.parametrize(
    "picks, words",
    [
        ([[60, 220], [120, 180], [180, 140], [240, 100]], "one line"),  # four collinear
        ([[100, 200], [100, 200], [100, 200], [100, 200]], "same point"),  # all coincident
        ([[100, 200], [220, 200], [100, 200], [100, 200]], "same point"),
        ([[100, 200], [220, 200], [180.0, 150.0], [180.5, 150.0]], "same point"),
    ],
)
def test_collinear_and_coincident_picks_refused(camera, picks, words):
    with pytest.raises(GroundPlaneError, match=words):
        ground_from_picks(camera, np.array(picks, dtype=float), 3.6, 1.2, 9.0, 10.0)


def test_nearly_collinear_picks_never_give_a_singular_plane(camera):
    """Picks just off one line either give a usable plane or a clear refusal."""
    rng = np.random.default_rng(3)
    good = _project(camera, np.array([[-1.2, 9.0], [2.4, 9.0], [2.4, 19.0], [-1.2, 19.0]]), 2.8, 9)
    for _ in range(200):
        picks = good + rng.normal(0.0, rng.choice([0.5, 5.0, 40.0]), good.shape)
        try:
            plane = ground_from_picks(camera, picks, 3.6, 1.2, 9.0, 10.0)
        except GroundPlaneError:
            continue
        assert normalised_condition(plane.homography, 320, 240) <= MAX_HOMOGRAPHY_CONDITION
        assert np.all(np.isfinite(plane.to_ground([[160.0, 239.0]])))


# ------------------------------------------------------------------ encodings and paths
@pytest.mark.parametrize("encoding", ["utf-16", "cp1252", "utf-8-sig"])
def test_calibration_saved_by_notepad_still_loads(tmp_path, encoding):
    """Re-saved in Notepad (UTF-16, a code page, a BOM): the values and the name survive."""
    path = save_camera(
        CameraModel(320, 240, GOOD_K, np.zeros(5), camera_name="x"), tmp_path / "c.yaml"
    )
    text = path.read_text(encoding="utf-8").replace("camera_name: x", 'camera_name: "Straße 5"')
    path.write_bytes(text.encode(encoding))
    cam = load_camera(path)
    assert cam.camera_name == "Straße 5"
    assert np.array_equal(cam.camera_matrix, GOOD_K)


def test_calibration_path_that_is_a_folder(tmp_path):
    with pytest.raises(CameraError, match="is a folder"):
        load_camera(tmp_path)


def test_homography_out_that_is_a_folder_is_refused(tmp_path, capsys):
    cal = save_camera(CameraModel(320, 240, GOOD_K, np.zeros(5)), tmp_path / "c.yaml")
    (tmp_path / "run").mkdir()
    code = main(["homography", "--calibration", str(cal), "--height", "2.8", "--tilt", "9",
                 "--out", str(tmp_path / "run")])  # fmt: skip
    assert code == 2 and "is a folder" in capsys.readouterr().err
    assert not (tmp_path / "run.yaml").exists()


DAMAGED_MATRICES = {
    "cols missing": ("   cols: 3\n", ""),
    "cols mistyped": ("   cols: 3\n", "   coXs: 3\n"),
    "too few numbers": ("0., 0., 1. ]", "0., 1. ]"),
    "rows too large": ("   rows: 3\n", "   rows: 30\n"),
    "unknown dt": ("   dt: d\n", "   dt: q\n"),
    "text in data": ("0., 0., 1. ]", "0., zero, 1. ]"),
}


def test_damaged_matrix_is_refused_without_crashing_the_process(tmp_path):
    """OpenCV's own FileNode.mat() corrupts the heap on such a matrix (the process died with
    'malloc(): invalid size'); the loaders read matrices themselves. Run in a child process,
    many times over, so that a regression shows as a failure instead of killing pytest."""
    import subprocess
    import sys
    import textwrap

    good = save_camera(CameraModel(320, 240, GOOD_K, np.zeros(5)), tmp_path / "good.yaml")
    text = good.read_text()
    assert "   cols: 3\n" in text and "0., 0., 1. ]" in text
    files = []
    for i, (old, new) in enumerate(DAMAGED_MATRICES.values()):
        path = tmp_path / f"bad{i}.yaml"
        path.write_text(text.replace(old, new, 1))
        files.append(str(path))
    script = textwrap.dedent(
        """
        import sys
        from app.core.camera import load_camera
        from app.core.errors import CameraError
        from app.core.ground import GroundPlaneError, load_ground
        for _ in range(40):
            for name in sys.argv[1:]:
                for load, error in ((load_camera, CameraError), (load_ground, GroundPlaneError)):
                    try:
                        load(name)
                    except error:
                        pass
                    else:
                        raise SystemExit(f"{name} loaded")
        print("all refused")
        """
    )
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-c", script, *files], capture_output=True, text=True,
                          cwd=root, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "all refused" in proc.stdout
    for path in files:
        with pytest.raises(CameraError, match="corrupt"):
            load_camera(path)
