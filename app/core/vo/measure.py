"""One frame pair's measurements from the tracked features: the sky's rotation, the ground's motion.

* **Sky** (`measure_sky`): the azimuth and elevation changes of the distant features give the
  change of heading and the camera's pitch / roll change (`heading.sky_rotation`), freed of the
  parallax of driving towards them (`SkyParallax`).
* **Ground** (`measure_ground`): the green ground features mapped to the ground plane (each
  frame with its own jitter level), a robust rigid fit (`odometry.ground_motion`) refined by
  the joint solve with the sky's rotation and the roller's motion model
  (`odometry.solve_motion`), and per-feature rotation samples for the heading pool.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.core.vo.features import FeatureTracker, Preset, TrackStep
from app.core.vo.geometry import ViewGeometry
from app.core.vo.heading import SkyRotation, sky_rotation
from app.core.vo.odometry import (
    GroundMotion,
    JointMotion,
    ground_motion,
    ground_rotation_samples,
    solve_motion,
)
from app.core.vo.robust import median_rows

MIN_SKY = 6  # sky features for a rotation
MIN_GROUND = 3  # ground pairs for a rigid fit
SKY_PRIOR_MAX_RAD = math.radians(2.0)  # the sky's rotation seeds the ground fit below this
REFERENCE_FPS = 15.0  # the motion model's slip is given per frame at this rate


class SkyParallax:
    """How far each sky feature rises because the camera comes closer, learnt per feature.

    A feature at distance D drifts outwards in azimuth by sin(az) s / D and rises by
    sin(el) cos(el) cos(az) s / D for a forward step s. Its 1 / D is fitted from the azimuth
    drift over its life (`learn`), starting from the features' common value. Uncorrected, the
    rise reads as the camera pitching by ~1e-5 rad a frame with the sign of the driving
    direction, which scales every distance by 1-2 %."""

    PRIOR_W = 2e-4  # the common value counts as a few frames of one feature's drift

    def __init__(self) -> None:
        self.last_forward = 0.0  # the last frame's forward step (m)
        self.inv_dist_common = 0.0  # the sky features' common 1 / distance (1/m)

    def rise(
        self, features: FeatureTracker, idx: np.ndarray, az: np.ndarray, el: np.ndarray
    ) -> np.ndarray:
        num_den = features.parallax[idx]
        inv_d = (num_den[:, 0] + self.PRIOR_W * self.inv_dist_common) / (
            num_den[:, 1] + self.PRIOR_W
        )
        return self.last_forward * inv_d * np.sin(el) * np.cos(el) * np.cos(az)

    def learn(
        self,
        features: FeatureTracker,
        idx: np.ndarray,
        az0: np.ndarray,
        az1: np.ndarray,
        rot_sky: SkyRotation,
    ) -> None:
        s = self.last_forward
        if not math.isfinite(rot_sky.dheading_rad) or abs(s) < 0.01:
            return
        if math.isfinite(rot_sky.inv_dist):
            self.inv_dist_common = 0.95 * self.inv_dist_common + 0.05 * rot_sky.inv_dist / s
        x = np.sin(az0) * s
        y = az1 - az0 - rot_sky.dheading_rad
        ok = np.abs(y) < 5e-3  # a moving object or a bad track would poison the sums
        par = features.parallax
        par[idx[ok], 0] += x[ok] * y[ok]
        par[idx[ok], 1] += x[ok] * x[ok]


def measure_sky(
    geo: ViewGeometry,
    step: TrackStep,
    sky: np.ndarray,
    parallax: SkyParallax,
    features: FeatureTracker,
) -> SkyRotation | None:
    """The sky's rotation fit of this pair (None with fewer than six features)."""
    if int(np.count_nonzero(sky)) < MIN_SKY:
        return None
    assert step.prev_und is not None and step.cur_und is not None
    az0, el0 = geo.azimuth_elevation(step.prev_und[sky])
    az1, el1 = geo.azimuth_elevation(step.cur_und[sky])
    idx = np.flatnonzero(sky)
    rot = sky_rotation(
        az0,
        el0,
        az1,
        el1,
        cos_tilt=geo.cos_tilt,
        el_parallax=parallax.rise(features, idx, az0, el0),
    )
    parallax.learn(features, idx, az0, az1, rot)
    return rot


@dataclass
class GroundMeasurement:
    """The ground's motion of one frame pair (`joint` None when it could not be measured)."""

    motion: GroundMotion | None = None
    joint: JointMotion | None = None
    flow_px: float = 0.0  # the common image flow of the ground features (px)
    samples: np.ndarray | None = None  # per-feature rotations for the pool, and weights
    weights: np.ndarray | None = None


def measure_ground(
    geo: ViewGeometry,
    step: TrackStep,
    gnd: np.ndarray,
    homographies: tuple[np.ndarray, np.ndarray],
    rot_sky: SkyRotation | None,
    preset: Preset,
    dt: float,
    px_angle: float,
) -> GroundMeasurement:
    out = GroundMeasurement()
    if int(np.count_nonzero(gnd)) < MIN_GROUND:
        return out
    assert step.prev_und is not None and step.cur_und is not None
    g0 = geo.to_ground(step.prev_und[gnd], homographies[0])
    g1 = geo.to_ground(step.cur_und[gnd], homographies[1])
    ok = np.all(np.isfinite(g0), 1) & np.all(np.isfinite(g1), 1)
    g0, g1 = g0[ok], g1[ok]
    # ground size of one pixel at each point (along the road dominates)
    y = np.maximum(g1[:, 1], 0.1)
    h2 = geo.height_m**2
    scale = (y * y + h2) / (geo.fy * geo.height_m)
    flow = step.cur_px[gnd][ok] - step.prev_px[gnd][ok]
    if len(flow):
        # the common flow: near zero when standing, whatever the tracking noise
        med = median_rows(flow)
        out.flow_px = float(np.hypot(med[0], med[1]))
    prior = 0.0
    if rot_sky and math.isfinite(rot_sky.dheading_rad):
        if abs(rot_sky.dheading_rad) < SKY_PRIOR_MAX_RAD:
            prior = rot_sky.dheading_rad
    motion = ground_motion(g0, g1, scale, prior)
    out.motion = motion
    if not math.isfinite(motion.dheading_rad):
        return out
    inl = motion.inliers
    gi = g1[inl]
    r2 = np.maximum((gi * gi).sum(1), 0.01) + geo.height_m**2
    sig_px = preset.lk_sigma_px
    sigma_x = np.sqrt(r2) / geo.fx * sig_px
    # along the road one pixel covers (y^2 + h^2) / (f h); `depth_weight_power` < 2 trusts
    # the near rows less than that (their flow is the largest and the most likely to be
    # biased by appearance changes)
    p_w = preset.depth_weight_power
    sigma_y = r2 ** (0.5 * p_w) / (geo.fy * geo.height_m ** (p_w - 1.0)) * sig_px
    sky_meas = None
    if rot_sky is not None and math.isfinite(rot_sky.dheading_rad):
        sky_meas = (rot_sky.dheading_rad, max(rot_sky.sigma_rad, 2e-5))
    out.joint = solve_motion(
        g0[inl],
        gi,
        sigma_x,
        sigma_y,
        (motion.dheading_rad, motion.shift_m),
        sky_meas,
        preset.slip_sigma_m * dt * REFERENCE_FPS,
    )
    out.samples, out.weights = ground_rotation_samples(g0, g1, out.joint.shift_m, inl, px_angle)
    return out
