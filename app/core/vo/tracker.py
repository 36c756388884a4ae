"""The tracking engine: one camera frame in, one pose out (monocular visual odometry).

Per frame (DESIGN.md, the method), each step a stage with its own state and tests:

1. Check the frame: black, featureless or frozen (identical to the last) frames are flagged
   low-confidence and add no motion (`Tracker._frame_status`).
2. Track and top up the Harris features of the sky and ground regions (`features`), on an
   image freed of the sensor's fixed pattern (`fpn`).
3. Vibration: the camera's pitch and roll jitter on its mount, from the sky's and the
   ground's common shifts and the mat edges' vanishing point (`jitter.JitterEstimator`); each
   frame pair is projected with the measured change alone (`geometry`).
4. Rotation and translation: the sky features' azimuth changes (`measure.measure_sky`) and the
   ground features' rigid motion on the ground plane, solved jointly with the roller's motion
   model and robust to moving objects (`measure.measure_ground`); the mat edges traced where
   the pose predicts them give absolute fixes (`edgefix.EdgeFixer`).
5. The motion gate (`gate.MotionGate`): near-zero motion snaps to zero (standing still adds
   no drift); an implausible step (a sudden jump) is held and flagged.
6. Integration: the step is chained into the pose (`odometry.PoseIntegrator`), the along-road
   travel re-measured against a keyframe (`keyframe.KeyframeCorrector`), and heading and
   lateral position pulled towards the mat edges' fixes (`edgefix`).

`Tracker.process` is the only entry point; the GUI, the CLI and the tests call it per frame.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import cv2
import numpy as np

from app.core.camera import CameraModel
from app.core.vo.edgefix import EdgeFixer, reference_edges
from app.core.vo.features import (
    PRESETS,
    REGION_GROUND,
    REGION_SKY,
    FeatureTracker,
    Preset,
    PresetName,
    maturity_of,
)
from app.core.vo.fpn import FixedPatternFilter
from app.core.vo.frame import (
    FrameChecker,
    FrameResult,
    TrackerConfig,
    TrackerError,
    preset_for,
    to_grey,
    work_view,
)
from app.core.vo.gate import MotionGate, Step, compose
from app.core.vo.heading import EdgeFix, PoseFilter, SkyRotation
from app.core.vo.jitter import JitterEstimator
from app.core.vo.keyframe import KeyframeCorrector
from app.core.vo.measure import (
    GroundMeasurement,
    SkyParallax,
    drop_edge_like,
    drop_off_plane,
    jitter_pairs,
    learn_lift,
    measure_ground,
    measure_sky,
    select_features,
)
from app.core.vo.odometry import PoseIntegrator
from app.core.vo.predict import bottom_px_per_m, motion_predictor, pyramid_levels
from app.core.vo.revisit import RevisitCorrector
from app.core.vo.status import FrameStatus

__all__ = [
    "PRESETS",
    "FrameResult",
    "FrameStatus",
    "Preset",
    "PresetName",
    "Tracker",
    "TrackerConfig",
    "TrackerError",
    "preset_for",
]

DEFAULT_FPS = 15.0
STANDSTILL_M_S_LEARN = 1.2  # m/s: the road slides enough to learn the sensor pattern from
BEYOND_PROFILE_CONFIDENCE = 0.4  # motion beyond the roller profile: tracked, low confidence
# no mat-edge fixes while turning faster than this (deg/s): a roller follows its lane at well
# under 1 deg/s and turns at the ends of a pass, where the lane's edges are not in view
EDGE_MAX_TURN_DEG_S = 6.0
# frames without ground features over which the last speed is kept (then: no translation)
DEAD_RECKON_FRAMES = 3
# A ground fit on fewer inliers than this cannot show an outlier among them (a rigid motion
# has three unknowns): with the distant features' rotation and a last step at hand, such a
# frame is dead-reckoned like one without ground features
FEW_GROUND_INLIERS = 5


class Tracker:
    """Monocular visual odometry of the roller camera; call `process` once per frame."""

    def __init__(self, camera: CameraModel, ground, config: TrackerConfig | None = None):
        config = config or TrackerConfig()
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
        # Large frames are processed at a reduced size (a factor of 2 per pyramid level)
        self._levels, self.geometry = work_view(
            camera, np.asarray(ground.homography, np.float64), self._preset.max_work_width
        )
        self._scale = float(2**self._levels)
        self.width = self.geometry.camera.image_width
        self.height = self.geometry.camera.image_height
        sky = config.sky_row if config.sky_row is not None else ground.sky_row
        gr = config.ground_row if config.ground_row is not None else ground.ground_row
        self._set_rows(sky, gr)
        self.features = FeatureTracker(
            self.width,
            self.height,
            self.sky_row,
            self.ground_row,
            self._preset,
            undistort=lambda px: self.geometry.undistort(px),
        )
        self.pose = PoseIntegrator()
        # one LK pixel of azimuth: the precision of one rotation sample (sky or ground)
        self._px_angle = 0.1 / camera.fx
        self.jitter = JitterEstimator(self.geometry, self._px_angle)
        self.edges = EdgeFixer(
            self.geometry, reference_edges(ground), self.width, self.height, self.ground_row
        )
        self.gate = MotionGate(config.max_speed_mps, config.max_turn_rate_dps)
        # the roller's forward direction against the camera-fixed ground frame: the camera's
        # pan against the picked rectangle, less the camera's yaw on its mount
        self.axis_rad = self.geometry.pan_rad - math.radians(config.mount_yaw_deg)
        self.keyframes = KeyframeCorrector(self.geometry, self.axis_rad)
        self.keyframes.lever_m = float(config.camera_lever_m)
        if config.revisits:
            self.keyframes.revisits = RevisitCorrector(self.geometry, self.axis_rad)
        self._low_frames = 0
        # the fastest profile motion in one frame, at most 1 m (what LK is built for)
        self._deep_levels = pyramid_levels(
            self.geometry,
            self.features,
            min(config.max_speed_mps / DEFAULT_FPS, 1.0),
        )
        self._px_per_m = bottom_px_per_m(self.geometry, self.features)
        self._lk_reach_px = (self.features.lk_window // 2) * 2.0**self.features.lk_levels
        self._frames = 0
        # distant features drift away from the direction of travel: the roller's axis
        # (counter-clockwise) is azimuth -axis (positive right) in the level frame
        self.parallax = SkyParallax(travel_az=-self.axis_rad)
        self.parallax.lever_m = float(config.camera_lever_m)
        # the keyframe's level change from the sky features takes off their rise
        self.keyframes.parallax = self.parallax
        self.fpn = FixedPatternFilter(self.width, self.height, max(0, self.ground_row - 8))
        self._index = 0
        self._last_time: float | None = None
        self.checker = FrameChecker()
        self._distance = 0.0
        self._bad_run = 0
        self._no_ground_run = 0  # frames in a row with the sky's rotation only
        self._moving_frames = 0
        self._fpn_travel = 0.0
        self._display_frame: np.ndarray | None = None
        self._edge_segments = np.zeros((0, 4), np.float32)
        self._pool = np.zeros(0)

    def _set_rows(self, sky_row: int, ground_row: int) -> None:
        h = self.image_height
        sky = int(np.clip(sky_row, 0, h))
        gr = int(np.clip(ground_row, sky, h))
        self._rows_full = (sky, gr)
        self.sky_row, self.ground_row = int(sky / self._scale), int(np.ceil(gr / self._scale))

    # ------------------------------------------------------------------ compatibility
    @property
    def filter(self) -> PoseFilter:
        return self.edges.filter

    @property
    def reference_edges(self) -> list[float]:
        return self.edges.reference_edges

    @property
    def last_edge_fixes(self) -> list[EdgeFix]:
        return self.edges.last_fixes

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

    # ------------------------------------------------------------------ run summary
    def stats(self) -> dict:
        """What the run's tracking was like: held frames, low confidence, and warnings that
        name the profile limit when the motion went beyond it (never a silent freeze)."""
        cfg = self.config
        out = self.gate.report(cfg.max_speed_mps, cfg.max_turn_rate_dps)
        out["frames"] = self._frames
        out["low_confidence_frames"] = self._low_frames
        out["profile"]["mount_yaw_deg"] = cfg.mount_yaw_deg
        out["profile"]["camera_lever_m"] = cfg.camera_lever_m
        out["start_heading_deg"] = round(math.degrees(self.axis_rad), 4)
        rv = self.keyframes.revisits
        if rv is not None:
            st = rv.stats
            out["revisits"] = {
                "places": st.places,
                "matches": st.matches,
                "rejected": st.rejected,
                "fed_m": round(st.fed_m, 3),
            }
        return out

    # ------------------------------------------------------------------ per frame
    def process(self, image: np.ndarray, time_s: float | None = None) -> FrameResult:
        t_start = time.perf_counter()
        index, time_s, dt, grey = self._next_frame(image, time_s)
        # 1. the frame itself
        status = self.checker.status(grey)
        if status is not FrameStatus.OK:
            self._bad_run += 1
            if status is not FrameStatus.FROZEN:
                self.features.reset()
            return self._result(index, time_s, t_start, (0.0, 0.0, 0.0), 0.0, status, 0.0)
        # 2. features
        lk_img = self._tracking_image(grey)
        if (
            self._preset.edge_exclusion_m > 0
            and self.reference_edges
            and index % max(1, self._preset.detect_every) == 0
        ):
            self._update_edge_exclusion()
        step = self.features.step(lk_img, *self._prediction(dt))
        self._auto_adapt()
        sel = drop_edge_like(select_features(step), lk_img, self.features.lk_window)
        if self._preset.off_plane_check:
            sel = drop_off_plane(sel, self.features)
        # 3. vibration (the sky's fit is also step 4's rotation)
        rot_sky = measure_sky(
            self.geometry,
            sel.step,
            sel.sky,
            self.parallax,
            self.features,
            steady=not self.jitter.active,
        )
        self.jitter.update(rot_sky, *jitter_pairs(sel), self._preset)
        # 4. rotation and translation, and the mat edges' absolute fixes
        ground = measure_ground(
            self.geometry,
            sel.step,
            sel.ground,
            self.jitter.homographies(),
            rot_sky,
            self._preset,
            dt,
            self._px_angle,
            self.axis_rad,
            self.gate.predicted(dt),
            self.config.camera_lever_m,
        )
        if self._preset.off_plane_check:
            learn_lift(self.features, ground)
        fixes, segments = self.edges.measure(
            grey,
            index,
            dt,
            self.ground_row,
            self.pose,
            self.jitter,
            self._preset,
            sky_missing=rot_sky is None,
        )
        if fixes and self._turning_fast():
            fixes = []
        pool = [rot_sky.per_feature_rad] if rot_sky and _finite_rotation(rot_sky) else []
        if ground.samples is not None:
            pool.append(ground.samples)
        # 5. the gate: standstill, jump
        shift, dh, status, confidence = self._decide(ground, rot_sky, sel.warming, dt)
        # 6. integration, keyframe re-measurement and the mat edges' pull
        motion = self._integrate(lk_img, shift, dh, status, fixes, dt)
        if fixes and confidence < 1.0:
            confidence = min(1.0, confidence + 0.2)
        self._edge_segments = segments
        self._pool = np.concatenate(pool) if pool else np.zeros(0)
        return self._result(index, time_s, t_start, motion, dt, status, confidence)

    def _next_frame(
        self, image: np.ndarray, time_s: float | None
    ) -> tuple[int, float, float, np.ndarray]:
        """(index, time, time step, work image) of the next frame."""
        full = to_grey(image, self.image_width, self.image_height)
        self._display_frame = full
        index = self._index
        self._index += 1
        t = index / DEFAULT_FPS if time_s is None else float(time_s)
        dt = 1.0 / DEFAULT_FPS
        if self._last_time is not None and t > self._last_time:
            dt = t - self._last_time
        self._last_time = t
        return index, t, dt, self._work_image(full)

    def _tracking_image(self, grey: np.ndarray) -> np.ndarray:
        """The image LK tracks: the sensor's fixed pattern removed, optionally blurred."""
        lk_img = self.fpn.apply(grey) if self._preset.fpn_filter else grey
        if self._preset.prefilter_sigma > 0:
            lk_img = cv2.GaussianBlur(lk_img, (0, 0), self._preset.prefilter_sigma)
        # learn the pattern from frames in which the road has slid on by a few pixels since
        # the last lesson (slow creeping would teach it the scene instead)
        if self._preset.fpn_filter and self._moving_frames >= 2 and self._fpn_travel > 0.08:
            self.fpn.update(grey)
            self._fpn_travel = 0.0
        return lk_img

    def _prediction(self, dt: float) -> tuple[Callable | None, int | None]:
        """(predictor, pyramid depth) for this frame's tracking: the last measured step,
        scaled to this frame's time step, seeds Lucas-Kanade; without one (the start, after
        a gap) the pyramid is made deep enough for the fastest motion of the profile."""
        last = self.gate.last
        if last is None:
            return None, self._deep_levels
        k = dt / last.dt if last.dt > 0 else 1.0
        # while vibrating, the smoothed velocity (each raw step shakes by centimetres)
        shift = self.gate.smooth_shift if self.jitter.active else last.shift
        # the largest image shift the step makes (the bottom row): within the window's
        # half-width the base level finds it alone, and the plain search is cheaper; beyond
        # it the coarse levels must find it first, and on road texture (lane markings,
        # cracks, repeated patches) they lock onto a near-match short of the true shift,
        # which reads as travel lost: start each search where the last step predicts
        shift_px = (abs(float(shift[1])) * self._px_per_m + self.geometry.fx * abs(last.dh)) * k
        if shift_px < self.features.lk_window // 2:
            return None, None
        h = self.jitter.current_homography()
        return motion_predictor(self.geometry, h, shift * k, last.dh * k), None

    def _decide(
        self,
        ground: GroundMeasurement,
        rot_sky: SkyRotation | None,
        warming: bool,
        dt: float,
    ) -> tuple[np.ndarray, float, FrameStatus, float]:
        """(shift, dheading, status, confidence) of the frame, through the motion gate."""
        status = FrameStatus.OK
        confidence = 1.0
        shift = np.zeros(2)
        joint, gain = ground.joint, self.jitter.gain
        sky_ok = rot_sky is not None and _finite_rotation(rot_sky)
        too_few = (
            ground.motion is not None
            and ground.motion.n_inliers < FEW_GROUND_INLIERS
            and sky_ok
            and self.gate.predicted(dt) is not None
            and self._no_ground_run < DEAD_RECKON_FRAMES
        )
        if too_few:
            joint = None
        if joint is not None and ground.motion is not None and math.isfinite(joint.dheading_rad):
            self._no_ground_run = 0
            dh = joint.dheading_rad
            shift = joint.shift_m
            settled = self.features.settled()  # (keeps its own anchor: once a frame)
            if self.gate.standstill(shift, ground.flow_px, gain, dt, settled):
                shift = np.zeros(2)
                if abs(dh) < math.radians(0.02):
                    dh = 0.0
                status = FrameStatus.STANDSTILL
            confidence = min(1.0, ground.motion.n_inliers / 15.0)
            if warming:
                status = FrameStatus.WARMING_UP if status is FrameStatus.OK else status
                confidence = min(confidence, 0.6)
        elif sky_ok:
            assert rot_sky is not None
            dh = rot_sky.dheading_rad
            status = FrameStatus.NO_GROUND
            confidence = 0.3
            self._no_ground_run += 1
            predicted = self.gate.predicted(dt)
            if predicted is not None and self._no_ground_run <= DEAD_RECKON_FRAMES:
                # a vehicle keeps its speed over a few frames without road features (a car
                # swinging into a turn, the road leaving the view): standing still there
                # lost half a metre a frame
                shift = predicted[0]
        else:
            dh = 0.0
            few = len(self.features.pts) < 5
            status = FrameStatus.FEATURELESS if few else FrameStatus.WARMING_UP
            confidence = 0.0 if few else 0.2
        if not math.isfinite(dh):
            dh = 0.0
        if status is FrameStatus.STANDSTILL:
            self.gate.settle(Step(np.zeros(2), dh, dt))
        elif status in (FrameStatus.OK, FrameStatus.WARMING_UP, FrameStatus.NO_GROUND) and (
            joint is not None or status is FrameStatus.NO_GROUND
        ):
            translation = status is not FrameStatus.NO_GROUND
            d = self.gate.judge(Step(np.asarray(shift, np.float64), dh, dt), gain, translation)
            if d.held:
                return self.gate.held_applied, 0.0, FrameStatus.JUMP_HELD, 0.0
            if d.catch_up is not None:
                both = compose(d.catch_up, Step(np.asarray(shift, np.float64), dh, dt))
                shift, dh = both.shift, both.dh
            if d.beyond_profile:
                confidence = min(confidence, BEYOND_PROFILE_CONFIDENCE)
        else:
            self.gate.settle(None)
        return shift, dh, status, confidence

    def _integrate(
        self,
        lk_img: np.ndarray,
        shift: np.ndarray,
        dh: float,
        status: FrameStatus,
        fixes: list[EdgeFix],
        dt: float,
    ) -> tuple[float, float, float]:
        """Apply the step, the keyframe's and the edges' corrections: the world motion."""
        pose = self.pose
        x_before, y_before, h_before = pose.x, pose.y, pose.heading
        shift = self.gate.smooth(
            shift,
            status is FrameStatus.STANDSTILL,
            self.jitter.gain,
            self._preset.vibration_smoothing,
        )
        shift = self.gate.smooth_lateral(
            shift,
            self.axis_rad,
            dh,
            dt,
            status is FrameStatus.STANDSTILL,
            self.config.camera_lever_m,
        )
        pose.apply(shift, dh)
        # the step along the direction of travel (x right, y forward in the level frame)
        taz = self.parallax.travel_az
        self.parallax.last_forward = float(shift[0] * math.sin(taz) + shift[1] * math.cos(taz))
        # ... and the lever's swing across it (the model's, not the fit's sideways noise: over
        # its axle the camera does not move sideways, and a vibrating roller's few millimetres
        # of fitted sideways shake taught the sky's distances noise, freeway-day-b vibration
        # high 0.39 -> 0.83 % per pass)
        self.parallax.last_sideways = -self.config.camera_lever_m * dh
        self.keyframes.step(lk_img, status, pose, self.features, self.jitter, self._preset)
        moving = status in (FrameStatus.OK, FrameStatus.WARMING_UP)
        self.edges.correct(pose, fixes, moving)
        if status.tracked:
            self._bad_run = 0
        # enough image motion at the ground rows to learn the sensor's fixed pattern
        moved = math.hypot(*shift) > 0.25 * STANDSTILL_M_S_LEARN * dt
        self._moving_frames = self._moving_frames + 1 if moved else 0
        self._fpn_travel += math.hypot(*shift)
        return pose.x - x_before, pose.y - y_before, pose.heading - h_before

    def _turning_fast(self) -> bool:
        """The last step turned faster than EDGE_MAX_TURN_DEG_S: a mat edge (a straight line
        along the lane) is not what the fixer sees then, but a kerb of the street turned
        into, a shadow or a cross line, and a fix would pull the heading back from the turn
        (city-car: 0.2 degrees a frame at the start of each turn)."""
        last = self.gate.last
        if last is None or last.dt <= 0:
            return False
        return abs(math.degrees(last.dh)) / last.dt > EDGE_MAX_TURN_DEG_S

    def _update_edge_exclusion(self) -> None:
        self.features.exclude_mask = self.edges.exclusion_mask(
            self.pose, self.jitter, self.ground_row, self._preset.edge_exclusion_m
        )

    # ------------------------------------------------------------------ helpers
    def _work_image(self, grey: np.ndarray) -> np.ndarray:
        for _ in range(self._levels):
            grey = cv2.pyrDown(grey)
        return grey

    def set_regions(self, sky_row: int, ground_row: int) -> None:
        """Move the sky / ground rows (full-size image rows) between two frames."""
        self._set_rows(sky_row, ground_row)
        ft = self.features
        ft.sky_row, ft.ground_row = self.sky_row, self.ground_row
        ft.set_preset(ft.preset)
        ft.reset()
        self.fpn = FixedPatternFilter(self.width, self.height, max(0, self.ground_row - 8))
        self.edges.set_ground_row(self.ground_row)

    def _auto_adapt(self) -> None:
        """`auto`: lower the Harris quality level while the ground gives too few corners."""
        ft = self.features
        _, ground_budget = ft.budgets()
        n_ground = int(np.count_nonzero(ft.region == REGION_GROUND))
        if self._preset_name != PresetName.AUTO:
            return  # a fixed preset keeps the dissertation's parameters
        if n_ground < 0.6 * ground_budget:
            ft.quality_scale = max(ft.quality_scale * 0.9, 0.05)
        elif n_ground >= 0.95 * ground_budget:
            ft.quality_scale = min(ft.quality_scale * 1.02, 10.0)

    def _result(
        self,
        index: int,
        time_s: float,
        t_start: float,
        motion: tuple[float, float, float],
        dt: float,
        status: FrameStatus,
        confidence: float,
    ) -> FrameResult:
        dx, dy, dh = motion
        self._frames += 1
        self._low_frames += int(confidence < 0.5)
        step_len = math.hypot(dx, dy)
        self._distance += step_len
        speed = step_len / dt if dt > 0 else 0.0
        ft = self.features
        mat = maturity_of(ft.age)
        green = mat == 2
        if status.unusable:
            self._edge_segments = np.zeros((0, 4), np.float32)
            self._pool = np.zeros(0)
        return FrameResult(
            index=index,
            time_s=time_s,
            x_m=self.pose.x,
            y_m=self.pose.y,
            heading_deg=math.degrees(self.pose.heading + self.axis_rad),
            dx_m=dx,
            dy_m=dy,
            dheading_deg=math.degrees(dh),
            speed_m_s=speed,
            distance_m=self._distance,
            points=ft.pts * np.float32(self._scale) if self._levels else ft.pts.copy(),
            region=ft.region.copy(),
            maturity=mat,
            edge_lines=self._edge_segments.astype(np.float32) * np.float32(self._scale),
            heading_pool_deg=np.degrees(self._pool).astype(np.float32),
            n_features=len(ft.pts),
            n_green_sky=int(np.count_nonzero(green & (ft.region == REGION_SKY))),
            n_green_ground=int(np.count_nonzero(green & (ft.region == REGION_GROUND))),
            confidence=min(max(float(confidence), 0.0), 1.0),
            low_confidence=bool(confidence < 0.5),
            status=status,
            processing_ms=(time.perf_counter() - t_start) * 1000.0,
            sky_row=self._rows_full[0],
            ground_row=self._rows_full[1],
            preset=self._preset_name,
            frame=self._display_frame,
        )


def _finite_rotation(rot: SkyRotation | None) -> bool:
    return rot is not None and math.isfinite(rot.dheading_rad)
