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
from app.core.ground.plane import GroundPlane, GroundPlaneError

# ============================================================================ files
_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_RESERVED = {"homography", "image_width", "image_height", "horizon_row", "sky_row", "ground_row"}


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
    for key, value in plane.inputs.items():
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
    if not isinstance(inputs.get("mode"), str):
        inputs["mode"] = "file"
    try:
        return GroundPlane(hom, width, height, inputs)
    except GroundPlaneError as exc:
        raise GroundPlaneError(f"The ground-plane file {path} is unusable: {exc}") from exc
