"""A full disk, a read-only or impossible output path: a clear error, the previous file kept,
no half-written file and no temporary file left behind."""

from __future__ import annotations

import errno
import os

import cv2
import numpy as np
import pytest

from app.cli import main
from app.core import camera as camera_module
from app.core import fileio
from app.core.camera import CameraModel, load_camera, save_camera
from app.core.fileio import WriteError, atomic_write_text
from app.core.ground import ground_from_height_tilt, load_ground, save_ground
from app.core.settings import Settings, load_settings, save_settings


@pytest.fixture
def cam():
    return CameraModel.nominal(320, 240, 36, 27, camera_name="old")


def _no_temp_files(folder):
    return [p.name for p in folder.rglob("*") if ".tmp-" in p.name] == []


def _fill_disk(monkeypatch):
    def replace(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(fileio.os, "replace", replace)


def test_full_disk_keeps_every_previous_file(tmp_path, cam, monkeypatch):
    cal = save_camera(cam, tmp_path / "cal.yaml")
    hom = save_ground(ground_from_height_tilt(cam, 2.8, 9.0), tmp_path / "h.yaml")
    settings = save_settings(Settings(units="imperial"), tmp_path / "settings.json")
    text = tmp_path / "note.txt"
    text.write_text("old")
    before = {p: p.read_bytes() for p in (cal, hom, settings, text)}

    _fill_disk(monkeypatch)
    new = CameraModel.nominal(320, 240, 40, 30, camera_name="new")
    for write in (
        lambda: save_camera(new, cal),
        lambda: save_ground(ground_from_height_tilt(new, 2.0, 20.0), hom),
        lambda: save_settings(Settings(units="metric"), settings),
        lambda: atomic_write_text(text, "new"),
    ):
        with pytest.raises(WriteError, match="disk is full"):
            write()
    assert {p: p.read_bytes() for p in before} == before
    assert _no_temp_files(tmp_path)


def test_homography_command_on_a_full_disk(tmp_path, cam, monkeypatch, capsys):
    cal = save_camera(cam, tmp_path / "cal.yaml")
    out = tmp_path / "h.yaml"
    out.write_text("previous plane")
    _fill_disk(monkeypatch)
    code = main(["homography", "--calibration", str(cal), "--height", "2.8", "--tilt", "9",
                 "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "error: The disk is full" in err
    assert out.read_text() == "previous plane"
    assert _no_temp_files(tmp_path)


def test_output_whose_parent_is_a_file(tmp_path, cam, capsys):
    cal = save_camera(cam, tmp_path / "cal.yaml")
    blocker = tmp_path / "notes.txt"
    blocker.write_text("a file, not a folder")
    code = main(["homography", "--calibration", str(cal), "--height", "2.8", "--tilt", "9",
                 "--out", str(blocker / "h.yaml")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2
    assert f"{blocker} is a file, not a folder" in err
    assert blocker.read_text() == "a file, not a folder"
    with pytest.raises(WriteError, match="is a file, not a folder"):
        save_camera(cam, blocker / "deeper" / "cal.yaml")


def test_output_that_is_a_folder(tmp_path, cam):
    folder = tmp_path / "h.yaml"
    folder.mkdir()
    (folder / "keep.txt").write_text("x")
    with pytest.raises(WriteError, match="folder of that name"):
        save_ground(ground_from_height_tilt(cam, 2.8, 9.0), folder)
    assert (folder / "keep.txt").read_text() == "x"
    assert _no_temp_files(tmp_path)


@pytest.mark.skipif(os.name == "nt" or os.geteuid() == 0, reason="root ignores permissions")
def test_read_only_folder(tmp_path, cam):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(WriteError, match="No permission"):
            save_camera(cam, ro / "cal.yaml")
    finally:
        ro.chmod(0o700)


def test_a_writer_that_leaves_a_short_file_does_not_replace_the_old_one(tmp_path, cam, monkeypatch):
    """A full disk that OpenCV does not report: the file is read back before it replaces the
    previous one."""
    cal = save_camera(cam, tmp_path / "cal.yaml")
    before = cal.read_bytes()
    real = cv2.FileStorage

    class ShortWriter:
        def __init__(self, name, mode):
            self.name, self.fs = name, real(name, mode)

        def __getattr__(self, attr):
            return getattr(self.fs, attr)

        def release(self):
            self.fs.release()
            with open(self.name, "r+b") as fh:  # the disk filled up half-way
                fh.truncate(os.path.getsize(self.name) // 2)

    monkeypatch.setattr(camera_module.cv2, "FileStorage", ShortWriter)
    with pytest.raises(WriteError, match="does not read back|missing|differs"):
        save_camera(CameraModel.nominal(320, 240, 40, 30, camera_name="new"), cal)
    monkeypatch.setattr(camera_module.cv2, "FileStorage", real)
    assert cal.read_bytes() == before
    assert load_camera(cal).camera_name == "old"
    assert _no_temp_files(tmp_path)


def test_temporary_names_are_unique(tmp_path):
    names = {fileio._temporary_name(tmp_path / "a.yaml").name for _ in range(50)}
    assert len(names) == 50 and all(n.endswith(".yaml") for n in names)


def test_round_trips_still_exact(tmp_path, cam):
    cal = save_camera(cam, tmp_path / "c.yaml")
    assert np.array_equal(load_camera(cal).camera_matrix, cam.camera_matrix)
    plane = ground_from_height_tilt(cam, 2.8, 9.0)
    assert np.allclose(load_ground(save_ground(plane, tmp_path / "h.yaml")).homography,
                       plane.homography)  # fmt: skip
    save_settings(Settings(roller_width_m=2.5), tmp_path / "s.json")
    assert load_settings(tmp_path / "s.json").roller_width_m == 2.5


@pytest.mark.skipif(os.name == "nt", reason="POSIX file size limit")
def test_no_traceback_when_even_the_log_cannot_be_written(tmp_path, cam):
    """With no room for any byte (here a file size limit of 0), the log file fails too: the
    user sees one error line, not a '--- Logging error ---' traceback per log line."""
    import resource
    import subprocess
    import sys
    from pathlib import Path

    cal = save_camera(cam, tmp_path / "cal.yaml")
    old = tmp_path / "h.yaml"
    old.write_text("previous")

    def no_room():
        resource.setrlimit(resource.RLIMIT_FSIZE, (0, resource.RLIM_INFINITY))

    home = tmp_path / "home"
    proc = subprocess.run(
        [sys.executable, "-m", "app", "homography", "--calibration", str(cal), "--height", "2.8",
         "--tilt", "9", "--out", str(old)],
        capture_output=True, text=True, preexec_fn=no_room, timeout=120,
        cwd=Path(__file__).resolve().parents[1], env={**os.environ, "ROLLERPATH_HOME": str(home)},
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "Logging error" not in proc.stderr
    assert "error: Could not write" in proc.stderr
    assert old.read_text() == "previous"
    assert _no_temp_files(tmp_path)


@pytest.mark.skipif(os.name == "nt", reason="POSIX file size limit")
def test_failing_log_writes_print_no_traceback(tmp_path):
    """A command that logs (Qt messages while rendering a form) on a disk with no room."""
    import resource
    import subprocess
    import sys
    from pathlib import Path

    def no_room():
        resource.setrlimit(resource.RLIMIT_FSIZE, (0, resource.RLIM_INFINITY))

    proc = subprocess.run(
        [sys.executable, "-m", "app", "screenshot", "startup", str(tmp_path / "s.png")],
        capture_output=True, text=True, preexec_fn=no_room, timeout=300,
        cwd=Path(__file__).resolve().parents[1],
        env={**os.environ, "ROLLERPATH_HOME": str(tmp_path / "home"), "QT_QPA_PLATFORM": "offscreen"},
    )  # fmt: skip
    assert "Logging error" not in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 2 and "error:" in proc.stderr


def test_trajectory_writer_on_a_full_disk_leaves_no_partial_file_and_names_it(tmp_path):
    """A full disk shows when the buffered rows are flushed at close: the temporary file goes,
    nothing is renamed into place, and the error names trajectory.csv."""
    import errno

    import pytest

    from app.core.fileio import WriteError
    from app.core.jobs.output import TrajectoryCsvWriter

    path = tmp_path / "trajectory.csv"
    writer = TrajectoryCsvWriter(path)

    class FullDisk:
        def __init__(self, fh):
            self.fh = fh

        def flush(self):
            raise OSError(errno.ENOSPC, "No space left on device")

        def __getattr__(self, name):
            return getattr(self.fh, name)

    writer._fh = FullDisk(writer._fh)
    with pytest.raises(WriteError, match="trajectory.csv"):
        writer.close("complete")
    assert not path.exists()
    assert list(tmp_path.iterdir()) == []
