"""Frame sources: video files, image folders and patterns, cameras (with a scripted fake)."""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pytest

from app.core.errors import SourceError
from app.core.frames.sources import (
    CameraSource,
    Frame,
    ImageSequenceSource,
    SourceEvent,
    VideoFileSource,
    camera_apis,
    natural_key,
    open_source,
    to_grey_u8,
)


def numbered_image(i: int, w: int = 64, h: int = 48) -> np.ndarray:
    """A grey image whose mean brightness encodes i (survives lossy compression)."""
    return np.full((h, w), 10 + 8 * i, np.uint8)


def write_video(path, n=12, fps=15.0, size=(64, 48), colour=False):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size, colour)
    assert writer.isOpened()
    for i in range(n):
        img = numbered_image(i, *size)
        writer.write(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if colour else img)
    writer.release()
    return path


# ----------------------------------------------------------------- video files
def test_video_round_trip_frames_times_and_grey(tmp_path):
    path = write_video(tmp_path / "clip.avi", n=12, fps=15.0, colour=True)
    with open_source(path) as src:
        assert isinstance(src, VideoFileSource)
        assert src.fps == pytest.approx(15.0)
        assert src.size == (64, 48)
        assert src.frame_count == 12
        assert not src.is_live
        frames = list(src.frames())
    assert [f.index for f in frames] == list(range(12))
    assert np.allclose([f.time_s for f in frames], np.arange(12) / 15.0, atol=1e-6)
    for i, f in enumerate(frames):
        assert f.image.dtype == np.uint8 and f.image.shape == (48, 64)
        assert abs(float(f.image.mean()) - (10 + 8 * i)) < 3


def test_mjpg_packets_decode_like_the_ordinary_path(tmp_path):
    path = tmp_path / "noise.avi"
    rng = np.random.default_rng(3)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, (80, 60), False)
    for _ in range(6):
        writer.write(cv2.GaussianBlur(rng.integers(0, 255, (60, 80), dtype=np.uint8), (5, 5), 1))
    writer.release()
    fast = VideoFileSource(path)
    slow = VideoFileSource(path, backend="any")
    assert fast.packets and not slow.packets
    a, b = list(fast.frames()), list(slow.frames())
    fast.close()
    slow.close()
    assert len(a) == len(b) == 6
    for fa, fb in zip(a, b):
        assert fa.index == fb.index and fa.time_s == pytest.approx(fb.time_s)
        assert cv2.norm(fa.image, fb.image, cv2.NORM_INF) <= 2


def test_video_fps_override_sets_timestamps(tmp_path):
    path = write_video(tmp_path / "clip.avi", n=5, fps=15.0)
    with open_source(str(path), fps=30.0) as src:
        times = [f.time_s for f in src.frames()]
    assert np.allclose(times, np.arange(5) / 30.0)


def test_bad_video_names_file_and_formats(tmp_path):
    bad = tmp_path / "broken.avi"
    bad.write_bytes(b"this is not a video at all" * 20)
    with pytest.raises(SourceError) as info:
        open_source(bad)
    msg = str(info.value)
    assert "broken.avi" in msg and "mp4" in msg and "png" in msg


def test_missing_source_is_clear(tmp_path):
    with pytest.raises(SourceError, match="does not exist"):
        open_source(tmp_path / "nothing.mp4")


def test_single_image_is_refused_with_hint(tmp_path):
    img = tmp_path / "one.png"
    cv2.imwrite(str(img), numbered_image(1))
    with pytest.raises(SourceError, match="single image"):
        open_source(img)


def test_folder_with_one_video_opens_it(tmp_path):
    write_video(tmp_path / "video.avi", n=4)
    (tmp_path / "setup.json").write_text("{}")
    with open_source(tmp_path) as src:
        assert isinstance(src, VideoFileSource)
        assert len(list(src.frames())) == 4


# ----------------------------------------------------------------- image folders
def write_images(folder, names, size=(64, 48)):
    folder.mkdir(parents=True, exist_ok=True)
    for i, name in enumerate(names):
        cv2.imwrite(str(folder / name), numbered_image(i, *size))


def test_folder_sorted_naturally_with_nominal_fps(tmp_path):
    names = [f"frame{i}.png" for i in (0, 1, 2, 9, 10, 11)]
    write_images(tmp_path / "seq", names)
    (tmp_path / "seq" / "notes.txt").write_text("ignored")
    with open_source(tmp_path / "seq", fps=10.0) as src:
        assert isinstance(src, ImageSequenceSource)
        assert [p.name for p in src.files] == names  # frame2 < frame9 < frame10
        frames = list(src.frames())
    assert [f.index for f in frames] == list(range(6))
    assert np.allclose([f.time_s for f in frames], np.arange(6) / 10.0)
    means = [float(f.image.mean()) for f in frames]
    assert means == sorted(means)  # order preserved: brightness was written increasing


def test_glob_pattern(tmp_path):
    write_images(tmp_path, ["a_1.png", "a_2.png", "b_1.png", "a_10.png"])
    with open_source(str(tmp_path / "a_*.png")) as src:
        assert [p.name for p in src.files] == ["a_1.png", "a_2.png", "a_10.png"]
        assert src.fps == 15.0
        assert len(list(src.frames())) == 3


def test_empty_pattern_and_folder(tmp_path):
    with pytest.raises(SourceError, match="No images match"):
        open_source(str(tmp_path / "*.png"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(SourceError, match="holds no images"):
        open_source(tmp_path / "empty")


def test_unreadable_image_is_named(tmp_path):
    write_images(tmp_path, ["f1.png", "f2.png"])
    (tmp_path / "f3.png").write_bytes(b"garbage")
    with open_source(tmp_path) as src:
        assert isinstance(src.read(), Frame)
        assert isinstance(src.read(), Frame)
        with pytest.raises(SourceError, match="f3.png"):
            src.read()


def test_mixed_sizes_refused(tmp_path):
    write_images(tmp_path, ["f1.png", "f2.png"])
    cv2.imwrite(str(tmp_path / "f3.png"), np.zeros((40, 50), np.uint8))
    with open_source(tmp_path) as src:
        src.read()
        src.read()
        with pytest.raises(SourceError) as info:
            src.read()
    msg = str(info.value)
    assert "f3.png" in msg and "50x40" in msg and "64x48" in msg


def test_natural_key_and_grey_conversion():
    assert sorted(["f10", "f2", "f1"], key=natural_key) == ["f1", "f2", "f10"]
    bgr = np.zeros((4, 5, 3), np.uint8)
    bgr[..., 2] = 255  # pure red
    grey = to_grey_u8(bgr)
    assert grey.shape == (4, 5) and grey.dtype == np.uint8 and int(grey[0, 0]) == 76
    wide = np.array([[1000, 2000], [3000, 5000]], np.uint16)
    g16 = to_grey_u8(wide)
    assert g16.dtype == np.uint8 and g16.min() == 0 and g16.max() == 255


# ----------------------------------------------------------------- cameras (fake capture)
class FakeCapture:
    """A scripted device: frames from a shared feed; `fail_reads` makes reads fail."""

    def __init__(self, feed, opened=True):
        self.feed = feed
        self.opened = opened
        self.released = False

    def isOpened(self):  # noqa: N802
        return self.opened and not self.released

    def read(self):
        return self.feed.next_read()

    def get(self, prop):
        return 15.0 if prop == cv2.CAP_PROP_FPS else 0.0

    def set(self, prop, value):
        return True

    def release(self):
        self.released = True


class FakeFeed:
    """State of the fake device, controlled by the test."""

    def __init__(self):
        self.lock = threading.Lock()
        self.connected = True
        self.silent = False
        self.counter = 0
        self.opens = 0

    def next_read(self):
        time.sleep(0.002)
        with self.lock:
            if not self.connected:
                return False, None
            if self.silent:
                pass
            else:
                self.counter += 1
                return True, numbered_image(self.counter % 20)
        time.sleep(0.02)  # a silent device blocks in read() without failing
        return self.next_read()

    def factory(self, index, api):
        with self.lock:
            self.opens += 1
            return FakeCapture(self, opened=self.connected)


def read_until(src, predicate, timeout=5.0):
    """Read items until one satisfies predicate; returns (items read, the matching one)."""
    seen = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        item = src.read(timeout_s=0.1)
        if item is None:
            break
        seen.append(item)
        if predicate(item):
            return seen, item
    raise AssertionError(f"condition not met; saw {[getattr(i, 'kind', 'frame') for i in seen]}")


def test_camera_lost_then_reconnected_frames_continue():
    feed = FakeFeed()
    src = open_source(
        "0",
        capture_factory=feed.factory,
        reconnect_delays_s=(0.02, 0.05),
        stall_timeout_s=10.0,
    )
    try:
        assert isinstance(src, CameraSource) and src.is_live and src.fps == 15.0
        before, _ = read_until(src, lambda i: isinstance(i, Frame) and i.index >= 3)
        with feed.lock:
            feed.connected = False
        seen, lost = read_until(src, lambda i: isinstance(i, SourceEvent) and i.kind != "idle")
        assert lost.kind == "lost" and "Camera 0" in lost.message
        last_index = max(i.index for i in before + seen if isinstance(i, Frame))
        time.sleep(0.2)  # several failed reconnect attempts
        with feed.lock:
            feed.connected = True
        seen, back = read_until(src, lambda i: isinstance(i, SourceEvent) and i.kind != "idle")
        assert back.kind == "reconnected"
        _, frame = read_until(src, lambda i: isinstance(i, Frame))
        assert frame.index == last_index + 1  # the index keeps counting
        kinds = [i.kind for i in seen if isinstance(i, SourceEvent) and i.kind != "idle"]
        assert kinds.count("lost") == 0  # "lost" reported once only
        assert feed.opens >= 3  # first open plus at least one failed attempt and the success
        times = [f.time_s for f in before if isinstance(f, Frame)]
        assert times == sorted(times) and times[0] == 0.0
    finally:
        src.close()
    assert not src.grabbing


def test_camera_stall_reported_once_then_frames_resume():
    feed = FakeFeed()
    src = CameraSource(0, capture_factory=feed.factory, stall_timeout_s=0.2)
    try:
        read_until(src, lambda i: isinstance(i, Frame))
        with feed.lock:
            feed.silent = True
        seen, stalled = read_until(src, lambda i: isinstance(i, SourceEvent) and i.kind != "idle")
        assert stalled.kind == "stalled" and "0.2 s" in stalled.message
        time.sleep(0.3)
        assert src.read(timeout_s=0.1).kind == "idle"  # not reported twice
        with feed.lock:
            feed.silent = False
        read_until(src, lambda i: isinstance(i, Frame))
    finally:
        src.close()


def test_camera_keeps_only_latest_frame():
    feed = FakeFeed()
    src = CameraSource(0, capture_factory=feed.factory)
    try:
        read_until(src, lambda i: isinstance(i, Frame))
        time.sleep(0.15)  # the consumer is busy; the grabber keeps reading
        with feed.lock:
            frame = src.read()
            newest = feed.counter
        assert isinstance(frame, Frame)
        assert src.dropped_frames > 5
        # the frame delivered is the newest one the device gave, not the one queued first
        delivered = round((float(frame.image.mean()) - 10) / 8)
        assert (newest - delivered) % 20 <= 1
    finally:
        src.close()


def test_camera_that_never_opens_is_clear():
    feed = FakeFeed()
    feed.connected = False
    with pytest.raises(SourceError) as info:
        CameraSource(3, capture_factory=feed.factory)
    assert "Camera 3" in str(info.value) and "backend" in str(info.value)


def test_camera_give_up_ends_source():
    feed = FakeFeed()
    src = CameraSource(
        0, capture_factory=feed.factory, reconnect_delays_s=(0.02,), give_up_after_s=0.1
    )
    try:
        read_until(src, lambda i: isinstance(i, Frame))
        with feed.lock:
            feed.connected = False
        kinds = []
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            item = src.read(timeout_s=0.1)
            if item is None:
                break
            if isinstance(item, SourceEvent) and item.kind != "idle":
                kinds.append(item.kind)
        assert kinds == ["lost", "ended"]
    finally:
        src.close()


def test_camera_backends():
    assert camera_apis("dshow") == (cv2.CAP_DSHOW,)
    assert camera_apis("msmf") == (cv2.CAP_MSMF,)
    assert camera_apis("v4l2") == (cv2.CAP_V4L2,)
    assert camera_apis("any") == (cv2.CAP_ANY,)
    assert cv2.CAP_ANY in camera_apis("auto")
    with pytest.raises(SourceError, match="Unknown camera backend"):
        camera_apis("gopro")


def test_camera_lost_longer_than_stall_timeout_reports_lost_not_stalled():
    feed = FakeFeed()
    src = CameraSource(
        0, capture_factory=feed.factory, stall_timeout_s=0.1, reconnect_delays_s=(0.05,)
    )
    try:
        read_until(src, lambda i: isinstance(i, Frame))
        with feed.lock:
            feed.connected = False
        read_until(src, lambda i: getattr(i, "kind", "") == "lost")
        kinds = []
        deadline = time.monotonic() + 0.4
        while time.monotonic() < deadline:
            item = src.read(timeout_s=0.05)
            kinds.append(getattr(item, "kind", "frame"))
        with feed.lock:
            feed.connected = True
        seen, _ = read_until(src, lambda i: getattr(i, "kind", "") == "reconnected")
        kinds += [getattr(i, "kind", "frame") for i in seen]
        assert "stalled" not in kinds and "frame" not in kinds[:-1]
    finally:
        src.close()


def test_demo_opens_the_cached_demo_video(tmp_path, monkeypatch):
    from app.core.frames import demo

    write_video(tmp_path / "video.avi", n=6)
    calls = []

    def fake_demo_job(progress=None, should_stop=None):
        calls.append(progress)
        return tmp_path

    monkeypatch.setattr(demo, "demo_job", fake_demo_job)
    with demo.open_demo() as src:
        assert src.description == "demo" and src.frame_count == 6
        assert len(list(src.frames())) == 6
    (tmp_path / "video.avi").unlink()
    with pytest.raises(SourceError, match="no video.avi"):
        demo.open_demo()
    with pytest.raises(SourceError, match="only apply to a camera"):
        open_source(str(tmp_path), stall_timeout_s=1.0)
    # "demo" is not a spec of the sources: the job set-up resolves it
    with pytest.raises(SourceError, match="does not exist"):
        open_source("demo")


def test_open_camera_capture_tries_the_backend_and_reports_a_missing_camera():
    from app.core.frames.sources import camera_apis, open_camera_capture

    assert camera_apis("dshow") == (cv2.CAP_DSHOW,)
    assert len(camera_apis("auto")) >= 2  # a platform backend first, then OpenCV's choice
    cap = open_camera_capture(97, "any")
    assert not cap.isOpened()
