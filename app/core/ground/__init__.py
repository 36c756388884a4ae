"""The ground plane: the homography from undistorted image pixels to metres on the road (x
right, y forward, origin under the camera) and back, the horizon and the suggested sky and
ground rows (`plane`); building it from four picks or from camera height and tilt, with the
checks on the picks and the pose they imply (`build`); what it was made from, typed
(`inputs`: `PickInputs`, `GeometricInputs` or `FileInputs`); its YAML file (`files`); and the
bird's-eye view of the road and snapping picks onto the mat edges (`topdown`). Other modules
import from this package (`from app.core.ground import GroundPlane, load_ground`)."""

from app.core.ground.build import (
    ground_from_height_tilt,
    ground_from_picks,
    ground_points,
    plane_warnings,
    validate_picks,
)
from app.core.ground.files import ground_file_path, load_ground, save_ground
from app.core.ground.inputs import FileInputs, GeometricInputs, GroundInputs, PickInputs
from app.core.ground.plane import (
    MAX_GROUND_METRES_PER_PIXEL,
    MAX_HOMOGRAPHY_CONDITION,
    MIN_PICK_SEPARATION_PX,
    MIN_SKY_ROWS,
    PICK_NAMES,
    PICK_SHORT,
    GroundPlane,
    GroundPlaneError,
    normalised_condition,
)
from app.core.ground.topdown import TopDownView, snap_picks_to_edges, top_down_view, view_extent

__all__ = [
    "MAX_GROUND_METRES_PER_PIXEL",
    "MAX_HOMOGRAPHY_CONDITION",
    "MIN_PICK_SEPARATION_PX",
    "MIN_SKY_ROWS",
    "PICK_NAMES",
    "PICK_SHORT",
    "FileInputs",
    "GeometricInputs",
    "GroundInputs",
    "GroundPlane",
    "GroundPlaneError",
    "PickInputs",
    "TopDownView",
    "ground_file_path",
    "ground_from_height_tilt",
    "ground_from_picks",
    "ground_points",
    "load_ground",
    "normalised_condition",
    "plane_warnings",
    "save_ground",
    "snap_picks_to_edges",
    "top_down_view",
    "validate_picks",
    "view_extent",
]
