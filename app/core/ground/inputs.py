"""What a ground plane was made from, typed: `PickInputs` (four picks and the measured
distances), `GeometricInputs` (camera height and tilt) or `FileInputs` (a plane read from a file
that does not say, or no longer holds, how it was made).

All three share the facts every plane may carry: the calibration file and camera name, the
camera pose the homography implies with the calibration (picks only), the raw-frame rows the
horizon spans (with lens distortion), the time the file was created, and any other keys a file
held (`extra`, written back unchanged). The image size is the plane's own
(`GroundPlane.image_width`, `image_height`). `mode` ("picks", "geometric", "file") follows from
the type.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def _frozen_array(value: Any, shape: tuple[int, int] | None = None) -> np.ndarray:
    arr = np.array(value, dtype=np.float64)
    if shape is not None:
        arr = arr.reshape(shape)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, kw_only=True, eq=False)
class GroundInputs:
    """The facts shared by every kind of ground-plane inputs (None = not known)."""

    calibration_file: str | None = None
    camera_name: str | None = None
    #: the camera pose the homography implies with the calibration's camera matrix
    implied_height_m: float | None = None
    implied_tilt_deg: float | None = None
    implied_pan_deg: float | None = None
    implied_foot_x_m: float | None = None
    implied_foot_y_m: float | None = None
    #: |r1| / |r2| of the implied rotation: 1 for picks that form a true rectangle
    consistency: float | None = None
    #: the highest and lowest raw-frame row of the horizon, shape (1, 2)
    horizon_raw_rows: np.ndarray | None = None
    #: when the plane's file was first written (ISO time)
    created: str | None = None
    #: other keys a file held, kept to be written back as they were
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.horizon_raw_rows is not None:
            object.__setattr__(self, "horizon_raw_rows", _frozen_array(self.horizon_raw_rows))
        object.__setattr__(self, "extra", dict(self.extra))

    @property
    def mode(self) -> str:
        return "file"


@dataclass(frozen=True, kw_only=True, eq=False)
class PickInputs(GroundInputs):
    """Four RAW pixel picks NL, NR, FR, FL (4x2) and the measured distances (metres)."""

    points_px: np.ndarray
    #: the picks undistorted with the calibration (4x2), when known
    points_undistorted_px: np.ndarray | None = None
    lane_width_m: float
    d1_m: float
    d2_m: float
    d3_m: float

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "points_px", _frozen_array(self.points_px, (-1, 2)))
        if self.points_undistorted_px is not None:
            object.__setattr__(
                self, "points_undistorted_px", _frozen_array(self.points_undistorted_px, (-1, 2))
            )

    @property
    def mode(self) -> str:
        return "picks"


@dataclass(frozen=True, kw_only=True, eq=False)
class GeometricInputs(GroundInputs):
    """Camera height above the road, tilt down from horizontal, and the distance ahead where
    the optical axis meets the road (-1 when it never does)."""

    height_m: float
    tilt_deg: float
    distance_m: float

    @property
    def mode(self) -> str:
        return "geometric"


@dataclass(frozen=True, kw_only=True, eq=False)
class FileInputs(GroundInputs):
    """A plane read from a file without complete picks or geometry (or made in code)."""

    #: the `mode` the file named ("file" when it named none); written back as it was
    saved_mode: str = "file"


AnyInputs = PickInputs | GeometricInputs | FileInputs
