"""Counts -> degrees C for a radiometric camera, with emissivity and reflected temperature.

Three kinds of conversion (the `model` key of a radiometric.yaml, OpenCV FileStorage YAML like
the calibration files):

* `linear`: apparent temperature T = gain * counts + offset (degrees C). FLIR's "TLinear"
  output at 0.01 K per count is gain 0.01, offset -273.15.
* `two_point`: the same line through two reference readings (counts_1, temp_1_c) and
  (counts_2, temp_2_c), e.g. a cold and a hot black body. The points must differ and the
  hotter one must have more counts (a reversed or equal pair is refused).
* `planck`: the camera's own Planck constants R, B, F, O (FLIR metadata: PlanckR1*R2 as R,
  PlanckB, PlanckF, PlanckO): signal S = counts; T_K = B / ln(R / (S - O) + F).

`min_counts` / `max_counts` bound the calibrated range: a pixel outside it (and a saturated
pixel, 0 or 65535) is never turned into a temperature (NaN) and the per-cell recorder flags the
cell instead.

Emissivity and reflected temperature: the camera measures the radiance of a black body at the
apparent temperature; the surface emits eps * L(T_surface) and reflects (1 - eps) *
L(T_reflected). So L(T_surface) = (L(T_app) - (1 - eps) L(T_refl)) / eps. For a Planck
conversion L is the camera's own signal curve; for linear ones a band radiance at 10 um (the
middle of the 8-14 um LWIR band). What comes out is the SURFACE temperature of the mat.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.core.errors import RollerPathError

MODELS = ("linear", "two_point", "planck")
C2_UM_K = 14387.77  # second radiation constant, um K
BAND_UM = 10.0  # LWIR band centre for the linear models' radiance
KELVIN = 273.15


class ThermalError(RollerPathError):
    """A radiometric calibration is missing, damaged or impossible."""


def band_radiance(temp_c: np.ndarray | float) -> np.ndarray:
    """Relative spectral radiance at 10 um of a black body at temp_c (Planck's law)."""
    t = np.asarray(temp_c, dtype=np.float64) + KELVIN
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        return 1.0 / np.expm1(C2_UM_K / (BAND_UM * t))


def band_temperature(radiance: np.ndarray | float) -> np.ndarray:
    """Inverse of band_radiance (NaN for radiance <= 0)."""
    r = np.asarray(radiance, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = C2_UM_K / (BAND_UM * np.log1p(1.0 / np.where(r > 0, r, np.nan)))
    return t - KELVIN


@dataclass(frozen=True)
class Conversion:
    """One camera's counts -> degrees C conversion (apparent temperature) and its range."""

    model: str = "linear"
    gain: float = 0.01  # linear / two_point: degrees C per count
    offset: float = -273.15  # degrees C at 0 counts
    planck_r: float = 0.0
    planck_b: float = 0.0
    planck_f: float = 1.0
    planck_o: float = 0.0
    min_counts: int = 1
    max_counts: int = 65534
    emissivity: float | None = None  # None: the settings' value
    reflected_temp_c: float | None = None  # None: the settings' value
    source: str = ""  # where it came from (a file name), for messages

    # ------------------------------------------------------------------ building
    @classmethod
    def linear(cls, gain: float, offset: float, **kw) -> Conversion:
        conv = cls(model="linear", gain=float(gain), offset=float(offset), **kw)
        conv.validate()
        return conv

    @classmethod
    def two_point(
        cls, counts_1: float, temp_1_c: float, counts_2: float, temp_2_c: float, **kw
    ) -> Conversion:
        """The line through two reference readings; refused when they are equal or reversed."""
        where = f" in {kw['source']}" if kw.get("source") else ""
        vals = (counts_1, temp_1_c, counts_2, temp_2_c)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in vals):
            raise ThermalError(f"The two-point calibration{where} needs four finite numbers.")
        if counts_1 == counts_2 or temp_1_c == temp_2_c:
            raise ThermalError(
                f"The two-point calibration{where} has equal points (counts {counts_1:g} and "
                f"{counts_2:g}, {temp_1_c:g} and {temp_2_c:g} C): two different reference "
                "temperatures with different readings are needed."
            )
        gain = (temp_2_c - temp_1_c) / (counts_2 - counts_1)
        if gain <= 0:
            raise ThermalError(
                f"The two-point calibration{where} is reversed: the hotter point "
                f"({max(temp_1_c, temp_2_c):g} C) has fewer counts than the colder one. Check "
                "that each temperature goes with its own reading."
            )
        conv = cls(model="two_point", gain=gain, offset=temp_1_c - gain * counts_1, **kw)
        conv.validate()
        return conv

    @classmethod
    def planck(cls, r: float, b: float, f: float, o: float, **kw) -> Conversion:
        conv = cls(
            model="planck",
            planck_r=float(r),
            planck_b=float(b),
            planck_f=float(f),
            planck_o=float(o),
            **kw,
        )
        conv.validate()
        return conv

    def validate(self) -> None:
        where = f" ({self.source})" if self.source else ""
        problems = []
        if self.model not in MODELS:
            problems.append(f"model must be one of {', '.join(MODELS)} (got {self.model!r})")
        if self.model in ("linear", "two_point"):
            if not (math.isfinite(self.gain) and self.gain > 0):
                problems.append(f"gain must be a positive number of C per count (got {self.gain})")
            if not math.isfinite(self.offset):
                problems.append("offset must be a finite number of C")
        if self.model == "planck":
            if not (self.planck_r > 0 and self.planck_b > 0 and math.isfinite(self.planck_f)):
                problems.append("Planck R and B must be positive and F finite")
            if not math.isfinite(self.planck_o):
                problems.append("Planck O must be finite")
        if not (0 <= self.min_counts < self.max_counts <= 65535):
            problems.append(
                f"the calibrated range min_counts {self.min_counts} .. max_counts "
                f"{self.max_counts} must lie within 0 .. 65535, low before high"
            )
        if self.emissivity is not None and not (0.1 <= self.emissivity <= 1.0):
            problems.append(f"emissivity must be between 0.1 and 1 (got {self.emissivity})")
        if self.reflected_temp_c is not None and not (-100 <= self.reflected_temp_c <= 200):
            problems.append("reflected temperature must be between -100 and 200 C")
        if problems:
            raise ThermalError(f"Invalid radiometric calibration{where}: " + "; ".join(problems))

    # ------------------------------------------------------------------ converting
    def apparent_c(self, counts: np.ndarray | float) -> np.ndarray:
        """Apparent (black-body) temperature of counts, NaN outside the calibrated range."""
        c = np.asarray(counts, dtype=np.float64)
        ok = (c >= self.min_counts) & (c <= self.max_counts)
        if self.model == "planck":
            with np.errstate(divide="ignore", invalid="ignore"):
                s = c - self.planck_o
                t = self.planck_b / np.log(
                    self.planck_r / np.where(s > 0, s, np.nan) + self.planck_f
                )
            t = t - KELVIN
        else:
            t = self.gain * c + self.offset
        return np.where(ok & np.isfinite(t), t, np.nan)

    def counts_for(self, apparent_c: np.ndarray | float) -> np.ndarray:
        """Counts (float) of an apparent temperature: the inverse (simulator, tests)."""
        t = np.asarray(apparent_c, dtype=np.float64)
        if self.model == "planck":
            tk = t + KELVIN
            return self.planck_r / (np.exp(self.planck_b / tk) - self.planck_f) + self.planck_o
        return (t - self.offset) / self.gain

    def _signal(self, temp_c: Any) -> Any:
        if self.model == "planck":
            return self.counts_for(temp_c) - self.planck_o
        return band_radiance(temp_c)

    def _from_signal(self, signal: np.ndarray) -> np.ndarray:
        if self.model == "planck":
            with np.errstate(divide="ignore", invalid="ignore"):
                s = np.where(signal > 0, signal, np.nan)
                return self.planck_b / np.log(self.planck_r / s + self.planck_f) - KELVIN
        return band_temperature(signal)

    def surface_c(
        self, apparent_c: np.ndarray, emissivity: float, reflected_c: float
    ) -> np.ndarray:
        """Surface temperature from apparent temperature, emissivity and reflected temperature."""
        if emissivity >= 1.0:
            return np.asarray(apparent_c, dtype=np.float64)
        app = np.asarray(apparent_c, dtype=np.float64)
        s = self._signal(app) - (1.0 - emissivity) * self._signal(np.asarray(float(reflected_c)))
        return self._from_signal(s / emissivity)

    def apparent_from_surface(
        self, surface_c: np.ndarray, emissivity: float, reflected_c: float
    ) -> np.ndarray:
        """What the camera reads for a surface (the simulator's forward model)."""
        t = np.asarray(surface_c, dtype=np.float64)
        if emissivity >= 1.0:
            return t
        s = emissivity * self._signal(t) + (1.0 - emissivity) * self._signal(
            np.asarray(float(reflected_c))
        )
        return self._from_signal(s)

    def lookup_table(self, emissivity: float, reflected_c: float) -> np.ndarray:
        """float32 table of 65536 entries: surface temperature of each count (NaN outside the
        calibrated range); one table per run makes the per-pixel conversion a single take()."""
        counts = np.arange(65536, dtype=np.float64)
        temps = self.surface_c(self.apparent_c(counts), emissivity, reflected_c)
        return temps.astype(np.float32)

    def range_c(self) -> tuple[float, float]:
        lo, hi = self.apparent_c(np.array([self.min_counts, self.max_counts], dtype=np.float64))
        return float(lo), float(hi)

    def describe(self) -> str:
        lo, hi = self.range_c()
        if self.model == "planck":
            what = f"Planck R={self.planck_r:g} B={self.planck_b:g} F={self.planck_f:g} O={self.planck_o:g}"
        else:
            what = f"{self.model} {self.gain:g} C/count {self.offset:+g} C"
        return f"{what}, calibrated {lo:.1f} .. {hi:.1f} C"


# ---------------------------------------------------------------------- files
def save_conversion(conv: Conversion, path: str | Path) -> Path:
    """Write a radiometric.yaml (OpenCV FileStorage YAML), atomically."""
    from app.core.fileio import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        fs = cv2.FileStorage(str(tmp) + ".yaml", cv2.FILE_STORAGE_WRITE)
        try:
            fs.write("model", conv.model)
            if conv.model == "planck":
                for key in ("planck_r", "planck_b", "planck_f", "planck_o"):
                    fs.write(key, float(getattr(conv, key)))
            else:
                fs.write("gain", float(conv.gain))
                fs.write("offset", float(conv.offset))
            fs.write("min_counts", int(conv.min_counts))
            fs.write("max_counts", int(conv.max_counts))
            if conv.emissivity is not None:
                fs.write("emissivity", float(conv.emissivity))
            if conv.reflected_temp_c is not None:
                fs.write("reflected_temp_c", float(conv.reflected_temp_c))
            fs.write("note", "counts -> apparent degrees C; surface temperatures after emissivity")
        finally:
            fs.release()
        Path(str(tmp) + ".yaml").replace(tmp)
    return path


def _num(fs: cv2.FileStorage, key: str) -> float | None:
    node = fs.getNode(key)
    if node.empty() or node.isNone():
        return None
    if not (node.isReal() or node.isInt()):
        raise ThermalError(f"{key} must be a number")
    return float(node.real())


def load_conversion(path: str | Path) -> Conversion:
    """Read a radiometric.yaml; ThermalError naming the problem when it is unusable."""
    path = Path(path)
    if not path.is_file():
        raise ThermalError(f"The radiometric calibration {path} does not exist.")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_FORMAT_YAML)
    except cv2.error as exc:
        raise ThermalError(
            f"The radiometric calibration {path} is not readable YAML: {exc.msg}"
        ) from exc
    if not fs.isOpened():
        raise ThermalError(f"The radiometric calibration {path} cannot be opened.")
    try:
        node = fs.getNode("model")
        model = node.string() if not node.empty() else "linear"
        try:
            common = {"source": str(path)}
            for key in ("min_counts", "max_counts"):
                v = _num(fs, key)
                if v is not None:
                    common[key] = int(v)  # type: ignore[assignment]
            for key in ("emissivity", "reflected_temp_c"):
                v = _num(fs, key)
                if v is not None:
                    common[key] = v  # type: ignore[assignment]
            if model == "two_point":
                vals = [_num(fs, k) for k in ("counts_1", "temp_1_c", "counts_2", "temp_2_c")]
                if any(v is None for v in vals):
                    raise ThermalError(
                        f"The two-point calibration {path} needs counts_1, temp_1_c, counts_2 "
                        "and temp_2_c."
                    )
                c1, t1, c2, t2 = (float(v) for v in vals)  # type: ignore[arg-type]
                return Conversion.two_point(c1, t1, c2, t2, **common)  # type: ignore[arg-type]
            if model == "planck":
                vals = [_num(fs, k) for k in ("planck_r", "planck_b", "planck_f", "planck_o")]
                if vals[0] is None or vals[1] is None:
                    raise ThermalError(
                        f"The Planck calibration {path} needs planck_r and planck_b."
                    )
                r, b = float(vals[0]), float(vals[1])
                f = 1.0 if vals[2] is None else float(vals[2])
                o = 0.0 if vals[3] is None else float(vals[3])
                return Conversion.planck(r, b, f, o, **common)  # type: ignore[arg-type]
            if model == "linear":
                gain, offset = _num(fs, "gain"), _num(fs, "offset")
                if gain is None or offset is None:
                    raise ThermalError(f"The linear calibration {path} needs gain and offset.")
                return Conversion.linear(gain, offset, **common)  # type: ignore[arg-type]
            raise ThermalError(
                f"The radiometric calibration {path} has model {model!r}; use one of "
                + ", ".join(MODELS)
                + "."
            )
        except ThermalError:
            raise
        except RollerPathError as exc:
            raise ThermalError(f"The radiometric calibration {path}: {exc}") from exc
        except (TypeError, ValueError) as exc:
            raise ThermalError(f"The radiometric calibration {path}: {exc}") from exc
    finally:
        fs.release()


def planck_from_metadata(meta: dict) -> Conversion | None:
    """A Planck conversion from camera metadata (FLIR tags PlanckR1, PlanckR2, PlanckB,
    PlanckF, PlanckO as exiftool names them), or None when they are not all there."""
    try:
        r1 = float(meta["PlanckR1"])
        r2 = float(meta.get("PlanckR2", 1.0))
        b = float(meta["PlanckB"])
        f = float(meta.get("PlanckF", 1.0))
        o = float(meta.get("PlanckO", 0.0))
    except (KeyError, TypeError, ValueError):
        return None
    # FLIR: S = R1 / (R2 * (exp(B/T) - F)) + O, i.e. R = R1 / R2
    return Conversion.planck(r1 / r2, b, f, o, source="metadata")
