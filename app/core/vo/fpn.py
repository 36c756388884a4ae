"""Fixed-pattern noise of an uncooled infrared sensor, learnt while driving and removed.

Microbolometer cameras add a pattern that is fixed to the sensor: per-pixel offsets and column
stripes. It does not move with the scene, so Lucas-Kanade on weakly textured road (the hot mat
is thermally smooth) is pulled towards zero motion: on the simulator it made distances 4-10 %
short. While the roller moves, the road texture slides through the image and averages out in a
running mean of each frame's high-pass (frame minus its blur), leaving the fixed pattern. The
mean is clipped per frame (a mat edge that stays in place while driving straight must not be
learnt as "pattern") and only the ground rows are corrected; the sky's distant features hardly
move, so there the scene itself would be learnt.
"""

from __future__ import annotations

import cv2
import numpy as np


class FixedPatternFilter:
    def __init__(self, width: int, height: int, first_row: int, clip: float = 2.5):
        self.row0 = int(np.clip(first_row, 0, height))
        self.shape = (height - self.row0, width)
        self.clip = float(clip)
        self.estimate = np.zeros(self.shape, np.float32)
        self.pixels = np.zeros(self.shape, np.float32)
        self.columns = np.zeros(self.shape[1], np.float32)
        self.frames = 0
        self.min_alpha = 0.005

    def apply(self, grey: np.ndarray) -> np.ndarray:
        """The frame with the learnt pattern removed from the ground rows (uint8)."""
        if self.frames < 30 or self.shape[0] <= 0:
            return grey
        out = grey.copy()
        sub = out[self.row0 :].astype(np.float32)
        sub -= self.estimate
        sub += 0.5
        np.clip(sub, 0, 255, out=sub)
        out[self.row0 :] = sub  # (truncates: with the 0.5 above, rounds to the nearest)
        return out

    def update(self, grey: np.ndarray) -> None:
        """Learn from a frame in which the road moved (call only while driving).

        Column stripes are taken as each column's median high-pass (the slanted mat edges and
        lane lines cross a column in a few rows only, so the median ignores them); the
        per-pixel rest is clipped to a few grey levels, the size of a sensor's pattern."""
        if self.shape[0] <= 0:
            return
        sub = grey[self.row0 :].astype(np.float32)
        hp = sub - cv2.GaussianBlur(sub, (0, 0), 2.0)
        self.frames += 1
        alpha = max(1.0 / self.frames, self.min_alpha)
        # (the upper median: a partial sort, 5x cheaper than np.median; along contiguous rows
        # of the transposed copy, a third faster again)
        k = hp.shape[0] // 2
        col = np.partition(np.ascontiguousarray(hp.T), k, axis=1)[:, k]
        self.columns += alpha * (col - self.columns)
        rest = hp  # (in place from here: the high-pass is not needed again)
        rest -= col[None, :]
        np.clip(rest, -self.clip, self.clip, out=rest)
        rest -= self.pixels
        rest *= alpha
        self.pixels += rest
        self.estimate = self.pixels + self.columns[None, :]
