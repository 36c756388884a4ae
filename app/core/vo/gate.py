"""The motion gate: standing still, implausible steps, and the velocity smoothing of vibration.

* **Standstill**: when the ground's common image flow is below a twentieth of a pixel and the
  measured shift is a few millimetres, the roller stands: the step snaps to zero (standing
  still adds no drift). Under vibration the raw image flow shakes and the de-jittered shift
  decides alone, and a roller does not stop within one frame: a single near-zero step while it
  was moving is a noisy measurement, not a stop.
* **Implausible steps**: a step that breaks the roller profile (`max_speed_mps`,
  `max_turn_rate_dps`) or changes the speed faster than any vehicle can accelerate, and that
  disagrees with the motion before it, is held for one frame (a sudden jump, a bumped camera):
  no turn, and the roller keeps its recent speed (whatever jumped, the image or the
  camera, the vehicle under it did not stop within a frame). The hold
  is decided by the next frame: when that step agrees with the held one, the motion is real
  and sustained, so the held step is taken after all (`Decision.catch_up`) and the motion is
  tracked on, flagged low-confidence while it stays beyond the profile. When the next step
  agrees with the motion before the hold, the held step was a single spike and stays dropped.
  A hold is never a cap: consistent motion is always taken.
* **Smoothing**: vibration leaves a few millimetres of noise in each frame's shift that cancel
  in the position but lengthen the path; the velocity is smoothed while de-jitter is active.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# The roller profile's defaults: far above any roller (3-12 km/h rolling, at most ~25 km/h
# between sections; an articulated roller turns at ~10-20 deg/s), so that they only catch
# what no roller does, and still above a car in town (issue 15: 10 m/s, 30 deg/s turns).
# 15 m/s is also 1 m of travel per frame at 15 frames/s, the most the tracker is built for.
MAX_SPEED_M_S = 15.0
MAX_TURN_DEG_S = 60.0
# No wheeled vehicle changes its speed faster than ~1 g (hard braking); 2 g leaves room for
# the measurement noise of one frame (a few centimetres at 15 frames/s).
MAX_ACCEL_M_S2 = 20.0
# ... and none does so in fact: the bound of the motion a frame's step can have
# (`MotionGate.predicted`), short of the gate's allowance for one frame's noise
VEHICLE_ACCEL_M_S2 = 10.0
AGREE_FRACTION = 0.2  # two steps agree within 20 % of their size, plus the bounds above
AGREE_TURN_DEG_S = 6.0  # ... and turn rates within this much, plus:
# Steering changes the turn rate within a fraction of a second, never within a frame: a car
# swinging into a 30 deg/s turn takes ~0.3 s (100 deg/s^2); 300 deg/s^2 leaves room for the
# abrupt steering of a simulator, and still catches a bumped camera's one-frame swing.
MAX_YAW_ACCEL_DEG_S2 = 300.0
# The measured steps are noisy (under vibration by up to a metre per second from one frame to
# the next): the tolerance grows by this many of the recent step-to-step changes' robust RMS.
NOISE_SIGMAS = 4.0
NOISE_WINDOW = 31
# The camera's step across the vehicle's axis. The vehicle rolls along its axis; what the
# ground shows across it from one frame to the next is mostly the fit's own error (it pairs
# with the rotation's: 0.88 correlation on freeway-day-b, seed 2) and a cab's sway, both back
# and forth (-0.25 correlation from one step to the next). Summed into the path they add
# length: 7 m of sideways zigzag over 104 m read 0.6 % long. The path takes the sideways
# velocity smoothed over LATERAL_TAU_S: the same sideways travel (a camera yawed on its
# mount, a car's lever arm in a turn), without the zigzag.
LATERAL_TAU_S = 0.3
STANDSTILL_PX = 0.05  # common image flow of the ground below this = standing still
STANDSTILL_M = 0.004
STANDSTILL_SETTLED_M = 0.02  # the largest step a settled image may have and still stand


@dataclass(frozen=True)
class Step:
    """One frame's measured motion: shift (m, previous camera frame), turn (rad), time (s)."""

    shift: np.ndarray
    dh: float
    dt: float

    @property
    def speed(self) -> float:
        return math.hypot(float(self.shift[0]), float(self.shift[1])) / self.dt

    @property
    def turn_rate_deg(self) -> float:
        return abs(math.degrees(self.dh)) / self.dt

    @property
    def velocity(self) -> tuple[float, float]:
        return float(self.shift[0]) / self.dt, float(self.shift[1]) / self.dt


def speed_change(a: Step, b: Step) -> float:
    """|velocity a - velocity b| (m/s)."""
    (ax, ay), (bx, by) = a.velocity, b.velocity
    return math.hypot(ax - bx, ay - by)


def agree_speed(a: Step, b: Step, noise_m_s: float = 0.0) -> bool:
    """Two steps whose velocities a vehicle can have one frame after the other, given the
    measurement's own step-to-step noise (m/s)."""
    tol = MAX_ACCEL_M_S2 * max(a.dt, b.dt) + AGREE_FRACTION * max(a.speed, b.speed)
    return speed_change(a, b) <= tol + NOISE_SIGMAS * noise_m_s


def agree_turn(a: Step, b: Step) -> bool:
    """Two steps whose turn rates a vehicle can have one frame after the other."""
    wa, wb = math.degrees(a.dh) / a.dt, math.degrees(b.dh) / b.dt
    tol = MAX_YAW_ACCEL_DEG_S2 * max(a.dt, b.dt) + AGREE_TURN_DEG_S
    return abs(wa - wb) <= tol + AGREE_FRACTION * max(abs(wa), abs(wb))


def agree(a: Step, b: Step, noise_m_s: float = 0.0) -> bool:
    """Two steps that continue each other (speed and turn rate)."""
    return agree_speed(a, b, noise_m_s) and agree_turn(a, b)


def compose(a: Step, b: Step) -> Step:
    """Step a then step b, as one step in a's frame."""
    c, s = math.cos(a.dh), math.sin(a.dh)
    bx, by = float(b.shift[0]), float(b.shift[1])
    shift = np.asarray(a.shift, np.float64) + np.array([c * bx - s * by, s * bx + c * by])
    return Step(shift, a.dh + b.dh, a.dt + b.dt)


@dataclass
class Decision:
    """What the gate makes of a measured step."""

    held: bool = False  # this step is held (the frame moves by the held motion only)
    beyond_profile: bool = False  # taken, but faster or sharper than the roller profile
    # a held step taken after all: its motion minus what the held frame moved by, applied
    # before this frame's step (None: nothing to catch up)
    catch_up: Step | None = None
    dropped_spike: bool = False  # the held step was a single spike and stays dropped


@dataclass
class GateStats:
    """What the gate did over a run (`Tracker.stats`)."""

    held_frames: int = 0
    held_seconds: float = 0.0
    longest_hold_s: float = 0.0
    spikes_dropped: int = 0
    holds_taken: int = 0  # held steps taken after all (the next step agreed)
    beyond_speed_frames: int = 0
    beyond_turn_frames: int = 0
    max_speed_m_s: float = 0.0
    max_turn_rate_deg_s: float = 0.0
    current_hold_s: float = 0.0


class MotionGate:
    """Decides per frame whether the measured step is a stop, a jump, or motion."""

    def __init__(
        self, max_speed_m_s: float = MAX_SPEED_M_S, max_turn_deg_s: float = MAX_TURN_DEG_S
    ) -> None:
        self.max_speed_m_s = float(max_speed_m_s)
        self.max_turn_deg_s = float(max_turn_deg_s)
        self.smooth_shift = np.zeros(2)  # the (smoothed) shift of the last frame (m)
        self.stats = GateStats()
        self._last: Step | None = None  # the last step taken (None: none since a gap)
        self._pending: Step | None = None  # the step held at the last frame
        self._held_applied = np.zeros(2)  # what the held frame moved by instead
        self._changes: list[float] = []  # recent step-to-step speed changes (m/s)
        self.noise_m_s = 0.0  # their robust RMS: the steps' own noise
        self._standing = False  # the last frame was a standstill
        self._lateral_m_s = 0.0  # the smoothed sideways velocity (`smooth_lateral`)

    def standstill(
        self,
        shift: np.ndarray,
        flow_px: float,
        jitter_gain: float,
        dt: float,
        settled: bool = False,
    ) -> bool:
        """True when this frame's step (shift, common ground flow) is a roller standing;
        `settled`: the road has not moved in the image for several frames
        (`FeatureTracker.settled`)."""
        # under vibration the raw image flow shakes; the de-jittered shift decides alone
        still_flow = flow_px < STANDSTILL_PX or jitter_gain > 0.5
        still_m = STANDSTILL_M * (1.0 + jitter_gain) + 0.02 * dt
        # A roller does not stop within one frame: under vibration, a single near-zero
        # step while it was moving is a noisy measurement (smoothed below), not a stop.
        slowing = jitter_gain == 0 or math.hypot(*self.smooth_shift) < 2.0 * still_m
        small = math.hypot(*shift) < still_m
        # Hysteresis: a roller that stands keeps standing until its step itself grows past
        # the threshold. Sensor noise lifts the common flow over STANDSTILL_PX now and then;
        # taken as motion, those millimetre steps add path (and could count a pass on a
        # cell's edge) while nothing moves. A real start passes still_m within a frame or two.
        standing = bool(small and slowing and (still_flow or self._standing))
        if not standing and settled and jitter_gain <= 0.5:
            # the fitted step shakes by several millimetres on a standing roller (the far
            # rows' points, a metre per pixel, move with a tenth of a pixel of noise); taken
            # as motion, that walked the roller back and forth by a centimetre a frame (at a
            # reversal, 0.15 m of path in three seconds)
            standing = math.hypot(*shift) < STANDSTILL_SETTLED_M
        self._standing = standing
        return standing

    def predicted(self, dt: float) -> tuple[np.ndarray, float] | None:
        """(the shift the last step predicts for a frame of `dt`, the most a vehicle's step
        can differ from it: 1 g of acceleration plus the steps' own noise, in metres), or
        None without a last step."""
        last = self._last
        if last is None or last.dt <= 0:
            return None
        shift = np.asarray(last.shift, np.float64) * (dt / last.dt)
        tol = VEHICLE_ACCEL_M_S2 * max(dt, last.dt) + NOISE_SIGMAS * self.noise_m_s
        return shift, tol * dt

    def beyond(self, step: Step, translation: bool = True) -> tuple[bool, bool]:
        """(faster, sharper) than the roller profile allows."""
        fast = translation and step.speed > self.max_speed_m_s
        return bool(fast), bool(step.turn_rate_deg > self.max_turn_deg_s)

    def judge(self, step: Step, jitter_gain: float, translation: bool = True) -> Decision:
        """Take, hold, or take with a catch-up, one measured step (`translation` False: the
        frame measured only a rotation)."""
        if not translation:
            step = self._rotation_only(step)
        fast, sharp = self.beyond(step, translation)
        pending, self._pending = self._pending, None
        if pending is not None:
            if _agree(step, pending, translation, self.noise_m_s):
                # consecutive frames agree: the held motion was real, take it after all
                catch = Step(pending.shift - self._held_applied, pending.dh, pending.dt)
                self.stats.holds_taken += 1
                return self._take(step, fast, sharp, Decision(catch_up=catch))
            self.stats.spikes_dropped += 1
        if not self._suspect(step, translation, fast or sharp):
            return self._take(step, fast, sharp, Decision(dropped_spike=pending is not None))
        # held: no turn, and the roller keeps the speed it had
        self._pending = step
        self._held_applied = self.held_shift(jitter_gain, step.dt)
        st = self.stats
        st.held_frames += 1
        st.held_seconds += step.dt
        st.current_hold_s += step.dt
        st.longest_hold_s = max(st.longest_hold_s, st.current_hold_s)
        return Decision(held=True)

    def _suspect(self, step: Step, translation: bool, beyond: bool) -> bool:
        """A change of speed or turn rate no vehicle makes within a frame (so also a step
        beyond the profile that does not continue the motion before it)."""
        last = self._last
        if last is None:
            return beyond
        if translation and not agree_speed(step, last, self.noise_m_s):
            return True
        return not agree_turn(step, last)

    def _take(self, step: Step, fast: bool, sharp: bool, decision: Decision) -> Decision:
        st = self.stats
        st.current_hold_s = 0.0
        st.beyond_speed_frames += int(fast)
        st.beyond_turn_frames += int(sharp)
        st.max_speed_m_s = max(st.max_speed_m_s, step.speed)
        st.max_turn_rate_deg_s = max(st.max_turn_rate_deg_s, step.turn_rate_deg)
        decision.beyond_profile = fast or sharp
        if self._last is not None and decision.catch_up is None:
            self._changes.append(speed_change(step, self._last))
            if len(self._changes) > NOISE_WINDOW:
                self._changes.pop(0)
            ordered = sorted(self._changes)
            self.noise_m_s = 1.4826 * ordered[len(ordered) // 2]
        self._last = step
        return decision

    def _rotation_only(self, step: Step) -> Step:
        """A rotation-only step with the last known velocity (a frame that measured no
        translation says nothing of the speed: the next one is compared with the last)."""
        last = self._last
        if last is None or last.dt <= 0:
            return step
        return Step(np.asarray(last.shift, np.float64) * (step.dt / last.dt), step.dh, step.dt)

    def settle(self, step: Step | None) -> None:
        """A frame without a judged step: standing (`step`, taken as it is) or nothing
        measured (None: the next step has no motion to be compared with). A held step
        waiting for its next frame is dropped."""
        if self._pending is not None:
            self.stats.spikes_dropped += 1
            self._pending = None
        self.stats.current_hold_s = 0.0
        self._last = step
        if step is None:
            self._lateral_m_s = 0.0

    @property
    def last(self) -> Step | None:
        """The last step taken (None at the start and after a frame without a step)."""
        return self._last

    @property
    def held_applied(self) -> np.ndarray:
        """The shift the held frame moves by (`held_shift` when it was held)."""
        return self._held_applied.copy()

    def report(self, max_speed_mps: float, max_turn_rate_dps: float) -> dict:
        """The gate's part of `Tracker.stats`: holds, motion beyond the profile, warnings."""
        g = self.stats
        warnings: list[str] = []
        if g.beyond_speed_frames:
            warnings.append(
                f"The motion was faster than the roller profile's maximum speed "
                f"({max_speed_mps:g} m/s, {max_speed_mps * 3.6:.0f} km/h) on "
                f"{g.beyond_speed_frames} frames (up to {g.max_speed_m_s:.1f} m/s): tracked "
                "with low confidence. Check the video, or raise the profile's maximum speed."
            )
        if g.beyond_turn_frames:
            warnings.append(
                f"The roller turned faster than the profile's maximum turn rate "
                f"({max_turn_rate_dps:g} deg/s) on {g.beyond_turn_frames} frames (up to "
                f"{g.max_turn_rate_deg_s:.0f} deg/s): tracked with low confidence. Check the "
                "video, or raise the profile's maximum turn rate."
            )
        if g.held_frames - g.holds_taken > 0:
            warnings.append(
                f"{g.held_frames - g.holds_taken} single-frame jump(s) held and dropped (a "
                "bumped camera or a bad frame: the step disagreed with the frames around it)."
            )
        return {
            "held_frames": g.held_frames,
            "held_seconds": round(g.held_seconds, 3),
            "longest_hold_s": round(g.longest_hold_s, 3),
            "holds_taken": g.holds_taken,
            "spikes_dropped": g.spikes_dropped,
            "beyond_profile_speed_frames": g.beyond_speed_frames,
            "beyond_profile_turn_frames": g.beyond_turn_frames,
            "max_speed_m_s": round(g.max_speed_m_s, 3),
            "max_turn_rate_deg_s": round(g.max_turn_rate_deg_s, 2),
            "profile": {"max_speed_mps": max_speed_mps, "max_turn_rate_dps": max_turn_rate_dps},
            "warnings": warnings,
        }

    def held_shift(self, jitter_gain: float, dt: float) -> np.ndarray:
        """The shift a held frame of `dt` moves by: the recent speed (smoothed while
        vibrating; none after a gap or a standstill). A bumped camera or a bad frame says
        nothing of the vehicle, which keeps moving as it did: standing still there lost a
        car's metre of travel per held frame."""
        if jitter_gain > 0:
            return self.smooth_shift.copy()
        predicted = self.predicted(dt)
        return np.zeros(2) if predicted is None else predicted[0].copy()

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

    def smooth_lateral(
        self,
        shift: np.ndarray,
        axis_rad: float,
        dh: float,
        dt: float,
        standstill: bool,
        lever_m: float = 0.0,
    ) -> np.ndarray:
        """The shift with its part across the vehicle's axis (`axis_rad` in the camera's
        ground frame, turned by half the frame's turn `dh`) smoothed over LATERAL_TAU_S;
        the camera's swing about its turning axle (-lever_m * dh, `odometry.solve_motion`) is this
        frame's own and is not smoothed."""
        if standstill or dt <= 0:
            self._lateral_m_s = 0.0
            return shift
        h = axis_rad + 0.5 * dh
        c, s = math.cos(h), math.sin(h)
        sx, sy = float(shift[0]), float(shift[1])
        along = -sx * s + sy * c
        swing = -lever_m * dh
        across = sx * c + sy * s - swing
        self._lateral_m_s += min(1.0, dt / LATERAL_TAU_S) * (across / dt - self._lateral_m_s)
        across = self._lateral_m_s * dt + swing
        return np.array([-along * s + across * c, along * c + across * s])


def _agree(a: Step, b: Step, translation: bool, noise_m_s: float = 0.0) -> bool:
    if translation:
        return agree(a, b, noise_m_s)
    return agree(Step(np.zeros(2), a.dh, a.dt), Step(np.zeros(2), b.dh, b.dt))
