"""Tracking presets: the dissertation's table 4 (low / medium / high computation effort) plus
tuning fields with defaults. `auto` is handled by the tracker: it starts from `high` and adapts
the Harris quality level to the scene's feature supply.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from enum import StrEnum


class PresetName(StrEnum):
    """The presets' names (each member is its own string: files and settings read the same)."""

    AUTO = "auto"  # starts from `high` and adapts the quality level to the scene
    LOW = "low"
    MEDIUM = "medium"
    HIGH = "high"


@dataclass(frozen=True)
class Preset:
    """Feature and line-detection parameters (dissertation table 4) plus tuning extras."""

    name: str
    max_corners: int  # total corner budget over sky + ground
    block_size: int  # Harris block size (px)
    quality_level: float  # relative to the strongest corner of a cell
    min_distance: float  # px between corners
    hough_max_lines: int  # longest line segments kept
    hough_max_gap: float  # px
    hough_min_length: float  # px
    # --- extras (not in the dissertation) ---
    sky_share: float = 0.3  # share of the budget for the sky while it has features
    lk_window: int = 0  # Lucas-Kanade window (px, odd); 0 = from the image size
    lk_levels: int = 0  # pyramid levels above the base; 0 = from the image size
    fb_threshold_px: float = 0.5  # forward-backward tolerance
    grid_cols: int = 4  # bucketing cells across
    grid_rows_ground: int = 3  # bucketing cells down the ground region
    grid_rows_sky: int = 1
    gap_radius_px: float = 6.0  # no new corner closer than this to a live one
    vibration_threshold_deg: float = 0.08  # frame-to-frame pitch RMS that switches on de-jitter
    max_work_width: int = 640  # larger frames are processed halved (pyramid) down to this
    keyframe_travel_m: float = 0.6  # travel between keyframe re-measurements of the distance
    edge_exclusion_m: float = 0.0  # no corners this close to a known mat edge (0 = off)
    detect_every: int = 3  # frames between top-ups of the feature set
    edge_every: int = 3  # frames between mat-edge traces (while the edges are found)
    vp_point_sigma_px: float = 0.6  # scatter of traced edge points (vanishing-point pitch)
    lk_sigma_px: float = 0.15  # tracking noise of one feature (weights of the motion fit)
    depth_weight_power: float = 2.0  # along-road noise of a ground point ~ distance^power
    slip_sigma_m: float = 0.003  # sideways slip of the camera per frame at 15 fps (motion model)
    vibration_smoothing: float = 0.35  # velocity smoothing factor while de-jitter is active
    jitter_leak: float = 0.9  # per-frame pull of the jitter estimate back to the mount's rest
    fpn_filter: bool = True  # learn and remove the sensor's fixed-pattern noise (ground rows)
    # leave out of the motion fit the ground features whose own motion shows them off the
    # road plane (sidewalks behind a kerb, parked cars; `vo.lift`)
    off_plane_check: bool = True
    prefilter_sigma: float = 0.0  # Gaussian blur of the tracking image (px; 0 = none)
    min_contrast: float = 2.5  # grey-level std (10 px window) below which no corner is sought
    canny_low: float = 30.0
    canny_high: float = 90.0
    hough_threshold: int = 15
    # Harris block (px) tried in a ground cell where the preset's own block finds fewer than
    # half the corners it wants (night: weak road texture; 0 = never). Only `low` uses it:
    # medium's 10 px block finds enough at night and measured a little worse with it.
    starved_block_size: int = 0
    starved_min_distance: float = 0.0  # min_distance of that retry (and the gap mask while
    # the ground is starved); 0 = the preset's own
    # keyframe travel while the ground is starved (fewer, younger features: re-measure sooner)
    starved_keyframe_travel_m: float = 0.15

    def with_overrides(self, overrides: dict) -> Preset:
        """A copy with some fields replaced (unknown names are an error)."""
        if not overrides:
            return self
        known = {f.name for f in fields(self)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            from app.core.errors import SettingsError

            raise SettingsError(
                f"Unknown tracker override(s): {', '.join(unknown)}. "
                f"Known names: {', '.join(sorted(known))}."
            )
        return replace(self, **overrides)


PRESETS: dict[str, Preset] = {
    # with 50-100 corners few survive 0.6 m of travel: re-measure against the keyframe sooner
    # its 20 px Harris block averages faint night road grain away: a 5 px block where starved
    PresetName.LOW: Preset(
        PresetName.LOW,
        50,
        20,
        0.1,
        10,
        10,
        40,
        5,
        keyframe_travel_m=0.3,
        starved_block_size=5,
        starved_min_distance=5,
    ),
    PresetName.MEDIUM: Preset(
        PresetName.MEDIUM, 100, 10, 0.01, 5, 20, 40, 10, keyframe_travel_m=0.3
    ),
    PresetName.HIGH: Preset(PresetName.HIGH, 200, 5, 0.001, 1, 40, 40, 15),
}
