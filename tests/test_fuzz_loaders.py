"""Property tests for every loader a user can feed a file to: random bytes, truncations, byte
flips, and numbers replaced by NaN, infinity, huge values or the wrong type. Whatever comes in,
the command ends with a clean `error:` line and exit 2 (or works, when the damage happens to
leave a valid file), no traceback, no input file changed and no output left behind.

The commands run in-process (`app.cli.main`) to stay fast; `test_no_traceback_in_a_subprocess`
checks a few of the same inputs through a real process.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.cli import main
from app.core.camera import CameraModel, save_camera
from app.core.ground import GroundPlane, GroundPlaneError, ground_from_height_tilt, load_ground
from app.core.ground import save_ground as write_ground
from app.core.settings import Settings, load_settings_or_defaults, settings_file

FUZZ = settings(
    max_examples=200,
    deadline=None,
    derandomize=True,  # the same cases every run: a failure is reproducible
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

NASTY = [
    "nan", ".nan", ".NaN", "NaN", "inf", ".inf", "-.Inf", "Infinity", "-Infinity", "1e309",
    "1e300", "-1e300", "0", "-0", "-1", "99999999999999999999", "1" + "0" * 5000, '"text"',
    "[]", "{}", "null", "~", "true", "0x1F", "",
]  # fmt: skip
NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def _flip(valid: bytes, edits: list[tuple[int, int]]) -> bytes:
    data = bytearray(valid)
    for pos, value in edits:
        data[pos % len(data)] = value
    return bytes(data)


def _substitute(valid: bytes, picks: list[tuple[int, str]]) -> bytes:
    spans = [m.span() for m in NUMBER.finditer(valid)]
    if not spans:
        return valid
    chosen = {}
    for index, token in picks:
        chosen[spans[index % len(spans)]] = token.encode()
    out, last = [], 0
    for (a, b), token in sorted(chosen.items()):
        out += [valid[last:a], token]
        last = b
    out.append(valid[last:])
    return b"".join(out)


def damaged(valid: bytes) -> st.SearchStrategy[bytes]:
    """Random ways to break a valid file."""
    return st.one_of(
        st.binary(max_size=600),
        st.integers(0, len(valid) - 1).map(lambda n: valid[:n]),
        st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), min_size=1, max_size=12)
        .map(lambda e: _flip(valid, e)),
        st.lists(st.tuples(st.integers(0, 10**6), st.sampled_from(NASTY)), min_size=1, max_size=4)
        .map(lambda p: _substitute(valid, p)),
    )  # fmt: skip


def run_cli(argv: list[str], strict: bool = True) -> tuple[int, str, str]:
    """The command in-process; `strict`: a warning (numpy overflow...) counts as a failure,
    as it would print to the user's console."""
    out, err = io.StringIO(), io.StringIO()
    with (
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
        warnings.catch_warnings(),
    ):
        if strict:
            warnings.simplefilter("error")
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()


def assert_clean(code: int, err: str, allowed=(0, 2)) -> None:
    assert code in allowed, err
    assert "Traceback" not in err and "Unexpected error" not in err, err
    if code == 2:
        assert any(line.startswith("error:") for line in err.splitlines()), err


# ---------------------------------------------------------------------- the valid files
def _camera() -> CameraModel:
    k = np.array([[492.4, 0.0, 160.0], [0.0, 499.8, 120.0], [0.0, 0.0, 1.0]])
    return CameraModel(320, 240, k, [[-0.21, 0.05, 0.001, -0.001, 0.0]], 0.31, "fuzz cam")


@pytest.fixture(scope="module")
def valid_files(tmp_path_factory) -> dict[str, bytes]:
    folder = tmp_path_factory.mktemp("valid")
    cam = _camera()
    cal = save_camera(cam, folder / "cal.yaml")
    plane = ground_from_height_tilt(cam, 2.8, 9.0)
    # the same bytes every run: reproducible
    plane.inputs = dataclasses.replace(plane.inputs, created="2026-01-01T00:00:00")
    hom = write_ground(plane, folder / "h.yaml")
    rows = ["frame,time_s,x_m,y_m,heading_deg"] + [
        f"{i},{i / 15:.4f},{0.01 * i:.4f},{0.1 * i:.4f},{0.05 * i:.3f}" for i in range(40)
    ]
    return {
        "calibration": cal.read_bytes(),
        "homography": hom.read_bytes(),
        "settings": json.dumps(
            {
                "schema_version": 1,
                "units": "metric",
                "roller_width_m": 2.1,
                "required_passes": 5,
                "cell_size_m": 0.1,
                "preset": "auto",
                "camera_backend": "auto",
            },
            indent=2,
        ).encode(),  # fmt: skip
        "trajectory": ("\n".join(rows) + "\n").encode(),
    }


def _fresh(tmp_path: Path, name: str, data: bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    for other in tmp_path.iterdir():
        if other != path and other.is_file() and other.name.startswith(("out", ".")):
            other.unlink()
    return path


# ---------------------------------------------------------------------- calibration YAML
@FUZZ
@given(data=st.data())
def test_fuzz_calibration_yaml(tmp_path, valid_files, data):
    raw = data.draw(damaged(valid_files["calibration"]))
    cal = _fresh(tmp_path, "cal.yaml", raw)
    out = tmp_path / "out.yaml"
    code, _, err = run_cli(["homography", "--calibration", str(cal), "--height", "2.8",
                            "--tilt", "9", "--out", str(out)])  # fmt: skip
    assert_clean(code, err)
    assert cal.read_bytes() == raw
    assert out.exists() == (code == 0)
    assert [p.name for p in tmp_path.iterdir() if ".tmp-" in p.name] == []
    if code == 0:  # a damage that left a usable file: the plane it gave is usable too
        assert load_ground(out).check_usable() is None


# ---------------------------------------------------------------------- homography YAML
@FUZZ
@given(data=st.data())
def test_fuzz_homography_yaml(tmp_path, valid_files, data):
    raw = data.draw(damaged(valid_files["homography"]))
    path = _fresh(tmp_path, "h.yaml", raw)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            plane = load_ground(path)
    except GroundPlaneError as exc:
        assert str(path) in str(exc) or "homography" in str(exc)
    else:
        # whatever loads maps the road in front of the camera to finite metres
        assert isinstance(plane, GroundPlane)
        g = plane.to_ground([[plane.centre_column, plane.image_height - 1.0]])
        assert np.all(np.isfinite(g))
        assert 0 <= plane.sky_row < plane.ground_row < plane.image_height
        plane.describe()
    assert path.read_bytes() == raw


# ---------------------------------------------------------------------- settings JSON
@FUZZ
@given(data=st.data())
def test_fuzz_settings_json(valid_files, data):
    raw = data.draw(
        st.one_of(
            damaged(valid_files["settings"]),
            st.sampled_from(["utf-16", "utf-32", "latin-1", "cp1252"]).map(
                lambda enc: valid_files["settings"].decode().replace("metric", "métrïc").encode(enc)
            ),
        )
    )
    path = settings_file()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(raw)
    loaded, warning = load_settings_or_defaults(path)
    assert isinstance(loaded, Settings)
    loaded.validate()
    if warning:
        assert str(path) in warning and loaded == Settings()
    # a command reading the settings carries on (here: to its own "no archive" error)
    code, _, err = run_cli(["archive", "list"])
    assert_clean(code, err, allowed=(2,))
    assert "archive" in err.splitlines()[-1]
    assert path.read_bytes() == raw


# ---------------------------------------------------------------------- trajectory CSV
@FUZZ
@given(data=st.data())
def test_fuzz_trajectory_csv_through_evaluate(tmp_path, valid_files, data):
    truth = tmp_path / "truth.csv"
    if not truth.exists():
        truth.write_bytes(valid_files["trajectory"])
    raw = data.draw(damaged(valid_files["trajectory"]))
    est = _fresh(tmp_path, "est.csv", raw)
    code, out, err = run_cli(["evaluate", str(est), "--truth", str(truth), "--json"], strict=False)
    assert_clean(code, err)
    assert est.read_bytes() == raw
    assert truth.read_bytes() == valid_files["trajectory"]
    if code == 0:
        result = json.loads(out)
        assert isinstance(result, dict)


# ---------------------------------------------------------------------- a real process
def test_no_traceback_in_a_subprocess(tmp_path, valid_files):
    root = Path(__file__).resolve().parents[1]
    cases = {
        "cal.yaml": b"\x00\xff%YAML:1.0\n camera_matrix: !!opencv-matrix\n rows: 3",
        "h.yaml": valid_files["homography"][: len(valid_files["homography"]) // 2],
        "est.csv": b"frame,time_s,x_m,y_m,heading_deg\n1,0,nan,0,0\n",
    }
    for name, raw in cases.items():
        (tmp_path / name).write_bytes(raw)
    runs = [
        ["homography", "--calibration", str(tmp_path / "cal.yaml"), "--height", "2",
         "--tilt", "9", "--out", str(tmp_path / "o.yaml")],
        ["evaluate", str(tmp_path / "est.csv"), "--truth", str(tmp_path / "est.csv")],
        ["homography", "--height", "nan", "--tilt", "9", "--out", str(tmp_path / "o.yaml")],
    ]  # fmt: skip
    for argv in runs:
        proc = subprocess.run(
            [sys.executable, "-m", "app", *argv], capture_output=True, text=True, cwd=root,
            timeout=120,
        )  # fmt: skip
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr and "error:" in proc.stderr
    assert not (tmp_path / "o.yaml").exists()
