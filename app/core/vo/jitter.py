"""Vibration: the camera's pitch and roll jitter on its mount, relative to the set-up.

Each frame gives the change since the last one: the distant (sky) features' common elevation
change, and the ground features' fit of `odometry.ground_jitter` (a shape across the image that
forward motion does not have). The two are weighted by their standard errors and summed, leaking
back to zero because the mount vibrates about its rest position (the set-up the homography was
made in), which also keeps measurement noise from building up. Where the mat edges meet (their
vanishing point) measures the pitch itself and pins the level (`fix_pitch`, a Kalman update).

Compensation switches on only when the frame-to-frame changes are clearly larger than the
measurement's own noise: driving towards distant features also lifts them a little, and on a
steady camera that bias would be all the "correction" did. Each frame pair is then projected
with the measured change alone (`prev_pitch` / `pitch`): the leak moves the level between
frames, where it would read as a step of the roller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.core.vo.features import Preset
from app.core.vo.geometry import ViewGeometry
from app.core.vo.heading import SkyRotation
from app.core.vo.odometry import ground_jitter
from app.core.vo.robust import median

# The ground fit's standard error comes from its residuals, which miss the errors the points
# share (measured on the simulator: the real error is 1.4-2.2 times larger); scaled so that
# the sky and the vanishing point get their fair weight against it.
GROUND_JITTER_SIGMA_SCALE = 2.0
RECENT_CHANGES = 31  # two seconds at 15 frames/s: the window of the vibration's RMS
FLOOR_RAD = math.radians(0.003)  # a fit of a few points can look too good


def inverse_variance_mean(estimates: list[tuple[float, float]]) -> float:
    """The inverse-variance weighted mean of (value, sigma) pairs; NaN for none."""
    if not estimates:
        return float("nan")
    w = [1.0 / (s * s) for _, s in estimates]
    return sum(v * wi for (v, _), wi in zip(estimates, w, strict=True)) / sum(w)


@dataclass(frozen=True)
class JitterSnapshot:
    """The estimator's sums and level at one moment (a keyframe), to measure changes since."""

    pitch_sum: float
    pitch_sum_var: float
    pitch: float
    pitch_var: float  # the level's variance as applied (times the gain squared)
    roll_sum: float


class JitterEstimator:
    """Tracks the camera's pitch / roll jitter; `update` once per frame with good features."""

    def __init__(self, geometry: ViewGeometry, px_angle_rad: float):
        self.geometry = geometry
        self.px_angle = px_angle_rad  # one LK pixel of angle: the precision of one sample
        self.pitch = 0.0  # the applied level (rad), relative to the set-up
        self.roll = 0.0
        self.prev_pitch = 0.0  # the level the previous frame of this pair is projected with
        self.prev_roll = 0.0
        self.gain = 0.0  # 1 while compensating, 0 on a steady camera
        self.sigma = 0.0  # standard error of the last measured pitch change (rad)
        self.pitch_var = 0.0  # variance of the pitch level (rad^2)
        self.pitch_sum_var = 0.0  # variance gathered by the summed changes
        self.pitch_acc = 0.0  # the leaking level before the gain
        self.roll_acc = 0.0
        # the measured changes alone, summed without the leak (keyframe <-> now steps)
        self.pitch_sum = 0.0
        self.roll_sum = 0.0
        self._recent: list[float] = []
        self._ms = 0.0

    @property
    def active(self) -> bool:
        return self.gain > 0

    def homographies(self) -> tuple[np.ndarray, np.ndarray]:
        """Ground homographies of the previous and the current frame of this pair."""
        geo = self.geometry
        return (
            geo.jitter_homography(self.prev_pitch, self.prev_roll),
            geo.jitter_homography(self.pitch, self.roll),
        )

    def current_homography(self) -> np.ndarray:
        return self.geometry.jitter_homography(self.pitch, self.roll)

    def update(
        self,
        rot_sky: SkyRotation | None,
        u0: np.ndarray | None,
        u1: np.ndarray | None,
        preset: Preset,
    ) -> None:
        """One frame's change: from the sky's rotation fit and the ground pairs (undistorted
        px of the previous / current frame; None when the ground has too few)."""
        est_p, est_r = self._measure(rot_sky, u0, u1)
        dpitch = inverse_variance_mean(est_p)
        droll = inverse_variance_mean(est_r)
        self.sigma = 1.0 / math.sqrt(sum(1.0 / (sg * sg) for _, sg in est_p)) if est_p else 0.0
        leak = preset.jitter_leak
        if not math.isfinite(dpitch):
            self.pitch *= leak
            self.roll *= leak
            self.prev_pitch, self.prev_roll = self.pitch, self.roll
            return
        self._accumulate(dpitch, droll, leak)
        self._switch(math.radians(preset.vibration_threshold_deg))
        self.pitch = self.gain * self.pitch_acc
        self.roll = self.gain * self.roll_acc
        # This frame's pair is projected with the measured change alone: the leak and the
        # fade move the level between frames, where they would read as a step of the roller.
        step_p = self.gain * dpitch
        step_r = self.gain * droll if math.isfinite(droll) else 0.0
        self.prev_pitch, self.prev_roll = self.pitch - step_p, self.roll - step_r
        self.pitch_sum += step_p
        self.roll_sum += step_r
        self.pitch_sum_var += (self.gain * self.sigma) ** 2

    def _measure(
        self, rot_sky: SkyRotation | None, u0: np.ndarray | None, u1: np.ndarray | None
    ) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
        """(value, sigma) estimates of the pitch and the roll change: sky and ground measure
        the change independently, each with its own standard error (floored)."""
        est_p: list[tuple[float, float]] = []
        est_r: list[tuple[float, float]] = []
        # Six sky features at least: a handful gave a better pitch by day (distant trees),
        # and a worse one at night (lamps close by, whose parallax is not learnt), than the
        # ground's and the mat edges'.
        if rot_sky is not None and rot_sky.n >= 6 and math.isfinite(rot_sky.dpitch_rad):
            f_sky = max(FLOOR_RAD, self.px_angle / math.sqrt(rot_sky.n))
            sp = rot_sky.sigma_pitch_rad if math.isfinite(rot_sky.sigma_pitch_rad) else 1e-3
            est_p.append((rot_sky.dpitch_rad, max(sp, f_sky)))
            if math.isfinite(rot_sky.droll_rad) and math.isfinite(rot_sky.sigma_roll_rad):
                est_r.append((rot_sky.droll_rad, max(rot_sky.sigma_roll_rad, f_sky)))
        # (on a steady camera the sky alone is enough to notice vibration starting)
        if u0 is not None and u1 is not None and len(u0) >= 10 and (self.gain > 0 or not est_p):
            az0, el0 = self.geometry.azimuth_elevation(u0)
            az1, el1 = self.geometry.azimuth_elevation(u1)
            gp, gr, sgp, sgr = ground_jitter(az0, el0, az1, el1, self.geometry.cos_tilt)
            if math.isfinite(gp) and math.isfinite(sgp):
                est_p.append((gp, max(sgp * GROUND_JITTER_SIGMA_SCALE, FLOOR_RAD)))
            if math.isfinite(gr) and math.isfinite(sgr):
                est_r.append((gr, max(sgr, FLOOR_RAD)))
        return est_p, est_r

    def _accumulate(self, dpitch: float, droll: float, leak: float) -> None:
        # How strongly the camera shakes: a robust RMS of the last two seconds' changes
        # (1.48 x their median size), so that a passing car or worker, which throws a few
        # frames' estimates, does not switch the compensation on; known within a few frames.
        self._recent.append(abs(dpitch))
        if len(self._recent) > RECENT_CHANGES:
            self._recent.pop(0)
        self._ms = (1.4826 * median(np.array(self._recent))) ** 2
        self.pitch_acc = leak * (self.pitch_acc + dpitch)
        # the level's error: the leak's pull, the change's own error, and the part of the true
        # jitter the pull takes away
        sig_dp = self.sigma
        self.pitch_var = (
            leak * leak * self.pitch_var
            + sig_dp * sig_dp
            + (1.0 - leak) ** 2 * self.pitch_acc * self.pitch_acc
        )
        self.roll_acc = (
            leak * (self.roll_acc + droll) if math.isfinite(droll) else leak * self.roll_acc
        )

    def _switch(self, threshold: float) -> None:
        # On at once (the pair of frames is always projected with the same level, so
        # switching does not read as motion; a fade would leave the first shaken frames
        # uncorrected), off below 70 % of the threshold (no flapping around it).
        rms = math.sqrt(self._ms)
        if rms > threshold:
            self.gain = 1.0
        elif rms < 0.7 * threshold:
            self.gain = 0.0

    def fix_pitch(self, pitch: float, sigma: float) -> None:
        """An absolute measurement of the pitch (the mat edges' vanishing point) corrects the
        level: a Kalman update, skipped when it disagrees beyond 4 standard errors."""
        var_z = sigma * sigma
        innov = pitch - self.pitch_acc
        if innov * innov > 16.0 * (self.pitch_var + var_z):
            return
        k = self.pitch_var / (self.pitch_var + var_z)
        self.pitch_acc += k * innov
        self.pitch_var *= 1.0 - k
        self.pitch = self.gain * self.pitch_acc

    # ------------------------------------------------------------------ keyframes
    def snapshot(self) -> JitterSnapshot:
        return JitterSnapshot(
            pitch_sum=self.pitch_sum,
            pitch_sum_var=self.pitch_sum_var,
            pitch=self.pitch,
            pitch_var=self.pitch_var * self.gain**2,
            roll_sum=self.roll_sum,
        )

    def level_at(self, snap: JitterSnapshot) -> tuple[float, float]:
        """(pitch, roll) of a snapshot's frame seen at today's level minus the changes since.

        The pitch change since then: the sum of the frames' changes (its error grows with each
        frame) or the difference of the levels (bounded once the mat edges' vanishing point
        pins them), whichever is better, or both weighted."""
        rel = self.pitch_sum - snap.pitch_sum
        v_sum = self.pitch_sum_var - snap.pitch_sum_var
        v_lvl = snap.pitch_var + self.pitch_var * self.gain**2
        if v_sum > 0 and v_lvl > 0:
            rel_lvl = self.pitch - snap.pitch
            rel = (rel / v_sum + rel_lvl / v_lvl) / (1.0 / v_sum + 1.0 / v_lvl)
        return self.pitch - rel, self.roll - (self.roll_sum - snap.roll_sum)
