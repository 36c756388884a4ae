"""`homography` refuses to overwrite its inputs and checks every number as the form does."""

from __future__ import annotations

import pytest

from app.cli import main
from app.core.camera import CameraModel, load_camera, save_camera
from app.core.ground import load_ground


@pytest.fixture
def cal(tmp_path):
    return save_camera(
        CameraModel.nominal(320, 240, 36, 27, camera_name="c"), tmp_path / "cal.yaml"
    )


def _geo(cal, out, *extra):
    return ["homography", "--calibration", str(cal), "--height", "2.8", "--tilt", "9",
            "--out", str(out), *extra]  # fmt: skip


@pytest.mark.parametrize("name", ["cal.yaml", "cal", "./sub/../cal.yaml"])
def test_out_equal_to_the_calibration_is_refused(cal, tmp_path, monkeypatch, capsys, name):
    before = cal.read_bytes()
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    code = main(_geo(cal, name))
    err = capsys.readouterr().err
    assert code == 2
    assert "error:" in err and "inputs" in err and str(cal) in err
    assert cal.read_bytes() == before
    assert load_camera(cal).camera_name == "c"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cal.yaml", "sub"]


def test_out_equal_to_the_frame_is_refused(cal, tmp_path, capsys):
    import cv2
    import numpy as np

    frame = tmp_path / "frame.xml"
    assert cv2.imwrite(str(tmp_path / "f.png"), np.zeros((240, 320), np.uint8))
    frame.write_bytes((tmp_path / "f.png").read_bytes())
    before = frame.read_bytes()
    code = main(["homography", "--calibration", str(cal), "--points",
                 "100,200 220,200 200,120 120,120", "--lane-width", "3", "--d1", "1",
                 "--d2", "8", "--d3", "10", "--frame", str(frame), "--out", str(frame)])  # fmt: skip
    assert code == 2 and "inputs" in capsys.readouterr().err
    assert frame.read_bytes() == before


def test_another_output_is_written(cal, tmp_path, capsys):
    assert main(_geo(cal, tmp_path / "h.yaml")) == 0
    assert load_ground(tmp_path / "h.yaml").inputs.mode == "geometric"


@pytest.mark.parametrize(
    "option, value, words",
    [
        ("--tilt", "95", "tilt must be a number between 0 and 89 degrees"),
        ("--tilt", "nan", "between 0 and 89"),
        ("--height", "0", "camera height must be a number more than 0"),
        ("--height", "inf", "camera height"),
        ("--height", "1e308", "at most 20 m"),
        ("--height", "abc", "camera height"),
        ("--distance", "-3", "distance D"),
    ],
)
def test_numeric_options_are_range_checked(cal, tmp_path, capsys, option, value, words):
    args = _geo(cal, tmp_path / "h.yaml")
    args[args.index(option) + 1 if option in args else len(args) :] = (
        [value, *args[args.index(option) + 2 :]] if option in args else [option, value]
    )
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "error:" in err and words in err
    assert not (tmp_path / "h.yaml").exists()


@pytest.mark.parametrize(
    "option, value, words",
    [
        ("--lane-width", "0", "lane width W must be a number more than 0"),
        ("--lane-width", "60", "at most 50 m"),
        ("--d1", "nan", "d1 must be a number between -50 and 50 m"),
        ("--d2", "-1", "d2 must be a number between 0 and 200 m"),
        ("--d3", "1e9", "d3"),
    ],
)
def test_pick_distances_are_range_checked(cal, tmp_path, capsys, option, value, words):
    values = {"--lane-width": "3.6", "--d1": "1.2", "--d2": "9", "--d3": "10", option: value}
    args = ["homography", "--calibration", str(cal), "--points", "100,200 220,200 200,120 120,120",
            "--out", str(tmp_path / "h.yaml")]  # fmt: skip
    for key, v in values.items():
        args += [key, v]
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert words in capsys.readouterr().err
