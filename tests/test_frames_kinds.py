"""The frame sources beside `open_source`: in-memory images, a frame limit, a damaged video's
end, and a video's recording time."""

from __future__ import annotations

import os

import cv2
import numpy as np

from app.core.frames.base import Frame, ImageIteratorSource, SourceEvent, limit_frames
from app.core.frames.files import VideoFileSource, recording_time_guess


def write_video(path, n=20, size=(64, 48), fps=10):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size, False)
    rng = np.random.default_rng(1)
    for _ in range(n):
        writer.write((rng.random((size[1], size[0])) * 255).astype(np.uint8))
    writer.release()
    return path


def test_images_in_memory_become_frames_at_the_nominal_rate():
    images = [np.full((48, 64, 3), i, np.uint8) for i in range(4)]  # colour becomes grey
    with ImageIteratorSource(images, fps=8.0) as src:
        assert src.size == (64, 48)
        frames = list(src.frames())
    assert [f.index for f in frames] == [0, 1, 2, 3]
    assert [f.time_s for f in frames] == [0.0, 0.125, 0.25, 0.375]
    assert frames[2].image.shape == (48, 64) and frames[2].image[0, 0] == 2


def test_a_frame_limit_ends_the_source_and_closes_the_inner_one():
    inner = ImageIteratorSource(np.zeros((10, 48, 64), np.uint8))
    src = limit_frames(inner, 3)
    assert src.frame_count == 3 and limit_frames(inner, None) is inner
    assert len(list(src.frames())) == 3
    src.close()
    assert inner.closed


def test_a_cut_off_video_ends_with_an_event_naming_the_frame(tmp_path):
    full = write_video(tmp_path / "full.avi", n=40)
    data = full.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    items = []
    with VideoFileSource(cut) as src:
        while (item := src.read()) is not None:
            items.append(item)
    frames = [i for i in items if isinstance(i, Frame)]
    events = [i for i in items if isinstance(i, SourceEvent)]
    assert 5 < len(frames) < 40
    assert len(events) == 1 and events[0].kind == "ended"
    assert f"frame {len(frames)}" in events[0].message and "truncated" in events[0].message


def test_the_recording_time_is_the_file_time_minus_its_length(tmp_path):
    video = write_video(tmp_path / "clip.avi", n=25, fps=5)  # 5 s
    os.utime(video, (1_750_000_000, 1_750_000_000))
    assert recording_time_guess(video) == 1_750_000_000 - 5
    assert recording_time_guess(tmp_path / "missing.avi") is None
    (tmp_path / "junk.avi").write_bytes(b"nothing")
    assert recording_time_guess(tmp_path / "junk.avi") is None
