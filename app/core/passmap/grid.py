"""The pass-map configuration, its error and the count grid (PassGrid) with its geometry."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.core.errors import RollerPathError

TILE = 128  # cells per tile side
_EPS = 1e-9  # metres: tie tolerance for centres exactly on a line or a drum edge
MAX_STEP_M = 25.0  # a pose jump longer than this in one frame is not a roller moving: skip it
MAX_SUBSTEP_DEG = 5.0  # heading change per sub-step, so the linear crossing model holds
CSV_MAGIC = "# rollerpath-passmap 1"


class PassMapError(RollerPathError):
    """Bad pass-map settings or an unreadable pass-map file."""


@dataclass(frozen=True)
class PassMapConfig:
    cell_size_m: float = 0.1
    roller_width_m: float = 2.0
    required_passes: int = 4
    reference_offset_m: float = 0.0  # reference line's distance ahead (+) of the camera foot
    over_margin: int = 2  # counts > required + margin are "over-rolled"
    # dead band (m): the drum line must move this far along-track from where the last sweep
    # ended before it sweeps again, so pose jitter of a standing or creeping roller adds no
    # passes; 0 = sweep every frame step
    jitter_m: float = 0.05

    def validate(self) -> None:
        problems = []
        if not (math.isfinite(self.cell_size_m) and self.cell_size_m > 0):
            problems.append(
                f"cell size must be a positive number of metres (got {self.cell_size_m})"
            )
        if not (math.isfinite(self.roller_width_m) and self.roller_width_m > 0):
            problems.append(f"roller width must be positive (got {self.roller_width_m} m)")
        if int(self.required_passes) != self.required_passes or self.required_passes < 1:
            problems.append(
                f"required passes must be a whole number >= 1 (got {self.required_passes})"
            )
        if int(self.over_margin) != self.over_margin or self.over_margin < 0:
            problems.append(
                f"over-rolling margin must be a whole number >= 0 (got {self.over_margin})"
            )
        if not (math.isfinite(self.jitter_m) and 0 <= self.jitter_m <= 1.0):
            problems.append(f"dead band must be between 0 and 1 m (got {self.jitter_m})")
        if not math.isfinite(self.reference_offset_m):
            problems.append("reference offset must be a finite number of metres")
        if problems:
            raise PassMapError("Invalid pass-map settings: " + "; ".join(problems) + ".")


@dataclass(frozen=True)
class PassGrid:
    counts: np.ndarray  # int, (rows, cols); row = y index (row 0 = smallest y), col = x index
    x0_m: float  # centre of cell [0, 0]
    y0_m: float
    cell_size_m: float

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.counts.shape)  # type: ignore[return-value]

    def index_origin(self) -> tuple[int, int]:
        """Global cell indices (ix, iy) of cell [0, 0]."""
        return int(round(self.x0_m / self.cell_size_m)), int(round(self.y0_m / self.cell_size_m))

    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the cells' outer edges."""
        rows, cols = self.counts.shape
        h = self.cell_size_m / 2
        return (
            self.x0_m - h,
            self.y0_m - h,
            self.x0_m + (cols - 1) * self.cell_size_m + h,
            self.y0_m + (rows - 1) * self.cell_size_m + h,
        )

    def count_at(self, x_m: float, y_m: float) -> int:
        """Pass count of the cell containing ground point (x_m, y_m); 0 outside the grid."""
        ix0, iy0 = self.index_origin()
        c = int(round(x_m / self.cell_size_m)) - ix0
        r = int(round(y_m / self.cell_size_m)) - iy0
        rows, cols = self.counts.shape
        if 0 <= r < rows and 0 <= c < cols:
            return int(self.counts[r, c])
        return 0
