"""The motion gate: standing still, implausible steps, and the velocity smoothing of vibration.

* **Standstill**: when the ground's common image flow is below a twentieth of a pixel and the
  measured shift is a few millimetres, the roller stands: the step snaps to zero (standing
  still adds no drift). Under vibration the raw image flow shakes and the de-jittered shift
  decides alone, and a roller does not stop within one frame: a single near-zero step while it
  was moving is a noisy measurement, not a stop.
* **Implausible steps**: a step faster or a turn sharper than any roller is held (a sudden
  jump, a bumped camera): no turn, and the roller keeps its recent speed while vibrating (zero
  otherwise: there the recent steps are exact and a jump is more likely a bumped camera).
* **Smoothing**: vibration leaves a few millimetres of noise in each frame's shift that cancel
  in the position but lengthen the path; the velocity is smoothed while de-jitter is active.
"""

from __future__ import annotations

import math

import numpy as np

MAX_SPEED_M_S = 6.0  # faster than any roller: a sudden jump
MAX_TURN_DEG_S = 15.0  # a roller steers far slower
STANDSTILL_PX = 0.05  # common image flow of the ground below this = standing still
STANDSTILL_M = 0.004


class MotionGate:
    """Decides per frame whether the measured step is a stop, a jump, or motion."""

    def __init__(self) -> None:
        self.smooth_shift = np.zeros(2)  # the (smoothed) shift of the last frame (m)

    def standstill(self, shift: np.ndarray, flow_px: float, jitter_gain: float, dt: float) -> bool:
        """True when this frame's step (shift, common ground flow) is a roller standing."""
        # under vibration the raw image flow shakes; the de-jittered shift decides alone
        still_flow = flow_px < STANDSTILL_PX or jitter_gain > 0.5
        still_m = STANDSTILL_M * (1.0 + jitter_gain) + 0.02 * dt
        # A roller does not stop within one frame: under vibration, a single near-zero
        # step while it was moving is a noisy measurement (smoothed below), not a stop.
        slowing = jitter_gain == 0 or math.hypot(*self.smooth_shift) < 2.0 * still_m
        return bool(still_flow and math.hypot(*shift) < still_m and slowing)

    def implausible(self, shift: np.ndarray, dh: float, dt: float) -> bool:
        """A step faster, or a turn sharper, than any roller."""
        speed = math.hypot(*shift) / dt
        return speed > MAX_SPEED_M_S or abs(math.degrees(dh)) / dt > MAX_TURN_DEG_S

    def held_shift(self, jitter_gain: float) -> np.ndarray:
        """The shift a held frame moves by: the recent speed while vibrating, else none."""
        return self.smooth_shift.copy() if jitter_gain > 0 else np.zeros(2)

    def smooth(
        self, shift: np.ndarray, standstill: bool, jitter_gain: float, smoothing: float
    ) -> np.ndarray:
        """The shift to apply: smoothed while de-jitter is active (factor `smoothing`)."""
        if jitter_gain > 0:
            beta = 1.0 - jitter_gain * (1.0 - smoothing)
            self.smooth_shift = (1.0 - beta) * self.smooth_shift + beta * np.asarray(shift)
            if standstill:
                self.smooth_shift = np.zeros(2)
            return self.smooth_shift
        self.smooth_shift = np.asarray(shift, np.float64)
        return shift
