"""Pass counting on a cell grid: how many times the roller went over each point of the mat.

Definition (DESIGN.md, "Pass map"). The roller's *reference line* is a segment `roller_width_m`
long, perpendicular to the heading, centred on the *reference point* = the camera foot point
plus `reference_offset_m` ahead along the heading (the drums are not under the camera). A cell
gets one pass each time that line sweeps over the cell's centre:

* the centre's signed along-track distance to the line, `d = (p - ref) . forward`, changes sign
  between two consecutive poses (ahead `d > 0` -> not ahead `d <= 0`, or back), and
* at the moment of crossing (linear interpolation of the pose) the centre's lateral offset from
  the reference point lies in `[-W/2, +W/2)`.

So driving forward over a cell counts it once however small the steps (the half-open sign test
makes a centre that lies exactly on the line between two steps count in one step only);
reversing back over it counts again; standing still changes no sign and adds nothing; a frame
step that sweeps a cell twice (a sharp pivot, split into sub-steps) still counts it once. Ties
on the width (cell centres exactly on a drum edge) are half-open too, so two strips that just
touch do not both count their shared edge line.

Dead band (`jitter_m`, default 5 cm, half a cell). A tracked pose is noisy: a roller standing
or creeping forward shows steps back and forth of a few centimetres, and by the bare definition
each of them would sweep a thin band again (the map turns into stripes of extra passes). So the
line only sweeps once its ends have moved `jitter_m` along-track from where the last sweep
ended; a sideways move of the line along itself is followed without sweeping (it sweeps nothing).
Smooth motion gives the same counts as without the band, except that at a reversal the last
`jitter_m` before the turn-around point may miss its second pass. `jitter_m=0` is the bare
definition.

Extent is unbounded: counts live in 128 x 128-cell tiles in a dict keyed by tile index, and cell
(ix, iy) has its centre at (ix * cell_size_m, iy * cell_size_m). Each step touches only the cells
inside the bounding box of the two reference lines, vectorised with numpy: a few tens of
microseconds per frame at 0.1 m cells.

Colours (`grid_to_rgb`): white = never rolled; red (1st pass) -> orange -> yellow -> green at
the required count; green stays up to required + over_margin; beyond that a distinct purple
("over-rolled": too much rolling crushes the aggregate). Statistics count shares of the rolled
area: below (1 .. required-1), at (required .. required+over_margin), above (over-rolled).

CSV format (`save_passmap_csv` / `load_passmap_csv`), sparse so a long road stays small::

    # rollerpath-passmap 1
    # cell_size_m=0.1
    # x0_m=-1.2
    # y0_m=0.1
    # rows=300
    # cols=25
    x_m,y_m,pass_count
    -1.2,0.1,1
    ...

The header gives the grid's shape and the centre of cell [0, 0] (row 0 = smallest y); the body
lists every cell with a non-zero count by its centre in metres (cells not listed are 0). Files
are written atomically.

Modules: grid (PassMapConfig, PassGrid), counting (PassMap), stats (PassMapStats, grid_statistics,
compare_grids), colours (pass_colour, colour_table, grid_to_rgb), io (CSV and PNG files).
"""

from app.core.passmap.colours import OVER_ROLLED, WHITE, colour_table, grid_to_rgb, pass_colour
from app.core.passmap.counting import PassMap, passmap_from_trajectory
from app.core.passmap.grid import (
    CSV_MAGIC,
    MAX_STEP_M,
    MAX_SUBSTEP_DEG,
    TILE,
    PassGrid,
    PassMapConfig,
    PassMapError,
)
from app.core.passmap.io import load_passmap_csv, save_passmap_csv, save_passmap_png
from app.core.passmap.stats import PassMapStats, compare_grids, grid_statistics

__all__ = [
    "CSV_MAGIC",
    "MAX_STEP_M",
    "MAX_SUBSTEP_DEG",
    "OVER_ROLLED",
    "PassGrid",
    "PassMap",
    "PassMapConfig",
    "PassMapError",
    "PassMapStats",
    "TILE",
    "WHITE",
    "colour_table",
    "compare_grids",
    "grid_statistics",
    "grid_to_rgb",
    "load_passmap_csv",
    "pass_colour",
    "passmap_from_trajectory",
    "save_passmap_csv",
    "save_passmap_png",
]
