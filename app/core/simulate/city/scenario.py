"""A street scenario: the trajectory, the world, traffic, frames and setup.json (same interface as Scenario)."""

from __future__ import annotations

import math
from collections.abc import Iterator

import cv2
import numpy as np

from app.core.camera import CameraModel
from app.core.simulate.city.build import build_city
from app.core.simulate.city.renderer import CityRenderer
from app.core.simulate.city.route import city_trajectory
from app.core.simulate.city.spec import (
    LANE_HALF_M,
    LOOKS,
    MAX_LEAD_M,
    MAX_TAIL_M,
    SURFACES,
    CitySpec,
)
from app.core.simulate.city.world import Solid
from app.core.simulate.common import (
    RENDERER_VERSION,
    SimulationError,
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
from app.core.simulate.render import Pose, camera_rotation


# ===================================================================== the scenario
class CityScenario:
    """A street scene: camera, truth, setup and frames (rendered on demand); the same
    interface as scenarios.Scenario where write_scenario and the bench use it."""

    def __init__(
        self,
        spec: CitySpec,
        vibration_deg: float = 0.0,
        moving_objects: bool = False,
        seed: int = 0,
        seconds: float | None = None,
        width: int | None = None,
        height: int | None = None,
    ) -> None:
        _check_options(spec, vibration_deg, seconds)
        width, height = _image_size(spec, width, height)
        self.spec = spec
        self.name = spec.name
        self.vibration_deg = float(vibration_deg)
        self.moving_objects = bool(moving_objects)
        self.seed = int(seed)
        self.fps = float(spec.fps)
        self.camera = _car_camera(spec, width, height)
        self.tilt_deg = float(spec.tilt_deg)
        self.height_m = float(spec.camera_height_m)
        self.start_yaw_deg = start_yaw_of(spec, self.seed)
        self.mount_yaw_deg = float(spec.mount_yaw_deg)
        truth, start = city_trajectory(spec, self.start_yaw_deg)
        truth = cut_to(truth, seconds, self.fps)
        n = len(truth)
        _add_body_motion(truth, spec, self.vibration_deg, self.seed)
        self.truth = truth
        self.frame_count = n
        self.start_world = start
        # the lane's left edge from the frame-0 camera (the axle starts on the lane's centre)
        self.camera_lever_m = float(spec.camera_lever_m)
        self.d1_m = LANE_HALF_M - self.camera_lever_m * math.sin(math.radians(self.start_yaw_deg))
        self.world = build_city(spec, self.seed, start, self.moving_objects)
        self.renderer = CityRenderer(
            self.camera, self.world, self.height_m, self.tilt_deg, self.seed
        )
        self._traffic = self._plan_traffic()
        self.setup = self._make_setup()

    def pose(self, i: int) -> Pose:
        """The camera's pose at frame i in the homography frame (heading + mount yaw)."""
        return truth_pose(self.truth, i, self.mount_yaw_deg)

    def world_pose(self, i: int) -> Pose:
        p = self.pose(i)
        return Pose(
            p.x_m + self.start_world[0],
            p.y_m + self.start_world[1],
            p.heading_deg,
            p.pitch_jitter_deg,
            p.roll_jitter_deg,
        )

    def project(self, i: int, points_xyz: np.ndarray) -> np.ndarray:
        """Points in the homography frame -> pixels of frame i (NaN behind the camera)."""
        p = self.pose(i)
        rot = camera_rotation(p.heading_deg, self.tilt_deg + p.pitch_jitter_deg, p.roll_jitter_deg)
        q = (np.asarray(points_xyz, float).reshape(-1, 3) - [p.x_m, p.y_m, self.height_m]) @ rot
        k = self.camera.camera_matrix
        z = np.where(q[:, 2] > 1e-6, q[:, 2], np.nan)
        return np.stack([k[0, 0] * q[:, 0] / z + k[0, 2], k[1, 1] * q[:, 1] / z + k[1, 2]], axis=1)

    def _plan_traffic(self):
        if not self.moving_objects:
            return []
        rng = np.random.default_rng([self.seed, 778])
        out = []
        for rd in self.world.roads:
            for _ in range(6):
                out.append(
                    (
                        rd,
                        rng.uniform(-40.0, 120.0),
                        rng.uniform(8.0, 13.0),
                        rng.uniform(*self.world.look.car),
                    )
                )
        return out

    def movers(self, t_s: float) -> list[Solid]:
        """Oncoming cars in the other lane of every road (off the road plane, moving)."""
        out = []
        for rd, t0, v, value in self._traffic:
            a = rd.a1 - v * (t_s - t0 + 20.0)
            if not rd.a0 + 5 < a < rd.a1 - 5:
                continue
            xa, xb, ya, yb = rd.rect(-4.4, -2.6, a - 2.2, a + 2.2)
            body = Solid("box", xa, xb, ya, yb, 0.3, 1.0, value, layer=1)
            out.append(body)
            cab = rd.rect(-4.25, -2.75, a - 1.1, a + 0.9)
            out.append(
                Solid(
                    "box",
                    cab[0],
                    cab[1],
                    cab[2],
                    cab[3],
                    1.0,
                    1.45,
                    value * 0.55,
                    anchor=body,
                    layer=2,
                )
            )
        return out

    def render_frame(self, i: int) -> np.ndarray:
        if not 0 <= i < self.frame_count:
            raise IndexError(i)
        t = float(self.truth.time_s[i])
        cv2.setRNGSeed(int((self.seed * 1_000_003 + i * 7919 + 29) % (2**31 - 1)))
        img = self.renderer.render(self.world_pose(i), t, self.movers(t))
        return self.renderer.sensor(img, t, self.world.look.noise)

    def iter_frames(self) -> Iterator[np.ndarray]:
        for i in range(self.frame_count):
            yield self.render_frame(i)

    def _make_setup(self) -> dict:
        spec = self.spec
        w = 2 * LANE_HALF_M
        d1, d3 = self.d1_m, spec.d3_m
        iw, ih = self.camera.image_width, self.camera.image_height
        picks, d2 = rectangle_picks(
            lambda ground: self.project(0, ground),
            d1,
            w,
            spec.d2_m,
            d3,
            (iw, ih),
            "The lane's edges do not fit in the camera's view for the homography picks.",
        )
        horizon = self.camera.cy - self.camera.fy * math.tan(math.radians(self.tilt_deg))
        return {
            "scenario": spec.name,
            "description": spec.description,
            "kind": "city",
            "image_width": iw,
            "image_height": ih,
            "fps": self.fps,
            "points_px": [[round(float(u), 3), round(float(v), 3)] for u, v in picks],
            "points_order": "near-left, near-right, far-right, far-left (raw pixels): the car's "
            "lane on road A, its dashed centre line and its edge line",
            "lane_width_m": w,
            "d1_m": d1,
            "d2_m": d2,
            "d3_m": d3,
            "camera_height_m": self.height_m,
            "tilt_deg": self.tilt_deg,
            "horizon_row": round(horizon, 3),
            "sky_row": int(round(horizon - 0.06 * ih)),
            "ground_row": int(round(horizon + 0.125 * ih)),
            "roller_width_m": spec.roller_width_m,
            "required_passes": spec.required_passes,
            "cell_size_m": 0.1,
            "reference_offset_m": 0.0 - self.camera_lever_m,  # the drum line (no -0.0)
            "camera_lever_m": self.camera_lever_m,
            "coverage_length_m": round(self.truth.path_length_m(), 3),
            "passes": 1,
            "frame_count": self.frame_count,
            "duration_s": round(float(self.truth.time_s[-1]), 4),
            "lighting": spec.look,
            "site": "city",
            "surfaces": list(spec.surfaces),
            "max_speed_m_s": round(float(np.max(self.truth.extra["speed_m_s"])), 3),
            "turn_rate_deg_s": round(float(np.max(np.abs(self.truth.extra["yaw_rate_deg_s"]))), 3),
            **run_options(self),
            "ground_frame": "homography: y along the picked lane edges, x right, origin at the "
            "camera foot point at frame 0; heading CCW from +y, the vehicle's",
            "renderer_version": RENDERER_VERSION,
        }

    def passmap_config(self):
        return passmap_config_of(self.setup)


def _check_options(spec: CitySpec, vibration_deg: float, seconds: float | None) -> None:
    check_run_options(vibration_deg, seconds)
    if spec.look not in LOOKS:
        raise SimulationError(f"Unknown look {spec.look!r}; choose one of {', '.join(LOOKS)}.")
    bad = [s for s in spec.surfaces if s not in SURFACES]
    if bad:
        raise SimulationError(
            f"Unknown road surface(s) {', '.join(bad)}; choose from {', '.join(SURFACES)}."
        )
    if not (5.0 <= spec.lead_m <= MAX_LEAD_M and 5.0 <= spec.tail_m <= MAX_TAIL_M):
        raise SimulationError("The street route needs a lead of 5-120 m and a tail of 5-100 m.")
    check_yaws(spec.start_yaw_deg, spec.mount_yaw_deg)
    check_lever(spec.camera_lever_m)


def _image_size(spec: CitySpec, width: int | None, height: int | None) -> tuple[int, int]:
    iw, ih = spec.image_size
    width = iw if width is None else int(width)
    height = ih if height is None else int(height)
    check_image_size(width, height)
    return width, height


def _car_camera(spec: CitySpec, width: int, height: int) -> CameraModel:
    iw, ih = spec.image_size
    sx, sy = width / iw, height / ih
    k = np.array(
        [
            [spec.fx_px * sx, 0.0, width / 2.0 - 0.5],
            [0.0, spec.fx_px * sy, height / 2.0 - 0.5],
            [0.0, 0.0, 1.0],
        ]
    )
    return CameraModel(
        width,
        height,
        k,
        np.zeros((1, 5)),
        avg_reprojection_error=0.0,
        camera_name=f"simulated car camera ({spec.name})",
        extra={"simulated": 1},
    )


def _add_body_motion(truth, spec: CitySpec, vibration_deg: float, seed: int) -> None:
    """The body's pitch under acceleration and roll in the turns (plus vibration) as the
    truth's jitter columns (the first frame level)."""
    n = len(truth)
    rng = np.random.default_rng([seed, 556])
    acc = truth.extra["accel_m_s2"]
    lat = truth.extra["speed_m_s"] * np.radians(truth.extra["yaw_rate_deg_s"])
    pitch = -spec.body_pitch_deg_per_m_s2 * acc + jitter(n, vibration_deg, rng)
    roll = -spec.body_roll_deg_per_m_s2 * lat + jitter(n, vibration_deg, rng)
    pitch[0] = 0.0
    roll[0] = 0.0
    truth.extra["pitch_jitter_deg"] = pitch
    truth.extra["roll_jitter_deg"] = roll
