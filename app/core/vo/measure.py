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
from dataclasses import dataclass, replace

import numpy as np

from app.core.vo import lift
from app.core.vo.features import (
    APERTURE_MIN_RATIO,
    GREEN_AGE,
    REGION_GROUND,
    REGION_SKY,
    FeatureTracker,
    Preset,
    TrackStep,
    aperture_ratio,
)
from app.core.vo.geometry import ViewGeometry
from app.core.vo.heading import SkyRotation, epipolar_rotation, sky_rotation
from app.core.vo.odometry import (
    GroundMotion,
    JointMotion,
    ground_motion,
    ground_rotation_samples,
    solve_motion,
)
from app.core.vo.robust import median_rows

MIN_SKY = 6  # sky features for a rotation
MIN_GREEN_GROUND = 8  # fewer: younger ground features stand in (warming up)
MIN_GREEN_SKY = 6
# fewer green ground features than this while most are younger (car speed: a feature crosses
# the ground region in a few frames): every ground feature tracked for 2 frames or more counts
MIN_FULL_GROUND = 20
MIN_GROUND = 3  # ground pairs for a rigid fit
MIN_AFTER_APERTURE = 8  # ground features left after the edge-like ones are dropped
SKY_PRIOR_MAX_RAD = math.radians(2.0)  # the sky's rotation seeds the ground fit below this
REFERENCE_FPS = 15.0
DRIFT_FROM_M = 0.15  # forward step a frame from which sky features' own parallax is removed
DRIFT_FULL_M = 0.3  # ... and fully from here
INV_D_SLACK = 0.05  # 1/m: how far a sky feature's 1 / distance may be from its fit so far
MIN_SKY_PIN = 10  # sky features for their rotation to overrule a disagreeing ground
SKY_PIN_SIGMAS = 6.0  # ... when the two differ by this many of the sky's standard errors
SKY_PIN_MIN_RAD = math.radians(
    0.3
)  # ... plus this  # the motion model's slip is given per frame at this rate


class SkyParallax:
    """How far each sky feature rises because the camera comes closer, learnt per feature.

    A feature at distance D drifts outwards in azimuth by sin(az) s / D and rises by
    sin(el) cos(el) cos(az) s / D for a forward step s. Its 1 / D is fitted from the azimuth
    drift over its life (`learn`), starting from the features' common value. Uncorrected, the
    rise reads as the camera pitching by ~1e-5 rad a frame with the sign of the driving
    direction, which scales every distance by 1-2 %."""

    PRIOR_W = 2e-4  # the common value counts as a few frames of one feature's drift

    def __init__(self, travel_az: float = 0.0) -> None:
        self.last_forward = 0.0  # the last frame's forward step (m)
        # ... and its swing across the axis (m, positive right): a camera ahead of the axle
        # it turns about swings sideways in every turn, and a close feature's azimuth moves
        # with that swing as it does with the forward step
        self.last_sideways = 0.0
        self.lever_m = 0.0  # the camera's distance ahead of its turning axle (m)
        self.inv_dist_common = 0.0  # the sky features' common 1 / distance (1/m)
        # the direction of travel as a level-frame azimuth (rad, positive right): the
        # roller's axis against the set-up's +y. Parallax grows with the angle from it.
        self.travel_az = float(travel_az)

    def inverse_distances(self, features: FeatureTracker, idx: np.ndarray) -> np.ndarray:
        """Each sky feature's 1 / distance (1/m): its own fit, drawn to the common value."""
        num_den = features.parallax[idx]
        return (num_den[:, 0] + self.PRIOR_W * self.inv_dist_common) / (
            num_den[:, 1] + self.PRIOR_W
        )

    def _approach(self, az: np.ndarray) -> np.ndarray:
        """How far the last step brought the camera towards a feature at azimuth `az` (m)."""
        rel = az - self.travel_az
        return self.last_forward * np.cos(rel) + self.last_sideways * np.sin(rel)

    def _passing(self, az: np.ndarray) -> np.ndarray:
        """The last step across the ray to a feature at azimuth `az` (m, to its left): the
        feature's azimuth drifts outwards by this / distance."""
        rel = az - self.travel_az
        return self.last_forward * np.sin(rel) - self.last_sideways * np.cos(rel)

    def chord_az(self, dheading_rad: float) -> float:
        """The level-frame azimuth of this frame's step: the axis turned by half the turn,
        and off it by the lever's swing (-lever * turn) across the forward step. A car's
        camera 1.6 m ahead of its rear axle turning 3 degrees a frame at 0.8 m a frame steps
        6 degrees off its axis; taken along the axis, the distant features' epipolar
        rotation read such turns 0.28 degrees a frame too large (city-car-overcast)."""
        az = self.travel_az - 0.5 * dheading_rad
        s = self.last_forward
        if abs(s) > 1e-3:
            az += math.atan(-self.lever_m * dheading_rad / s)
        return az

    def rise(self, inv_d: np.ndarray, az: np.ndarray, el: np.ndarray) -> np.ndarray:
        return self._approach(az) * inv_d * np.sin(el) * np.cos(el)

    def drift_weight(self) -> float:
        """How much of each feature's own parallax to remove: none at a roller's pace (its
        few centimetres a frame make the features' own distances noisier than the common
        fit of `heading.sky_rotation`), all of it from DRIFT_FULL_M a frame on (a car in a
        street: buildings 10-60 m away drift by tenths of a degree a frame, each its own)."""
        s = abs(self.last_forward)
        return min(max((s - DRIFT_FROM_M) / (DRIFT_FULL_M - DRIFT_FROM_M), 0.0), 1.0)

    def drift(self, inv_d: np.ndarray, az: np.ndarray) -> np.ndarray:
        """How far each feature's azimuth drifts outwards this frame because the camera comes
        closer (rad): what a close building shows and a truly distant feature does not."""
        w = self.drift_weight()
        if w == 0.0:
            return np.zeros(len(az))
        return w * inv_d * self._passing(az)

    def learn(
        self,
        features: FeatureTracker,
        idx: np.ndarray,
        az0: np.ndarray,
        az1: np.ndarray,
        rot_sky: SkyRotation,
        inv_d_used: np.ndarray,
        elevations: tuple[np.ndarray, np.ndarray, float] | None = None,
    ) -> None:
        """Add this frame's parallax to each feature's fit of 1 / distance.

        The azimuth drift alone cannot tell a feature's distance from an error of the
        frame's rotation: a rotation read 1e-3 rad too large makes every feature right of
        the travel look farther and every one on the left closer, and the drift so learnt
        then keeps the rotation wrong, frame after frame (in a street, where every "sky"
        feature is a tree or a facade 10-60 m away, 0.04 degrees a frame). The rise above
        the horizon as the camera comes closer (`rise`) measures the same 1 / distance and
        does not depend on the rotation: `elevations` (el0, el1, cos tilt) adds it, less the
        frame's fitted pitch and roll (which take the features' common lift, so it is the
        differences between the features' rises that teach their distances).

        With the rise at hand, the azimuth drift teaches nothing: each feature's distance
        is a free unknown, so a rotation error b is explained away exactly by distances
        off by -b / (step sin(azimuth)), on both sides at once, and in the sum of the two
        fits (the azimuth's drift is the larger, so it weighs the more) the distances kept
        the rotation's error, and so the rotation kept it too. Learnt from the rise alone, the distances know nothing of
        the rotation, and the drift they take off leaves the rotation free to be right
        (city-car, 130 s, final heading auto / high: +4.97 / +3.83 -> +2.32 / +0.43 deg;
        city-roller +0.16 / +1.52 -> +0.22 / -0.76)."""
        s = self.last_forward
        if not math.isfinite(rot_sky.dheading_rad) or math.hypot(s, self.last_sideways) < 0.01:
            return
        if math.isfinite(rot_sky.inv_dist):
            # the fit saw what the per-feature correction left of the common drift
            w = self.drift_weight()
            common = w * float(np.mean(inv_d_used)) if len(inv_d_used) and w > 0 else 0.0
            self.inv_dist_common = 0.95 * self.inv_dist_common + 0.05 * (
                common + rot_sky.inv_dist / s
            )
        par = features.parallax
        rise = elevations is not None and math.isfinite(rot_sky.dpitch_rad)
        if not rise:
            # the azimuth drift only where the rise cannot be used (a vibrating camera)
            x = self._passing(az0)
            y = az1 - az0 - rot_sky.dheading_rad
            # a moving object or a bad track would poison the sums: judged against the drift
            # the feature's own fit expects, give or take a feature 1 / INV_D_SLACK closer or
            # farther than that, not against no drift at all (at a car's pace a tree 30 m
            # away drifts by 7e-3 rad a frame; a bound on the drift itself kept only the
            # features' smaller drifts, and their distances came out 1.5-4 times too far,
            # which left a one-sided parallax in the rotation: 0.04 degrees a frame)
            ok = np.abs(y - x * inv_d_used) < 5e-3 + INV_D_SLACK * np.abs(x)
            par[idx[ok], 0] += x[ok] * y[ok]
            par[idx[ok], 1] += x[ok] * x[ok]
            return
        assert elevations is not None
        el0, el1, cos_tilt = elevations
        lift = rot_sky.dpitch_rad * np.cos(az0)
        if math.isfinite(rot_sky.droll_rad):
            lift = lift - rot_sky.droll_rad * cos_tilt * np.sin(az0)
        xe = self._approach(az0) * np.sin(el0) * np.cos(el0)
        ye = el1 - el0 - lift
        ok = np.abs(ye - xe * inv_d_used) < 5e-3 + INV_D_SLACK * np.abs(xe)
        par[idx[ok], 0] += xe[ok] * ye[ok]
        par[idx[ok], 1] += xe[ok] * xe[ok]


def measure_sky(
    geo: ViewGeometry,
    step: TrackStep,
    sky: np.ndarray,
    parallax: SkyParallax,
    features: FeatureTracker,
    steady: bool = True,
) -> SkyRotation | None:
    """The sky's rotation fit of this pair (None with fewer than six features); `steady`:
    the camera does not vibrate (the de-jitter is off)."""
    if int(np.count_nonzero(sky)) < MIN_SKY:
        return None
    assert step.prev_und is not None and step.cur_und is not None
    az0, el0 = geo.azimuth_elevation(step.prev_und[sky])
    az1, el1 = geo.azimuth_elevation(step.cur_und[sky])
    idx = np.flatnonzero(sky)
    inv_d = parallax.inverse_distances(features, idx)

    # each feature's azimuth freed of its own parallax: close buildings and trees drift
    # outwards with the translation, truly distant features do not
    az1_own = az1 - parallax.drift(inv_d, az0)
    rise = parallax.rise(inv_d, az0, el0)

    def fit(travel_az: float) -> SkyRotation:
        return sky_rotation(
            az0,
            el0,
            az1_own,
            el1,
            cos_tilt=geo.cos_tilt,
            el_parallax=rise,
            travel_az=travel_az,
        )

    rot = fit(parallax.travel_az)
    if parallax.lever_m and math.isfinite(rot.dheading_rad):
        # the features' common outward drift is about the step's own direction, which a
        # camera ahead of its turning axle swings off the axis (at a roller's 3 km/h turning
        # 5 deg/s, 10 degrees for a camera 1.7 m ahead): fitted again about that direction
        rot = fit(parallax.chord_az(rot.dheading_rad))
    # the rise only while the camera is steady: a vibrating camera's elevations shake by
    # its pitch, and the fitted pitch takes that off less well than the parallax needs
    # (measured: the roller sites' vibration variants came out worse with it)
    elevations = (el0, el1, geo.cos_tilt) if steady else None
    parallax.learn(features, idx, az0, az1, rot, inv_d, elevations)
    w = parallax.drift_weight()
    if w > 0 and math.isfinite(rot.dheading_rad):
        # at a car's pace, the rotation that needs no distances (`epipolar_rotation`); the
        # chord of the step runs half the turn off the axis, and the lever's swing off that
        epi = epipolar_rotation(az0, el0, az1, el1, parallax.chord_az(rot.dheading_rad))
        if epi is not None:
            dh = rot.dheading_rad + w * (epi[0] - rot.dheading_rad)
            sigma = math.hypot((1.0 - w) * rot.sigma_rad, w * epi[1])
            rot = replace(rot, dheading_rad=dh, sigma_rad=sigma)
    return rot


@dataclass
class GroundMeasurement:
    """The ground's motion of one frame pair (`joint` None when it could not be measured)."""

    motion: GroundMotion | None = None
    joint: JointMotion | None = None
    flow_px: float = 0.0  # the common image flow of the ground features (px)
    samples: np.ndarray | None = None  # per-feature rotations for the pool, and weights
    weights: np.ndarray | None = None
    # the features fitted (indices), their ground points (previous, this frame) and the
    # metres one pixel covers along the road at each (for `lift.learn`)
    idx: np.ndarray | None = None
    g0: np.ndarray | None = None
    g1: np.ndarray | None = None
    px_m: np.ndarray | None = None


def measure_ground(
    geo: ViewGeometry,
    step: TrackStep,
    gnd: np.ndarray,
    homographies: tuple[np.ndarray, np.ndarray],
    rot_sky: SkyRotation | None,
    preset: Preset,
    dt: float,
    px_angle: float,
    axis_rad: float = 0.0,
    predicted: tuple[np.ndarray, float] | None = None,
    lever_m: float = 0.0,
) -> GroundMeasurement:
    """The ground's motion of this pair; `axis_rad` is the roller's forward axis in the
    camera's ground frame (the motion model's direction, `odometry.solve_motion`),
    `predicted` the last step's shift for this frame and the most a vehicle can change it by
    (`odometry.ground_motion`), `lever_m` the camera's distance ahead of the axle it turns
    about (the model's sideways swing)."""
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
    out.idx, out.g0, out.g1, out.px_m = np.flatnonzero(gnd)[ok], g0, g1, scale
    flow = step.cur_px[gnd][ok] - step.prev_px[gnd][ok]
    if len(flow):
        # the common flow: near zero when standing, whatever the tracking noise
        med = median_rows(flow)
        out.flow_px = float(np.hypot(med[0], med[1]))
    prior = 0.0
    if rot_sky and math.isfinite(rot_sky.dheading_rad):
        if abs(rot_sky.dheading_rad) < SKY_PRIOR_MAX_RAD:
            prior = rot_sky.dheading_rad
    motion = ground_motion(g0, g1, scale, prior, predicted=predicted)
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
    slip = preset.slip_sigma_m * dt * REFERENCE_FPS
    start = (motion.dheading_rad, motion.shift_m)
    out.joint = solve_motion(
        g0[inl], gi, sigma_x, sigma_y, start, sky_meas, slip, axis_rad=axis_rad, lever_m=lever_m
    )
    if sky_meas is not None and rot_sky is not None and rot_sky.n >= MIN_SKY_PIN:
        # The ground's fit and the distant features disagree far beyond their errors: the
        # ground's inliers are not all on the road plane (a kerb, a parked or passing car
        # moving coherently). The distant features measure the rotation directly: pin it
        # there and take the shift for that rotation.
        gap = abs(out.joint.dheading_rad - sky_meas[0])
        if gap > SKY_PIN_SIGMAS * sky_meas[1] + SKY_PIN_MIN_RAD:
            pinned = (sky_meas[0], sky_meas[1] * 1e-3)
            out.joint = solve_motion(
                g0[inl],
                gi,
                sigma_x,
                sigma_y,
                start,
                pinned,
                slip,
                axis_rad=axis_rad,
                lever_m=lever_m,
            )
    out.samples, out.weights = ground_rotation_samples(g0, g1, out.joint.shift_m, inl, px_angle)
    return out


@dataclass
class Selection:
    """The features of one tracking step used for this frame's motion."""

    step: TrackStep
    sky: np.ndarray  # bool masks over the step's pairs
    ground: np.ndarray
    warming: bool  # younger ground features stand in for too few green ones


def select_features(step: TrackStep) -> Selection:
    """Green features of each region; until enough have matured (start, after a bad
    frame, fast motion), younger ones stand in rather than losing the motion of those
    frames."""
    green = step.age >= GREEN_AGE
    sky = green & (step.region == REGION_SKY)
    gnd = green & (step.region == REGION_GROUND)
    warming = False
    all_gnd = step.region == REGION_GROUND
    n_green = int(np.count_nonzero(gnd))
    if n_green < MIN_FULL_GROUND and np.count_nonzero(all_gnd) > 2 * n_green:
        # fast image motion: the features leave before they mature
        gnd = all_gnd & (step.age >= 2)
    if np.count_nonzero(gnd) < MIN_GREEN_GROUND:
        gnd = step.region == REGION_GROUND
        warming = True
    if np.count_nonzero(sky) < MIN_GREEN_SKY:
        sky = (step.region == REGION_SKY) & (step.age >= 3)
    return Selection(step, sky, gnd, warming)


def drop_edge_like(sel: Selection, grey: np.ndarray, window: int) -> Selection:
    """The selection without ground features that sit on a straight edge (`aperture_ratio`):
    a kerb, a long shadow line or a lane line's side runs along the travel, and Lucas-Kanade
    cannot see motion along it, so those features read as standing still and shorten every
    step they join. Kept when too few others remain (the rigid fit still needs its points)."""
    gi = np.flatnonzero(sel.ground)
    if len(gi) <= MIN_AFTER_APERTURE:
        return sel
    edge = aperture_ratio(grey, sel.step.cur_px[gi], window) < APERTURE_MIN_RATIO
    if len(gi) - int(np.count_nonzero(edge)) < MIN_AFTER_APERTURE:
        return sel
    ground = sel.ground.copy()
    ground[gi[edge]] = False
    return Selection(sel.step, sel.sky, ground, sel.warming)


def drop_off_plane(sel: Selection, features: FeatureTracker) -> Selection:
    """The selection without ground features whose own motion shows them off the road plane
    (`lift.off_plane`: sidewalks behind a kerb, parked cars); kept when too few others remain."""
    gi = np.flatnonzero(sel.ground)
    if len(gi) <= MIN_AFTER_APERTURE:
        return sel
    off = lift.off_plane(features, gi)
    n_off = int(np.count_nonzero(off))
    if n_off == 0 or len(gi) - n_off < MIN_AFTER_APERTURE:
        return sel
    ground = sel.ground.copy()
    ground[gi[off]] = False
    return Selection(sel.step, sel.sky, ground, sel.warming)


def learn_lift(features: FeatureTracker, ground: GroundMeasurement) -> None:
    """Teach the fitted features' lift fits this frame's motion (`lift.learn`)."""
    if ground.joint is None or ground.idx is None:
        return
    assert ground.g0 is not None and ground.g1 is not None and ground.px_m is not None
    lift.learn(features, ground.idx, ground.g0, ground.g1, ground.px_m, ground.joint)


def jitter_pairs(sel: Selection) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Ground pairs for the jitter fit: every ground pair (a young feature's one step is
    as good as an old one's; at night the green ones alone are too few)."""
    step = sel.step
    if int(np.count_nonzero(sel.ground)) < 3 or step.prev_und is None:
        return None, None
    assert step.cur_und is not None
    all_gnd = step.region == REGION_GROUND
    if np.count_nonzero(all_gnd) > np.count_nonzero(sel.ground):
        return step.prev_und[all_gnd], step.cur_und[all_gnd]
    return step.prev_und[sel.ground], step.cur_und[sel.ground]
