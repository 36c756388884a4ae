"""Ground-plane files: OpenCV FileStorage YAML with the homography, the image size, the
suggested rows and the inputs the plane was made from."""

from __future__ import annotations

import datetime as _dt
import math
import re
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.core.camera import open_storage, read_node, storage_check, write_extra
from app.core.errors import CameraError
from app.core.fileio import WriteError, atomic_path
from app.core.ground.inputs import (
    AnyInputs,
    FileInputs,
    GeometricInputs,
    GroundInputs,
    PickInputs,
)
from app.core.ground.plane import GroundPlane, GroundPlaneError

# ============================================================================ files
_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_RESERVED = {"homography", "image_width", "image_height", "horizon_row", "sky_row", "ground_row"}
#: the shared facts in the order they are written (after the mode and the kind's own values)
_SHARED_TEXT = ("calibration_file", "camera_name")
_SHARED_NUMBERS = (
    "implied_height_m",
    "implied_tilt_deg",
    "implied_pan_deg",
    "implied_foot_x_m",
    "implied_foot_y_m",
    "consistency",
)
_PICK_KEYS = ("points_px", "points_undistorted_px", "lane_width_m", "d1_m", "d2_m", "d3_m")
_GEOMETRIC_KEYS = ("height_m", "tilt_deg", "distance_m")


def inputs_to_file(inputs: GroundInputs) -> dict[str, Any]:
    """The inputs as file keys, in file order (mode, the kind's own values, the shared facts,
    then the keys a loaded file held besides); None values are left out."""
    out: dict[str, Any] = {
        "mode": inputs.saved_mode if isinstance(inputs, FileInputs) else inputs.mode
    }
    own: tuple[str, ...] = ()
    if isinstance(inputs, PickInputs):
        own = _PICK_KEYS
    elif isinstance(inputs, GeometricInputs):
        own = _GEOMETRIC_KEYS
    for key in (*own, *_SHARED_TEXT, *_SHARED_NUMBERS, "horizon_raw_rows", "created"):
        out[key] = getattr(inputs, key)
    for key, value in inputs.extra.items():
        out.setdefault(key, value)
    return {k: v for k, v in out.items() if v is not None}


def inputs_from_file(values: dict[str, Any]) -> AnyInputs:
    """Typed inputs from a file's checked extra keys: picks or geometry when the file names the
    mode and holds all its values, otherwise `FileInputs` (the keys kept in `extra`)."""
    rest = dict(values)
    mode = rest.pop("mode", None)
    shared: dict[str, Any] = {}
    for key in (*_SHARED_TEXT, "created"):
        if isinstance(rest.get(key), str):
            shared[key] = rest.pop(key)
    for key in (*_SHARED_NUMBERS, "horizon_raw_rows"):
        if key in rest:  # load_ground has dropped damaged ones
            shared[key] = rest.pop(key)
    if mode == "picks" and all(k in rest for k in _PICK_KEYS if k != "points_undistorted_px"):
        own = {k: rest.pop(k) for k in _PICK_KEYS if k in rest}
        return PickInputs(**own, **shared, extra=rest)
    if mode == "geometric" and all(k in rest for k in _GEOMETRIC_KEYS):
        own = {k: rest.pop(k) for k in _GEOMETRIC_KEYS}
        return GeometricInputs(**own, **shared, extra=rest)
    saved = mode if isinstance(mode, str) else "file"
    return FileInputs(saved_mode=saved, **shared, extra=rest)


def ground_file_path(path: str | Path) -> Path:
    """The file `save_ground` writes for `path` (.yaml added unless it is YAML or XML)."""
    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml", ".xml"):
        path = path.with_suffix(".yaml")
    return path


def save_ground(plane: GroundPlane, path: str | Path) -> Path:
    """Write the ground plane as OpenCV FileStorage YAML, atomically.

    Keys: `homography` (3x3, undistorted px -> ground m), `image_width`, `image_height`,
    `horizon_row`, `sky_row`, `ground_row` and the inputs (mode, points_px, lane_width_m, d1_m,
    d2_m, d3_m or height_m, tilt_deg, calibration_file, ...).
    """
    path = ground_file_path(path)
    extra: dict[str, Any] = {}
    for key, value in inputs_to_file(plane.inputs).items():
        if key in _RESERVED or not _KEY_RE.match(str(key)) or value is None:
            continue
        if isinstance(value, float) and not math.isfinite(value):
            continue
        extra[key] = value
    extra.setdefault("created", _dt.datetime.now().isoformat(timespec="seconds"))
    hz = plane.horizon_row
    check = storage_check([*_RESERVED, *extra], "homography", plane.homography)
    try:
        with atomic_path(path, verify=check) as tmp:
            fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
            if not fs.isOpened():
                raise WriteError(f"Could not open {path} for writing.")
            try:
                fs.write("homography", plane.homography)
                fs.write("image_width", int(plane.image_width))
                fs.write("image_height", int(plane.image_height))
                fs.write("horizon_row", float(hz) if math.isfinite(hz) else -1e9)
                fs.write("sky_row", int(plane.sky_row))
                fs.write("ground_row", int(plane.ground_row))
                write_extra(fs, extra)
            finally:
                fs.release()
    except cv2.error as exc:
        raise WriteError(f"Could not write the ground-plane file {path}: {exc}") from exc
    return path


def load_ground(path: str | Path) -> GroundPlane:
    """Read a ground-plane (homography) file; GroundPlaneError names what is wrong."""
    path = Path(path)
    try:
        fs = open_storage(path, "ground-plane (homography)")
    except CameraError as exc:
        raise GroundPlaneError(str(exc)) from exc
    try:
        root = fs.root()
        values = {key: read_node(fs.getNode(key)) for key in root.keys()}
    except (cv2.error, SystemError, ValueError) as exc:
        raise GroundPlaneError(f"The ground-plane file {path} is corrupt: {exc}") from exc
    finally:
        fs.release()
    hom = values.get("homography")
    if hom is None:
        raise GroundPlaneError(
            f"The file {path} has no `homography`; it is not a ground-plane file. Load a file "
            "saved by the homography form or `python -m app homography`."
        )
    try:
        hom = np.asarray(hom, dtype=np.float64)
    except (TypeError, ValueError):
        hom = np.zeros(0)
    if hom.shape != (3, 3) or not np.all(np.isfinite(hom)):
        raise GroundPlaneError(
            f"The `homography` in {path} is not a valid 3x3 matrix of finite numbers."
        )
    width, height = values.get("image_width"), values.get("image_height")
    if (
        not isinstance(width, int)
        or not isinstance(height, int)
        or not 0 < width <= 100_000
        or not 0 < height <= 100_000
    ):
        raise GroundPlaneError(
            f"The ground-plane file {path} lacks a valid image_width/image_height."
        )
    inputs = {k: v for k, v in values.items() if k not in _RESERVED}
    # optional extras: keep only those of the right form (a damaged one is dropped, not fatal)
    for key, size in (("points_px", 8), ("points_undistorted_px", 8), ("horizon_raw_rows", 0)):
        value = inputs.get(key)
        if value is None:
            continue
        ok = isinstance(value, np.ndarray) and value.size > 0 and np.all(np.isfinite(value))
        if ok and size and value.size != size:
            ok = False
        if not ok:
            del inputs[key]
        elif key != "horizon_raw_rows":
            inputs[key] = value.reshape(-1, 2)
    for key in [k for k in inputs if k.endswith(("_m", "_deg")) or k == "consistency"]:
        value = inputs[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            del inputs[key]
        elif not math.isfinite(value) or abs(value) > 1e6:
            del inputs[key]
    try:
        return GroundPlane(hom, width, height, inputs_from_file(inputs))
    except GroundPlaneError as exc:
        raise GroundPlaneError(f"The ground-plane file {path} is unusable: {exc}") from exc
