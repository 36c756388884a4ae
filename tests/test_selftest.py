"""The installation self-test (run by CI on the frozen build) and the packaging files."""

from __future__ import annotations

from pathlib import Path

from app.selftest import run_self_test

REPO = Path(__file__).resolve().parents[1]


def test_self_test_passes_from_source(qapp):
    lines: list[str] = []
    assert run_self_test(lines.append) == 0, "\n".join(lines)
    checks = [line.split()[1] for line in lines if line.strip().startswith(("ok", "FAIL"))]
    assert checks == ["files", "calibration", "video", "tracking", "archive", "site", "gui"]
    assert lines[-1] == "self-test passed"


def test_self_test_reports_a_broken_install(qapp, monkeypatch, tmp_path):
    monkeypatch.setattr("app.core.paths.install_root", lambda: tmp_path)
    lines: list[str] = []
    assert run_self_test(lines.append) == 1
    assert any(line.strip().startswith("FAIL  files") for line in lines)
    assert "FAILED" in lines[-1]


def test_packaging_files_name_the_data_and_the_icon():
    spec = (REPO / "packaging" / "rollerpath.spec").read_text()
    for needed in (
        '"resources"',
        '"calibration_files"',
        "rollerpath.ico",
        "console=not WINDOWS",
        'collect_submodules("amqtt")',
    ):
        assert needed in spec
    iss = (REPO / "packaging" / "rollerpath.iss").read_text()
    assert ".rollerpath" in iss and "{group}\\RollerPath" in iss
    ico = (REPO / "resources" / "icons" / "rollerpath.ico").read_bytes()
    assert ico[:4] == b"\x00\x00\x01\x00"  # an ICO header
