"""The street route (two 90-degree turns), its speed profile and the car's true trajectory."""

from __future__ import annotations

import math

import numpy as np

from app.core.evaluation.metrics import Trajectory
from app.core.simulate.city.spec import ROAD_B_LENGTH_M, TURN_RADIUS_M, CitySpec
from app.core.simulate.common import camera_ahead_of_axle


# ===================================================================== route (truth)
def _route_samples(spec: CitySpec, yaw_deg: float, ds: float = 0.05):
    """Fine samples of the route in world metres: x, y, heading (deg), speed limit (m/s)."""
    r = TURN_RADIUS_M
    parts_x: list[np.ndarray] = []
    parts_y: list[np.ndarray] = []
    parts_h: list[np.ndarray] = []
    parts_v: list[np.ndarray] = []

    def add(x, y, h, v):
        parts_x.append(np.asarray(x, float))
        parts_y.append(np.asarray(y, float))
        parts_h.append(np.asarray(h, float))
        parts_v.append(np.full(len(np.atleast_1d(x)), float(v)))

    # straight 1 along +y from (0, -lead) to (0, 0); the start yaw steered back within 20 m
    lead = spec.lead_m
    y = np.arange(0.0, lead, ds) - lead
    d = y + lead
    length = min(20.0, 0.5 * lead)
    dc = np.clip(d, 0.0, length)
    k = math.tan(math.radians(yaw_deg))
    x = -k * dc * (1.0 - dc / length) ** 3
    slope = np.where(d < length, -k * (1.0 - dc / length) ** 2 * (1.0 - 4.0 * dc / length), 0.0)
    add(x, y, -np.degrees(np.arctan(slope)), spec.speeds_m_s[0])
    # right turn about (r, 0): from angle pi down to pi/2
    n = max(8, int(0.5 * math.pi * r / ds))
    th = np.linspace(math.pi, 0.5 * math.pi, n, endpoint=False)
    add(r + r * np.cos(th), r * np.sin(th), np.degrees(th - math.pi), spec.turn_speed_m_s)
    # straight 2 along +x at y = r
    xs = np.arange(0.0, ROAD_B_LENGTH_M, ds) + r
    add(xs, np.full_like(xs, r), np.full_like(xs, -90.0), spec.speeds_m_s[1])
    # left turn about (r + L2, 2r): from angle -pi/2 up to 0
    ph = np.linspace(-0.5 * math.pi, 0.0, n, endpoint=False)
    cx = r + ROAD_B_LENGTH_M
    add(cx + r * np.cos(ph), 2 * r + r * np.sin(ph), np.degrees(ph), spec.turn_speed_m_s)
    # straight 3 along +y
    ys = np.arange(0.0, spec.tail_m + ds / 2, ds) + 2 * r
    add(np.full_like(ys, cx + r), ys, np.zeros_like(ys), spec.speeds_m_s[2])
    return (
        np.concatenate(parts_x),
        np.concatenate(parts_y),
        np.concatenate(parts_h),
        np.concatenate(parts_v),
    )


def _speed_profile(s: np.ndarray, limit: np.ndarray, accel: float, decel: float) -> np.ndarray:
    """Speed along the path: the limit, reached and left with bounded acceleration."""
    v = limit.copy()
    ds = np.diff(s)
    v[0] = 0.0
    for i in range(1, len(v)):
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * accel * ds[i - 1]))
    v[-1] = 0.0
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * decel * ds[i]))
    return v


def city_trajectory(spec: CitySpec, yaw_deg: float) -> tuple[Trajectory, tuple[float, float]]:
    """The true trajectory (homography frame: origin at the start) and the start's world
    position; extras: speed, acceleration, yaw rate, pass, direction."""
    wx, wy, wh, lim = _route_samples(spec, yaw_deg)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(wx), np.diff(wy)))])
    v = _speed_profile(s, lim, spec.accel_m_s2, spec.decel_m_s2)
    vm = 0.5 * (v[1:] + v[:-1])
    dt = np.diff(s) / np.maximum(vm, 1e-3)
    t_move = np.concatenate([[0.0], np.cumsum(dt)])
    t_path = t_move + spec.start_still_s
    duration = float(t_path[-1]) + spec.end_still_s
    n = int(math.floor(duration * spec.fps)) + 1
    times = np.arange(n) / spec.fps
    sf = np.interp(times, t_path, s)
    h = np.interp(sf, s, wh)
    # the route is the rear axle's; the camera rides ahead of it
    x, y = camera_ahead_of_axle(np.interp(sf, s, wx), np.interp(sf, s, wy), h, spec.camera_lever_m)
    speed = np.interp(times, t_path, v, left=0.0, right=0.0)
    accel = np.gradient(speed, times) if n > 2 else np.zeros(n)
    yaw_rate = np.gradient(h, times) if n > 2 else np.zeros(n)
    moving = speed > 1e-6
    start = (float(x[0]), float(y[0]))
    truth = Trajectory(
        np.arange(n),
        times,
        x - start[0],
        y - start[1],
        h,
        {
            "speed_m_s": speed,
            "accel_m_s2": accel,
            "yaw_rate_deg_s": yaw_rate,
            "pass": np.where(times >= spec.start_still_s, 1, 0).astype(np.int64),
            "direction": moving.astype(np.int64),
        },
    )
    return truth, start
