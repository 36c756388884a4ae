"""The radiometric folder source's read-ahead and the thermal speed check's figures."""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pytest
from thermal_helpers import write_raw16_video

from app.core.errors import SourceError
from app.core.evaluation.bench.thermal import overheads
from app.core.frames.radiometric import RadiometricFolderSource


def _frames(folder, n=12):
    rng = np.random.default_rng(3)
    files = []
    for i in range(n):
        img = (rng.integers(9000, 12000, (24, 32)) + 50 * i).astype(np.uint16)
        path = folder / f"f{i:03d}.png"
        cv2.imwrite(str(path), img)
        files.append(path)
    return files


def _decode_threads() -> int:
    return sum(t.name.startswith("radiometric-decode") for t in threading.enumerate())


def test_read_ahead_gives_the_same_frames_and_stops_with_the_source(tmp_path):
    files = _frames(tmp_path)
    before = _decode_threads()  # sources other tests left to the garbage collector
    plain = RadiometricFolderSource(files, "plain", prefetch=0)
    ahead = RadiometricFolderSource(files, "ahead", prefetch=3)
    a = list(plain.frames())
    b = list(ahead.frames())
    assert len(a) == len(b) == len(files)
    for fa, fb in zip(a, b):
        assert fa.index == fb.index and fa.time_s == fb.time_s
        assert np.array_equal(fa.raw, fb.raw) and np.array_equal(fa.image, fb.image)
    ahead.close()
    assert _decode_threads() <= before


def test_read_ahead_reports_a_damaged_frame_when_it_is_due(tmp_path):
    files = _frames(tmp_path, 6)
    files[4].write_bytes(b"not a png")
    before = _decode_threads()
    src = RadiometricFolderSource(files, "damaged", prefetch=3)
    got = []
    with pytest.raises(SourceError, match="f004.png"):
        for f in src.frames():
            got.append(f.index)
    assert got == [0, 1, 2, 3]  # every frame before the damaged one arrived
    src.close()
    assert _decode_threads() <= before


def test_overheads_from_hand_numbers():
    cpu = {
        "8bit": 2.0,
        "8bit_thermal_view": 2.5,
        "16bit_plain": 4.0,
        "16bit_thermal": 4.4,
        "16bit_thermal_tiff": 3.0,
    }
    decode = {k: {"cpu_ms": v} for k, v in {"png16": 1.2, "view8": 0.2}.items()}
    o = overheads(cpu, decode)
    assert o["thermal_work"] == 10.0
    assert o["16bit_thermal_vs_8bit"] == 120.0
    assert o["16bit_thermal_vs_8bit_thermal_view"] == 76.0
    # decode aside: (4.4 - 1.2) vs (2.5 - 0.2) = 3.2 vs 2.3
    assert o["16bit_thermal_vs_8bit_thermal_view_decode_aside"] == pytest.approx(39.1)
    assert o["16bit_tiff_thermal_vs_8bit_thermal_view"] == 20.0
    assert "16bit_png_stored_thermal_vs_8bit_thermal_view" not in o  # not measured


def test_a_raw_16bit_video_is_read_ahead_alike(tmp_path):
    from app.core.frames.radiometric import RadiometricVideoSource

    path = tmp_path / "raw16.mkv"
    frames = write_raw16_video(path, 32, 24, scale=5, step=700, count=8)
    before = _decode_threads()
    plain = [f.raw for f in RadiometricVideoSource(str(path), prefetch=0).frames()]
    src = RadiometricVideoSource(str(path), prefetch=3)
    ahead = [f.raw for f in src.frames()]
    assert len(plain) == len(ahead) == 8
    assert all(
        np.array_equal(a, b) and np.array_equal(a, f) for a, b, f in zip(plain, ahead, frames)
    )
    assert src.read() is None  # still the end
    src.close()
    assert _decode_threads() <= before


def test_a_simulator_folder_with_16bit_frames_is_recognised(tmp_path):
    """A scene folder's own images are 8-bit (truth maps); its frames16/ makes it 16-bit, so
    tracking it without a calibration is worth the warning."""
    from app.core.frames.radiometric import looks_16bit

    scene = tmp_path / "scene"
    scene.mkdir()
    cv2.imwrite(str(scene / "truth_passmap.png"), np.zeros((8, 8), np.uint8))
    assert not looks_16bit(scene)
    (scene / "frames16").mkdir()
    _frames(scene / "frames16", n=2)
    assert looks_16bit(scene)
    assert looks_16bit(scene / "frames16")
    plain = tmp_path / "plain"
    plain.mkdir()
    cv2.imwrite(str(plain / "a.png"), np.zeros((8, 8), np.uint8))
    assert not looks_16bit(plain)


class _Raw16Camera:
    """A scripted radiometric camera: 16-bit frames (or 8-bit ones), unplugged on request."""

    def __init__(self, depth=np.uint16):
        self.lock = threading.Lock()
        self.connected = True
        self.depth = depth
        self.count = 0
        self.opens = 0

    def factory(self, index, api):
        feed = self

        class Cap:
            released = False

            def isOpened(self):  # noqa: N802 - OpenCV's name
                return feed.connected and not self.released

            def read(self):
                time.sleep(0.002)
                with feed.lock:
                    if not feed.connected or self.released:
                        return False, None
                    feed.count += 1
                    level = 9000 + feed.count if feed.depth == np.uint16 else 100
                    return True, np.full((24, 32), level, feed.depth)

            def get(self, prop):
                return 15.0 if prop == cv2.CAP_PROP_FPS else 0.0

            def set(self, prop, value):
                return True

            def release(self):
                self.released = True

        with self.lock:
            self.opens += 1
        return Cap()


def _next(src, kind, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        item = src.read(timeout_s=0.1)
        if kind == "frame" and hasattr(item, "raw"):
            return item
        if getattr(item, "kind", None) == kind:
            return item
    raise AssertionError(f"no {kind} within {timeout} s")


def test_a_radiometric_camera_that_disconnects_reconnects_and_keeps_its_counts():
    from app.core.frames.radiometric import RadiometricCameraSource

    cam = _Raw16Camera()
    src = RadiometricCameraSource(0, capture_factory=cam.factory, reconnect_delays_s=(0.02,))
    try:
        first = _next(src, "frame")
        assert first.raw.dtype == np.uint16 and first.image.dtype == np.uint8
        with cam.lock:
            cam.connected = False
        lost = _next(src, "lost")
        assert "Camera 0" in lost.message and "reconnect" in lost.message
        with cam.lock:
            cam.connected = True
        assert _next(src, "reconnected") is not None
        again = _next(src, "frame")
        assert again.index > first.index and int(again.raw[0, 0]) > int(first.raw[0, 0])
        assert cam.opens >= 2
    finally:
        src.close()


def test_a_camera_that_gives_8bit_video_is_refused_as_radiometric():
    from app.core.frames.radiometric import NotRadiometricError, RadiometricCameraSource

    cam = _Raw16Camera(depth=np.uint8)
    with pytest.raises(NotRadiometricError, match="8-bit"):
        RadiometricCameraSource(0, capture_factory=cam.factory)
