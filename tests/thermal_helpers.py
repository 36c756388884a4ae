"""Shared by the thermal tests: a raw 16-bit video (FFV1), as a radiometric camera records."""

from __future__ import annotations

import cv2
import numpy as np
import pytest


def write_raw16_video(
    path, width: int, height: int, scale: int, step: int, count: int
) -> list[np.ndarray]:
    """`count` 16-bit frames (a ramp of `scale` counts per pixel, `step` counts brighter each
    frame) written losslessly as FFV1 to path; the frames. Skips the test where this OpenCV
    build cannot write them."""
    w = cv2.VideoWriter(
        str(path),
        cv2.CAP_FFMPEG,
        cv2.VideoWriter.fourcc(*"FFV1"),
        15,
        (width, height),
        [cv2.VIDEOWRITER_PROP_DEPTH, cv2.CV_16U, cv2.VIDEOWRITER_PROP_IS_COLOR, 0],
    )
    if not w.isOpened():
        pytest.skip("this OpenCV build cannot write 16-bit FFV1")
    ramp = np.arange(width * height).reshape(height, width)
    frames = [(ramp * scale + step * i).astype(np.uint16) for i in range(count)]
    for f in frames:
        w.write(f)
    w.release()
    return frames
