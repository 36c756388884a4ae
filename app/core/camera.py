"""The camera model: intrinsics, lens distortion, and their calibration file.

Files are OpenCV FileStorage YAML with the keys of OpenCV's own calibration tools
(`image_width`, `image_height`, `camera_matrix`, `distortion_coefficients`,
`avg_reprojection_error`) plus optional extras (camera name, pattern, per-view errors, date).

"Undistorted pixels" throughout RollerPath are pixel coordinates of an ideal pinhole camera with
the same camera matrix: what `cv2.undistortPoints(..., P=K)` returns. Homographies map those to
ground metres.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.core.errors import CameraError
from app.core.fileio import WriteError, atomic_path

#: the numbers of distortion coefficients OpenCV's models use
DISTORTION_SIZES = (4, 5, 8, 12, 14)
#: the largest image side (pixels) a calibration may claim
MAX_IMAGE_SIDE = 100_000
#: largest |coefficient| accepted: real lenses, even OpenCV's rational model, stay far below
MAX_DISTORTION_COEFFICIENT = 1e4


def camera_matrix_problem(k: np.ndarray) -> str | None:
    """What makes `k` unusable as a pinhole camera matrix (None when it is fine).

    It must be 3x3 and finite, upper triangular with the last row 0 0 1 (OpenCV's form), and
    have positive focal lengths: then it is invertible and maps the image the right way up.
    """
    k = np.asarray(k, dtype=np.float64)
    if k.size != 9:
        return f"has {k.size} numbers instead of 3x3"
    k = k.reshape(3, 3)
    if not np.all(np.isfinite(k)):
        return "holds NaN or infinite numbers"
    fx, fy = float(k[0, 0]), float(k[1, 1])
    if not (fx > 0 and fy > 0):
        return f"has focal lengths fx = {fx:g}, fy = {fy:g} px (both must be more than zero)"
    last = k[2]
    if abs(last[0]) > 1e-9 or abs(last[1]) > 1e-9 or abs(last[2] - 1.0) > 1e-9:
        return (
            f"has the last row {last[0]:g} {last[1]:g} {last[2]:g} (a camera matrix ends in 0 0 1)"
        )
    if abs(k[1, 0]) > 1e-9 * max(fx, fy):
        return "is not upper triangular (k21 must be 0)"
    if not 0.1 <= fx / fy <= 10.0:
        return f"has fx/fy = {fx / fy:.3g} (pixels that much longer than wide are not a camera)"
    return None


def camera_geometry_problem(k: np.ndarray, width: int, height: int) -> str | None:
    """A camera matrix that is valid but does not fit images of `width` x `height`."""
    k = np.asarray(k, dtype=np.float64).reshape(3, 3)
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    # fields of view between about 0.1 and 179.9 degrees
    if not (width / 2000.0 <= fx <= 1000.0 * width and height / 2000.0 <= fy <= 1000.0 * height):
        return (
            f"focal lengths fx = {fx:g}, fy = {fy:g} px do not fit {width}x{height} images "
            "(the field of view would be nearly 0 or 180 degrees)"
        )
    if not (-0.5 * width <= cx <= 1.5 * width and -0.5 * height <= cy <= 1.5 * height):
        return (
            f"the principal point ({cx:g}, {cy:g}) px lies far outside the {width}x{height} image"
        )
    if abs(k[0, 1]) > fx:
        return f"the skew {k[0, 1]:g} is larger than the focal length"
    return None


_STANDARD_KEYS = (
    "image_width",
    "image_height",
    "camera_matrix",
    "distortion_coefficients",
    "avg_reprojection_error",
    "camera_name",
)


@dataclass
class CameraModel:
    image_width: int
    image_height: int
    camera_matrix: np.ndarray
    distortion_coefficients: np.ndarray
    avg_reprojection_error: float = float("nan")
    camera_name: str = ""
    # Anything else stored in the file: str, int, float or numpy arrays.
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        try:
            k = np.asarray(self.camera_matrix, dtype=np.float64)
            d = np.asarray(self.distortion_coefficients, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise CameraError("The camera matrix or distortion holds non-numbers.") from exc
        problem = camera_matrix_problem(k)
        if problem:
            raise CameraError(f"Invalid camera: the camera matrix {problem}.")
        if d.size not in DISTORTION_SIZES or not np.all(np.isfinite(d)):
            raise CameraError(
                f"Invalid camera: {d.size} distortion coefficients (need 4, 5, 8, 12 or 14 "
                "finite numbers)."
            )
        self.camera_matrix = k.reshape(3, 3)
        self.distortion_coefficients = d.reshape(1, -1)
        self.image_width = int(self.image_width)
        self.image_height = int(self.image_height)
        if not (0 < self.image_width <= MAX_IMAGE_SIDE and 0 < self.image_height <= MAX_IMAGE_SIDE):
            raise CameraError(
                f"Invalid camera: image size {self.image_width}x{self.image_height} pixels."
            )
        self._maps: tuple[np.ndarray, np.ndarray] | None = None

    # ----------------------------------------------------------------- construction
    @classmethod
    def nominal(
        cls,
        image_width: int,
        image_height: int,
        hfov_deg: float,
        vfov_deg: float,
        camera_name: str = "",
    ) -> CameraModel:
        """A distortion-free model from the image size and the fields of view."""
        fx = (image_width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        fy = (image_height / 2.0) / math.tan(math.radians(vfov_deg) / 2.0)
        k = np.array([[fx, 0.0, image_width / 2.0], [0.0, fy, image_height / 2.0], [0.0, 0.0, 1.0]])
        return cls(image_width, image_height, k, np.zeros((1, 5)), camera_name=camera_name)

    # ----------------------------------------------------------------- properties
    @property
    def fx(self) -> float:
        return float(self.camera_matrix[0, 0])

    @property
    def fy(self) -> float:
        return float(self.camera_matrix[1, 1])

    @property
    def cx(self) -> float:
        return float(self.camera_matrix[0, 2])

    @property
    def cy(self) -> float:
        return float(self.camera_matrix[1, 2])

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height), OpenCV's order."""
        return (self.image_width, self.image_height)

    @property
    def has_distortion(self) -> bool:
        # (asked for every point conversion: cached for the array it was computed on)
        d = self.distortion_coefficients
        cached = self.__dict__.get("_has_dist")
        if cached is None or cached[0] is not d:
            cached = (d, bool(np.any(np.abs(d) > 1e-12)))
            self.__dict__["_has_dist"] = cached
        return cached[1]

    def fov_deg(self) -> tuple[float, float]:
        h = 2.0 * math.degrees(math.atan(self.image_width / (2.0 * self.fx)))
        v = 2.0 * math.degrees(math.atan(self.image_height / (2.0 * self.fy)))
        return h, v

    # ----------------------------------------------------------------- checks
    def check_image_size(self, width: int, height: int, what: str = "The images") -> None:
        """Raise a CameraError when frames of this size do not fit the calibration."""
        if (int(width), int(height)) != self.image_size:
            raise CameraError(
                f"{what} are {width}x{height} pixels but the calibration"
                f"{' of ' + self.camera_name if self.camera_name else ''} is for "
                f"{self.image_width}x{self.image_height}. Load the calibration of this camera "
                "or calibrate it."
            )

    # ----------------------------------------------------------------- geometry
    def undistort_points(self, points: np.ndarray) -> np.ndarray:
        """Raw pixel coordinates (N,2) -> undistorted pixel coordinates (N,2), float64."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2))
        if not self.has_distortion:
            return pts.reshape(-1, 2).copy()
        out = cv2.undistortPoints(
            pts, self.camera_matrix, self.distortion_coefficients, P=self.camera_matrix
        )
        return out.reshape(-1, 2)

    def distort_points(self, points: np.ndarray) -> np.ndarray:
        """Undistorted pixel coordinates (N,2) -> raw pixel coordinates (N,2)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2))
        if not self.has_distortion:
            return pts.copy()
        kinv = np.linalg.inv(self.camera_matrix)
        homog = np.hstack([pts, np.ones((len(pts), 1))]) @ kinv.T
        obj = homog.reshape(-1, 1, 3)
        img, _ = cv2.projectPoints(
            obj, np.zeros(3), np.zeros(3), self.camera_matrix, self.distortion_coefficients
        )
        return img.reshape(-1, 2)

    def undistort_image(self, image: np.ndarray) -> np.ndarray:
        """The image as the ideal pinhole camera with the same camera matrix would see it."""
        if not self.has_distortion:
            return image.copy()
        if self._maps is None:
            self._maps = cv2.initUndistortRectifyMap(
                self.camera_matrix,
                self.distortion_coefficients,
                None,
                self.camera_matrix,
                self.image_size,
                cv2.CV_16SC2,
            )
        return cv2.remap(image, self._maps[0], self._maps[1], cv2.INTER_LINEAR)


# --------------------------------------------------------------------- files
def save_camera(model: CameraModel, path: str | Path) -> Path:
    """Write a calibration file atomically; a failure leaves any previous file intact."""
    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml", ".xml", ".json"):
        path = path.with_suffix(".yaml")
    keys = [*_STANDARD_KEYS, *(k for k, v in model.extra.items() if v is not None)]
    check = storage_check(keys, "camera_matrix", model.camera_matrix)
    try:
        with atomic_path(path, verify=check) as tmp:
            fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
            if not fs.isOpened():
                raise WriteError(f"Could not open {path} for writing.")
            try:
                fs.write("image_width", int(model.image_width))
                fs.write("image_height", int(model.image_height))
                fs.write("camera_matrix", model.camera_matrix)
                fs.write("distortion_coefficients", model.distortion_coefficients)
                err = model.avg_reprojection_error
                fs.write("avg_reprojection_error", float(err) if np.isfinite(err) else -1.0)
                fs.write("camera_name", model.camera_name or "")
                write_extra(fs, model.extra)
            finally:
                fs.release()
    except cv2.error as exc:
        raise WriteError(f"Could not write the calibration file {path}: {exc}") from exc
    return path


def storage_check(keys: list[str], matrix_key: str, matrix: np.ndarray) -> Callable[[Path], None]:
    """A `verify` for `atomic_path`: the written FileStorage file opens, holds every key and
    gives the main matrix back (a full disk can leave a short file without an error)."""

    def check(tmp: Path) -> None:
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_READ)
        try:
            if not fs.isOpened():
                raise WriteError(f"{tmp.name} does not open")
            present = set(fs.root().keys())
            missing = [k for k in keys if k not in present]
            if missing:
                raise WriteError(f"{', '.join(missing)} missing")
            back = read_matrix(fs.getNode(matrix_key))
            if not np.array_equal(back, np.asarray(matrix)):
                raise WriteError(f"{matrix_key} differs")
        finally:
            fs.release()

    return check


def write_extra(fs: cv2.FileStorage, extra: dict[str, Any]) -> None:
    """Write extra scalar / string / array entries to an open FileStorage."""
    for key, value in extra.items():
        if value is None:
            continue
        if isinstance(value, bool):
            fs.write(key, int(value))
        elif isinstance(value, int | float | str):
            fs.write(key, value)
        else:
            arr = np.asarray(value, dtype=np.float64)
            if arr.ndim == 0:
                fs.write(key, float(arr))
            else:
                fs.write(key, arr.reshape(arr.shape[0], -1) if arr.ndim > 1 else arr.reshape(1, -1))


_MATRIX_KEYS = {"rows", "cols", "dt", "data"}
_DEPTHS = {
    "u": np.uint8,
    "c": np.int8,
    "w": np.uint16,
    "s": np.int16,
    "i": np.int32,
    "f": np.float32,
    "d": np.float64,
    "h": np.float16,
}
#: the most numbers one matrix in a calibration or homography file may hold
MAX_MATRIX_ELEMENTS = 5_000_000


def read_matrix(node: cv2.FileNode) -> np.ndarray:
    """An `!!opencv-matrix` node as an array, read element by element.

    `FileNode.mat()` is not used: on a damaged matrix (a missing `cols`, fewer numbers than
    rows x cols) OpenCV 5 writes past its buffer before it notices, and the process dies of
    heap corruption. Here the header is checked against the data first. ValueError names
    what is wrong.
    """
    rows, cols, dt, data = (node.getNode(k) for k in ("rows", "cols", "dt", "data"))
    if not (rows.isInt() and cols.isInt() and dt.isString() and data.isSeq()):
        raise ValueError("a matrix lacks rows, cols, dt or data")
    r, c = int(rows.real()), int(cols.real())
    match = re.fullmatch(r"([1-4]?)([ucwsifdh])", dt.string().strip())
    if match is None:
        raise ValueError(f"a matrix has an unknown element type dt: {dt.string()!r}")
    channels = int(match.group(1) or 1)
    n = data.size()
    if r < 0 or c < 0 or r * c * channels != n or n > MAX_MATRIX_ELEMENTS:
        raise ValueError(
            f"a {r}x{c} matrix holds {n} numbers instead of {max(r, 0) * max(c, 0) * channels}"
        )
    values = []
    for i in range(n):
        item = data.at(i)
        if not (item.isReal() or item.isInt()):
            raise ValueError("a matrix holds something that is not a number")
        values.append(item.real())
    arr = np.array(values, dtype=np.float64)
    dtype: Any = _DEPTHS[match.group(2)]
    if np.issubdtype(dtype, np.integer):
        info = np.iinfo(dtype)
        if (
            not np.all(np.isfinite(arr))
            or arr.min(initial=0) < info.min
            or arr.max(initial=0) > info.max
        ):
            raise ValueError("a matrix of whole numbers holds values out of range")
    out = arr.astype(dtype)
    return out.reshape(r, c) if channels == 1 else out.reshape(r, c, channels)


def read_node(node: cv2.FileNode, depth: int = 0) -> Any:
    """A FileStorage node as a Python value (None when empty or of no use here)."""
    if node.empty() or node.isNone():
        return None
    if node.isString():
        return node.string()
    if node.isInt():
        return int(node.real())
    if node.isReal():
        return float(node.real())
    if node.isMap():
        # anything with a matrix's keys is read as one (and refused when incomplete)
        return read_matrix(node) if _MATRIX_KEYS & set(node.keys()) else None
    if node.isSeq():
        if depth > 8 or node.size() > MAX_MATRIX_ELEMENTS:
            raise ValueError("a list is nested too deeply or too long")
        return [read_node(node.at(i), depth + 1) for i in range(node.size())]
    return None


#: larger than any calibration or homography file (they are a few kB)
MAX_STORAGE_BYTES = 50_000_000


def _storage_text(raw: bytes) -> str | None:
    """The text of a file that OpenCV cannot read as it is: a byte-order mark, or a Windows
    code page (a camera name typed in Notepad). None for plain UTF-8, read from the file."""
    if raw[:3] == b"\xef\xbb\xbf":
        return raw[3:].decode("utf-8", errors="replace")
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
        return raw.decode("utf-16", errors="replace")
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("cp1252", errors="replace")
    return None


def open_storage(path: str | Path, what: str) -> cv2.FileStorage:
    """Open a FileStorage file for reading, with clear errors for missing or corrupt files.

    UTF-8 files are read by OpenCV directly; a file saved as UTF-16 or in a Windows code page
    (Notepad) is decoded here and read from memory, so its text values survive.
    """
    path = Path(path)
    if path.is_dir():
        raise CameraError(f"The {what} file {path} is a folder, not a file.")
    if not path.is_file():
        raise CameraError(f"The {what} file {path} does not exist.")
    try:
        size = path.stat().st_size
        if size > MAX_STORAGE_BYTES:
            raise CameraError(
                f"The {what} file {path} is {size / 1e6:.0f} MB: far too large to be a {what} file."
            )
        text = _storage_text(path.read_bytes())
    except OSError as exc:
        raise CameraError(f"The {what} file {path} cannot be read: {exc.strerror or exc}.") from exc
    try:
        if text is None:
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        else:
            fs = cv2.FileStorage(
                text.replace("\x00", ""), cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY
            )
    except (cv2.error, SystemError) as exc:  # OpenCV raises SystemError on some parse errors
        raise CameraError(
            f"The {what} file {path} is corrupt or not an OpenCV YAML/XML file."
        ) from exc
    if not fs.isOpened():
        raise CameraError(f"The {what} file {path} could not be opened (corrupt or unreadable).")
    return fs


def load_camera(path: str | Path) -> CameraModel:
    """Read a calibration file; raise CameraError naming the problem if it is unusable."""
    path = Path(path)
    fs = open_storage(path, "calibration")
    try:
        root = fs.root()
        values = {key: read_node(fs.getNode(key)) for key in root.keys()}
    except (cv2.error, SystemError, ValueError) as exc:
        raise CameraError(f"The calibration file {path} is corrupt: {exc}") from exc
    finally:
        fs.release()
    missing = [k for k in ("camera_matrix", "distortion_coefficients") if values.get(k) is None]
    if missing:
        raise CameraError(
            f"The calibration file {path} lacks {', '.join(missing)}; it is not a camera "
            "calibration."
        )
    try:
        k = np.asarray(values["camera_matrix"], dtype=np.float64)
        dist = np.asarray(values["distortion_coefficients"], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CameraError(
            f"The calibration file {path} has a camera_matrix or distortion_coefficients that "
            "is not a matrix of numbers."
        ) from exc
    problem = camera_matrix_problem(k)
    if problem:
        raise CameraError(
            f"The calibration file {path} has an invalid camera_matrix: it {problem}. "
            "Calibrate the camera again or load another file."
        )
    if dist.size not in DISTORTION_SIZES or not np.all(np.isfinite(dist)):
        raise CameraError(
            f"The calibration file {path} has invalid distortion_coefficients (need 4, 5, 8, 12 "
            "or 14 finite numbers)."
        )
    if np.any(np.abs(dist) > MAX_DISTORTION_COEFFICIENT):
        raise CameraError(
            f"The calibration file {path} has distortion_coefficients far too large for a lens "
            f"(largest {float(np.max(np.abs(dist))):g}). Calibrate the camera again."
        )
    width = values.get("image_width")
    height = values.get("image_height")
    if (
        not isinstance(width, int)
        or not isinstance(height, int)
        or not 0 < width <= MAX_IMAGE_SIDE
        or not 0 < height <= MAX_IMAGE_SIDE
    ):
        raise CameraError(f"The calibration file {path} lacks a valid image_width/image_height.")
    problem = camera_geometry_problem(k, width, height)
    if problem:
        raise CameraError(
            f"The calibration file {path} has an invalid camera_matrix: {problem}. Calibrate "
            "the camera again or load another file."
        )
    err = values.get("avg_reprojection_error")
    err = float(err) if isinstance(err, int | float) and 0 <= err < 1e6 else float("nan")
    extra = {k: v for k, v in values.items() if k not in _STANDARD_KEYS}
    return CameraModel(
        width,
        height,
        k,
        dist,
        avg_reprojection_error=err,
        camera_name=name if isinstance(name := values.get("camera_name"), str) else "",
        extra=extra,
    )
