"""How a tracking job gets temperatures: the job set-up's three small calls into this package.

* `open_source(spec, radiometric, fps, open_plain)`: with a radiometric calibration asked for,
  the radiometric source of spec (frames16/ of a simulator folder, 16-bit images, a raw 16-bit
  video or camera); when spec gives 8-bit frames, a warning and the plain source (tracking
  carries on without temperatures).
* `resolve(radiometric, source, spec, warnings)`: the conversion to use, or None with a warning
  saying why (no calibration for a 16-bit source, an 8-bit source, a bad calibration file).
* `attach(job, conversion, settings)`: a `ThermalRecorder` as the run's observer (job.thermal),
  sharing the job's pass map (each step swept once; the job's zones are the recorder's).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.core.errors import SourceError
from app.core.thermal.conversion import Conversion, ThermalError, load_conversion
from app.core.thermal.recorder import ThermalConfig, ThermalRecorder

log = logging.getLogger(__name__)


def open_source(
    spec: Any, radiometric: Any, fps: float | None, open_plain: Callable[[], Any], notes: list[str]
) -> Any:
    from app.core.frames.radiometric import NotRadiometricError, open_radiometric

    if radiometric is None:
        return open_plain()
    try:
        return open_radiometric(spec, fps)
    except NotRadiometricError as exc:
        notes.append(f"{exc} Tracking without temperatures.")
        return open_plain()
    except SourceError as exc:
        if "does not exist" in str(exc):
            raise
        notes.append(f"{exc} Tracking without temperatures.")
        return open_plain()


def resolve(radiometric: Any, source: Any, spec: Any, warnings: list[str]) -> Conversion | None:
    from app.core.frames.base import LimitedSource
    from app.core.frames.radiometric import looks_16bit

    inner = source
    while isinstance(inner, LimitedSource):
        inner = inner.inner
    is16 = getattr(inner, "bit_depth", 8) == 16
    if radiometric is None:
        if is16 or looks_16bit(spec):
            warnings.append(
                "the source holds 16-bit (radiometric) frames but no radiometric calibration "
                "was given (--radiometric R.yaml): tracking without temperatures"
            )
        return None
    if not is16:
        warnings.append(
            "temperatures were asked for but the source gives 8-bit frames (grey levels, not "
            "radiometric counts): tracking without temperatures"
        )
        return None
    try:
        if isinstance(radiometric, Conversion):
            radiometric.validate()
            return radiometric
        return load_conversion(Path(str(radiometric)))
    except ThermalError as exc:
        warnings.append(f"{exc}; tracking without temperatures")
        return None


def attach(job: Any, conversion: Conversion | None, settings: Any) -> ThermalRecorder | None:
    job.thermal = None
    if conversion is None:
        return None
    rec = ThermalRecorder(
        job.camera,
        job.ground,
        conversion,
        job.passmap_config,
        ThermalConfig.from_settings(settings, conversion),
    )
    rec.share_passmap(job)
    job.observers.append(rec)
    job.thermal = rec
    return rec
