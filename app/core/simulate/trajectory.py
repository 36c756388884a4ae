"""Rolling patterns: the true path of the camera's foot point on a roller compacting a lane.

A roller works a lane in strips as wide as its drum: forward and back on one strip (reversing
keeps the heading, the machine drives backwards along the same line), then, on a forward pass,
a smooth steer over to the next strip. It pauses at each reversal, drives 3-6 km/h with a
limited acceleration, staggers its reversal points a little and wobbles a few centimetres.
The roller faces +y (the paving direction); heading follows the tangent of the path. A real
roller never starts exactly parallel to the mat: `start_yaw_deg` makes the first pass leave the
origin at that heading and steer back onto its strip line within `start_yaw_length_m` (the
path's lateral offset is -tan(yaw) * s * (1 - s/L)^3, so the start heading is exactly the yaw
and the roller is back on its line, parallel to the mat, after L metres).

Ground frame of DESIGN.md (the homography's: y along the mat edges, x right, heading 0 = +y,
positive counter-clockwise, the origin at the camera's foot point at frame 0). The first
frame's heading is the start yaw, not zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.core.evaluation.metrics import Trajectory
from app.core.units import kmh_to_mps


@dataclass(frozen=True)
class RollingPattern:
    lane_width_m: float = 3.66
    roller_width_m: float = 2.0
    pass_length_m: float = 63.0
    passes: int = 10
    strips: int = 2
    passes_per_strip: int = 2  # passes (forward + back = 2) on a strip before steering over
    edge_overhang_m: float = 0.1  # the drum overhangs the unsupported mat edge a little
    speed_kmh: tuple[float, float] = (3.2, 5.8)
    accel_m_s2: float = 0.5
    pause_s: tuple[float, float] = (1.0, 3.0)
    start_still_s: float = 1.0
    end_still_s: float = 1.0
    wobble_m: float = 0.04
    stagger_m: float = 0.5
    steer_length_m: float = 16.0
    coverage_length_m: float | None = None  # make the total path length exactly this
    start_yaw_deg: float = 0.0  # heading against the mat at frame 0 (CCW positive)
    start_yaw_length_m: float = 20.0  # distance over which the roller steers back to its line

    def strip_centres(self) -> np.ndarray:
        """Strip centre lines, x relative to the lane's left edge (x = 0 there)."""
        lo = self.roller_width_m / 2.0 - self.edge_overhang_m
        hi = self.lane_width_m - self.roller_width_m / 2.0 + self.edge_overhang_m
        if self.strips <= 1 or hi <= lo:
            return np.array([lo])
        return np.linspace(lo, hi, self.strips)

    @property
    def d1_m(self) -> float:
        """Lateral distance from the camera (on strip 0 at frame 0) to the mat's left edge."""
        return float(self.strip_centres()[0])


@dataclass
class _Pass:
    direction: int  # +1 forward, -1 backward
    y0: float
    y1: float
    x0: float
    x1: float  # lateral end (a steer if different from x0)
    speed_m_s: float
    wobble: tuple[float, float, float, float]  # amplitude a1, wavelength l1, phase1, phase2
    start_yaw_deg: float = 0.0  # heading at y0 (the first pass only)

    def x_of_y(self, y: np.ndarray, pattern: RollingPattern) -> np.ndarray:
        lo, hi = min(self.y0, self.y1), max(self.y0, self.y1)
        span = max(hi - lo, 1e-6)
        # position along the pass in the driving direction, 0..1
        u = (y - self.y0) / (self.y1 - self.y0) if self.y1 != self.y0 else np.zeros_like(y)
        u = np.clip(u, 0.0, 1.0)
        x = np.full_like(y, self.x0)
        if self.x1 != self.x0:
            steer = min(pattern.steer_length_m, 0.7 * span)
            start = min(3.0, 0.1 * span)
            s = np.clip((u * span - start) / steer, 0.0, 1.0)
            smooth = s * s * s * (10 - 15 * s + 6 * s * s)  # zero slope and curvature at ends
            x = self.x0 + (self.x1 - self.x0) * smooth
        if self.start_yaw_deg:
            length = min(pattern.start_yaw_length_m, 0.6 * span)
            d = np.clip(np.abs(y - self.y0), 0.0, length)
            x = x - math.tan(math.radians(self.start_yaw_deg)) * d * (1.0 - d / length) ** 3
        a, wavelength, p1, p2 = self.wobble
        window = np.sin(np.pi * u) ** 2  # zero value and slope at the reversals
        x = x + window * a * (
            np.sin(2 * np.pi * y / wavelength + p1)
            + 0.5 * np.sin(2 * np.pi * y / (0.37 * wavelength) + p2)
        )
        return x


def _profile_time(length: float, v: float, a_max: float) -> tuple[float, float, float]:
    """(v, ramp time, total time) of a cosine-ramped trapezoid speed profile over `length`."""
    t_ramp = math.pi * v / (2.0 * a_max)
    if v * t_ramp > length:  # too short to reach the speed
        v = math.sqrt(2.0 * a_max * length / math.pi)
        t_ramp = math.pi * v / (2.0 * a_max)
    cruise = (length - v * t_ramp) / v
    return v, t_ramp, 2 * t_ramp + cruise


def _distance(t: np.ndarray, v: float, t_ramp: float, total: float) -> np.ndarray:
    """Distance covered at time t of the profile (vectorised)."""
    t = np.clip(t, 0.0, total)
    w = math.pi / t_ramp
    s_ramp = v * t_ramp / 2.0
    length = 2 * s_ramp + v * (total - 2 * t_ramp)
    acc = v / 2.0 * (t - np.sin(w * t) / w)
    cru = s_ramp + v * (t - t_ramp)
    td = total - t
    dec = length - v / 2.0 * (td - np.sin(w * td) / w)
    return np.where(t < t_ramp, acc, np.where(t > total - t_ramp, dec, cru))


def _plan(pattern: RollingPattern, rng: np.random.Generator) -> list[_Pass]:
    centres = pattern.strip_centres() - pattern.d1_m  # world x of the strips (strip 0 at x = 0)
    # strip sequence: 0,1,...,n-1,n-2,...,1,0,1,... changing strip every passes_per_strip passes
    n = len(centres)
    cycle = list(range(n)) + list(range(n - 2, 0, -1)) if n > 1 else [0]
    per = max(2, int(pattern.passes_per_strip) // 2 * 2)
    passes: list[_Pass] = []
    y = 0.0
    x = 0.0
    for k in range(pattern.passes):
        direction = 1 if k % 2 == 0 else -1
        strip = cycle[(k // per) % len(cycle)]
        x_target = float(centres[strip]) if direction > 0 else x
        if direction > 0:
            y1 = pattern.pass_length_m + rng.uniform(-1, 1) * pattern.stagger_m
        else:
            y1 = rng.uniform(-1, 1) * pattern.stagger_m
        speed = kmh_to_mps(rng.uniform(*pattern.speed_kmh))
        wobble = (
            pattern.wobble_m * rng.uniform(0.5, 1.0),
            rng.uniform(12.0, 30.0),
            rng.uniform(0, 2 * np.pi),
            rng.uniform(0, 2 * np.pi),
        )
        yaw = pattern.start_yaw_deg if k == 0 else 0.0
        passes.append(_Pass(direction, y, y1, x, x_target, speed, wobble, yaw))
        y, x = y1, x_target
    return passes


def _pass_geometry(p: _Pass, pattern: RollingPattern, step: float = 0.02):
    """Fine samples along a pass: y, x, heading (deg), cumulative arc length."""
    n = max(8, int(abs(p.y1 - p.y0) / step) + 1)
    ys = np.linspace(p.y0, p.y1, n)
    xs = p.x_of_y(ys, pattern)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(xs), np.diff(ys)))])
    dxdy = np.gradient(xs, ys, edge_order=2)
    heading = -np.degrees(np.arctan(dxdy))
    if p.start_yaw_deg:
        heading[0] = p.start_yaw_deg  # exact (the wobble has zero slope at a pass's ends)
    return ys, xs, heading, s


def rolling_trajectory(pattern: RollingPattern, fps: float, seed: int = 0) -> Trajectory:
    """The true trajectory of a rolling pattern, sampled at the frame rate."""
    rng = np.random.default_rng([seed, 7001])
    passes = _plan(pattern, rng)
    if pattern.coverage_length_m and passes:
        # stretch the last pass so that the whole path is exactly the coverage length
        for _ in range(3):
            total = sum(_pass_geometry(p, pattern)[3][-1] for p in passes)
            missing = pattern.coverage_length_m - total
            last = passes[-1]
            new_y1 = last.y1 + missing * (1 if last.y1 >= last.y0 else -1)
            if (new_y1 - last.y0) * (last.y1 - last.y0) <= 1.0:
                break
            last.y1 = new_y1

    segments: list[tuple[float, float, str, tuple[Any, ...]]] = []  # (t0, t1, kind, data)
    t = 0.0
    if pattern.start_still_s > 0:
        segments.append(
            (t, t + pattern.start_still_s, "still", (0.0, 0.0, float(pattern.start_yaw_deg), 0))
        )
        t += pattern.start_still_s
    last_pose = (0.0, 0.0, 0.0, 0)
    for k, p in enumerate(passes, start=1):
        ys, xs, hd, s = _pass_geometry(p, pattern)
        v, t_ramp, dur = _profile_time(float(s[-1]), p.speed_m_s, pattern.accel_m_s2)
        segments.append((t, t + dur, "move", (ys, xs, hd, s, v, t_ramp, dur, p.direction, k)))
        t += dur
        last_pose = (float(xs[-1]), float(ys[-1]), float(hd[-1]), k)
        pause = rng.uniform(*pattern.pause_s) if k < len(passes) else pattern.end_still_s
        if pause > 0:
            segments.append((t, t + pause, "still", last_pose))
            t += pause
    duration = t
    n_frames = int(math.floor(duration * fps)) + 1
    times = np.arange(n_frames) / fps
    x = np.zeros(n_frames)
    y = np.zeros(n_frames)
    h = np.zeros(n_frames)
    speed = np.zeros(n_frames)
    pass_no = np.zeros(n_frames, dtype=np.int64)
    direction = np.zeros(n_frames, dtype=np.int64)
    for t0, t1, kind, data in segments:
        sel = (times >= t0) & (times < t1) if t1 < duration else (times >= t0)
        if not np.any(sel):
            continue
        if kind == "still":
            x[sel], y[sel], h[sel], pass_no[sel] = data
            continue
        ys, xs, hd, s, v, t_ramp, dur, sign, k = data
        tt = times[sel] - t0
        dist = _distance(tt, v, t_ramp, dur)
        x[sel] = np.interp(dist, s, xs)
        y[sel] = np.interp(dist, s, ys)
        h[sel] = np.interp(dist, s, hd)
        dt = 1e-3
        speed[sel] = (_distance(tt + dt, v, t_ramp, dur) - _distance(tt - dt, v, t_ramp, dur)) / (
            2 * dt
        )
        pass_no[sel] = k
        direction[sel] = np.where(speed[sel] > 1e-6, sign, 0)
    # frame 0 is the origin by definition
    x -= x[0]
    y -= y[0]
    return Trajectory(
        np.arange(n_frames),
        times,
        x,
        y,
        h,
        {"speed_m_s": speed, "pass": pass_no, "direction": direction},
    )
