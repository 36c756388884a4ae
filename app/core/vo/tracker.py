"""The tracking engine: one camera frame in, one pose out (monocular visual odometry).

Per frame (DESIGN.md, the method; the modules named here hold the formulas):

1. Check the frame: black, featureless or frozen (identical to the last) frames are flagged
   low-confidence and add no motion.
2. Track and top up the Harris features of the sky and ground regions (`features`).
3. Vibration: distant features shift together when the camera pitches or rolls on its mount,
   ground features too (with a shape across the image that forward motion does not have).
   The two measurements of the change are weighted by their errors, freed of the sky's
   parallax (features rise as the camera comes closer), and accumulated, leaking back to the
   mount's rest position; where the mat edges meet (their vanishing point) measures the pitch
   itself and pins that level (a Kalman update). Each frame pair is projected with the
   measured change alone (`vo_geometry`). Under vibration a roller's speed cannot change
   within a frame: one near-zero step is not a stop, and a jump keeps the recent speed.
4. Rotation: the pooled weighted median of the sky features' azimuth changes, the ground
   features' rigid fit and the mat edges' angle changes (`heading`).
5. Translation: the green ground features' shift on the ground plane for that rotation, robust
   to moving objects (`odometry`). Near-zero motion snaps to zero (standing still adds no
   drift); an implausible step (a sudden jump) is held at zero and flagged.
6. Integration and the absolute mat-edge fix of heading and lateral position (`heading`).

`Tracker.process` is the only entry point; the GUI, the CLI and the tests call it per frame.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from app.core.camera import CameraModel
from app.core.errors import RollerPathError
from app.core.vo.features import (
    GREEN_AGE,
    PRESETS,
    REGION_GROUND,
    REGION_SKY,
    FeatureTracker,
    Preset,
    maturity_of,
)
from app.core.vo.fpn import FixedPatternFilter
from app.core.vo.heading import (
    EdgeFix,
    PoseFilter,
    detect_edge_segments,
    edge_band_mask,
    measure_edges,
    sky_rotation,
    trace_edges,
    vanishing_pitch,
)
from app.core.vo.odometry import (
    PoseIntegrator,
    ground_jitter,
    ground_motion,
    ground_rotation_samples,
    solve_motion,
)
from app.core.vo.robust import median, median_rows

DEFAULT_FPS = 15.0
MAX_SPEED_M_S = 6.0  # faster than any roller: a sudden jump
MAX_TURN_DEG_S = 15.0  # a roller steers far slower
STANDSTILL_PX = 0.05  # common image flow of the ground below this = standing still
STANDSTILL_M = 0.004
# The ground fit's standard error comes from its residuals, which miss the errors the points
# share (measured on the simulator: the real error is 1.4-2.2 times larger); scaled so that
# the sky and the vanishing point get their fair weight against it.
GROUND_JITTER_SIGMA_SCALE = 2.0
STANDSTILL_M_S_LEARN = 1.2  # m/s: the road slides enough to learn the sensor pattern from


def _inverse_variance_mean(estimates: list[tuple[float, float]]) -> float:
    """The inverse-variance weighted mean of (value, sigma) pairs; NaN for none."""
    if not estimates:
        return float("nan")
    w = [1.0 / (s * s) for _, s in estimates]
    return sum(v * wi for (v, _), wi in zip(estimates, w, strict=True)) / sum(w)


class TrackerError(RollerPathError):
    """The tracker cannot work with these inputs; the message says what to fix."""


@dataclass(frozen=True)
class TrackerConfig:
    preset: str = "auto"
    sky_row: int | None = None
    ground_row: int | None = None
    overrides: dict = field(default_factory=dict)


@dataclass(frozen=True)
class FrameResult:
    index: int
    time_s: float
    x_m: float
    y_m: float
    heading_deg: float
    dx_m: float
    dy_m: float
    dheading_deg: float
    speed_m_s: float
    distance_m: float
    points: np.ndarray
    region: np.ndarray
    maturity: np.ndarray
    edge_lines: np.ndarray
    heading_pool_deg: np.ndarray
    n_features: int
    n_green_sky: int
    n_green_ground: int
    confidence: float
    low_confidence: bool
    status: str
    processing_ms: float
    sky_row: int
    ground_row: int
    preset: str
    frame: np.ndarray | None = None


def preset_for(name_or_preset: str | Preset) -> tuple[str, Preset]:
    """(name, base parameters) for a preset name or object; `auto` starts from `high`."""
    if isinstance(name_or_preset, Preset):
        return name_or_preset.name, name_or_preset
    name = str(name_or_preset).strip().lower()
    if name == "auto":
        return "auto", PRESETS["high"]
    if name not in PRESETS:
        raise TrackerError(
            f"Unknown preset {name_or_preset!r}; choose one of auto, {', '.join(PRESETS)}."
        )
    return name, PRESETS[name]


class Tracker:
    """Monocular visual odometry of the roller camera; call `process` once per frame."""

    def __init__(self, camera: CameraModel, ground, config: TrackerConfig | None = None):
        config = config or TrackerConfig()
        from app.core.vo.geometry import ViewGeometry

        self.camera = camera
        self.ground = ground
        self.config = config
        w, h = camera.image_width, camera.image_height
        if (getattr(ground, "image_width", w), getattr(ground, "image_height", h)) != (w, h):
            raise TrackerError(
                f"The ground plane was set up on {ground.image_width}x{ground.image_height} "
                f"images but the calibration is for {w}x{h}. Use matching files."
            )
        self.image_width, self.image_height = w, h
        self._preset_name, base = preset_for(config.preset)
        self._preset = base.with_overrides(dict(config.overrides))
        # Large frames are processed at a reduced size (a factor of 2 per pyramid level, so
        # that u' = u / 2 exactly): the whole method is scale-free and 640 px across already
        # resolves the road better than the study's 320x240 camera.
        self._levels = 0
        while (w >> self._levels) > max(int(self._preset.max_work_width), 160):
            self._levels += 1
        self._scale = float(2**self._levels)
        work_cam = camera
        work_h = np.asarray(ground.homography, np.float64)
        if self._levels:
            k = camera.camera_matrix.copy()
            k[:2] /= self._scale
            work_cam = CameraModel(
                w >> self._levels,
                h >> self._levels,
                k,
                camera.distortion_coefficients,
                camera.avg_reprojection_error,
                camera.camera_name,
            )
            work_h = work_h @ np.diag([self._scale, self._scale, 1.0])
        self.width, self.height = work_cam.image_width, work_cam.image_height
        self.geometry = ViewGeometry(work_cam, work_h)
        sky = config.sky_row if config.sky_row is not None else ground.sky_row
        gr = config.ground_row if config.ground_row is not None else ground.ground_row
        sky = int(np.clip(sky, 0, h))
        gr = int(np.clip(gr, sky, h))
        self.sky_row, self.ground_row = int(sky / self._scale), int(np.ceil(gr / self._scale))
        self._rows_full = (sky, gr)
        self.features = FeatureTracker(
            self.width,
            self.height,
            self.sky_row,
            self.ground_row,
            self._preset,
            undistort=lambda px: self.geometry.undistort(px),
        )
        self.pose = PoseIntegrator()
        self.filter = PoseFilter()
        inputs = getattr(ground, "inputs", {}) or {}
        self.reference_edges: list[float] = []
        try:
            lane = float(inputs["lane_width_m"])
            d1 = float(inputs["d1_m"])
            if math.isfinite(lane) and math.isfinite(d1) and lane > 0:
                self.reference_edges = [-d1, lane - d1]
        except (KeyError, TypeError, ValueError):
            pass
        self._index = 0
        self._last_time: float | None = None
        self._prev_small: np.ndarray | None = None
        self._distance = 0.0
        self._pitch = 0.0  # estimated jitter of the camera (rad), relative to the set-up
        self._roll = 0.0
        self._prev_pitch = 0.0
        self._prev_roll = 0.0
        self._last_speed = 0.0
        self._bad_run = 0
        self._frames_without_fix = 0
        self._edge_y_range = self._edge_range()
        self._last_edge_lines = np.zeros((0, 4), np.float32)
        self._moving_frames = 0
        self._fpn_travel = 0.0
        self._key: dict | None = None
        self._smooth_shift = np.zeros(2)
        self._key_frames = 0
        self._jitter_ms = 0.0
        self._jitter_gain = 0.0
        self._jitter_recent: list[float] = []
        self._last_status = ""
        self._jitter_sigma = 0.0  # standard error of the last measured pitch change (rad)
        self._pitch_var = 0.0  # variance of the pitch level (rad^2)
        self._pitch_sum_var = 0.0  # variance gathered by the summed changes
        self._last_forward = 0.0  # the last frame's forward step (m), for the sky parallax
        self._inv_dist_common = 0.0  # the sky features' common 1 / distance (1/m)
        # one LK pixel of azimuth: the precision of one rotation sample (sky or ground)
        self._px_angle = 0.1 / camera.fx
        self._pitch_acc = 0.0
        self._roll_acc = 0.0
        # the measured changes alone, summed without the leak (keyframe <-> now steps)
        self._pitch_sum = 0.0
        self._roll_sum = 0.0
        self.fpn = FixedPatternFilter(self.width, self.height, max(0, self.ground_row - 8))

    # ------------------------------------------------------------------ presets
    @property
    def preset(self) -> Preset:
        return self._preset

    @property
    def preset_name(self) -> str:
        return self._preset_name

    def set_preset(self, name_or_preset: str | Preset) -> None:
        self._preset_name, base = preset_for(name_or_preset)
        self._preset = base.with_overrides(dict(self.config.overrides))
        self.features.set_preset(self._preset)
        self.features.quality_scale = 1.0

    # ------------------------------------------------------------------ per frame
    def process(self, image: np.ndarray, time_s: float | None = None) -> FrameResult:
        t_start = time.perf_counter()
        full = self._grey(image)
        self._display_frame = full
        grey = self._work_image(full)
        index = self._index
        self._index += 1
        if time_s is None:
            time_s = index / DEFAULT_FPS
        time_s = float(time_s)
        dt = 1.0 / DEFAULT_FPS
        if self._last_time is not None and time_s > self._last_time:
            dt = time_s - self._last_time
        self._last_time = time_s

        status = self._frame_status(grey)
        if status != "ok":
            self._bad_run += 1
            if status != "frozen":
                self.features.reset()
            return self._result(index, time_s, grey, t_start, (0.0, 0.0, 0.0), 0.0, status, 0.0)

        lk_img = self.fpn.apply(grey) if self._preset.fpn_filter else grey
        if self._preset.prefilter_sigma > 0:
            lk_img = cv2.GaussianBlur(lk_img, (0, 0), self._preset.prefilter_sigma)
        # learn the pattern from frames in which the road has slid on by a few pixels since
        # the last lesson (slow creeping would teach it the scene instead)
        if self._preset.fpn_filter and self._moving_frames >= 2 and self._fpn_travel > 0.08:
            self.fpn.update(grey)
            self._fpn_travel = 0.0
        if (
            self._preset.edge_exclusion_m > 0
            and self.reference_edges
            and index % max(1, self._preset.detect_every) == 0
        ):
            self._update_edge_exclusion()
        step = self.features.step(lk_img)
        self._auto_adapt()
        green = step.age >= GREEN_AGE
        sky = green & (step.region == REGION_SKY)
        gnd = green & (step.region == REGION_GROUND)
        warming = False
        # Until enough features have matured (start, after a bad frame), younger ones stand in
        # rather than losing the motion of those frames; the result says so.
        if np.count_nonzero(gnd) < 8:
            gnd = step.region == REGION_GROUND
            warming = True
        if np.count_nonzero(sky) < 6:
            sky = (step.region == REGION_SKY) & (step.age >= 3)
        geo = self.geometry
        pool_vals: list[np.ndarray] = []
        pool_w: list[np.ndarray] = []

        # --- sky: rotation and jitter (six features or more)
        n_sky = int(np.count_nonzero(sky))
        rot_sky = None
        if n_sky >= 6:
            s0 = step.prev_und[sky]
            s1 = step.cur_und[sky]
            az0, el0 = geo.azimuth_elevation(s0)
            az1, el1 = geo.azimuth_elevation(s1)
            idx = np.flatnonzero(sky)
            rot_sky = sky_rotation(
                az0,
                el0,
                az1,
                el1,
                cos_tilt=geo.cos_tilt,
                el_parallax=self._sky_parallax(idx, az0, el0),
            )
            self._learn_sky_parallax(idx, az0, az1, rot_sky)
            if math.isfinite(rot_sky.dheading_rad):
                pool_vals.append(rot_sky.per_feature_rad)
                pool_w.append(np.ones(len(rot_sky.per_feature_rad)))
        # --- ground: rigid motion
        n_gnd = int(np.count_nonzero(gnd))
        motion = None
        joint = None
        g0 = g1 = scale = None
        flow_px = 0.0
        u0 = u1 = None
        if n_gnd >= 3:
            u0 = step.prev_und[gnd]
            u1 = step.cur_und[gnd]
        # the jitter fit takes every ground pair (a young feature's one step is as good as
        # an old one's; at night the green ones alone are too few)
        all_gnd = step.region == REGION_GROUND
        if u0 is not None and np.count_nonzero(all_gnd) > n_gnd:
            j0 = step.prev_und[all_gnd]
            j1 = step.cur_und[all_gnd]
        else:
            j0, j1 = u0, u1
        self._update_jitter(rot_sky, j0, j1)
        if n_gnd >= 3:
            h0 = geo.jitter_homography(self._prev_pitch, self._prev_roll)
            h1 = geo.jitter_homography(self._pitch, self._roll)
            g0 = geo.to_ground(u0, h0)
            g1 = geo.to_ground(u1, h1)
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
                flow_px = float(np.hypot(med[0], med[1]))
            prior = 0.0
            if rot_sky and math.isfinite(rot_sky.dheading_rad):
                if abs(rot_sky.dheading_rad) < math.radians(2.0):
                    prior = rot_sky.dheading_rad
            motion = ground_motion(g0, g1, scale, prior)
            if math.isfinite(motion.dheading_rad):
                inl = motion.inliers
                gi = g1[inl]
                r2 = np.maximum((gi * gi).sum(1), 0.01) + geo.height_m**2
                sig_px = self._preset.lk_sigma_px
                sigma_x = np.sqrt(r2) / geo.fx * sig_px
                # along the road one pixel covers (y^2 + h^2) / (f h); `depth_weight_power` < 2
                # trusts the near rows less than that (their flow is the largest and the
                # most likely to be biased by appearance changes)
                p_w = self._preset.depth_weight_power
                sigma_y = r2 ** (0.5 * p_w) / (geo.fy * geo.height_m ** (p_w - 1.0)) * sig_px
                sky_meas = None
                if rot_sky is not None and math.isfinite(rot_sky.dheading_rad):
                    sky_meas = (rot_sky.dheading_rad, max(rot_sky.sigma_rad, 2e-5))
                joint = solve_motion(
                    g0[inl],
                    gi,
                    sigma_x,
                    sigma_y,
                    (motion.dheading_rad, motion.shift_m),
                    sky_meas,
                    self._preset.slip_sigma_m * dt * DEFAULT_FPS,
                )
                samples, weights = ground_rotation_samples(
                    g0, g1, joint.shift_m, inl, self._px_angle
                )
                pool_vals.append(samples)
                pool_w.append(weights)

        # --- mat edges: traced to sub-pixel precision where the known edges should be; the
        # dissertation's Canny + Hough only while an edge is not found that way
        h1 = geo.jitter_homography(self._pitch, self._roll)
        fixes: list[EdgeFix] = []
        lines: list[np.ndarray] = []
        segments = np.zeros((0, 4), np.float32)
        lost_s = self._frames_without_fix * dt
        # Edges every `edge_every` frames (5 fixes a second are plenty to stop drift), the
        # Hough search for a lost edge every fourth.
        # While vibrating without a sky (night), every frame: the edges' vanishing point is
        # then the best measure of the pitch.
        edge_frame = (
            index % max(1, self._preset.edge_every) == 0
            or self._frames_without_fix > 0
            or (self._jitter_gain > 0 and rot_sky is None)
        )
        if self.reference_edges and edge_frame:
            search = min(0.3 + 0.1 * lost_s, 1.2)
            gate_rad = math.radians(min(2.0 + 1.0 * lost_s, 12.0))
            untraced = []
            traced = []
            all_traces = trace_edges(
                grey,
                geo,
                h1,
                self.reference_edges,
                self.pose.heading,
                self.pose.x,
                self._edge_y_range,
                search,
            )
            for ref, trace in zip(self.reference_edges, all_traces):
                f = trace.fix
                if (
                    f is not None
                    and abs(f.heading_rad - self.pose.heading) < gate_rad
                    and abs(f.camera_x_m - self.pose.x) < search + 0.1
                ):
                    fixes.append(f)
                    lines.append(trace.line_raw)
                    traced.append(trace)
                else:
                    untraced.append(ref)
            if len(traced) >= 2 and self._jitter_gain > 0:
                vp = vanishing_pitch(traced, geo, self._preset.vp_point_sigma_px)
                if vp is not None:
                    self._pitch_fix(*vp)
            if untraced and index % 4 == 0:
                band = min(0.35 + 0.1 * lost_s, 1.5)
                mask = edge_band_mask(
                    geo, h1, self.ground_row, untraced, self.pose.heading, self.pose.x, band
                )
                if mask is not None:
                    segments = detect_edge_segments(grey, self.ground_row, self._preset, mask)
                if len(segments):
                    fixes += measure_edges(
                        segments,
                        geo,
                        h1,
                        self.pose.heading,
                        self.pose.x,
                        untraced,
                        gate_m=band,
                        gate_rad=gate_rad,
                    )
        elif not self.reference_edges and index % 4 == 0:
            segments = detect_edge_segments(grey, self.ground_row, self._preset)
        elif not edge_frame:
            segments = self._last_edge_lines
        if lines:
            segments = np.concatenate([np.array(lines, np.float32), segments])
        if edge_frame:
            self._frames_without_fix = 0 if fixes else self._frames_without_fix + 1
            self._last_edge_lines = segments
        self.last_edge_fixes = fixes

        # --- the pool of rotation measurements (shown to the user) and the frame's motion
        vals = np.concatenate(pool_vals) if pool_vals else np.zeros(0)
        status = "ok"
        confidence = 1.0
        shift = np.zeros(2)
        dh = float("nan")
        if joint is not None and math.isfinite(joint.dheading_rad):
            dh = joint.dheading_rad
            shift = joint.shift_m
            # under vibration the raw image flow shakes; the de-jittered shift decides alone
            still_flow = flow_px < STANDSTILL_PX or self._jitter_gain > 0.5
            still_m = STANDSTILL_M * (1.0 + self._jitter_gain) + 0.02 * dt
            # A roller does not stop within one frame: under vibration, a single near-zero
            # step while it was moving is a noisy measurement (smoothed below), not a stop.
            slowing = self._jitter_gain == 0 or math.hypot(*self._smooth_shift) < 2.0 * still_m
            if still_flow and math.hypot(*shift) < still_m and slowing:
                shift = np.zeros(2)
                if abs(dh) < math.radians(0.02):
                    dh = 0.0
                status = "standstill"
            confidence = min(1.0, motion.n_inliers / 15.0)
            if warming:
                status = "warming up" if status == "ok" else status
                confidence = min(confidence, 0.6)
        elif rot_sky is not None and math.isfinite(rot_sky.dheading_rad):
            dh = rot_sky.dheading_rad
            status = "no ground features"
            confidence = 0.3
        else:
            dh = 0.0
            status = "featureless" if len(self.features.pts) < 5 else "warming up"
            confidence = 0.0 if status == "featureless" else 0.2
        if not math.isfinite(dh):
            dh = 0.0
        speed = math.hypot(*shift) / dt
        if speed > MAX_SPEED_M_S or abs(math.degrees(dh)) / dt > MAX_TURN_DEG_S:
            # held: no turn, and the roller keeps the speed it had (zero while not vibrating:
            # there the recent steps are exact and a jump is more likely a bumped camera)
            shift = self._smooth_shift.copy() if self._jitter_gain > 0 else np.zeros(2)
            dh = 0.0
            status = "jump held"
            confidence = 0.0

        x_before, y_before, h_before = self.pose.x, self.pose.y, self.pose.heading
        if self._jitter_gain > 0:
            # Vibration leaves a few mm of noise in each frame's shift that cancels in the
            # position but lengthens the path: smooth the velocity while it is active.
            beta = 1.0 - self._jitter_gain * (1.0 - self._preset.vibration_smoothing)
            self._smooth_shift = (1.0 - beta) * self._smooth_shift + beta * np.asarray(shift)
            if status == "standstill":
                self._smooth_shift = np.zeros(2)
            shift = self._smooth_shift
        else:
            self._smooth_shift = np.asarray(shift, np.float64)
        self.pose.apply(shift, dh)
        self._last_forward = float(shift[1])
        self._keyframe_step(lk_img, status)
        moving = status in ("ok", "warming up")
        corr_h, corr_x = self.filter.correction(self.pose.heading, self.pose.x, fixes, moving)
        self.pose.nudge(corr_h, corr_x)
        if fixes and confidence < 1.0:
            confidence = min(1.0, confidence + 0.2)
        if status in ("ok", "standstill", "warming up"):
            self._bad_run = 0
        # enough image motion at the ground rows to learn the sensor's fixed pattern
        moved = math.hypot(*shift) > 0.25 * STANDSTILL_M_S_LEARN * dt
        self._moving_frames = self._moving_frames + 1 if moved else 0
        self._fpn_travel += math.hypot(*shift)
        motion_w = (
            self.pose.x - x_before,
            self.pose.y - y_before,
            self.pose.heading - h_before,
        )
        self._edge_segments = segments
        self._pool = vals
        return self._result(index, time_s, grey, t_start, motion_w, dt, status, confidence)

    # ------------------------------------------------------------------ sky parallax
    def _sky_parallax(self, idx: np.ndarray, az: np.ndarray, el: np.ndarray) -> np.ndarray:
        """How far each sky feature rises this frame because the camera comes closer (rad).

        A feature at distance D drifts outwards in azimuth by sin(az) s / D and rises by
        sin(el) cos(el) cos(az) s / D for a forward step s. Its 1 / D is fitted from the
        azimuth drift over its life (`_learn_sky_parallax`), starting from the features'
        common value. Uncorrected, the rise reads as the camera pitching by ~1e-5 rad a frame
        with the sign of the driving direction, which scales every distance by 1-2 %."""
        num_den = self.features.parallax[idx]
        prior_w = 2e-4  # the common value counts as a few frames of one feature's drift
        inv_d = (num_den[:, 0] + prior_w * self._inv_dist_common) / (num_den[:, 1] + prior_w)
        return self._last_forward * inv_d * np.sin(el) * np.cos(el) * np.cos(az)

    def _learn_sky_parallax(self, idx, az0, az1, rot_sky) -> None:
        s = self._last_forward
        if not math.isfinite(rot_sky.dheading_rad) or abs(s) < 0.01:
            return
        if math.isfinite(rot_sky.inv_dist):
            self._inv_dist_common = 0.95 * self._inv_dist_common + 0.05 * rot_sky.inv_dist / s
        x = np.sin(az0) * s
        y = az1 - az0 - rot_sky.dheading_rad
        ok = np.abs(y) < 5e-3  # a moving object or a bad track would poison the sums
        par = self.features.parallax
        par[idx[ok], 0] += x[ok] * y[ok]
        par[idx[ok], 1] += x[ok] * x[ok]

    def _update_edge_exclusion(self) -> None:
        band = edge_band_mask(
            self.geometry,
            self.geometry.jitter_homography(self._pitch, self._roll),
            self.ground_row,
            self.reference_edges,
            self.pose.heading,
            self.pose.x,
            self._preset.edge_exclusion_m,
        )
        if band is None:
            self.features.exclude_mask = None
            return
        full = np.full((self.height, self.width), 255, np.uint8)
        full[self.ground_row :][band > 0] = 0
        self.features.exclude_mask = full

    # ------------------------------------------------------------------ keyframes
    def _keyframe_step(self, lk_img: np.ndarray, status: str) -> None:
        """Re-measure the along-road travel over several frames against a keyframe.

        Frame-to-frame Lucas-Kanade is pulled towards zero motion by anything fixed to the
        image (the sensor's pattern that is left, compression blocks): each step comes out a
        little short, and the shortfall adds up (1-5 % on the simulator, worst at night).
        Tracking the same features from a keyframe a few frames back, starting from where the
        frame-to-frame chain put them, the true match is pixels away from "no motion", out of
        that pull's reach. The along-road part of the difference corrects the pose (across the
        road the mat edges are the better reference)."""
        key = self._key
        if status not in ("ok", "standstill") or key is None:
            self._last_status = status
            self._set_keyframe(lk_img)
            return
        self._key_frames += 1
        moved = math.hypot(self.pose.x - key["x"], self.pose.y - key["y"])
        # also after a second of creeping: motion too slow for the frame-to-frame chain
        # (snapped to standstill) still shows against the keyframe
        travel = self._preset.keyframe_travel_m
        if self.features.ground_starved:
            travel = min(travel, self._preset.starved_keyframe_travel_m)
        # and at once when the roller stops: the last metres are settled before it stands,
        # rather than moving the standing roller a second later
        stopping = status == "standstill" and self._last_status != "standstill" and moved > 0.02
        self._last_status = status
        if moved < travel and self._key_frames < 15 and not stopping:
            return
        corr = self._keyframe_correction(lk_img, key)
        if corr is not None:
            self.pose.x += corr[0]
            self.pose.y += corr[1]
        self._set_keyframe(lk_img)

    def _set_keyframe(self, lk_img: np.ndarray) -> None:
        self.features.set_keyframe()
        self._key = {
            "img": lk_img,
            "x": self.pose.x,
            "y": self.pose.y,
            "heading": self.pose.heading,
            "pitch_sum": self._pitch_sum,
            "pitch_sum_var": self._pitch_sum_var,
            "pitch": self._pitch,
            "pitch_var": self._pitch_var * self._jitter_gain**2,
            "roll_sum": self._roll_sum,
        }
        self._key_frames = 0

    def _keyframe_correction(self, lk_img: np.ndarray, key: dict) -> tuple[float, float] | None:
        ft = self.features
        sel = (ft.region == REGION_GROUND) & np.isfinite(ft.key_px[:, 0])
        if np.count_nonzero(sel) < 10:
            return None
        pk = ft.key_px[sel].reshape(-1, 1, 2)
        pc = ft.pts[sel].reshape(-1, 1, 2)
        win = (ft.lk_window, ft.lk_window)
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.002)
        pn, st, _ = cv2.calcOpticalFlowPyrLK(
            key["img"],
            lk_img,
            pk,
            pc.copy(),
            winSize=win,
            maxLevel=1,
            criteria=crit,
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
        )
        pn = pn.reshape(-1, 2)
        ok = (st.ravel() == 1) & (np.abs(pn - pc.reshape(-1, 2)).max(axis=1) < 1.5)
        if np.count_nonzero(ok) < 10:
            return None
        geo = self.geometry
        # the keyframe seen at today's jitter level minus the changes measured since
        # The pitch change since then: the sum of the frames' changes (its error grows with
        # each frame) or the difference of the levels (bounded once the mat edges' vanishing
        # point pins them), whichever is better, or both weighted.
        rel = self._pitch_sum - key["pitch_sum"]
        v_sum = self._pitch_sum_var - key["pitch_sum_var"]
        v_lvl = key["pitch_var"] + self._pitch_var * self._jitter_gain**2
        if v_sum > 0 and v_lvl > 0:
            rel_lvl = self._pitch - key["pitch"]
            rel = (rel / v_sum + rel_lvl / v_lvl) / (1.0 / v_sum + 1.0 / v_lvl)
        key_pitch = self._pitch - rel
        key_roll = self._roll - (self._roll_sum - key["roll_sum"])
        g0 = geo.to_ground(
            geo.undistort(pk.reshape(-1, 2)[ok]), geo.jitter_homography(key_pitch, key_roll)
        )
        g1 = geo.to_ground(geo.undistort(pn[ok]), geo.jitter_homography(self._pitch, self._roll))
        fin = np.all(np.isfinite(g0), 1) & np.all(np.isfinite(g1), 1)
        g0, g1 = g0[fin], g1[fin]
        if len(g0) < 10:
            return None
        r2 = np.maximum((g1 * g1).sum(1), 0.01) + geo.height_m**2
        scale = r2 / (geo.fy * geo.height_m)
        dh_chain = self.pose.heading - key["heading"]
        m = ground_motion(g0, g1, scale, dh_chain)
        if not math.isfinite(m.dheading_rad) or m.n_inliers < 8:
            return None
        sig_px = self._preset.lk_sigma_px
        inl = m.inliers
        joint = solve_motion(
            g0[inl],
            g1[inl],
            np.sqrt(r2[inl]) / geo.fx * sig_px,
            scale[inl] * sig_px,
            (dh_chain, m.shift_m),
            (dh_chain, math.radians(0.05)),
            self._preset.slip_sigma_m * max(self._key_frames, 1),
        )
        c, s = math.cos(key["heading"]), math.sin(key["heading"])
        d = joint.shift_m
        end_x = key["x"] + c * d[0] - s * d[1]
        end_y = key["y"] + s * d[0] + c * d[1]
        ex, ey = end_x - self.pose.x, end_y - self.pose.y
        # along the road only
        hx, hy = -math.sin(self.pose.heading), math.cos(self.pose.heading)
        along = ex * hx + ey * hy
        travel = math.hypot(d[0], d[1])
        if abs(along) > 0.1 * travel + 0.03:
            return None  # implausible: keep the chain
        chain = math.hypot(self.pose.x - key["x"], self.pose.y - key["y"])
        if chain < 0.05 and abs(along) < 0.01:
            return None  # standing: the keyframe sees only its own noise
        return along * hx, along * hy

    # ------------------------------------------------------------------ helpers
    def _edge_range(self) -> tuple[float, float]:
        """Ground distances (m) over which mat edges are traced: from the bottom of the image
        to about 25 m (further, a pixel covers too much road to add precision)."""
        geo = self.geometry
        u = self.width / 2.0
        rows = np.array([[u, self.height - 2.0], [u, float(self.ground_row)]])
        g = geo.to_ground(geo.undistort(rows))
        near = float(g[0, 1]) if np.isfinite(g[0, 1]) else 5.0
        far = float(g[1, 1]) if np.isfinite(g[1, 1]) else 15.0
        return near + 0.3, float(np.clip(max(far, 25.0), near + 3.0, 25.0))

    def _grey(self, image: np.ndarray) -> np.ndarray:
        img = np.asarray(image)
        if img.ndim == 3 and img.shape[2] == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        elif img.ndim == 3 and img.shape[2] == 4:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY)
        elif img.ndim == 3 and img.shape[2] == 1:
            img = img[:, :, 0]
        if img.ndim != 2:
            raise TrackerError(f"A frame must be a grey or colour image; got shape {img.shape}.")
        if img.dtype != np.uint8:
            if img.dtype == np.uint16:
                img = (img >> 8).astype(np.uint8)
            else:
                img = np.clip(img, 0, 255).astype(np.uint8)
        h, w = img.shape
        if (w, h) != (self.image_width, self.image_height):
            raise TrackerError(
                f"The frames are {w}x{h} pixels but the calibration is for "
                f"{self.image_width}x{self.image_height}. Load the calibration and ground plane "
                "of this camera."
            )
        return np.ascontiguousarray(img)

    def _work_image(self, grey: np.ndarray) -> np.ndarray:
        for _ in range(self._levels):
            grey = cv2.pyrDown(grey)
        return grey

    def set_regions(self, sky_row: int, ground_row: int) -> None:
        """Move the sky / ground rows (full-size image rows) between two frames."""
        h = self.image_height
        sky = int(np.clip(sky_row, 0, h))
        gr = int(np.clip(ground_row, sky, h))
        self._rows_full = (sky, gr)
        self.sky_row, self.ground_row = int(sky / self._scale), int(np.ceil(gr / self._scale))
        ft = self.features
        ft.sky_row, ft.ground_row = self.sky_row, self.ground_row
        ft.set_preset(ft.preset)
        ft.reset()
        self.fpn = FixedPatternFilter(self.width, self.height, max(0, self.ground_row - 8))
        self._edge_y_range = self._edge_range()

    def _frame_status(self, grey: np.ndarray) -> str:
        small = grey[::4, ::4]
        mean, std = cv2.meanStdDev(small)
        prev = self._prev_small
        self._prev_small = small.copy()
        if float(std[0, 0]) < 2.0:
            return "black" if float(mean[0, 0]) < 16 else "featureless"
        if (
            prev is not None
            and prev.shape == small.shape
            and cv2.norm(small, prev, cv2.NORM_INF) == 0
        ):
            return "frozen"
        return "ok"

    def _update_jitter(self, rot_sky, u0, u1) -> None:
        """Track the camera's pitch / roll jitter relative to the set-up.

        Each frame gives the change since the last one (distant features: their common
        elevation change; without a sky: the ground features' fit of `ground_jitter`). The sum
        leaks back to zero because the mount's vibration is about its rest position (the set-up
        the homography was made in), which also keeps measurement noise from building up.
        Compensation is only switched on when the frame-to-frame changes are clearly larger than
        the measurement's own noise: driving towards distant features also lifts them a little,
        and on a steady camera that bias would be all the "correction" did."""
        leak = self._preset.jitter_leak
        # Sky and ground measure the change independently; each is weighted by its own
        # standard error of this frame (floored: a fit of a few points can look too good).
        floor = math.radians(0.003)
        est_p: list[tuple[float, float]] = []
        est_r: list[tuple[float, float]] = []
        # Six sky features at least: a handful gave a better pitch by day (distant trees),
        # and a worse one at night (lamps close by, whose parallax is not learnt), than the
        # ground's and the mat edges'.
        if rot_sky is not None and rot_sky.n >= 6 and math.isfinite(rot_sky.dpitch_rad):
            f_sky = max(floor, self._px_angle / math.sqrt(rot_sky.n))
            sp = rot_sky.sigma_pitch_rad if math.isfinite(rot_sky.sigma_pitch_rad) else 1e-3
            est_p.append((rot_sky.dpitch_rad, max(sp, f_sky)))
            if math.isfinite(rot_sky.droll_rad) and math.isfinite(rot_sky.sigma_roll_rad):
                est_r.append((rot_sky.droll_rad, max(rot_sky.sigma_roll_rad, f_sky)))
        # (on a steady camera the sky alone is enough to notice vibration starting)
        if u0 is not None and len(u0) >= 10 and (self._jitter_gain > 0 or not est_p):
            az0, el0 = self.geometry.azimuth_elevation(u0)
            az1, el1 = self.geometry.azimuth_elevation(u1)
            gp, gr, sgp, sgr = ground_jitter(az0, el0, az1, el1, self.geometry.cos_tilt)
            if math.isfinite(gp) and math.isfinite(sgp):
                est_p.append((gp, max(sgp * GROUND_JITTER_SIGMA_SCALE, floor)))
            if math.isfinite(gr) and math.isfinite(sgr):
                est_r.append((gr, max(sgr, floor)))
        dpitch = _inverse_variance_mean(est_p)
        droll = _inverse_variance_mean(est_r)
        self._jitter_sigma = (
            1.0 / math.sqrt(sum(1.0 / (sg * sg) for _, sg in est_p)) if est_p else 0.0
        )
        if not math.isfinite(dpitch):
            self._pitch *= leak
            self._roll *= leak
            self._prev_pitch, self._prev_roll = self._pitch, self._roll
            return
        # How strongly the camera shakes: a robust RMS of the last two seconds' changes
        # (1.48 x their median size), so that a passing car or worker, which throws a few
        # frames' estimates, does not switch the compensation on; known within a few frames.
        self._jitter_recent.append(abs(dpitch))
        if len(self._jitter_recent) > 31:
            self._jitter_recent.pop(0)
        self._jitter_ms = (1.4826 * median(np.array(self._jitter_recent))) ** 2
        self._pitch_acc = leak * (self._pitch_acc + dpitch)
        # the level's error: the leak's pull, the change's own error, and the part of the true
        # jitter the pull takes away
        sig_dp = self._jitter_sigma
        self._pitch_var = (
            leak * leak * self._pitch_var
            + sig_dp * sig_dp
            + (1.0 - leak) ** 2 * self._pitch_acc * self._pitch_acc
        )
        self._roll_acc = (
            leak * (self._roll_acc + droll) if math.isfinite(droll) else leak * self._roll_acc
        )
        # On at once (the pair of frames is always projected with the same level, so
        # switching does not read as motion; a fade would leave the first shaken frames
        # uncorrected), off below 70 % of the threshold (no flapping around it).
        rms = math.sqrt(self._jitter_ms)
        threshold = math.radians(self._preset.vibration_threshold_deg)
        if rms > threshold:
            self._jitter_gain = 1.0
        elif rms < 0.7 * threshold:
            self._jitter_gain = 0.0
        self._pitch = self._jitter_gain * self._pitch_acc
        self._roll = self._jitter_gain * self._roll_acc
        # This frame's pair is projected with the measured change alone: the leak and the
        # fade move the level between frames, where they would read as a step of the roller.
        step_p = self._jitter_gain * dpitch
        step_r = self._jitter_gain * droll if math.isfinite(droll) else 0.0
        self._prev_pitch, self._prev_roll = self._pitch - step_p, self._roll - step_r
        self._pitch_sum += step_p
        self._roll_sum += step_r
        self._pitch_sum_var += (self._jitter_gain * self._jitter_sigma) ** 2

    def _pitch_fix(self, pitch: float, sigma: float) -> None:
        """An absolute measurement of the pitch (the mat edges' vanishing point) corrects the
        level: a Kalman update, skipped when it disagrees beyond 4 standard errors."""
        var_z = sigma * sigma
        innov = pitch - self._pitch_acc
        if innov * innov > 16.0 * (self._pitch_var + var_z):
            return
        k = self._pitch_var / (self._pitch_var + var_z)
        self._pitch_acc += k * innov
        self._pitch_var *= 1.0 - k
        self._pitch = self._jitter_gain * self._pitch_acc

    def _auto_adapt(self) -> None:
        """`auto`: lower the Harris quality level while the ground gives too few corners."""
        ft = self.features
        _, ground_budget = ft.budgets()
        n_ground = int(np.count_nonzero(ft.region == REGION_GROUND))
        if self._preset_name != "auto":
            return  # a fixed preset keeps the dissertation's parameters
        if n_ground < 0.6 * ground_budget:
            ft.quality_scale = max(ft.quality_scale * 0.9, 0.05)
        elif n_ground >= 0.95 * ground_budget:
            ft.quality_scale = min(ft.quality_scale * 1.02, 10.0)

    def _result(self, index, time_s, grey, t_start, motion, dt, status, confidence) -> FrameResult:
        dx, dy, dh = motion
        step_len = math.hypot(dx, dy)
        self._distance += step_len
        speed = step_len / dt if dt > 0 else 0.0
        ft = self.features
        mat = maturity_of(ft.age)
        green = mat == 2
        n_green_sky = int(np.count_nonzero(green & (ft.region == REGION_SKY)))
        n_green_ground = int(np.count_nonzero(green & (ft.region == REGION_GROUND)))
        edges = getattr(self, "_edge_segments", None)
        pool = getattr(self, "_pool", None)
        if status in ("black", "featureless", "frozen"):
            edges = np.zeros((0, 4), np.float32)
            pool = np.zeros(0)
            self._edge_segments = edges
            self._pool = pool
        low = confidence < 0.5
        return FrameResult(
            index=index,
            time_s=time_s,
            x_m=self.pose.x,
            y_m=self.pose.y,
            heading_deg=math.degrees(self.pose.heading),
            dx_m=dx,
            dy_m=dy,
            dheading_deg=math.degrees(dh),
            speed_m_s=speed,
            distance_m=self._distance,
            points=ft.pts * np.float32(self._scale) if self._levels else ft.pts.copy(),
            region=ft.region.copy(),
            maturity=mat,
            edge_lines=(edges if edges is not None else np.zeros((0, 4), np.float32)).astype(
                np.float32
            )
            * np.float32(self._scale),
            heading_pool_deg=np.degrees(pool if pool is not None else np.zeros(0)).astype(
                np.float32
            ),
            n_features=len(ft.pts),
            n_green_sky=n_green_sky,
            n_green_ground=n_green_ground,
            confidence=min(max(float(confidence), 0.0), 1.0),
            low_confidence=bool(low),
            status=status,
            processing_ms=(time.perf_counter() - t_start) * 1000.0,
            sky_row=self._rows_full[0],
            ground_row=self._rows_full[1],
            preset=self._preset_name,
            frame=self._display_frame,
        )
