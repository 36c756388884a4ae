"""Named synthetic scenes mirroring the dissertation's four sites, and writing them to disk.

A scenario = a camera (calibration), a world (site + day/night look), a rolling pattern (the
true trajectory), options (vibration, moving objects, seed, a shorter duration) and the
rendering of each frame. `write_scenario` puts everything a user of RollerPath would have on
disk, plus the truth: video.avi, calibration.yaml, setup.json (the rectangle picks on the mat
edges and the suggested region rows, exactly what a user enters in the homography form),
truth.csv and the true pass map.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator

import cv2
import numpy as np

from app.core.camera import CameraModel
from app.core.evaluation.metrics import Trajectory
from app.core.simulate import textures as tx
from app.core.simulate.city import CityScenario, CitySpec
from app.core.simulate.common import (
    RENDERER_VERSION,
    SimulationCancelled,
    SimulationError,
    camera_ahead_of_axle,
    check_image_size,
    check_lever,
    check_run_options,
    check_yaws,
    cut_to,
    jitter,
    passmap_config_of,
    rectangle_picks,
    run_options,
    start_yaw_of,
    truth_pose,
)
from app.core.simulate.render import Box, Pose, Renderer, project_world
from app.core.simulate.specs import SCENARIOS, ScenarioSpec, scenario_names
from app.core.simulate.trajectory import RollingPattern, rolling_trajectory
from app.core.simulate.writer import write_scenario

__all__ = [
    "RENDERER_VERSION",
    "SCENARIOS",
    "CityScenario",
    "CitySpec",
    "Scenario",
    "ScenarioSpec",
    "SimulationCancelled",
    "SimulationError",
    "make_scenario",
    "scenario_names",
    "write_scenario",
]


def _camera(spec: ScenarioSpec, width: int, height: int) -> CameraModel:
    cam = CameraModel.nominal(
        width, height, spec.hfov_deg, spec.vfov_deg, camera_name="simulated 320x240 LWIR"
    )
    return CameraModel(
        width,
        height,
        cam.camera_matrix,
        np.asarray(spec.distortion, dtype=np.float64).reshape(1, -1),
        avg_reprojection_error=0.0,
        camera_name=f"simulated LWIR camera ({spec.name})",
        extra={"simulated": 1},
    )


def _rolling_pattern(spec: ScenarioSpec, start_yaw_deg: float) -> RollingPattern:
    return RollingPattern(
        lane_width_m=spec.lane_width_m,
        roller_width_m=spec.roller_width_m,
        pass_length_m=spec.pass_length_m,
        passes=spec.passes,
        strips=spec.strips,
        passes_per_strip=spec.passes_per_strip,
        speed_kmh=spec.speed_kmh,
        pause_s=spec.pause_s,
        coverage_length_m=spec.coverage_length_m,
        start_yaw_deg=start_yaw_deg,
    )


def _roller_truth(
    pattern: RollingPattern, fps: float, seed: int, vibration_deg: float, seconds: float | None
) -> Trajectory:
    """The rolling pattern's trajectory (cut to `seconds`) with the camera's pitch/roll jitter."""
    truth = cut_to(rolling_trajectory(pattern, fps, seed=seed), seconds, fps)
    rng = np.random.default_rng([seed, 555])
    n = len(truth)
    truth.extra["pitch_jitter_deg"] = jitter(n, vibration_deg, rng)
    truth.extra["roll_jitter_deg"] = jitter(n, vibration_deg, rng)
    # frame 0 is the reference (the user's picks): no jitter there
    truth.extra["pitch_jitter_deg"][0] = 0.0
    truth.extra["roll_jitter_deg"][0] = 0.0
    return truth


def _build_world(spec: ScenarioSpec, d1_m: float, height_m: float, seed: int) -> tx.World:
    site = (
        tx.county_site(spec.lane_width_m)
        if spec.site == "county"
        else tx.freeway_site(spec.lane_width_m, spec.concrete, spec.joint_skew)
    )
    look = tx.NIGHT if spec.lighting == "night" else tx.DAY
    full_len = spec.pass_length_m + 2.0
    y_range = (-45.0, full_len + 120.0)
    return tx.build_world(
        site,
        look,
        spec.lane_width_m,
        -d1_m,
        y_range,
        height_m,
        seed=spec.world_seed * 1000 + seed,
    )


class Scenario:
    """One synthetic scene: camera, truth, setup and frames (rendered on demand)."""

    def __init__(
        self,
        spec: ScenarioSpec,
        vibration_deg: float = 0.0,
        moving_objects: bool = False,
        seed: int = 0,
        seconds: float | None = None,
        width: int = 320,
        height: int = 240,
    ) -> None:
        check_run_options(vibration_deg, seconds)
        check_image_size(width, height)
        self.spec = spec
        self.name = spec.name
        self.vibration_deg = float(vibration_deg)
        self.moving_objects = bool(moving_objects)
        self.seed = int(seed)
        self.fps = float(spec.fps)
        self.camera = _camera(spec, width, height)
        # tilt so that the horizon sits at horizon_fraction of the height (undistorted image)
        horizon_v = spec.horizon_fraction * height
        self.tilt_deg = math.degrees(math.atan((self.camera.cy - horizon_v) / self.camera.fy))
        self.height_m = float(spec.camera_height_m)
        check_yaws(spec.start_yaw_deg, spec.mount_yaw_deg)
        check_lever(spec.camera_lever_m)
        self.start_yaw_deg = start_yaw_of(spec, self.seed)
        self.mount_yaw_deg = float(spec.mount_yaw_deg)

        pattern = _rolling_pattern(spec, self.start_yaw_deg)
        self.pattern = pattern
        truth = _roller_truth(pattern, self.fps, self.seed, self.vibration_deg, seconds)
        self.camera_lever_m = float(spec.camera_lever_m)
        # the pattern is the drum axle's; the camera rides ahead of it (frame 0 is its origin)
        xc, yc = camera_ahead_of_axle(truth.x_m, truth.y_m, truth.heading_deg, self.camera_lever_m)
        truth.x_m, truth.y_m = xc - xc[0], yc - yc[0]
        # the mat's left edge from the frame-0 camera (the axle is on strip 0's line)
        self.d1_m = pattern.d1_m + float(xc[0])
        n = len(truth)
        self.truth: Trajectory = truth
        self.frame_count = n

        self.world = _build_world(spec, self.d1_m, self.height_m, self.seed)
        self.renderer = Renderer(
            self.camera, self.world, self.height_m, self.tilt_deg, seed=self.seed
        )
        # the camera's automatic gain settles on the first view (deterministic frames in any
        # order: the reference does not depend on which frame is rendered first)
        self.renderer.set_agc_reference(self.pose(0))
        self._paver_y0 = spec.pass_length_m + 45.0
        self._paver_speed = 0.06  # m/s, a typical paving speed (3.6 m/min)
        self._cars = self._plan_traffic()
        self.setup = self._make_setup()

    @property
    def paver_y0_m(self) -> float:
        """Where the paver stands at the start (drawn with --moving-objects; it is there all
        the same: the lane behind it is the mat being rolled)."""
        return self._paver_y0

    @property
    def paver_speed_m_s(self) -> float:
        return self._paver_speed

    # ------------------------------------------------------------------ truth helpers
    def pose(self, i: int) -> Pose:
        """The camera's pose at frame i: the roller's position, its heading plus the mount yaw
        (the truth's heading is the roller's), the vibration."""
        return truth_pose(self.truth, i, self.mount_yaw_deg)

    def project(self, i: int, points_xyz: np.ndarray) -> np.ndarray:
        """World points -> raw pixels of frame i (NaN behind the camera)."""
        raw, depth = project_world(
            self.camera, self.pose(i), self.height_m, self.tilt_deg, points_xyz
        )
        raw[depth <= 0] = np.nan
        return raw

    def mat_edges_x(self) -> tuple[float, float]:
        return -self.d1_m, self.spec.lane_width_m - self.d1_m

    def mat_end_y(self, t_s: float) -> float:
        if not self.moving_objects:
            return 1e9
        return self._paver_y0 + self._paver_speed * t_s

    def boxes(self, t_s: float) -> tuple[Box, ...]:
        if not self.moving_objects:
            return ()
        look = self.world.look
        night = look is tx.NIGHT
        xl, xr = self.mat_edges_x()
        yb = self.mat_end_y(t_s)
        xc = 0.5 * (xl + xr)
        mat = look.surfaces["mat"][0]
        paver = (
            Box(xl - 0.1, xr + 0.1, yb, yb + 2.0, 0.0, 0.7, min(250.0, mat + 35)),  # screed
            Box(xc - 1.4, xc + 1.4, yb + 2.0, yb + 7.5, 0.3, 3.0, 150.0 if night else 165.0),
            Box(xc - 1.6, xc + 1.6, yb + 7.5, yb + 10.0, 0.4, 1.9, 128.0 if night else 145.0),
            Box(xc - 1.2, xc + 1.2, yb + 3.0, yb + 5.5, 3.0, 3.15, 90.0 if night else 120.0),
        )
        # a worker walking up and down the right shoulder at 1.1 m/s
        y_lo, y_hi = 15.0, self.spec.pass_length_m + 30.0
        span = y_hi - y_lo
        ph = (1.1 * t_s + 10.0) % (2 * span)
        yw = y_lo + (ph if ph < span else 2 * span - ph)
        xw = xr + 1.3
        body = 140.0 if night else 150.0
        # legs swing with the stride (1.4 steps per second)
        swing = 0.18 * math.sin(2 * math.pi * 0.7 * t_s)
        worker = (
            Box(xw - 0.17, xw - 0.03, yw - 0.07 + swing, yw + 0.07 + swing, 0.0, 0.85, body),
            Box(xw + 0.03, xw + 0.17, yw - 0.07 - swing, yw + 0.07 - swing, 0.0, 0.85, body),
            Box(xw - 0.21, xw + 0.21, yw - 0.13, yw + 0.13, 0.85, 1.5, body + 8.0),
            Box(xw - 0.1, xw + 0.1, yw - 0.1, yw + 0.1, 1.52, 1.76, body + 22.0),
        )
        return paver + worker + self._traffic(t_s, night)

    def _traffic(self, t_s: float, night: bool) -> tuple[Box, ...]:
        """Cars in the open lanes beside the work zone (same direction on a freeway, oncoming
        on a county road): fast movers a tracker has to reject as outliers."""
        y_cam = float(np.interp(t_s, self.truth.time_s, self.truth.y_m))
        out: list[Box] = []
        body = 100.0 if night else 125.0
        for lane_x, direction, times, speeds in self._cars:
            # the car passes the origin (y = 0) at time t0, heading `direction` along y
            y = direction * speeds * (t_s - times)
            near = np.nonzero((y - y_cam > -15.0) & (y - y_cam < 350.0))[0]
            for k in near:
                yc = float(y[k])
                front = yc + 2.25 * direction
                out.extend(
                    (
                        Box(lane_x - 0.9, lane_x + 0.9, yc - 2.25, yc + 2.25, 0.25, 1.0, body),
                        Box(
                            lane_x - 0.75,
                            lane_x + 0.75,
                            yc - 1.2 * direction - 0.01,
                            yc + 0.6 * direction,
                            1.0,
                            1.45,
                            body - 20.0,
                        ),
                        # the warm engine bay at the front
                        Box(
                            lane_x - 0.85,
                            lane_x + 0.85,
                            min(front, front - 1.0 * direction),
                            max(front, front - 1.0 * direction),
                            0.3,
                            0.95,
                            body + 35.0,
                        ),
                    )
                )
        # boxes with reversed extents (oncoming cabin) are put in order
        return tuple(
            Box(
                min(b.x0, b.x1),
                max(b.x0, b.x1),
                min(b.y0, b.y1),
                max(b.y0, b.y1),
                b.z0,
                b.z1,
                b.value,
            )
            for b in out
        )

    def _plan_traffic(self) -> list:
        """(lane x, direction, pass times, speeds) of the cars in each open lane."""
        if not self.moving_objects:
            return []
        rng = np.random.default_rng([self.seed, 777])
        xl = -self.d1_m
        if self.spec.site == "county":
            lanes = [(xl - 1.65, -1, (15.0, 22.0), 20.0)]  # oncoming, 55-80 km/h
        else:
            lanes = [(xl - 1.83, 1, (20.0, 27.0), 14.0), (xl - 5.49, 1, (22.0, 30.0), 10.0)]
        duration = float(self.truth.time_s[-1]) + 60.0
        out = []
        for lane_x, direction, (v_lo, v_hi), mean_gap in lanes:
            passing: list[float] = []
            t = -30.0 + rng.exponential(mean_gap)
            while t < duration:
                passing.append(t)
                t += 2.0 + rng.exponential(mean_gap)
            times = np.array(passing)
            out.append((lane_x, direction, times, rng.uniform(v_lo, v_hi, len(times))))
        return out

    # ------------------------------------------------------------------ frames
    def render_frame(self, i: int) -> np.ndarray:
        """Frame i (grey uint8 H x W); deterministic for the scenario's seed."""
        if not 0 <= i < self.frame_count:
            raise IndexError(i)
        t = float(self.truth.time_s[i])
        cv2.setRNGSeed(int((self.seed * 1_000_003 + i * 7919 + 17) % (2**31 - 1)))
        return self.renderer.render(
            self.pose(i), t, boxes=self.boxes(t), mat_end_y=self.mat_end_y(t)
        )

    def iter_frames(self) -> Iterator[np.ndarray]:
        for i in range(self.frame_count):
            yield self.render_frame(i)

    # ------------------------------------------------------------------ setup.json
    def _make_setup(self) -> dict:
        spec = self.spec
        w = spec.lane_width_m
        d1, d3 = self.d1_m, spec.d3_m
        # the picks are the mat rectangle seen by the frame-0 camera, panned by the start yaw
        # and the mount yaw: the homography they give is the mat's frame
        nominal = self.pose(0)
        iw, ih = self.camera.image_width, self.camera.image_height
        # the nearest rectangle whose corners are all in view (a wide lane needs it further)
        picks, d2 = rectangle_picks(
            lambda ground: project_world(
                self.camera, nominal, self.height_m, self.tilt_deg, ground
            )[0],
            d1,
            w,
            spec.d2_m,
            d3,
            (iw, ih),
            f"The mat edges of a {w:g} m lane do not fit in the camera's view for the "
            "homography picks; use a narrower lane.",
        )
        horizon_und = self.camera.cy - self.camera.fy * math.tan(math.radians(self.tilt_deg))
        horizon_raw = float(
            self.camera.distort_points(np.array([[self.camera.cx, horizon_und]]))[0, 1]
        )
        sky_row = int(round(horizon_raw - 0.06 * ih))
        ground_row = int(round(horizon_raw + 0.125 * ih))
        return {
            "scenario": spec.name,
            "description": spec.description,
            "image_width": iw,
            "image_height": ih,
            "fps": self.fps,
            "points_px": [[round(float(u), 3), round(float(v), 3)] for u, v in picks],
            "points_order": "near-left, near-right, far-right, far-left (raw pixels)",
            "lane_width_m": w,
            "d1_m": round(d1, 6),
            "d2_m": d2,
            "d3_m": d3,
            "camera_height_m": self.height_m,
            "tilt_deg": round(self.tilt_deg, 6),
            "horizon_row": round(horizon_raw, 3),
            "sky_row": sky_row,
            "ground_row": ground_row,
            "roller_width_m": spec.roller_width_m,
            "required_passes": spec.required_passes,
            "cell_size_m": 0.1,
            "reference_offset_m": 0.0 - self.camera_lever_m,  # the drum line (no -0.0)
            "camera_lever_m": self.camera_lever_m,
            "pass_length_m": spec.pass_length_m,
            "coverage_length_m": round(self.truth.path_length_m(), 3),
            "nominal_coverage_length_m": spec.coverage_length_m,
            "passes": spec.passes,
            "frame_count": self.frame_count,
            "duration_s": round(float(self.truth.time_s[-1]), 4),
            "lighting": spec.lighting,
            "site": spec.site,
            **run_options(self),
            "ground_frame": "homography: y along the picked mat edges, x right, origin at the "
            "camera foot point at frame 0; heading CCW from +y, the roller's",
            "renderer_version": RENDERER_VERSION,
        }

    def passmap_config(self):
        return passmap_config_of(self.setup)


def make_scenario(
    name: str,
    vibration_deg: float = 0.0,
    moving_objects: bool = False,
    seed: int = 0,
    seconds: float | None = None,
    width: int | None = None,
    height: int | None = None,
    **overrides,
) -> Scenario | CityScenario:
    """A named scenario; keyword overrides change ScenarioSpec (or CitySpec) fields
    (pass_length_m, passes, lane_width_m, roller_width_m, strips, start_yaw_deg,
    mount_yaw_deg, ...). width/height None: the scenario's own image size."""
    spec = SCENARIOS.get(name)
    if spec is None:
        raise SimulationError(f"Unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}.")
    if isinstance(spec, CitySpec):
        if overrides:
            fields = {f.name for f in dataclasses.fields(CitySpec)}
            bad = sorted(set(overrides) - fields)
            if bad:
                raise SimulationError(
                    f"Unknown option(s) for the street scene {name}: {', '.join(bad)}."
                )
            spec = dataclasses.replace(
                spec, **{k: v for k, v in overrides.items() if v is not None}
            )
        return CityScenario(spec, vibration_deg, moving_objects, seed, seconds, width, height)
    width = 320 if width is None else width
    height = 240 if height is None else height
    if overrides:
        fields = {f.name for f in dataclasses.fields(ScenarioSpec)}
        bad = sorted(set(overrides) - fields)
        if bad:
            raise SimulationError(f"Unknown scenario option(s): {', '.join(bad)}.")
        clean = {k: v for k, v in overrides.items() if v is not None}
        if "pass_length_m" in clean or "passes" in clean:
            clean.setdefault("coverage_length_m", None)
        spec = dataclasses.replace(spec, **clean)
        _check_spec(spec)
    return Scenario(spec, vibration_deg, moving_objects, seed, seconds, width, height)


def _check_spec(spec: ScenarioSpec) -> None:
    problems = []
    if not (1.0 <= spec.lane_width_m <= 8.0):
        problems.append("lane width must be 1-8 m")
    if not (0.5 <= spec.roller_width_m <= min(4.0, spec.lane_width_m + 0.2)):
        problems.append("roller width must be 0.5-4 m and not wider than the lane")
    if not (3.0 <= spec.pass_length_m <= 1000.0):
        problems.append("pass length must be 3-1000 m")
    if not (1 <= spec.passes <= 200):
        problems.append("passes must be 1-200")
    if not (1 <= spec.strips <= 6):
        problems.append("strips must be 1-6")
    if problems:
        raise SimulationError("Invalid scenario options: " + "; ".join(problems) + ".")
