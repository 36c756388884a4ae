"""Radiometric sources, the per-cell temperature recorder and the CLI slice, on one short
simulated radiometric scene (a cooling mat; 13 s, written once for the module)."""

import json
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from thermal_helpers import write_raw16_video

from app.cli import main
from app.core.camera import load_camera
from app.core.evaluation.metrics import load_trajectory
from app.core.frames.radiometric import (
    NotRadiometricError,
    RadiometricFrame,
    open_radiometric,
)
from app.core.jobs.output import ground_from_setup, load_setup
from app.core.passmap import PassMapConfig
from app.core.thermal.conversion import Conversion, load_conversion
from app.core.thermal.evaluate import load_truth, temperature_metrics
from app.core.thermal.recorder import ThermalConfig, ThermalRecorder

SECONDS = "13"


@pytest.fixture(scope="module")
def scene(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("thermal") / "scene"
    code = main(
        [
            "simulate",
            "freeway-day-a",
            "--radiometric",
            "--seconds",
            SECONDS,
            "--out",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    return out


def _replay(scene: Path, conv: Conversion, frames: int | None = None) -> ThermalRecorder:
    """The recorder fed with the TRUE poses (measurement alone, no tracking error)."""
    cam = load_camera(scene / "calibration.yaml")
    setup = load_setup(scene / "setup.json")
    ground = ground_from_setup(cam, setup)
    tr = load_trajectory(scene / "truth.csv")
    cfg = ThermalConfig(emissivity=0.95, reflected_temp_c=float(conv.reflected_temp_c or 20))
    rec = ThermalRecorder(
        cam, ground, conv, PassMapConfig(roller_width_m=setup["roller_width_m"]), cfg
    )
    src = open_radiometric(str(scene))
    for i, f in enumerate(src.frames()):
        if frames is not None and i >= frames:
            break
        rec.on_frame(
            f,
            SimpleNamespace(
                x_m=tr.x_m[i], y_m=tr.y_m[i], heading_deg=tr.heading_deg[i], time_s=tr.time_s[i]
            ),
        )
    src.close()
    return rec


def test_scene_files_and_truth(scene):
    files = sorted((scene / "frames16").iterdir())
    assert len(files) == int(float(SECONDS) * 15) + 1
    img = cv2.imread(str(files[0]), cv2.IMREAD_UNCHANGED)
    assert img.dtype == np.uint16 and img.shape == (240, 320)
    conv = load_conversion(scene / "radiometric.yaml")
    temps = conv.apparent_c(img)
    assert np.nanmax(temps) > 60 and np.nanmin(temps) < 0  # hot mat, cold sky
    truth = load_truth(scene / "truth_temperature.csv")
    mat = truth["on_mat"] > 0.5
    assert mat.sum() > 1000
    # the mat laid longest ago (smallest y) is the coldest
    y, t = truth["y_m"][mat], truth["temp_c"][mat]
    assert np.median(t[y < 4]) < np.median(t[y > 8]) - 1.0
    info = json.loads((scene / "thermal.json").read_text())
    assert info["spec"]["emissivity"] == 0.95 and info["tau_s"] > 600


def test_source_gives_stretched_view_and_raw(scene):
    src = open_radiometric(str(scene))
    f = src.read()
    assert isinstance(f, RadiometricFrame)
    assert f.image.dtype == np.uint8 and f.raw.dtype == np.uint16
    first = sorted((scene / "frames16").iterdir())[0]
    assert np.array_equal(f.raw, cv2.imread(str(first), cv2.IMREAD_UNCHANGED))
    assert f.image.std() > 20  # contrast-stretched, not a flat image
    src.close()


def test_8bit_folder_and_video_refused(tmp_path):
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), np.full((48, 64), 100, np.uint8))
    with pytest.raises(NotRadiometricError, match="8-bit"):
        open_radiometric(str(tmp_path))


def test_raw16_video_round_trip(tmp_path):
    path = tmp_path / "raw16.mkv"
    frames = write_raw16_video(path, 64, 48, scale=7, step=1000, count=3)
    src = open_radiometric(str(path))
    got = [f.raw for f in src.frames()]
    src.close()
    assert len(got) == 3 and all(np.array_equal(a, b) for a, b in zip(got, frames))


def test_recorder_on_true_poses_within_half_a_degree(scene):
    conv = load_conversion(scene / "radiometric.yaml")
    rec = _replay(scene, conv)
    res = rec.results()
    est = {"x_m": res.x_m, "y_m": res.y_m, "pass": res.number, "temp_c": res.temp_c}
    m = temperature_metrics(est, load_truth(scene / "truth_temperature.csv"))
    assert m["temperature_passes_matched"] > 500
    assert m["temperature_error_c_p95"] < 1.0
    stats = rec.statistics(res)
    assert (
        stats["histogram"]
        and sum(b["passes"] for b in stats["histogram"]) == stats["passes_with_temperature"]
    )


def test_counts_outside_the_range_flagged_never_converted(scene):
    good = load_conversion(scene / "radiometric.yaml")
    # the calibrated range ends at 50 C: the mat (60-100 C) is out of it
    top = int((50.0 - good.offset) / good.gain)
    narrow = Conversion.linear(
        good.gain,
        good.offset,
        min_counts=good.min_counts,
        max_counts=top,
        emissivity=0.95,
        reflected_temp_c=-10.0,
    )
    rec = _replay(scene, narrow)
    res = rec.results()
    lay = rec.layers(res)
    flagged = lay.flag == "out_of_range"
    assert flagged.sum() > 500
    assert np.all(np.isnan(lay.first_c[flagged]))
    assert np.all(np.isnan(res.temp_c[res.flag == "out_of_range"]))
    assert rec.statistics(res)["cells_out_of_range"] == int(flagged.sum())


def _track_radiometric(scene: Path, out: Path, *extra: str) -> int:
    """`track` of the scene folder with its radiometric calibration into `out`; the exit code."""
    return main(
        ["track", str(scene), "--radiometric", str(scene / "radiometric.yaml"), "--out", str(out)]
        + list(extra)
    )


def test_track_radiometric_and_evaluate(scene, tmp_path, capsys):
    out = tmp_path / "run"
    assert _track_radiometric(scene, out, "--json") == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["temperature"]["passes_with_temperature"] > 100
    for name in ("cell_temperatures.csv", "temperature_map.csv", "temperature_summary.json"):
        assert (out / name).is_file()
    assert main(["evaluate", str(out / "trajectory.csv"), "--truth", str(scene), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    for key in ("temperature_error_c_p95", "cessation_recall_pct", "cessation_false_alarm_pct"):
        assert key in m
    assert m["temperature_error_c_p95"] < 3.0


def _track_warns(args, capsys) -> str:
    assert main(args) == 0
    return capsys.readouterr().err


def _explicit_track(scene: Path, tmp_path: Path, source: Path, out: Path, *extra: str) -> list:
    """`track` arguments: `source` with the scene's calibration and homography named on the
    command line, then `extra`, 20 frames into `out`."""
    return [
        "track",
        str(source),
        "--calibration",
        str(scene / "calibration.yaml"),
        "--homography",
        str(_homography(scene, tmp_path)),
        *extra,
        "--out",
        str(out),
        "--max-frames",
        "20",
    ]


def test_16bit_without_calibration_tracks_without_temperatures(scene, tmp_path, capsys):
    out = tmp_path / "a"
    err = _track_warns(_explicit_track(scene, tmp_path, scene / "frames16", out), capsys)
    assert "16-bit" in err and "without temperatures" in err
    assert (out / "trajectory.csv").is_file() and not (out / "cell_temperatures.csv").exists()


def test_8bit_source_with_radiometric_tracks_without_temperatures(scene, tmp_path, capsys):
    out = tmp_path / "b"
    args = _explicit_track(
        scene, tmp_path, scene / "video.avi", out, "--radiometric", str(scene / "radiometric.yaml")
    )
    err = _track_warns(args, capsys)
    assert "8-bit" in err and "without temperatures" in err
    assert (out / "trajectory.csv").is_file() and not (out / "cell_temperatures.csv").exists()


def test_reversed_two_point_tracks_without_temperatures(scene, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "%YAML:1.0\n---\nmodel: two_point\ncounts_1: 9000\ntemp_1_c: 20.\n"
        "counts_2: 8000\ntemp_2_c: 200.\n"
    )
    out = tmp_path / "c"
    err = _track_warns(
        ["track", str(scene), "--radiometric", str(bad), "--out", str(out), "--max-frames", "20"],
        capsys,
    )
    assert "reversed" in err and "without temperatures" in err
    assert (out / "trajectory.csv").is_file() and not (out / "cell_temperatures.csv").exists()


def _homography(scene: Path, tmp_path: Path) -> Path:
    from app.core.ground import save_ground

    cam = load_camera(scene / "calibration.yaml")
    path = tmp_path / "h.yaml"
    if not path.exists():
        save_ground(ground_from_setup(cam, load_setup(scene / "setup.json")), path)
    return path


def test_archive_keeps_temperatures_and_veta_fills_last_temp(scene, tmp_path, capsys):
    from app.core.archive.store import Archive

    db = tmp_path / "jobs.rollerpath"
    out = tmp_path / "arch"
    assert _track_radiometric(scene, out, "--archive", str(db), "--job", "hot mat") == 0
    capsys.readouterr()
    from app.core.thermal.output import zone_payload

    with Archive.open(db) as archive:
        meta = zone_payload(archive.job_meta("hot mat"), 1)
    lay = meta["cells"]
    assert len(lay["x_m"]) == len(lay["last_pass_c"]) == len(lay["pass_temps_c"]) > 100
    assert meta["summary"]["passes_with_temperature"] > 100
    veta = tmp_path / "v.csv"
    assert (
        main(
            [
                "archive",
                "export",
                "hot mat",
                "--archive",
                str(db),
                "--format",
                "veta",
                "--out",
                str(veta),
            ]
        )
        == 0
    )
    lines = veta.read_text().splitlines()
    col = lines[0].split(",").index("LastTemp_c")
    temps = [r.split(",")[col] for r in lines[1:]]
    known = [float(t) for t in temps if t != "?"]
    assert len(known) > 100 and all(0 < t < 200 for t in known)
    assert "?" in temps  # cells rolled before the camera saw them stay unknown
    gj = tmp_path / "g.geojson"
    assert (
        main(
            [
                "archive",
                "export",
                "hot mat",
                "--archive",
                str(db),
                "--format",
                "geojson",
                "--out",
                str(gj),
            ]
        )
        == 0
    )
    from app.core.archive.gis import validate_geojson

    doc = json.loads(gj.read_text())
    assert validate_geojson(doc) == []
    temp = [f["properties"] for f in doc["features"] if f["properties"]["kind"] == "temperature"]
    layers = {p["layer"] for p in temp}
    assert {"first_pass", "last_pass"} <= layers
    last = [p for p in temp if p["layer"] == "last_pass"]
    assert sum(p["cells"] for p in last) == sum(t is not None for t in lay["last_pass_c"])
    assert all(p["temp_from_c"] <= p["mean_temp_c"] < p["temp_to_c"] for p in last)
    # KML (needs a georeference): a hidden folder of temperature bands
    import xml.etree.ElementTree as ET

    from app.core.archive.exports import load_job_data
    from app.core.archive.gis import export_kml
    from app.core.georef import ControlPoint, fit_georeference

    geo = fit_georeference(
        [
            ControlPoint(0.0, 0.0, 500_000.0, 4_100_000.0),
            ControlPoint(0.0, 8.0, 500_000.0, 4_100_008.0),
        ],
        "EPSG:32615",
    )
    with Archive.open(db) as archive:
        data = load_job_data(archive, "hot mat")
    root = ET.parse(export_kml(data, tmp_path / "j.kml", geo)).getroot()
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    folders = [
        f
        for f in root.findall(".//k:Folder", ns)
        if f.find("k:name", ns).text == "Surface temperature"
    ]
    assert len(folders) == 1
    names = [m.find("k:name", ns).text for m in folders[0].findall("k:Placemark", ns)]
    assert any(n.startswith("last pass") for n in names)
    # the PDF gains a temperature page (map + histogram)
    import re

    pdf = tmp_path / "r.pdf"
    assert (
        main(
            [
                "archive",
                "export",
                "hot mat",
                "--archive",
                str(db),
                "--format",
                "pdf",
                "--out",
                str(pdf),
            ]
        )
        == 0
    )
    assert len(re.findall(rb"/Type\s*/Page[^s]", pdf.read_bytes())) == 2


def test_thermal_speed_check_on_the_scene(scene, tmp_path, capsys):
    """`bench --thermal` on the scene: every case tracked all frames, the radiometric one
    with temperatures, and the overheads computed from the same figures."""
    assert (
        main(["bench", "--thermal", "--thermal-scene", str(scene), "--repeats", "1", "--json"]) == 0
    )
    res = json.loads(capsys.readouterr().out)
    n = int(float(SECONDS) * 15) + 1
    for case in ("8bit", "8bit_thermal_view", "16bit_plain", "16bit_thermal", "16bit_thermal_tiff"):
        assert res[case]["frames"] == n and res[case]["cpu_ms"] > 0
    assert 0 < res["16bit_thermal"]["frames_measured"] < n  # a few readings a second
    assert res["16bit_thermal"]["passes_with_temperature"] > 100
    o = res["overheads_pct"]
    plain, hot = res["16bit_plain"]["cpu_ms"], res["16bit_thermal"]["cpu_ms"]
    assert o["thermal_work"] == pytest.approx(100 * (hot - plain) / plain, abs=0.1)
    assert set(res["decode"]) == {"png16", "tiff16", "png16_stored", "video8", "view8"}
    # a folder that is no radiometric scene: one clear line, exit 2
    assert main(["bench", "--thermal", "--thermal-scene", str(tmp_path)]) == 2
    assert "radiometric" in capsys.readouterr().err
