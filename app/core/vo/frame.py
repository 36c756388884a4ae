"""The tracker's configuration, its per-frame result, and the first step: checking a frame.

`TrackerConfig` and `FrameResult` are what callers hand the tracker and read back;
`preset_for` resolves a preset name. `to_grey` brings any frame to 8-bit grey of the calibrated
size, and `FrameChecker` flags frames with nothing to track (black, featureless, frozen).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from app.core.camera import CameraModel
from app.core.errors import RollerPathError
from app.core.vo.features import PRESETS, Preset, PresetName
from app.core.vo.gate import MAX_SPEED_M_S, MAX_TURN_DEG_S
from app.core.vo.geometry import ViewGeometry
from app.core.vo.status import FrameStatus


class TrackerError(RollerPathError):
    """The tracker cannot work with these inputs; the message says what to fix."""


@dataclass(frozen=True)
class TrackerConfig:
    """How to track: the preset, the region rows, and the roller's profile.

    `mount_yaw_deg` is the camera's yaw on its mount against the roller's axis (degrees,
    counter-clockwise positive). The images cannot tell it from the roller's own start yaw
    against the mat (both pan the camera), so it is an input: 0 assumes the camera looks
    along the roller's axis. The reported heading is the camera's pan against the picked
    rectangle minus this yaw, plus the turn since the first frame.
    `camera_lever_m` is how far the camera rides ahead (+) of the axle its frame turns about
    (a roller's drum under the cab, a car's rear axle; metres along the axis, measured with
    a tape): the wheels do not slip sideways, so in every turn the camera swings across the
    axis by this times the turn, and the motion model and the distant features' step
    direction expect that swing. 0 puts the camera over the axle.
    `max_speed_mps` and `max_turn_rate_dps` are the roller profile: a step beyond them that
    disagrees with the motion before it is held for a frame; sustained motion beyond them is
    tracked with low confidence and a warning (`Tracker.stats`).
    `revisits` re-measures the position along the lane where earlier passes went
    (`revisit.RevisitCorrector`)."""

    preset: str = PresetName.AUTO
    sky_row: int | None = None
    ground_row: int | None = None
    overrides: dict = field(default_factory=dict)
    mount_yaw_deg: float = 0.0
    camera_lever_m: float = 0.0
    max_speed_mps: float = MAX_SPEED_M_S
    max_turn_rate_dps: float = MAX_TURN_DEG_S
    revisits: bool = True

    def __post_init__(self) -> None:
        checks = (
            ("mount_yaw_deg", self.mount_yaw_deg, -45.0, 45.0),
            ("camera_lever_m", self.camera_lever_m, -5.0, 5.0),
            ("max_speed_mps", self.max_speed_mps, 0.1, 100.0),
            ("max_turn_rate_dps", self.max_turn_rate_dps, 1.0, 720.0),
        )
        for name, value, lo, hi in checks:
            try:
                ok = lo <= float(value) <= hi
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise TrackerError(f"Tracker setting {name} = {value!r} is outside {lo:g}..{hi:g}.")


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
    status: FrameStatus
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
    if name == PresetName.AUTO:
        return PresetName.AUTO, PRESETS[PresetName.HIGH]
    if name not in PRESETS:
        raise TrackerError(
            f"Unknown preset {name_or_preset!r}; choose one of auto, {', '.join(PRESETS)}."
        )
    return PresetName(name), PRESETS[name]


def tuned_preset(name: str, overrides: dict) -> Preset:
    """The named preset with tuned parameters; `auto` keeps its name (and so its adaptation)
    on `high`'s parameters. Unknown names and parameters are a TrackerError / SettingsError."""
    resolved, base = preset_for(name)
    tuned = base.with_overrides(dict(overrides))
    return replace(tuned, name=str(resolved)) if tuned.name != resolved else tuned


def to_grey(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """The frame as contiguous 8-bit grey; an error names a wrong shape or size."""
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
    if (w, h) != (width, height):
        raise TrackerError(
            f"The frames are {w}x{h} pixels but the calibration is for "
            f"{width}x{height}. Load the calibration and ground plane "
            "of this camera."
        )
    return np.ascontiguousarray(img)


class FrameChecker:
    """Flags frames that show nothing to track: black, featureless, or identical to the last."""

    def __init__(self) -> None:
        self._prev_small: np.ndarray | None = None

    def status(self, grey: np.ndarray) -> FrameStatus:
        small = grey[::4, ::4]
        mean, std = cv2.meanStdDev(small)
        prev = self._prev_small
        self._prev_small = small.copy()
        if float(std[0, 0]) < 2.0:
            return FrameStatus.BLACK if float(mean[0, 0]) < 16 else FrameStatus.FEATURELESS
        if (
            prev is not None
            and prev.shape == small.shape
            and cv2.norm(small, prev, cv2.NORM_INF) == 0
        ):
            return FrameStatus.FROZEN
        return FrameStatus.OK


def work_view(
    camera: CameraModel, homography: np.ndarray, max_work_width: int
) -> tuple[int, ViewGeometry]:
    """Large frames are processed at a reduced size (a factor of 2 per pyramid level, so
    that u' = u / 2 exactly): the whole method is scale-free and 640 px across already
    resolves the road better than the study's 320x240 camera
    (levels, the geometry of the work image)."""
    w, h = camera.image_width, camera.image_height
    levels = 0
    while (w >> levels) > max(int(max_work_width), 160):
        levels += 1
    scale = float(2**levels)
    work_cam = camera
    if levels:
        k = camera.camera_matrix.copy()
        k[:2] /= scale
        work_cam = CameraModel(
            w >> levels,
            h >> levels,
            k,
            camera.distortion_coefficients,
            camera.avg_reprojection_error,
            camera.camera_name,
        )
        homography = homography @ np.diag([scale, scale, 1.0])
    return levels, ViewGeometry(work_cam, homography)
